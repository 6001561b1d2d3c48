import dataclasses

import numpy as np
import pytest
from amaranth.hdl import Module, Mux, Signal, Value
from amaranth.lib import wiring
from amaranth.lib.fifo import SyncFIFO
from amaranth.lib.memory import Memory
from amaranth.sim import Simulator

from harris_fpga import HarrisConfig
from harris_fpga.dvi import Decoded, frames, timing_errors
from harris_fpga.gateware.core import HarrisDetector
from harris_fpga.gateware.layouts import Pixel
from harris_fpga.gateware.overlay import SETUP, WRITE_LAG, Overlay, rgb_video_layout
from harris_fpga.gateware.video_timing import VideoTimingGenerator
from harris_fpga.model import harris_sequence
from harris_fpga.overlay_model import LEVELS, overlay_frames
from harris_fpga.video_modes import MODES, VideoMode
from tests.images import PHOTOS, crop

# A 64×48 frame in 16-pixel cells of 8 corners: 32 corners a band, and two full bands read in
# 73 of the line's 84 cycles.
MODE = VideoMode("64x48", 64, 48, 4, 4, 12, 2, 2, 4, True, True, 1_000_000)
CONFIG = HarrisConfig(max_width=64, cell=16, per_cell=8)
DETECTOR = HarrisDetector(CONFIG)


def video_source(m, mode, images):
    """The timing of ``mode`` and, at its active pixels, the pixels of ``images`` one frame
    after another (then again from the first), from a ROM.
    """
    m.submodules.timing = timing = VideoTimingGenerator(mode)
    pixels = np.stack(images).ravel()
    m.submodules.rom = rom = Memory(shape=8, depth=len(pixels), init=pixels.tolist())
    read = rom.read_port(domain="comb")
    index = Signal(range(len(pixels)))
    with m.If(timing.o.de):
        m.d.sync += index.eq(Mux(index == len(pixels) - 1, 0, index + 1))
    m.d.comb += read.addr.eq(index)
    return timing.o, read.data


def decode_output(words, mode):
    """The overlay's outputs, one raw word a cycle, as a DVI receiver's capture."""
    layout = rgb_video_layout(mode)
    words = np.array(words, dtype=object)

    def field(*path):
        offset, shape = 0, layout
        for name in path:
            member = shape[name]
            offset, shape = offset + member.offset, member.shape
        return np.array([(int(v) >> offset) & ((1 << member.width) - 1) for v in words])

    de = field("timing", "de").astype(bool)
    rgb = np.stack([field("rgb", c) for c in "rgb"], axis=1).astype(np.uint8)
    return Decoded(de=de, hsync=field("timing", "hsync").astype(np.uint8),
                   vsync=field("timing", "vsync").astype(np.uint8),
                   rgb=np.where(de[:, None], rgb, 0).astype(np.uint8),
                   invalid=np.zeros(len(de), bool), offset=0)


def cycles_for(mode, overlay, count):
    """Cycles from reset until the vsync edge that closes the ``count``-th output frame."""
    return ((count - 1) * mode.v_total + overlay.delay + mode.height + mode.v_front + 1) \
        * mode.h_total


def run_overlay(images, schedule, count, *, grid=False, mode=MODE, detector=DETECTOR):
    """The overlay on a timing generator's video of ``images``, its corner input driven with
    ``schedule`` (cycle: record), until ``count`` output frames are complete; the capture.
    """
    m = Module()
    timing, gray = video_source(m, mode, images)
    m.submodules.overlay = overlay = Overlay(mode, detector)
    m.d.comb += [overlay.i.timing.eq(timing), overlay.i.gray.eq(gray), overlay.grid.eq(grid)]
    words = []

    async def bench(ctx):
        for cycle in range(cycles_for(mode, overlay, count)):
            record = schedule.get(cycle)
            ctx.set(overlay.corners.valid, record is not None)
            if record is not None:
                ctx.set(overlay.corners.payload, record)
            _, _, ready, word = await ctx.tick().sample(overlay.corners.ready,
                                                         Value.cast(overlay.o))
            assert ready
            words.append(word)

    sim = Simulator(m)
    sim.add_clock(1e-8)
    sim.add_testbench(bench)
    sim.run()
    return overlay, decode_output(words, mode)


def record(x, y, score=1):
    return {"x": int(x), "y": int(y), "score": int(score), "dx": 0, "dy": 0, "corner": 1,
            "eof": 0}


def closing(mode, threshold=0):
    return {"x": mode.width - 1, "y": mode.height - 1, "score": threshold, "dx": 0, "dy": 0,
            "corner": 0, "eof": 1}


