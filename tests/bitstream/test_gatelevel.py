"""Gate-level simulation: each board's design as Yosys synthesises it, against the model.

The design is the one the board file builds with its defaults (``make_top`` on ``DEFAULTS``):
its front-end units, its fabric (DSP budget, its own multipliers and line memories, the
registers it needs), its ``synth_*`` options, its line length and window; for the board top,
its clock, baud and receive buffer. The netlist is simulated cell by cell with Yosys's models
under Verilator: the detector alone on a photo crop and the two extremes that stress the
arithmetic and the suppression most, and frames back to back whose budget carries a threshold
from one to the next; the UART board top with the link's bytes on its rx pin, bit by bit, and
its tx pin decoded by the host protocol. The detector's netlist also moves cycle for cycle as
the RTL simulated with the board's fabric (``simulate(..., fabric=...)``).
"""

import subprocess
import time

import numpy as np
import pytest


from harris_fpga.bitstream.gatelevel import synthesize, synthesize_netlist, yosys_share
from harris_fpga.bitstream.netlist import read_netlist, unregistered_dsps
from harris_fpga.boards import board_design
from harris_fpga.gateware.core import HarrisDetector
from harris_fpga.gateware.square import LogicSquare
from harris_fpga.link.protocol import RecordDecoder, StartRecord, encode_frame, pixel_crc
from harris_fpga.link.simlink import quiet_patience
from harris_fpga.model import harris_sequence
from harris_fpga.serial.serializer import board_fields
from harris_fpga.sim import simulate
from harris_fpga.sim.toolchain import find_verilator
from tests.images import crop, extremes


def boards(icebreaker, ulx3s, *ulx3s_marks):
    """Both boards, each with the minutes its case takes, as measured (for the deal in conftest)."""
    return [pytest.param("icebreaker", marks=pytest.mark.slow(minutes=icebreaker)),
            pytest.param("ulx3s", marks=[pytest.mark.slow(minutes=ulx3s), *ulx3s_marks])]


#: Family → the DSP block Yosys maps a multiplier to.
DSP = {"ice40": "SB_MAC16", "ecp5": "MULT18X18D"}


def frame_cases(config):
    """Label → frames with their run-time parameters, for the hardware ``config`` builds.

    Each frame's threshold and, where the board has them, a budget and the all-maxima switch;
    the back-to-back case gives the second frame the threshold the budget picks from the
    first's corners.
    """
    h, w = 48, 64
    photo, other = crop("camera", h, w), crop("astronaut", h, w)
    white, checkerboard = extremes(h, w)["white"], extremes(h, w)["checkerboard"]
    budget = dict(budget=20) if config.budget_unit else {}
    cases = {label: [(gray, config.at(threshold=0, **budget))]
             for label, gray in (("photo", photo), ("white", white),
                                 ("checkerboard", checkerboard))}
    sequence = [(photo, config.at(threshold=0, **budget)),
                (other, config.at(threshold=2_000, **budget))]
    if config.cell is not None:
        sequence.append((photo, config.at(threshold=5_000, all_maxima=True)))
    cases["back_to_back"] = sequence
    return cases


def _timed(label, start, **figures):
    print(f"{label}: " + ", ".join(f"{k} {v:.1f} s" for k, v in figures.items())
          + f" ({time.perf_counter() - start:.1f} s in all)")


@pytest.mark.parametrize("name", boards(2, 4))
def test_board_detector_netlist_is_bit_exact(name, tmp_path):
    platform, link, synth_opts = board_design(name)
    detector, config = link.detector, link.config
    start = time.perf_counter()
    netlist = synthesize(detector, platform=platform, synth_opts=synth_opts, out_dir=tmp_path)
    cells = netlist.cell_counts()
    assert cells.get(DSP[netlist.family], 0) == \
        HarrisDetector.multipliers(config) - detector.lut_squares
    assert unregistered_dsps(netlist.netlist()) == {}
    netlist.compile()

    simulated = rtl = 0.0
    for label, frames in frame_cases(config).items():
        want, runs = harris_sequence(frames), {}
        for stall in (0.0, 0.3):
            got, seconds = netlist.run(frames, stall=stall, seed=len(label))
            runs[stall] = got
            simulated += seconds
            assert len(got) == len(frames)
            for index, (frame, expected) in enumerate(zip(got, want)):
                where = f"{name} {label} frame {index}, stall {stall}"
                np.testing.assert_array_equal(frame.corners, expected["corners"],
                                              err_msg=where)
                assert frame.threshold == expected["threshold"], where
                assert frame.cycles > frames[index][0].size, where
        if len(frames) == 1:
            # The RTL with the board's fabric, in the simulation engines' own harness (which
            # stalls the taps too, so without stalls): every corner and the closing record in
            # the netlist's cycle. Yosys has kept every register, and the fabric states the
            # build's latencies.
            (frame,), ((gray, given),) = runs[0.0], frames
            begun = time.perf_counter()
            result = simulate(gray, given, backend="verilator", fabric=detector.fabric)
            rtl += time.perf_counter() - begun
            where = f"{name} {label}: the netlist's cycles and the RTL's"
            np.testing.assert_array_equal(frame.corner_cycles, result.corner_cycles,
                                          err_msg=where)
            assert frame.cycles == result.cycles, where
        if label == "photo":
            # The photo has corners to get right, offsets included where the board has them.
            assert len(want[0]["corners"]) > 20
            assert np.any(want[0]["corners"][:, 3:] != 0) == config.subpixel
        if label == "back_to_back" and config.budget_unit:
            assert want[1]["threshold"] != frames[1][1].threshold
    _timed(f"{name} detector", start, synthesis=netlist.synth_s, compile=netlist.compile_s,
           simulation=simulated, rtl=rtl)


