"""Which engine a run uses when none is named, and what Amaranth's simulator would cost.

Amaranth's simulator is the reference engine, so it runs wherever it finishes within
:data:`PYSIM_BUDGET_S`: crops and thumbnails. Larger frames, the bundled photo included, go to
Verilator, which compiles the design once (then cached) and runs far faster;
docs/performance.md gives both engines' rates and the compile's seconds.
"""

import shutil

__all__ = ["PYSIM_CYCLES_PER_S", "PYSIM_BUDGET_S", "expected_cycles", "pysim_seconds",
           "choose_backend", "duration"]

#: Amaranth's simulator on this command's default design for the bundled photo (3×3 window,
#: the grid selection, sub-pixel and budget units), in cycles per CPU second (it uses one
#: core, so per second on an idle machine), elaboration included: the benchmark's "Amaranth
#: simulator rate behind the engine choice" row (``python -m harris_fpga.bench.pysim_rate``) of
#: docs/performance.md, which a test holds this to.
PYSIM_CYCLES_PER_S = 588
#: The 5×5 window's cost, an estimate from its extra adders and line, which no benchmark
#: section measures.
_GAUSSIAN_5_SLOWDOWN = 1.2
#: Without the grid selection, sub-pixel and budget units the design is faster: the plain
#: design's cycles per CPU second over the default's, from the same section.
_FRONT_END_SLOWDOWN = 1.95

#: Longest estimated run for which Amaranth's simulator is chosen by default.
PYSIM_BUDGET_S = 90


def expected_cycles(pixels, stall):
    """Cycles a frame takes, roughly: one per pixel, and more under stalls (an input bubble
    and an output hold each cost cycles).
    """
    return pixels / (1 - stall) ** 2


def pysim_seconds(pixels, config, stall, cycles=None):
    """Estimated seconds of Amaranth's simulator on a frame of ``pixels`` pixels, or on
    ``cycles`` cycles where they are known (frames at a video timing, blanking included).
    """
    rate = PYSIM_CYCLES_PER_S / (_GAUSSIAN_5_SLOWDOWN if config.gaussian == 5 else 1)
    if config.cell is None and not config.subpixel and not config.budget_unit:
        rate *= _FRONT_END_SLOWDOWN
    return (expected_cycles(pixels, stall) if cycles is None else cycles) / rate


def duration(seconds):
    """A rough duration for people: ``45 s``, ``12 min``, ``2.4 h``."""
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h"


def choose_backend(pixels, config, *, stall=0.0, vcd=False, cycles=None):
    """The engine for a run, and the one-line reason.

    ``pixels`` are those of the frame, or of every frame of a sequence, whose ``cycles``,
    when given, are the estimate's (a video timing's blanking included).

    Returns
    -------
    tuple[str, str]
        ``("pysim" or "verilator", reason)``.
    """
    estimate = pysim_seconds(pixels, config, stall, cycles)
    if vcd:
        return "pysim", f"a VCD waveform needs it (about {duration(estimate)})"
    amount = f"{pixels:,} pixels" + ("" if cycles in (None, pixels) else
                                     f" ({cycles:,} cycles with blanking)")
    if estimate <= PYSIM_BUDGET_S:
        what = "this frame" if cycles is None else f"the {amount}"
        return "pysim", f"Amaranth's simulator finishes {what} in about {duration(estimate)}"
    missing = [tool for tool in ("perl", "make", "c++") if shutil.which(tool) is None]
    if missing:
        return "pysim", (f"about {duration(estimate)}: Verilator would be faster but needs "
                         f"{', '.join(missing)} (apt-get install perl make g++)")
    return "verilator", (f"Amaranth's simulator would need about {duration(estimate)} for "
                         f"{amount}")
