import dataclasses

import numpy as np
import pytest
from amaranth.sim import Simulator

from harris_fpga.gateware.video_timing import VideoTimingGenerator
from harris_fpga.video_modes import MODES

FIELDS = ("de", "hsync", "vsync", "line_start", "frame_start", "x", "y")
TEST = MODES["test"]


def run(mode, cycles):
    """The generator's outputs over its first ``cycles`` clocks after reset, field by field."""
    dut = VideoTimingGenerator(mode)
    got = {name: [] for name in FIELDS}

    async def bench(ctx):
        for _ in range(cycles):
            o = ctx.get(dut.o)
            for name in FIELDS:
                got[name].append(int(getattr(o, name)))
            await ctx.tick()

    sim = Simulator(dut)
    sim.add_clock(1e-8)
    sim.add_testbench(bench)
    sim.run()
    return {name: np.array(values) for name, values in got.items()}


def runs(active):
    """``(start, length)`` of each run of ones."""
    edges = np.diff(np.concatenate([[0], active.astype(int), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    return list(zip(starts.tolist(), (ends - starts).tolist()))


def expected_frame(mode):
    """Per pixel of one frame, from its first active pixel, whether it is active, in the hsync
    pulse and in the vsync pulse, laid out as the mode's numbers say: a line is
    ``width`` active pixels, the front porch, the sync, the back porch, and a frame its lines
    likewise; the vsync pulse runs from the hsync leading edge of the first sync line for
    ``v_sync`` whole lines (CEA-861's progressive timing).
    """
    line = np.array([1] * mode.width + [0] * (mode.h_front + mode.h_sync + mode.h_back))
    hpulse = np.zeros(mode.h_total, int)
    hpulse[mode.width + mode.h_front:][:mode.h_sync] = 1
    lines = np.array([1] * mode.height + [0] * (mode.v_front + mode.v_sync + mode.v_back))
    de = (lines[:, None] * line[None, :]).ravel()
    hs = np.tile(hpulse, mode.v_total)
    vs = np.zeros(mode.frame_cycles, int)
    start = (mode.height + mode.v_front) * mode.h_total + mode.width + mode.h_front
    vs[(start + np.arange(mode.v_sync * mode.h_total)) % mode.frame_cycles] = 1
    return de, hs, vs


VARIANTS = {
    "test": TEST,
    "negative syncs": dataclasses.replace(TEST, h_positive=False, v_positive=False),
    # The hsync pulse right after the active pixels; the vsync pulse reaching into the next
    # frame's first line, where its trailing edge falls on that line's hsync.
    "no front porch, no vertical back porch": dataclasses.replace(TEST, h_front=0, v_back=0),
    "no back porch, no vertical front porch": dataclasses.replace(TEST, h_back=0, v_front=0),
}


@pytest.mark.parametrize("name", VARIANTS)
def test_whole_frames(name):
    mode = VARIANTS[name]
    frames = 2
    got = run(mode, frames * mode.frame_cycles + mode.h_total)
    n = len(got["de"])
    de, hs, vs = (np.resize(a, n) for a in expected_frame(mode))
    hsync_active = got["hsync"] == int(mode.h_positive)
    vsync_active = got["vsync"] == int(mode.v_positive)
    np.testing.assert_array_equal(got["de"], de)
    np.testing.assert_array_equal(hsync_active, hs)
    np.testing.assert_array_equal(vsync_active, vs)

    # The same, measured: active pixels per line and lines per frame, the sync pulses'
    # positions and widths.
    rows = runs(got["de"])
    assert [length for _, length in rows] == [mode.width] * (frames * mode.height + 1)
    starts = np.array([s for s, _ in rows])
    assert set(np.diff(starts[:mode.height])) == {mode.h_total}
    assert starts[mode.height] - starts[mode.height - 1] == \
        (1 + mode.v_front + mode.v_sync + mode.v_back) * mode.h_total
    pulses = runs(hsync_active)
    assert {length for _, length in pulses} == {mode.h_sync}
    assert {s % mode.h_total for s, _ in pulses} == {mode.width + mode.h_front}
    vpulses = [(s, length) for s, length in runs(vsync_active)
               if s > 0]      # not the end of a pulse begun before reset (no back porch)
    assert len(vpulses) == frames
    for s, length in vpulses:
        assert length == mode.v_sync * mode.h_total
        assert s % mode.frame_cycles == \
            (mode.height + mode.v_front) * mode.h_total + mode.width + mode.h_front

    # Positions and strobes: each active pixel in raster order, the strobes on the first of
    # each line and of each frame.
    active = got["de"] == 1
    ys, xs = np.divmod(np.arange(frames * mode.width * mode.height) % (mode.width * mode.height),
                       mode.width)
    np.testing.assert_array_equal(got["x"][active][:len(xs)], xs)
    np.testing.assert_array_equal(got["y"][active][:len(ys)], ys)
    np.testing.assert_array_equal(np.flatnonzero(got["line_start"]), starts)
    np.testing.assert_array_equal(np.flatnonzero(got["frame_start"]),
                                  mode.frame_cycles * np.arange(frames + 1))
    # Through blanking the positions count on, to the last of the line and of the frame.
    assert got["x"].max() == mode.h_total - 1 and got["y"].max() == mode.v_total - 1


@pytest.mark.parametrize("name", [name for name in MODES if name != "test"])
def test_first_line_of_each_standard_mode(name):
    mode = MODES[name]
    got = run(mode, mode.h_total + mode.width + 1)
    line = slice(0, mode.h_total)
    assert runs(got["de"][line]) == [(0, mode.width)]
    idle = int(not mode.h_positive)
    assert runs(got["hsync"][line] != idle) == [(mode.width + mode.h_front, mode.h_sync)]
    # No vsync in the frame's first lines: it sits at its idle level.
    assert set(got["vsync"]) == {int(not mode.v_positive)}
    np.testing.assert_array_equal(got["x"][line], np.arange(mode.h_total))
    assert set(got["y"][line]) == {0}
    # The second line starts.
    assert runs(got["de"][mode.h_total:]) == [(0, mode.width)]
    assert got["y"][mode.h_total] == 1 and got["x"][mode.h_total] == 0
    assert np.flatnonzero(got["line_start"]).tolist() == [0, mode.h_total]
    assert np.flatnonzero(got["frame_start"]).tolist() == [0]


def test_init_wrong_mode():
    with pytest.raises(TypeError, match=r"Mode must be a VideoMode, not '640x480@60'"):
        VideoTimingGenerator("640x480@60")