def by_band(records, cell):
    """The records of each band, in order."""
    bands = {}
    for r in records:
        bands.setdefault(int(r[1]) // cell, []).append(r)
    return bands


def latest(frames_records, mode=MODE, detector=DETECTOR, lag=0):
    """Each band's records on the cycles that end at the latest the detector may send its
    last (its corner latency after the pixel its band's last pixel's lines bring in), then
    each frame's closing record.
    """
    cell, lat = detector.config.cell, detector.corner_latency
    schedule = {}
    for f, records in enumerate(frames_records):
        frame = f * mode.frame_cycles
        end = frame
        for k, band in sorted(by_band(records, cell).items()):
            last = min(mode.height, (k + 1) * cell) - 1
            end = (frame + (last + lat.lines) * mode.h_total + mode.width - 1 + lag
                   + lat.cycles)
            for i, r in enumerate(band):
                schedule[end - len(band) + 1 + i] = record(*r[:3])
        schedule[max(end, frame + mode.height * mode.h_total) + 1] = closing(mode)
    return schedule


def earliest(frames_records, mode=MODE, cell=CONFIG.cell):
    """Each band's records from the cycle its first pixel is seen on, the earliest a corner
    of it can come, then each frame's closing record after its last pixel.
    """
    schedule = {}
    for f, records in enumerate(frames_records):
        frame = f * mode.frame_cycles
        for k, band in sorted(by_band(records, cell).items()):
            for i, r in enumerate(band):
                schedule[frame + k * cell * mode.h_total + i] = record(*r[:3])
        schedule[frame + mode.height * mode.h_total] = closing(mode)
    return schedule


def photo_frames(mode=MODE, config=CONFIG, count=3):
    """Crops of the photos and their corner records from the golden model."""
    images = [crop(name, mode.height, mode.width)
              for name in ("astronaut", "camera", "coffee")[:count]]
    results = harris_sequence([(g, config) for g in images])
    return images, [r["corners"] for r in results]


def assert_frames(capture, images, records, config=CONFIG, grid=False, mode=MODE):
    """The capture's timing is the mode's, its complete frames the model's, and before the
    first of them it sends black (with the grid's tint, if on).
    """
    assert timing_errors(capture, mode) == []
    got = frames(capture)
    want = overlay_frames(images, records, config, grid=grid)
    assert len(got) == len(want)
    for g, w in zip(got, want):
        np.testing.assert_array_equal(g, w)
    # The lines before the first vsync are the last of a black frame without corners.
    first = np.flatnonzero(capture.vsync == int(mode.v_positive))[0]
    before = capture.rgb[:first][capture.de[:first]].reshape(-1, mode.width, 3)
    black = overlay_frames([np.zeros((mode.height, mode.width), np.uint8)], [[]], config,
                           grid=grid)[0]
    assert 0 < len(before) < mode.height
    np.testing.assert_array_equal(before, black[mode.height - len(before):])


def test_photo_corners_at_the_latest_with_the_grid():
    images, records = photo_frames()
    _, capture = run_overlay(images, latest(records), 3, grid=True)
    assert all(len(r) for r in records)
    assert_frames(capture, images, records, grid=True)


def worst_case(mode, config, seed):
    """Corner records that fill every band, half on its last row and then half on its first,
    so that the rows either side of each band boundary need two full bands and the last
    corner read for them is drawn there; x runs across the frame to both edges, the scores
    across the colours' bounds; then one more in the second band, beyond what it holds (as
    ``all_maxima`` could send), which is not drawn.
    """
    rng = np.random.default_rng(seed)
    cell = config.cell
    per_row = -(-mode.width // cell) * config.per_cell // 2
    xs = np.linspace(0, mode.width - 1, per_row).round().astype(int)
    scores = [1, LEVELS[0] - 1, LEVELS[0], LEVELS[1] - 1, LEVELS[1], LEVELS[2], 2 ** 31 - 1]
    records = []
    for k in range(-(-mode.height // cell)):
        for row in (min(mode.height, (k + 1) * cell) - 1, k * cell):
            for x in rng.permutation(xs):
                records.append((x, row, rng.choice(scores), 0, 0))
        if k == 1:
            records.append((mode.width // 2, k * cell, scores[-1], 0, 0))
    return np.array(records, dtype=np.int64)


# The worst case's line, as short as the scan allows: two full bands of 32, read one a clock
# with a clock to step past each band, after SETUP and before WRITE_LAG.
TIGHT = dataclasses.replace(MODE, name="64x48 tight", h_front=2, h_sync=2,
                            h_back=SETUP + 2 * 33 + WRITE_LAG - 68)


@pytest.mark.parametrize("when", ["latest", "earliest"])
def test_full_bands_at_band_boundaries_and_frame_edges_in_the_shortest_line(when):
    assert Overlay(TIGHT, DETECTOR).scan_cycles == TIGHT.h_total == 73
    images = [np.random.default_rng(k).integers(0, 256, (48, 64), dtype=np.uint8)
              for k in range(2)]
    records = [worst_case(TIGHT, CONFIG, seed) for seed in range(2)]
    schedule = latest(records, TIGHT) if when == "latest" else earliest(records, TIGHT)
    _, capture = run_overlay(images, schedule, 2, mode=TIGHT)
    assert_frames(capture, images, records, mode=TIGHT)


# The detector's own test: 8-pixel cells of 3 corners on a 32×24 frame, whose blanking covers
# the detector's drain after a frame.
SMALL = VideoMode("32x24", 32, 24, 4, 4, 4, 2, 2, 8, True, True, 1_000_000)
SMALL_CONFIG = HarrisConfig(max_width=32, cell=8, per_cell=3)
# The queue before the detector holds a pixel a clock; the detector, without the budget unit,
# takes every pixel as it comes, a frame's first included.
FEED_LAG = 1


def test_behind_the_detector():
    images = [crop(name, SMALL.height, SMALL.width) for name in PHOTOS]
    want = harris_sequence([(g, SMALL_CONFIG) for g in images])
    m = Module()
    timing, gray = video_source(m, SMALL, images)
    m.submodules.detector = detector = HarrisDetector(SMALL_CONFIG)
    m.submodules.overlay = overlay = Overlay(SMALL, detector, lag=FEED_LAG)
    m.submodules.feed = feed = SyncFIFO(width=Pixel.as_shape().size, depth=4)
    pixel = Signal(Pixel)
    eol = timing.x == SMALL.width - 1
    m.d.comb += [
        pixel.data.eq(gray), pixel.eol.eq(eol), pixel.eof.eq(eol & (timing.y == SMALL.height - 1)),
        feed.w_data.eq(pixel), feed.w_en.eq(timing.de),
        detector.i.valid.eq(feed.r_rdy), detector.i.payload.eq(feed.r_data),
        feed.r_en.eq(detector.i.ready),
        overlay.i.timing.eq(timing), overlay.i.gray.eq(gray),
    ]
    wiring.connect(m, detector.corners, overlay.corners)
    words, taken, corners = [], [], [[]]

    async def bench(ctx):
        for cycle in range(cycles_for(SMALL, overlay, len(images))):
            _, _, de, room, take, sent, record, word = await ctx.tick().sample(
                timing.de, feed.w_rdy, detector.i.valid & detector.i.ready,
                detector.corners.valid, detector.corners.payload, Value.cast(overlay.o))
            assert room or not de
            if take:
                taken.append(cycle)
            if sent and record.eof:
                corners.append([])
            elif sent:
                corners[-1].append((record.x, record.y, record.score, record.dx, record.dy))
            words.append(word)

    sim = Simulator(m)
    sim.add_clock(1e-8)
    sim.add_testbench(bench)
    sim.run()
    # The detector's corners are the golden model's, and it took every pixel at most
    # FEED_LAG clocks after the video showed it.
    for got, frame in zip(corners, want):
        np.testing.assert_array_equal(np.array(got).reshape(-1, 5), frame["corners"])
    assert all(len(frame["corners"]) for frame in want)
    k = np.arange(len(taken))
    f, rest = np.divmod(k, SMALL.width * SMALL.height)
    shown = f * SMALL.frame_cycles + rest // SMALL.width * SMALL.h_total + rest % SMALL.width
    assert len(taken) >= len(images) * SMALL.width * SMALL.height
    assert (np.array(taken) - shown).max() == FEED_LAG
    assert_frames(decode_output(words, SMALL), images, [w["corners"] for w in want],
                  config=SMALL_CONFIG, mode=SMALL)


@pytest.mark.parametrize("args,kwargs,error,match", [
    (("640x480@60", DETECTOR), {}, TypeError, "Mode must be a VideoMode"),
    ((MODE, CONFIG), {}, TypeError, "Detector must be a HarrisDetector"),
    ((MODE, DETECTOR), {"lag": 1.5}, TypeError, "Lag must be an integer"),
    ((MODE, HarrisDetector(HarrisConfig(max_width=64))), {}, ValueError, "grid selection"),
    ((MODES["640x480@60"], DETECTOR), {}, ValueError, "lines of up to 64 pixels"),
    ((MODE, DETECTOR), {"lag": -1}, ValueError, "non-negative"),
    ((MODE, DETECTOR), {"levels": (3, 2, 1)}, ValueError, "increase strictly"),
    ((dataclasses.replace(TIGHT, h_back=TIGHT.h_back - 1), DETECTOR), {}, ValueError,
     "lasts 72 cycles; the scan of 2 bands of 32 corners needs 73"),
    ((MODE, DETECTOR), {"lag": 10 * MODE.frame_cycles}, ValueError, "too short for a delay"),
])
def test_init_wrong_arguments(args, kwargs, error, match):
    with pytest.raises(error, match=match):
        Overlay(*args, **kwargs)
