import random
from dataclasses import replace
from functools import partial

import numpy as np
import pytest
from amaranth.back import verilog
from amaranth.sim import Simulator

from harris_fpga import HarrisConfig
from harris_fpga.boards.fabrics import ECP5
from harris_fpga.gateware.budget import CornerBudget
from harris_fpga.gateware.core import HarrisDetector
from harris_fpga.gateware.fabric import Fabric
from harris_fpga.gateware.line_memory import LineMemory
from harris_fpga.model import harris_sequence, harris_stages
from harris_fpga.sim import simulate
from harris_fpga.sim.pysim import run_pysim_frames
from tests.images import PHOTOS, assert_bit_exact, crop, extremes
from tests.streams import frame_payloads, monitored, stream_put

CONFIGS = [HarrisConfig(max_width=32, gaussian=5), HarrisConfig(max_width=32, gaussian=3)]


@pytest.mark.parametrize("config", CONFIGS, ids=["g5", "g3"])
@pytest.mark.parametrize("name", PHOTOS)
def test_photo_crops_are_bit_exact(name, config):
    gray = crop(name, 20, 28)
    result = simulate(gray, config)
    assert_bit_exact(result, gray, config)
    assert len(result.corners) > 0


@pytest.mark.parametrize("stall", [0.3, 0.7])
def test_stalls_change_nothing(stall):
    gray = crop("camera", 12, 20)
    cfg = CONFIGS[0]
    result = simulate(gray, cfg, stall=stall, seed=int(stall * 10))
    assert_bit_exact(result, gray, cfg)
    assert result.cycles > gray.size * (1 + stall / 2)     # the stalls really happened


@pytest.mark.parametrize("config", CONFIGS, ids=["g5", "g3"])
@pytest.mark.parametrize("name", list(extremes(2, 2)))
def test_extreme_images_are_bit_exact(name, config):
    # The overflow proof: a wrap anywhere would break bit-exactness on one of these.
    gray = extremes(14, 18)[name]
    assert_bit_exact(simulate(gray, config), gray, config)


@pytest.mark.parametrize("shape", [(1, 1), (1, 32), (9, 1), (2, 3)])
def test_smallest_and_widest_frames(shape):
    gray = np.random.default_rng(shape[0]).integers(0, 256, shape, dtype=np.uint8)
    assert_bit_exact(simulate(gray, CONFIGS[0]), gray, CONFIGS[0])


def test_frames_of_different_sizes_and_thresholds_back_to_back():
    cfg = CONFIGS[0]
    a, b = crop("astronaut", 10, 24), crop("coffee", 13, 17)
    base = harris_stages(b, cfg)["score"]
    threshold = int(np.percentile(base[base > 0], 60))
    frames = [(a, cfg), (b, cfg.at(threshold=threshold)), (a, cfg)]
    results = run_pysim_frames(frames, cfg, stall=0.2, seed=5)
    for (gray, frame_cfg), result in zip(frames, results):
        assert_bit_exact(result, gray, frame_cfg)
        assert result.threshold == frame_cfg.threshold
    # The threshold took effect on its own frame only.
    assert 0 < len(results[1].corners) < harris_stages(b, cfg)["mask"].sum()
    np.testing.assert_array_equal(results[0].corners, results[2].corners)


@pytest.mark.parametrize("config", CONFIGS, ids=["g5", "g3"])
def test_one_pixel_per_clock_and_latency(config):
    cfg = config
    gray = crop("camera", 16, 32)
    result = simulate(gray, cfg)
    _h, w = gray.shape
    # Every pixel comes out one clock after the one before it, within a line and across lines.
    assert np.all(np.diff(result.pixel_cycles.ravel()) == 1)
    # Latency: the R+1 lines of the gradient/Gaussian window, the suppression line and the
    # register stages, as the detector states it.
    latency = int(result.pixel_cycles[0, 0])
    stated = HarrisDetector(cfg).latency
    assert stated.lines == cfg.radius + 2
    assert latency == stated.at(w)
    # The frame's closing corner record leaves one register after its last pixel's taps.
    assert result.cycles == gray.size + latency + 1


