"""The one capture path: decoding, the framing check, the stall pattern, the band-wise model."""

from dataclasses import replace

import numpy as np
import pytest

from harris_fpga import HarrisConfig
from harris_fpga.config import FRONT_END
from harris_fpga.gateware.layouts import Corner, tap_layout
from harris_fpga.model import STAGES, harris_stages
from harris_fpga.reference import corner_peaks
from harris_fpga.sim import simulate
from harris_fpga.sim.capture import STAGE_DTYPES, FrameCapture, payload_words
from harris_fpga.sim.choice import (PYSIM_BUDGET_S, PYSIM_CYCLES_PER_S, choose_backend, duration,
                                    pysim_seconds)
from harris_fpga.sim.golden import mismatches, model_bands, sample_stages
from harris_fpga.sim.stalls import Stalls
from tests.images import crop


def test_stage_types_hold_every_value_of_their_width():
    from amaranth.hdl import Shape
    layout = tap_layout()
    for name in STAGES:
        shape = Shape.cast(layout[name].shape)
        info = np.iinfo(STAGE_DTYPES[name])
        lo = -(1 << (shape.width - 1)) if shape.signed else 0
        hi = (1 << (shape.width - (1 if shape.signed else 0))) - 1
        assert info.min <= lo and hi <= info.max, name
    assert sum(np.dtype(t).itemsize for t in STAGE_DTYPES.values()) == 28


def _corner(x, y, *, corner=1, eof=0, score=7, dx=0, dy=0):
    value = Corner.const({"x": x, "y": y, "score": score, "dx": dx, "dy": dy, "corner": corner,
                          "eof": eof})
    return value.as_bits()


def _capture(records, width=3, height=2, raster=True):
    capture = FrameCapture(width, height, backend="test", raster=raster)
    capture.start(0)
    gray = np.arange(width * height)
    taps = [tap_layout().const({"gray": int(v), "eol": (i + 1) % width == 0,
                                "eof": i == width * height - 1}).as_bits()
            for i, v in enumerate(gray)]
    capture.taps(payload_words(taps, capture.tap_words), np.arange(len(taps)) + 5)
    capture.corners(payload_words(records, capture.corner_words), np.arange(len(records)) + 9)
    return capture


def test_capture_files_every_field():
    result = _capture([_corner(1, 0, score=-3, dx=-16, dy=15),
                       _corner(2, 1, corner=0, eof=1, score=99)]).result()
    np.testing.assert_array_equal(result.stages["gray"], [[0, 1, 2], [3, 4, 5]])
    np.testing.assert_array_equal(result.corners, [[1, 0, -3, -16, 15]])
    assert result.threshold == 99                   # the closing record's score
    np.testing.assert_array_equal(result.corner_cycles, [9])
    np.testing.assert_array_equal(result.pixel_cycles, [[5, 6, 7], [8, 9, 10]])
    assert result.cycles == 11


@pytest.mark.parametrize("records, problem", [
    ([_corner(1, 0)], "no corner record closed the frame"),
    ([_corner(1, 1), _corner(0, 1)], "out of raster order"),
    ([_corner(1, 0, corner=0), _corner(2, 1, eof=1)], "neither a corner nor"),
    ([_corner(1, 1, eof=1)], "closing corner record is at (1, 1), not (2, 1)"),
])
def test_capture_checks_the_framing(records, problem):
    with pytest.raises(RuntimeError, match=problem.replace("(", r"\(").replace(")", r"\)")):
        _capture(records).result()


def test_capture_takes_the_grids_order_where_the_frame_is_selected():
    records = [_corner(1, 1), _corner(0, 1), _corner(2, 0), _corner(2, 1, corner=0, eof=1)]
    result = _capture(records, raster=False).result()
    np.testing.assert_array_equal(result.corners[:, :2], [[1, 1], [0, 1], [2, 0]])
    with pytest.raises(RuntimeError, match="outside the frame"):
        _capture([_corner(0, 5), _corner(2, 1, corner=0, eof=1)], raster=False).result()


def test_capture_counts_taps():
    capture = FrameCapture(3, 3, backend="test")
    capture.start(0)
    capture.corners(payload_words([_corner(2, 2, eof=1)], capture.corner_words), [4])
    with pytest.raises(RuntimeError, match="0 tap records for 9 pixels"):
        capture.result()


def test_stalls_are_splitmix64():
    # The first outputs of splitmix64 seeded with 0, top 32 bits: the C++ harness draws these.
    draws = Stalls(0.5, 0)
    assert [draws._state] == [0]
    expected = [0xE220A839, 0x6E789E6A, 0x06C45D18]
    assert [d < 2 ** 31 for d in expected] == [draws() for _ in expected]


