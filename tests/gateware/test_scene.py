import dataclasses
import functools
import random

import numpy as np
import pytest
from amaranth.hdl import Module
from amaranth.sim import Simulator

from harris_fpga import scene_model as sm
from harris_fpga.gateware.scene import SceneGenerator
from harris_fpga.gateware.video_timing import VideoTimingGenerator
from harris_fpga.video_modes import MODES, VideoMode

TEST = MODES["test"]
#: 64×48 with short porches: frames large enough to hold a few squares and cells.
SMALL = VideoMode("64x48", 64, 48, 3, 4, 5, 1, 1, 2, True, True, 1_000_000)


def run(mode, controls, *, first_frame=0, seed=0):
    """The timing generator and the scene generator from reset over ``len(controls)`` frames:
    per clock, the scene's ``o`` and ``video`` and the timing's levels. ``controls[k]`` is
    ``(pattern, freeze)`` on frame k's first pixel; on every other clock both are random.
    """
    m = Module()
    m.submodules.timing = timing = VideoTimingGenerator(mode)
    m.submodules.scene = scene = SceneGenerator(mode, first_frame=first_frame)
    m.d.comb += scene.timing.eq(timing.o)
    cycles = len(controls) * mode.frame_cycles + scene.latency
    names = ("valid", "data", "eol", "eof", "de", "hsync", "vsync", "t_de", "t_hsync",
             "t_vsync")
    got = {name: np.zeros(cycles, np.int64) for name in names}
    rng = random.Random(seed)

    async def bench(ctx):
        for cycle in range(cycles):
            frame, offset = divmod(cycle, mode.frame_cycles)
            if offset == 0 and frame < len(controls):
                pattern, freeze = controls[frame]
            else:
                pattern, freeze = rng.getrandbits(1), rng.getrandbits(1)
            ctx.set(scene.pattern, pattern)
            ctx.set(scene.freeze, freeze)
            o, video, t = ctx.get(scene.o.payload), ctx.get(scene.video), ctx.get(timing.o)
            got["valid"][cycle] = ctx.get(scene.o.valid)
            got["data"][cycle], got["eol"][cycle], got["eof"][cycle] = o.data, o.eol, o.eof
            got["de"][cycle], got["hsync"][cycle], got["vsync"][cycle] = (
                video.de, video.hsync, video.vsync)
            got["t_de"][cycle], got["t_hsync"][cycle], got["t_vsync"][cycle] = (
                t.de, t.hsync, t.vsync)
            await ctx.tick()

    sim = Simulator(m)
    sim.add_clock(1e-6)
    sim.add_testbench(bench)
    sim.run()
    return scene.latency, got


def check_frames(mode, controls, *, first_frame=0):
    """Run the gateware and compare every frame with the model's, bit for bit, and the
    framing and sync levels with the timing's.
    """
    latency, got = run(mode, controls, first_frame=first_frame)
    # The sync levels are the timing's, latency clocks later; valid is de.
    for name in ("de", "hsync", "vsync"):
        np.testing.assert_array_equal(got[name][latency:], got[f"t_{name}"][:-latency])
    np.testing.assert_array_equal(got["valid"], got["de"])
    # Every pixel of the active area, in raster order, framed as the detector expects.
    valid = got["valid"] == 1
    size = mode.width * mode.height
    assert valid.sum() == len(controls) * size
    eol = got["eol"][valid].reshape(len(controls), mode.height, mode.width)
    eof = got["eof"][valid].reshape(len(controls), mode.height, mode.width)
    assert (eol[:, :, -1] == 1).all() and eol[:, :, :-1].sum() == 0
    assert (eof[:, -1, -1] == 1).all() and eof.sum() == len(controls)
    assert got["eol"][~valid].sum() == 0 and got["eof"][~valid].sum() == 0
    frames = got["data"][valid].reshape(len(controls), mode.height, mode.width)
    expected = sm.scene_frames(mode.width, mode.height, controls, first_frame=first_frame)
    for index, (frame, model) in enumerate(zip(frames, expected, strict=True)):
        np.testing.assert_array_equal(frame, model, err_msg=f"frame {index}")


# Both patterns, a frozen frame (its successor repeats its motion), the motion going on.
CONTROLS = [(0, False), (1, True), (1, False), (0, False)]


@pytest.mark.parametrize("mode", [TEST, SMALL], ids=lambda mode: mode.name)
def test_frames_match_model(mode):
    check_frames(mode, CONTROLS)


def test_no_vertical_blanking():
    # Only the horizontal blanking between frames: the next frame's first texel is loaded
    # there.
    check_frames(dataclasses.replace(TEST, v_front=0, v_sync=0, v_back=0),
                 [(0, False), (1, False), (0, False)])


@functools.cache
def orbit_extremes():
    """Frame indices where p and q reach their largest and smallest values over the orbit."""
    extremes = {}
    for index, state in enumerate(sm.orbit()):
        for name in ("p", "q"):
            value = getattr(state, name)
            for kind, sign in (("max", 1), ("min", -1)):
                key = f"{name} {kind}"
                if sign * value > extremes.get(key, (0, 0))[1]:
                    extremes[key] = (index, sign * value)
    return {key: index for key, (index, _) in extremes.items()}


@pytest.mark.parametrize("key", ["p max", "p min", "q max", "q min"])
def test_extreme_frames(key):
    # The gateware from the frame before each extreme of the motion to the one after it: p
    # or q at its widest, and the steps into and out of it.
    first = orbit_extremes()[key] - 1
    check_frames(TEST, [(1, False), (0, False), (1, False)], first_frame=first)


def first_wrapping_frame(axis):
    """The first frame of the orbit whose texels along ``axis`` ("u" or "v") leave
    ``[0, 2**24)``: their sums wrap within the frame.
    """
    width, height = TEST.width, TEST.height
    for index, state in enumerate(sm.orbit()):
        amap = sm.affine(state, width, height)
        corners = [(x, y) for x in (0, width - 1) for y in (0, height - 1)]
        if axis == "u":
            values = [amap.u0 + amap.a * x + amap.b * y for x, y in corners]
        else:
            values = [amap.v0 - amap.b * x + amap.a * y for x, y in corners]
        if min(values) < 0 or max(values) >= 1 << sm.COORD_BITS:
            return index
    raise AssertionError(f"no frame of the orbit wraps along {axis}")


@pytest.mark.parametrize("axis", ["u", "v"])
def test_coordinates_wrap(axis):
    # The texels run through 2**24 within the frame: the sums wrap, and the frame is still
    # the model's.
    check_frames(TEST, [(0, False), (1, False)], first_frame=first_wrapping_frame(axis))


def test_init_wrong_mode():
    with pytest.raises(TypeError, match=r"Mode must be a VideoMode, not 'test'"):
        SceneGenerator("test")


def test_init_wrong_first_frame():
    with pytest.raises(TypeError, match=r"First frame must be an integer, not 1.0"):
        SceneGenerator(TEST, first_frame=1.0)
    with pytest.raises(ValueError, match=r"First frame must be at least 0, not -1"):
        SceneGenerator(TEST, first_frame=-1)


def test_init_short_blanking():
    mode = dataclasses.replace(TEST, h_front=1, h_sync=1, h_back=1, v_front=0, v_sync=0,
                               v_back=0)
    with pytest.raises(ValueError, match=r"has 3 clocks of blanking after a frame; the scene "
                                         r"needs at least 4"):
        SceneGenerator(mode)
