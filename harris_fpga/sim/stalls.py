"""The stall pattern both engines draw: splitmix64, one draw per decision, in a fixed order.

Amaranth's simulator (:mod:`.pysim`) and the Verilator harness (``harness.cpp``) draw from the
same generator with the same seed, in the same order on every cycle: the input bubble (only
while no pixel is on offer and pixels remain), then the ready of the tap port, then the ready
of the corner port. A draw stalls when its top 32 bits fall below ``stall · 2**32``, so the two
engines stall on exactly the same cycles and agree cycle for cycle at any stall probability.
"""

import numbers

__all__ = ["MAX_STALL", "MAX_SEED", "check_stall_and_seed", "threshold", "Stalls"]

#: Highest stall probability accepted. At 0.99 a frame takes on the order of 10⁴ cycles per
#: pixel, still finite for both engines; beyond it the threshold of a draw approaches 2**32,
#: where every cycle stalls and nothing ever moves.
MAX_STALL = 0.99

#: Seeds are the generator's 64-bit state.
MAX_SEED = 2 ** 64 - 1

_MASK = 2 ** 64 - 1


def check_stall_and_seed(stall, seed):
    """Refuse a stall probability or a seed that neither engine can draw a pattern from.

    A bool is neither a probability nor a seed, though Python counts it a number: ``stall=False``
    or ``seed=True`` is a mistake (an argument in the wrong place), not a request.

    Raises
    ------
    ValueError
        If ``stall`` is not a real number in [0, :data:`MAX_STALL`] or ``seed`` not an integer
        in [0, :data:`MAX_SEED`].
    """
    if not (isinstance(stall, numbers.Real) and not isinstance(stall, bool)
            and 0 <= stall <= MAX_STALL):
        raise ValueError(f"stall must be a probability in [0, {MAX_STALL}], not {stall!r}")
    if not (isinstance(seed, numbers.Integral) and not isinstance(seed, bool)
            and 0 <= seed <= MAX_SEED):
        raise ValueError(f"seed must be an integer in [0, 2**64), not {seed!r}")


def threshold(stall):
    """The 32-bit threshold a draw is compared with: ``round(stall · 2**32)``."""
    return round(float(stall) * 2 ** 32)


class Stalls:
    """Seeded stall decisions: call the object for the next one (True: stall this cycle)."""

    def __init__(self, stall, seed):
        self._threshold = threshold(stall)
        self._state = int(seed)

    def __call__(self):
        self._state = z = (self._state + 0x9E3779B97F4A7C15) & _MASK
        z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & _MASK
        z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & _MASK
        return (z ^ (z >> 31)) >> 32 < self._threshold