@pytest.mark.parametrize("rows", [1, 5, 256])
def test_bands_are_the_model(rows):
    gray = crop("coffee", 37, 23)
    for config in (HarrisConfig(max_width=64), HarrisConfig(max_width=64, gaussian=5,
                                                            threshold=300)):
        whole = harris_stages(gray, config)
        bands = list(model_bands(gray, config, rows))
        for name in STAGES:
            np.testing.assert_array_equal(np.concatenate([b[name] for _, _, b in bands]),
                                          whole[name], err_msg=name)


def test_band_check_finds_a_wrong_pixel():
    gray = crop("camera", 20, 24)
    config = HarrisConfig(max_width=24)
    result = simulate(gray, config)
    assert mismatches(result, gray, config, rows=6) == []
    result.stages["score"][13, 7] += 1
    assert mismatches(result, gray, config, rows=6) == ["score"]


def test_sample_is_the_frame_when_small_and_bands_when_large():
    gray = crop("camera", 40, 30)
    config = HarrisConfig(max_width=30)
    np.testing.assert_array_equal(sample_stages(gray, config)["score"],
                                  harris_stages(gray, config)["score"])
    assert sample_stages(gray, config, pixels=300)["score"].shape == (10, 30)


@pytest.mark.parametrize("num_peaks", [1, 37, 500, np.inf])
def test_corner_peaks_is_scikit_images(num_peaks):
    from skimage.feature import corner_harris
    from skimage.feature import corner_peaks as theirs
    for gray in (crop("astronaut", 120, 160), np.random.default_rng(0).integers(
            0, 256, (90, 70), dtype=np.uint8), np.zeros((9, 9), np.uint8)):
        response = corner_harris(gray, k=0.05, sigma=0.7)
        np.testing.assert_array_equal(
            corner_peaks(response, num_peaks),
            theirs(response, min_distance=1, threshold_rel=0, exclude_border=False,
                   num_peaks=num_peaks))


def test_backend_choice():
    config = replace(FRONT_END, max_width=320)                      # the main command's
    assert choose_backend(64 * 48, config)[0] == "pysim"           # a crop
    backend, reason = choose_backend(320 * 240, config)            # the bundled photo
    assert backend == "verilator" and (
        f"about {duration(76_800 / PYSIM_CYCLES_PER_S)} for 76,800 pixels" in reason)
    backend, reason = choose_backend(4000 * 3000, replace(config, max_width=4000))
    assert backend == "verilator" and duration(12_000_000 / PYSIM_CYCLES_PER_S) in reason
    assert choose_backend(4000 * 3000, config, vcd=True)[0] == "pysim"
    # The budget holds the crops a test or a first look would run, stalls included.
    assert pysim_seconds(64 * 48, config, 0.3) <= PYSIM_BUDGET_S < pysim_seconds(
        320 * 240, config, 0.0)
    base = HarrisConfig(max_width=320)
    assert pysim_seconds(320 * 240, base, 0.0) < pysim_seconds(320 * 240, config, 0.0)


def test_backend_choice_without_a_compiler(monkeypatch):
    monkeypatch.setattr("harris_fpga.sim.choice.shutil.which", lambda tool: None)
    backend, reason = choose_backend(4000 * 3000, HarrisConfig(max_width=4000))
    assert backend == "pysim" and "needs perl, make, c++" in reason


@pytest.mark.parametrize("change, message", [
    (dict(gray=np.zeros((HarrisConfig.MAX_SIZE + 1, 2), np.uint8)), "65535"),
    (dict(stall=0.995), "stall"),
    (dict(seed=2 ** 64), "seed"),
    (dict(seed=-1), "seed"),
])
@pytest.mark.parametrize("backend", ["pysim", "verilator"])
def test_simulate_refuses_what_no_engine_takes(backend, change, message, tmp_path):
    args = dict(gray=np.zeros((4, 4), np.uint8)) | change
    with pytest.raises(ValueError, match=message):
        simulate(args.pop("gray"), HarrisConfig(max_width=8), backend=backend, **args)


@pytest.mark.parametrize("width", [HarrisConfig.MAX_SIZE + 1, 70000])
def test_config_refuses_widths_corners_cannot_hold(width):
    with pytest.raises(ValueError, match="max_width must be an integer in 2..65535"):
        HarrisConfig(max_width=width)
    assert HarrisConfig(max_width=HarrisConfig.MAX_SIZE).max_width == 65535
