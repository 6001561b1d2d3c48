"""PLL settings and the reset that goes with a PLL-generated clock domain.

The solvers search the divider space exhaustively (it is small) and return the setting whose
output is closest to the request, within each family's documented VCO and phase-detector ranges.
"""

from dataclasses import dataclass

from amaranth.hdl import ClockDomain, ClockSignal, Signal
from amaranth.lib.cdc import FFSynchronizer, ResetSynchronizer

__all__ = ["ICE40PLL", "ECP5PLL", "ice40_pll", "ecp5_pll", "pll_domain"]


@dataclass(frozen=True)
class ICE40PLL:
    """Dividers of an iCE40 ``SB_PLL40_*`` in SIMPLE feedback mode.

    ``f_out = f_in · (divf + 1) / ((divr + 1) · 2**divq)``.
    """

    f_in: float
    divr: int
    divf: int
    divq: int
    filter_range: int

    @property
    def f_out(self):
        return self.f_in * (self.divf + 1) / ((self.divr + 1) * 2 ** self.divq)


@dataclass(frozen=True)
class ECP5PLL:
    """Dividers of an ECP5 ``EHXPLLL`` with CLKOP fed back.

    ``f_out = f_in · clkfb_div / clki_div``; the VCO runs at ``f_out · clkop_div``.
    """

    f_in: float
    clki_div: int
    clkfb_div: int
    clkop_div: int

    @property
    def f_out(self):
        return self.f_in * self.clkfb_div / self.clki_div


def _check(f_in, f_out):
    for name, f in (("input", f_in), ("output", f_out)):
        if not isinstance(f, (int, float)) or isinstance(f, bool) or f <= 0:
            raise ValueError(f"PLL {name} frequency must be a positive number, not {f!r}")


def ice40_pll(f_in, f_out):
    """The iCE40 PLL setting closest to ``f_out``.

    The ranges are those of the iCE40 sysCLOCK PLL guide (and icepll): phase detector
    10–133 MHz, VCO 533–1066 MHz, output 16–275 MHz.

    Raises
    ------
    ValueError
        If no setting reaches within 1 % of ``f_out``.
    """
    _check(f_in, f_out)
    best = None
    for divr in range(16):
        f_pfd = f_in / (divr + 1)
        if not 10e6 <= f_pfd <= 133e6:
            continue
        for divf in range(128):
            f_vco = f_pfd * (divf + 1)
            if not 533e6 <= f_vco <= 1066e6:
                continue
            for divq in range(1, 7):
                f = f_vco / 2 ** divq
                if 16e6 <= f <= 275e6 and (best is None or abs(f - f_out) < abs(best[0] - f_out)):
                    best = f, divr, divf, divq, f_pfd
    if best is None or abs(best[0] - f_out) > 0.01 * f_out:
        raise ValueError(f"An iCE40 PLL cannot make {f_out / 1e6:g} MHz from {f_in / 1e6:g} MHz")
    _, divr, divf, divq, f_pfd = best
    # Loop filter range by phase-detector frequency, as icepll chooses it.
    filter_range = next(i + 1 for i, top in enumerate((17e6, 26e6, 44e6, 66e6, 101e6, 1e12))
                        if f_pfd < top)
    return ICE40PLL(f_in, divr, divf, divq, filter_range)


def ecp5_pll(f_in, f_out):
    """The ECP5 PLL setting closest to ``f_out``.

    The ranges are those of the ECP5 sysCLOCK guide (and ecppll): phase detector
    3.125–400 MHz, VCO 400–800 MHz, output 3.125–400 MHz.

    Raises
    ------
    ValueError
        If no setting reaches within 1 % of ``f_out``.
    """
    _check(f_in, f_out)
    best = None
    for clki_div in range(1, 129):
        if not 3.125e6 <= f_in / clki_div <= 400e6:
            continue
        for clkfb_div in range(1, 81):
            f = f_in * clkfb_div / clki_div
            if not 3.125e6 <= f <= 400e6:
                continue
            for clkop_div in range(1, 129):
                if 400e6 <= f * clkop_div <= 800e6:
                    if best is None or abs(f - f_out) < abs(best[0] - f_out):
                        best = f, clki_div, clkfb_div, clkop_div
                    break
    if best is None or abs(best[0] - f_out) > 0.01 * f_out:
        raise ValueError(f"An ECP5 PLL cannot make {f_out / 1e6:g} MHz from {f_in / 1e6:g} MHz")
    _, clki_div, clkfb_div, clkop_div = best
    return ECP5PLL(f_in, clki_div, clkfb_div, clkop_div)


def pll_domain(m, clk, lock, *, hold_cycles, async_reset=False):
    """Make ``sync`` from a PLL output, in reset until the PLL locks and ``hold_cycles`` after.

    The hold also covers the iCE40 block RAMs, which read as zero for a few microseconds after
    configuration. Reset is released synchronously to ``clk``.

    Parameters
    ----------
    m : Module
    clk : Signal
        The PLL's (global) output.
    lock : Signal
        The PLL's lock output.
    hold_cycles : int
    async_reset : bool
        Whether ``sync``'s flip-flops take the reset asynchronously. An iCE40 flip-flop's
        synchronous reset acts only while its clock enable is high, so Yosys ORs a synchronous
        reset into the enable logic of every flip-flop with both: the reset net then reaches
        LUT inputs all over the device, off the global network, and that logic sits on the
        enables' paths. An asynchronous reset goes to the flip-flops' reset pins alone; it is
        still asserted and released in step with ``clk``, by the synchroniser.
    """
    m.domains.sync = sync = ClockDomain("sync", async_reset=async_reset)
    m.domains.pll_por = ClockDomain("pll_por", reset_less=True, local=True)
    m.d.comb += [sync.clk.eq(clk), ClockSignal("pll_por").eq(clk)]
    # The lock output is asynchronous to the clock, so it is synchronised before use. On the
    # iCE40 that also leaves the synchroniser's first flip-flop the one cell that nextpnr pins
    # beside the PLL (it routes LOCK through the logic tile next to it), not every reader.
    locked = Signal()
    m.submodules.lock_sync = FFSynchronizer(lock, locked, o_domain="pll_por")
    timer = Signal(range(hold_cycles + 1))
    ready = Signal()
    with m.If(~locked):
        m.d.pll_por += [timer.eq(0), ready.eq(0)]
    with m.Elif(timer == hold_cycles):
        m.d.pll_por += ready.eq(1)
    with m.Else():
        m.d.pll_por += timer.eq(timer + 1)
    m.submodules.reset_sync = ResetSynchronizer(~ready, domain="sync")
