"""The seed sweep with the real toolchain, on a design small enough to place in seconds, and
its command line.
"""

import argparse
import json
from pathlib import Path

import pytest
from amaranth.hdl import Elaboratable, Module, Signal
from amaranth.lib import io
from amaranth_boards.icebreaker import ICEBreakerPlatform

from harris_fpga.bitstream import build_board
from harris_fpga.bitstream.options import seed_range
from harris_fpga.bitstream.report import format_summary
from harris_fpga.config import HarrisConfig


class _Blinky(Elaboratable):
    """A counter on an LED: a design nextpnr places in a second or two."""

    def elaborate(self, platform):
        m = Module()
        count = Signal(24)
        m.d.sync += count.eq(count + 1)
        m.submodules.led = led = io.Buffer("o", platform.request("led_g", 0, dir="-"))
        m.d.comb += led.o.eq(count[-1])
        return m


# The toolchain itself: Yosys and three nextpnr placements of a counter (16 to 48 s at a load
# average of about 10), where the stand-ins of test_steps.py take seconds but write no real
# report.
@pytest.mark.slow(minutes=1)
def test_a_sweep_of_a_small_design_places_each_seed_once(tmp_path):
    lines = []
    report = build_board(ICEBreakerPlatform(), _Blinky(), board="blinky", out_dir=str(tmp_path),
                         config=HarrisConfig(), clock_hz=12e6, baud=115_200, seeds=(1, 2, 3),
                         jobs=2, log=lines.append)
    build = tmp_path / "build"
    placements = report["placements"]
    assert [p["seed"] for p in placements] == [1, 2, 3] and report["sweep"] is True
    # Each seed's own report, as nextpnr wrote it, gives the fmax the sweep recorded.
    for p in placements:
        own = json.loads((build / f"top.report.seed{p['seed']}.json").read_text())
        assert p["fmax_mhz"] == round(min(c["achieved"] for c in own["fmax"].values()), 2)
        assert p["met"] is (p["fmax_mhz"] >= 12.0)
        assert (build / f"top.seed{p['seed']}.tim").is_file()
        assert not (build / f"top.seed{p['seed']}.asc").exists()
    # The fastest is kept, packed and reported.
    best = max(placements, key=lambda p: p["fmax_mhz"])
    assert (report["seed"], report["fmax_mhz"]) == (best["seed"], best["fmax_mhz"])
    assert Path(report["bitstream"]).stat().st_size > 0
    assert sum(line.startswith("      seed ") for line in lines) == 3
    assert f"seed {best['seed']} {best['fmax_mhz']:.2f} MHz" in format_summary(report)


@pytest.mark.parametrize("text, seeds", [
    ("1-8", (1, 2, 3, 4, 5, 6, 7, 8)),
    ("3", (3,)),
    ("1-3,9,2-4", (1, 2, 3, 9, 4)),
])
def test_sweep_seeds(text, seeds):
    assert seed_range(text) == seeds


@pytest.mark.parametrize("text, message", [
    ("1-x", "seeds must be ranges like 1-8"),
    ("", "seeds must be ranges like 1-8"),
    ("5-2", "seed range 5-2 is empty"),
])
def test_bad_sweep_seeds(text, message):
    with pytest.raises(argparse.ArgumentTypeError, match=message):
        seed_range(text)