def test_slower_line_memory_adds_its_clocks():
    # The ULX3S build: block RAM reads of two clocks (the DP16KD's output register). Three
    # memories are read on the way (the stream buffer, the suppression's line and its answers),
    # each a clock later; the result does not change.
    cfg = CONFIGS[0]
    gray = crop("camera", 16, 32)
    fabric = Fabric(line_memory=partial(LineMemory, latency=2))
    result = run_pysim_frames([(gray, cfg)], cfg, fabric=fabric)[0]
    assert_bit_exact(result, gray, cfg)
    assert np.all(np.diff(result.pixel_cycles.ravel()) == 1)
    latency = int(result.pixel_cycles[0, 0])
    w = gray.shape[1]
    slower = HarrisDetector(cfg, fabric=fabric).latency
    assert latency == slower.at(w) == HarrisDetector(cfg).latency.at(w) + 3


@pytest.mark.parametrize("budget_unit", [False, True], ids=["plain", "budget"])
def test_corner_latency_bounds_each_band_and_a_full_band_reaches_it(budget_unit):
    cfg = HarrisConfig(max_width=16, cell=4, per_cell=1, budget_unit=budget_unit)
    gray = extremes(12, 16)["noise"]
    result = simulate(gray, cfg)
    assert_bit_exact(result, gray, cfg)
    detector = HarrisDetector(cfg)
    h, w = gray.shape
    # A band's last pixel is taken at most `latency` before its taps come out.
    taken = result.pixel_cycles.ravel() - detector.latency.at(w)
    lags = {}
    for y, cycle in zip(result.corners[:, 1], result.corner_cycles):
        band = y // cfg.cell
        last = min(h, (band + 1) * cfg.cell) * w - 1
        lags[band] = max(lags.get(band, cycle - taken[last]), cycle - taken[last])
    assert max(lags.values()) <= detector.corner_latency.at(w)
    counts = np.bincount(result.corners[:, 1] // cfg.cell)
    full = [k for k, n in enumerate(counts) if n == w // cfg.cell * cfg.per_cell]
    assert full and all(lags[k] == detector.corner_latency.at(w) for k in full)


@pytest.mark.parametrize("taps", [False, True])
def test_verilog_export(taps):
    text = verilog.convert(HarrisDetector(HarrisConfig(max_width=64), taps=taps), name="harris")
    assert "module harris" in text and "corners__payload" in text


@pytest.mark.parametrize("config,budget", [(CONFIGS[1], 8), (CONFIGS[1], 6), (CONFIGS[0], 8)])
def test_squares_from_logic_are_bit_exact(config, budget):
    # The iCE40 build: a 3×3 window's 12 multipliers on the UP5K's 8 DSPs.
    gray = extremes(10, 14)["noise"]
    fabric = Fabric(dsp_multipliers=budget)
    dut = HarrisDetector(config, fabric=fabric, taps=True)
    assert dut.lut_squares == HarrisDetector.multipliers(config) - budget
    result = run_pysim_frames([(gray, config)], config, fabric=fabric)[0]
    assert_bit_exact(result, gray, config)


@pytest.mark.parametrize("config", CONFIGS, ids=["g5", "g3"])
def test_the_ecp5_fabric_is_bit_exact(config):
    # The ULX3S build zeroes the windows outside the line after their registers, and its line
    # buffers write from registers and read in two clocks; lines of 1 to 3 pixels reread a
    # column before its write.
    for gray in (crop("camera", 12, 20), crop("coffee", 3, 9), crop("coffee", 1, 6)):
        result = run_pysim_frames([(gray, config)], config, stall=0.2, seed=3, fabric=ECP5)[0]
        assert_bit_exact(result, gray, config)


def test_init_wrong_fabric():
    with pytest.raises(TypeError, match="Fabric must be a Fabric, not 'ecp5'"):
        HarrisDetector(CONFIGS[1], fabric="ecp5")


def test_init_wrong_config():
    with pytest.raises(TypeError, match="Configuration must be a HarrisConfig"):
        HarrisDetector({"max_width": 64})


@pytest.mark.parametrize("config, budget, least", [(CONFIGS[1], 5, 6), (CONFIGS[1], 0, 6),
                                                   (CONFIGS[0], 7, 8)])
def test_init_too_few_dsp_multipliers(config, budget, least):
    # The squares can do without multipliers, the cross products and the score cannot.
    size = f"{config.gaussian}×{config.gaussian}"
    with pytest.raises(ValueError, match=f"The fabric's DSP multipliers must be at least "
                                         f"{least} for a {size} window, not {budget}"):
        HarrisDetector(config, fabric=Fabric(dsp_multipliers=budget))


def test_init_wrong_taps():
    with pytest.raises(TypeError, match="Taps must be a bool, not 'on'"):
        HarrisDetector(CONFIGS[1], taps="on")


def test_properties():
    fabric = Fabric(dsp_multipliers=8)
    dut = HarrisDetector(CONFIGS[1], fabric=fabric, taps=True)
    assert (dut.config, dut.fabric, dut.taps, dut.lut_squares) == (CONFIGS[1], fabric, True, 4)


# The front-end units: sub-pixel offsets, grid selection and budget, on whole frames.

FRONT = HarrisConfig(max_width=32, gaussian=3, cell=8, per_cell=3, subpixel=True,
                     budget_unit=True)


def run_frames(frames, *, stall=0.0, seed=0, config=FRONT, cycle_limit=None, fabric=Fabric()):
    """Frames back to back through the detector, each with its run-time parameters on the
    ports from its first pixel; per frame the corner records (N×5) and the closing record's
    threshold, and the cycles at which the taps came out. With ``cycle_limit`` the run stops
    there, closed or not: a design that stops cannot hang the test.
    """
    dut = HarrisDetector(config, fabric=fabric, taps=True)
    rng = random.Random(seed)
    got, taps = [], []

    async def producer(ctx):
        for gray, cfg in frames:
            ctx.set(dut.threshold, cfg.threshold)
            if config.budget_unit:
                ctx.set(dut.budget, cfg.budget)
            if config.cell is not None:
                ctx.set(dut.all_maxima, cfg.all_maxima)
            await stream_put(ctx, dut.i, frame_payloads(gray, key="data"), rng=rng,
                             stall=stall)

    async def pixels(ctx):
        cycle = 0
        ctx.set(dut.pixels.ready, 1)
        while True:
            _, _, valid = await ctx.tick().sample(dut.pixels.valid)
            if valid:
                taps.append(cycle)
            cycle += 1

    async def consumer(ctx):
        records = []
        while len(got) < len(frames):
            ready = rng.random() >= stall
            ctx.set(dut.corners.ready, ready)
            _, _, valid, r = await ctx.tick().sample(dut.corners.valid, dut.corners.payload)
            if valid and ready:
                if r.corner:
                    records.append((r.x, r.y, r.score, r.dx, r.dy))
                if r.eof:
                    got.append((np.array(records, dtype=np.int64).reshape(-1, 5), r.score))
                    records = []

    sim = Simulator(monitored(dut))
    sim.add_clock(1e-8)
    sim.add_testbench(producer, background=True)
    sim.add_testbench(pixels, background=True)
    sim.add_testbench(consumer)
    if cycle_limit is not None:
        sim.run_until(cycle_limit * 1e-8)
    else:
        sim.run()
    return got, taps


def assert_front_exact(frames, **kwargs):
    got, _ = run_frames(frames, **kwargs)
    assert len(got) == len(frames), f"{len(got)} of {len(frames)} frames closed"
    for (records, threshold), want in zip(got, harris_sequence(frames)):
        np.testing.assert_array_equal(records, want["corners"])
        assert threshold == want["threshold"]
    return got


@pytest.mark.parametrize("gaussian", [5, 3])
@pytest.mark.parametrize("name", PHOTOS)
def test_front_end_on_photo_crops_is_bit_exact(name, gaussian):
    gray = crop(name, 20, 28)
    config = replace(FRONT, gaussian=gaussian)
    got = assert_front_exact([(gray, config.at(threshold=500))], config=config)
    records = got[0][0]
    assert len(records) > 3 and np.any(records[:, 3:] != 0)


def test_front_end_under_stalls():
    gray = crop("camera", 16, 24)
    assert_front_exact([(gray, FRONT), (gray, FRONT.at(budget=7))], stall=0.4, seed=3)


def test_front_end_as_the_ulx3s_builds_it_under_stalls():
    # Windows zeroed after their registers, line buffers writing from registers, memories read
    # in two clocks, the selection's banks fed from registers; a 2-pixel-wide frame rereads
    # each column before its write.
    config = replace(FRONT, gaussian=5)
    frames = [(crop("camera", 16, 24), config), (crop("coffee", 2, 12), config.at(budget=3))]
    assert_front_exact(frames, config=config, stall=0.3, seed=5, fabric=ECP5)


@pytest.mark.parametrize("name", list(extremes(2, 2)))
def test_front_end_on_extreme_images(name):
    gray = extremes(14, 18)[name]
    assert_front_exact([(gray, FRONT), (gray, FRONT.at(budget=4))])


def test_front_end_two_frames_back_to_back_with_a_budget_change():
    a, b = crop("astronaut", 18, 30), crop("coffee", 13, 17)
    frames = [(a, FRONT.at(budget=20)), (b, FRONT.at(budget=20)), (a, FRONT.at(budget=6)),
              (a, FRONT.at(budget=6, all_maxima=True)), (b, FRONT.at(threshold=3))]
    got = assert_front_exact(frames, stall=0.2, seed=8)
    thresholds = [t for _, t in got]
    assert thresholds[0] == 0 and len(set(thresholds)) > 2


@pytest.mark.parametrize("latency", [1, 2])
def test_front_end_all_maxima_waits_for_the_frame_before_to_leave(latency):
    # The next frame's all_maxima is on the port while the frame before is still lines deep
    # in the pipeline. Had the grid selection seen it then, the frame before would lose the
    # corners of its last bands, or keep a band claimed that never fills, and the detector
    # would stop.
    a, b = crop("astronaut", 16, 24), crop("coffee", 12, 24)
    frames = [(a, FRONT.at(budget=20)), (b, FRONT.at(budget=20, all_maxima=True)),
              (a, FRONT.at(budget=20)), (b, FRONT.at(budget=8, all_maxima=True)),
              (b, FRONT.at(budget=8))]
    assert_front_exact(frames, cycle_limit=6000,          # about 3 300 when it works
                       fabric=Fabric(line_memory=partial(LineMemory, latency=latency)))


@pytest.mark.parametrize("stall", [0.0, 0.3])
def test_front_end_tiny_frames_wait_for_their_thresholds(stall):
    # Frames far narrower than the budget's scan: each first pixel reaches the thresholding
    # unit before its frame's threshold is picked, and waits there for it.
    rng = np.random.default_rng(3)
    shapes = [(4, 5), (3, 3), (5, 2), (6, 6), (1, 3), (3, 1), (6, 6)]
    frames = [(rng.integers(0, 256, shape, dtype=np.uint8), FRONT.at(budget=1 + k % 3))
              for k, shape in enumerate(shapes)]
    got = assert_front_exact(frames, stall=stall, seed=2)
    assert len({t for _, t in got}) > 2
    assert CornerBudget().answer_latency > HarrisDetector(FRONT).latency.at(6)


def test_front_end_keeps_one_pixel_per_clock_on_the_checkerboard():
    gray = extremes(12, 32)["checkerboard"]
    _, taps = run_frames([(gray, FRONT)])
    assert len(taps) == gray.size and np.all(np.diff(taps) == 1)