@pytest.mark.parametrize("name", boards(3, 8))
def test_board_uart_top_netlist_is_bit_exact(name, tmp_path):
    platform, link, synth_opts = board_design(name)
    config = link.config
    start = time.perf_counter()
    netlist = synthesize(link, platform=platform, synth_opts=synth_opts, out_dir=tmp_path)
    netlist.compile()

    h, w = 24, 32
    budget = dict(budget=6) if config.budget_unit else {}
    frames = [(crop("camera", h, w), config.at(threshold=0, **budget)),
              (crop("astronaut", h, w), config.at(threshold=1_000, **budget))]
    if config.cell is not None:
        frames.append((crop("camera", h, w), config.at(threshold=1_000, all_maxima=True)))
    sent = b"".join(encode_frame(gray, c.threshold, c.budget, c.all_maxima)
                    for gray, c in frames)
    received, cycles, seconds = netlist.run(sent, quiet_cycles=quiet_patience(link, [sent],
                                                                            whole=True))
    decoded = RecordDecoder().feed(received)
    assert len(decoded) == len(frames)
    for index, (frame, (gray, _), want) in enumerate(zip(decoded, frames,
                                                         harris_sequence(frames))):
        where = f"{name} frame {index}"
        assert frame.problems(pixel_crc(gray)) == [], where
        assert frame.start == StartRecord(w, h, **board_fields(config)), where
        np.testing.assert_array_equal(frame.corners, want["corners"], err_msg=where)
        assert frame.threshold == want["threshold"], where
    assert sum(len(frame.corners) for frame in decoded) > 10
    if config.budget_unit:
        assert decoded[1].threshold != frames[1][1].threshold
    assert cycles > 10 * link.divisor * len(sent)
    _timed(f"{name} UART top (divisor {link.divisor}, {cycles} cycles)", start,
           synthesis=netlist.synth_s, compile=netlist.compile_s, simulation=seconds)


#: Drives every gradient value into the square, one a clock, and prints each square as it
#: comes out: ``p`` shows the square of the value ``latency − 1`` clocks before.
_SQUARE_BENCH = """
module bench;
  reg clk = 0, en = 1; reg signed [10:0] x; integer v;
  wire [19:0] p;
  netlist dut(.clk(clk), .rst(1'b0), .x(x), .en(en), .p(p));
  initial begin
    for (v = -1023; v < 1023 + %(latency)d; v = v + 1) begin
      x = v; #1 clk = 1; #1 clk = 0;
      if (v >= -1023 + %(latency)d - 1) $display("%%0d", p);
    end
    $finish;
  end
endmodule
"""


@pytest.mark.slow(minutes=1)
def test_logic_square_netlist_squares_every_gradient(tmp_path):
    """The iCEBreaker's squares built without a multiplier, as its synthesis maps them: their
    tables in block RAM, whose initial contents are what a wrong mapping gets wrong.
    """
    platform, _, synth_opts = board_design("icebreaker")
    synthesize_netlist(LogicSquare(), platform=platform, synth_opts=synth_opts, out_dir=tmp_path)
    cells = [cell["type"] for cell in read_netlist(tmp_path / "netlist.json")["cells"].values()]
    assert cells.count("SB_RAM40_4K") == 3

    (tmp_path / "bench.v").write_text(_SQUARE_BENCH % {"latency": LogicSquare.latency})
    exe, env, _ = find_verilator()
    models = yosys_share() / "ice40" / "cells_sim.v"
    subprocess.run([exe, "--binary", "--timing", "-CFLAGS", "-fcoroutines", "-Wno-fatal",
                    "-Wno-lint", "-Wno-style", "-DNO_ICE40_DEFAULT_ASSIGNMENTS",
                    "--top-module", "bench", "-o", "bench", "-MAKEFLAGS",
                    "OPT_FAST=-O1 OPT_SLOW=-O1 OPT_GLOBAL=-O1",
                    "bench.v", "netlist.v", str(models)],
                   cwd=tmp_path, env=env, check=True, capture_output=True)
    done = subprocess.run([str(tmp_path / "obj_dir" / "bench")], capture_output=True,
                          text=True, check=True)
    got = np.array([int(line) for line in done.stdout.splitlines() if line.isdigit()])
    gradients = np.arange(-1023, 1024)
    np.testing.assert_array_equal(got, gradients ** 2)
