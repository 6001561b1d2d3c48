"""The Harris detector on a ULX3S (ECP5 LFE5U), fed over the FTDI UART.

Run ``python boards/ulx3s.py`` from a checkout, or this module from anywhere::

    python -m harris_fpga.boards.ulx3s --out build/ulx3s [--variant 12F|25F|45F|85F] [--program]

The 25 MHz oscillator feeds an EHXPLLL that makes the core clock. LED 0 is lit while a frame
is in flight, LED 1 when the last frame was bad.
"""

import argparse
import sys

from amaranth.hdl import Elaboratable, Instance, Module, Signal
from amaranth.lib import io
from amaranth_boards.ulx3s import (ULX3S_12F_Platform, ULX3S_25F_Platform, ULX3S_45F_Platform,
                                   ULX3S_85F_Platform)

from ..config import HarrisConfig
from ..bitstream import BoardDefaults, BoardTop, board_main, detector_config
from ..bitstream.clocks import ecp5_pll, pll_domain
from ..serial.top import SerialDetector
from .fabrics import ECP5

#: Variant → platform.
VARIANTS = {
    "12F": ULX3S_12F_Platform,
    "25F": ULX3S_25F_Platform,
    "45F": ULX3S_45F_Platform,
    "85F": ULX3S_85F_Platform,
}
DEFAULT_VARIANT = "85F"

#: Defaults: 1080p lines, the 5×5 window, 3 Mbaud (the FT231X's top rate) and a 150 MHz core
#: clock (an exact 50 clocks per bit), the first above 1080p60's 148.5 MHz with CEA-861
#: blanking that is a whole number of clocks per bit. With the front-end units all built
#: (32-pixel cells of 8 corners, sub-pixel centroids, budget) the build tries the seeds in
#: turn until one meets timing, in the order written here, the last to meet first (the
#: performance page gives the build's fmax, docs/timing.md each seed's).
#: They are the 85F's: a variant they do not fit builds the largest configuration that does
#: (:mod:`harris_fpga.bitstream.fit`).
DEFAULTS = BoardDefaults(config=HarrisConfig(max_width=1920, gaussian=5, cell=32, per_cell=8,
                                             subpixel=True, budget_unit=True),
                         clock_mhz=150.0, baud=3_000_000, seeds=(3, 1, 2),
                         variant=DEFAULT_VARIANT)

#: How the ECP5 builds the detector: its own blocks and the registers 150 MHz needs.
FABRIC = ECP5

#: synth_ecp5 as it comes: it maps the memories that remain (the receive buffer) and the
#: logic; the DSP blocks and line memories are already instances.
SYNTH_OPTS = []


class ULX3STop(Elaboratable):
    """Pins, PLL and LEDs around :class:`SerialDetector`.

    Parameters
    ----------
    config : HarrisConfig
    clock_hz : float
        Core clock, made by the PLL from 25 MHz.
    baud : int
    """

    def __init__(self, *, config: HarrisConfig, clock_hz: float, baud: int):
        self.pll = ecp5_pll(25e6, clock_hz)
        self.link = SerialDetector(config=config, clk_freq=self.pll.f_out, baud=baud,
                                   fabric=FABRIC)

    def elaborate(self, platform):
        m = Module()
        pll = self.pll

        clk25 = platform.request("clk25", dir="-")
        m.submodules.clk25 = clk25_buf = io.Buffer("i", clk25)
        clk = Signal()
        lock = Signal()
        m.submodules.pll = Instance(
            "EHXPLLL",
            a_FREQUENCY_PIN_CLKI=f"{pll.f_in / 1e6:g}",
            a_FREQUENCY_PIN_CLKOP=f"{pll.f_out / 1e6:g}",
            a_ICP_CURRENT="12", a_LPF_RESISTOR="8",
            a_MFG_ENABLE_FILTEROPAMP="1", a_MFG_GMCREF_SEL="2",
            p_PLLRST_ENA="DISABLED", p_INTFB_WAKE="DISABLED", p_STDBY_ENABLE="DISABLED",
            p_DPHASE_SOURCE="DISABLED", p_OUTDIVIDER_MUXA="DIVA",
            p_CLKOP_ENABLE="ENABLED", p_FEEDBK_PATH="CLKOP",
            p_CLKI_DIV=pll.clki_div, p_CLKFB_DIV=pll.clkfb_div,
            p_CLKOP_DIV=pll.clkop_div, p_CLKOP_CPHASE=pll.clkop_div - 1, p_CLKOP_FPHASE=0,
            i_CLKI=clk25_buf.i, i_CLKFB=clk, i_RST=0, i_STDBY=0,
            i_PHASESEL0=0, i_PHASESEL1=0, i_PHASEDIR=1, i_PHASESTEP=1, i_PHASELOADREG=1,
            i_PLLWAKESYNC=0, i_ENCLKOP=0,
            o_CLKOP=clk, o_LOCK=lock,
        )
        # nextpnr derives the core clock's constraint from the oscillator's through the PLL.
        pll_domain(m, clk, lock, hold_cycles=int(15e-6 * pll.f_out))

        m.submodules.link = link = self.link
        uart = platform.request("uart", 0, dir="-")
        m.submodules.rx = rx = io.Buffer("i", uart.rx)
        m.submodules.tx = tx = io.Buffer("o", uart.tx)
        m.submodules.led_busy = busy = io.Buffer("o", platform.request("led", 0, dir="-"))
        m.submodules.led_error = error = io.Buffer("o", platform.request("led", 1, dir="-"))
        m.d.comb += [
            link.rx.eq(rx.i),
            tx.o.eq(link.tx),
            busy.o.eq(link.busy),
            error.o.eq(link.error),
        ]
        return m


def make_top(args: argparse.Namespace) -> BoardTop:
    """The platform, the top-level, its detector configuration and its real clock."""
    config = detector_config(args)
    top = ULX3STop(config=config, clock_hz=args.clock_mhz * 1e6, baud=args.baud)
    return VARIANTS[args.variant](), top, config, top.pll.f_out


def main(argv: list[str] | None = None) -> int:
    """``python boards/ulx3s.py``: build, report and optionally program; the exit status."""
    return board_main(board="ulx3s", make_top=make_top, defaults=DEFAULTS,
                      synth_opts=SYNTH_OPTS, variants=VARIANTS, argv=argv)


if __name__ == "__main__":
    sys.exit(main())
