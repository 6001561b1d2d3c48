"""The Harris detector on an iCEBreaker (iCE40UP5K), fed over the FTDI UART.

Run ``python boards/icebreaker.py`` from a checkout, or this module from anywhere::

    python -m harris_fpga.boards.icebreaker --out build/icebreaker [--program]

The 12 MHz oscillator drives the PLL pad (pin 35) directly, and the PLL makes the core clock.
The green LED is lit while a frame is in flight, the red one when the last frame was bad.
"""

import argparse
import sys

from amaranth.hdl import Cat, Elaboratable, Instance, Module, Signal
from amaranth.lib import io
from amaranth_boards.icebreaker import ICEBreakerPlatform

from ..config import HarrisConfig
from ..bitstream import BoardDefaults, BoardTop, board_main, detector_config
from ..bitstream.clocks import ice40_pll, pll_domain
from ..serial.top import SerialDetector
from .fabrics import ICE40_UP5K

#: Defaults: 1024-pixel lines, the 3×3 window, 3 Mbaud (the FT2232H runs it reliably) and a
#: 48 MHz core clock (12 MHz × 4, an exact 16 clocks per bit). The build tries the seeds in
#: turn until one meets timing, in the order written here, the last to meet first: with
#: nearly every logic cell used, each seed stops on another path, so the others are there
#: for a changed netlist (the performance page gives the build's fmax, docs/timing.md each
#: seed's). 48 MHz carries
#: 800×600 at 60 frames/s with VESA blanking (a 40 MHz pixel clock) and 640×480 at 60
#: (25.175 MHz).
#: 1024 rather than 640: the line buffers then fill their block RAMs exactly, so no read-data
#: multiplexers join part-used RAMs, which costs fewer logic cells; 1280 needs more block RAM
#: than the UP5K has. The logic squares' tables take the other 12 block RAMs, so the 5×5 window
#: (10 such squares) does not fit, and neither do the grid selection, the budget unit and the
#: sub-pixel unit (``--cell 32``, ``--budget-unit``, ``--subpixel``), whose memories need block
#: RAM: the sub-pixel unit's six lines of scores alone would take 48.
DEFAULTS = BoardDefaults(config=HarrisConfig(max_width=1024, gaussian=3, cell=None, per_cell=1,
                                             subpixel=False, budget_unit=False),
                         clock_mhz=48.0, baud=3_000_000, seeds=(8, 3, 4, 5, 1, 2))

#: How the UP5K builds the detector: its 8 DSP blocks, the rest of the squares from logic.
FABRIC = ICE40_UP5K

#: Multipliers on the DSPs, and abc9's flip-flop-aware mapping, which packs into fewer logic
#: cells than without it.
SYNTH_OPTS = ["-dsp", "-dff"]

#: nextpnr's timing optimisation after placement, which moves cells on the critical paths
#: (docs/timing.md gives the placements of a 48 MHz netlist with and without it).
PNR_OPTS = ["--opt-timing"]


class ICEBreakerTop(Elaboratable):
    """Pins, PLL and LEDs around :class:`SerialDetector`.

    Parameters
    ----------
    config : HarrisConfig
    clock_hz : float
        Core clock, made by the PLL from 12 MHz.
    baud : int
    """

    def __init__(self, *, config: HarrisConfig, clock_hz: float, baud: int):
        self.pll = ice40_pll(12e6, clock_hz)
        self.link = SerialDetector(config=config, clk_freq=self.pll.f_out, baud=baud,
                                   fabric=FABRIC)

    def elaborate(self, platform):
        m = Module()

        clk12 = platform.request("clk12", dir="-")
        clk = Signal()
        lock = Signal()
        m.submodules.pll = Instance(
            "SB_PLL40_PAD",
            p_FEEDBACK_PATH="SIMPLE",
            p_DIVR=self.pll.divr, p_DIVF=self.pll.divf, p_DIVQ=self.pll.divq,
            p_FILTER_RANGE=self.pll.filter_range,
            i_PACKAGEPIN=clk12.io, i_RESETB=1, i_BYPASS=0,
            o_PLLOUTGLOBAL=clk, o_LOCK=lock,
        )
        # nextpnr derives the core clock's constraint from the oscillator's through the PLL.
        pll_domain(m, clk, lock, hold_cycles=int(15e-6 * self.pll.f_out), async_reset=True)

        m.submodules.link = link = self.link
        uart = platform.request("uart", 0, dir={"rx": "-", "tx": "-"})
        m.submodules.rx = rx = io.Buffer("i", uart.rx)
        m.submodules.tx = tx = io.Buffer("o", uart.tx)
        led_g = platform.request("led_g", 0, dir="-")
        led_r = platform.request("led_r", 0, dir="-")
        m.submodules.led_g = green = io.Buffer("o", led_g)
        m.submodules.led_r = red = io.Buffer("o", led_r)
        # The output pins are driven from flip-flops of their own, with no enable: the placer
        # puts them by the pins, and the link's logic stays by the link. Driven straight from
        # the link's registers, a 48 MHz build's critical path ran from the parser through the
        # green LED's register enable, beside its pin, most of it routing.
        pins = Signal(3, init=0b001)
        m.d.sync += pins.eq(Cat(link.tx, link.busy, link.error))
        m.d.comb += [
            link.rx.eq(rx.i),
            tx.o.eq(pins[0]),
            green.o.eq(pins[1]),
            red.o.eq(pins[2]),
        ]
        return m


def make_top(args: argparse.Namespace) -> BoardTop:
    """The platform, the top-level, its detector configuration and its real clock."""
    config = detector_config(args)
    top = ICEBreakerTop(config=config, clock_hz=args.clock_mhz * 1e6, baud=args.baud)
    return ICEBreakerPlatform(), top, config, top.pll.f_out


def main(argv: list[str] | None = None) -> int:
    """``python boards/icebreaker.py``: build, report and optionally program; the exit status."""
    return board_main(board="icebreaker", make_top=make_top, defaults=DEFAULTS,
                      synth_opts=SYNTH_OPTS, pnr_opts=PNR_OPTS, argv=argv)


if __name__ == "__main__":
    sys.exit(main())
