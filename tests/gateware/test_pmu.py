import numpy as np
import pytest
from amaranth.hdl import unsigned

from harris_fpga.gateware.fabric import Fabric
from harris_fpga.gateware.pmu import PixelManagementUnit
from tests.streams import frame_payloads, run_unit


def expected_windows(img, cols):
    r = cols // 2
    padded = np.pad(img, ((0, 0), (r, r)))
    ok = np.pad(np.ones_like(img), ((0, 0), (r, r)))
    h, w = img.shape
    return [(padded[y, x:x + cols].tolist(), ok[y, x:x + cols].tolist())
            for y in range(h) for x in range(w)]


_AFTER = Fabric(mask_after_window_registers=True)


@pytest.fixture(params=[dict(fabric=Fabric()), dict(fabric=_AFTER),
                        dict(fabric=_AFTER, flush_from_flip_flop=True)],
                ids=["masked_in", "mask_after", "flush_from_flip_flop"])
def options(request):
    """Both places of the zeroing, and the flush flag in a flip-flop, give the same windows."""
    return request.param


def run_and_check(frames, cols, options, stall=0.0, seed=0):
    dut = PixelManagementUnit(unsigned(8), cols=cols, **options)
    payloads = [p for f in frames for p in frame_payloads(f.tolist())]
    out = run_unit(dut, payloads, len(payloads), stall=stall, seed=seed)
    want = [wv for f in frames for wv in expected_windows(f, cols)]
    assert len(out) == len(want)
    for got, (win, ok), mark in zip(out, want, payloads):
        assert [got.value.win[j] for j in range(cols)] == win
        assert [(got.value.col_ok >> j) & 1 for j in range(cols)] == ok
        assert (got.eol, got.eof) == (mark["eol"], mark["eof"])


@pytest.mark.parametrize("cols", [3, 5, 7])
def test_random_frame(cols, options):
    run_and_check([np.random.default_rng(cols).integers(0, 256, (4, 9))], cols, options)


@pytest.mark.parametrize("shape", [(1, 1), (3, 1), (1, 2), (2, 3)])
def test_lines_narrower_than_the_window(shape, options):
    run_and_check([np.arange(1, 1 + shape[0] * shape[1]).reshape(shape)], 5, options)


def test_frames_back_to_back_with_stalls(options):
    rng = np.random.default_rng(1)
    run_and_check([rng.integers(0, 256, (3, 6)), rng.integers(0, 256, (4, 2))], 5,
                  options, stall=0.5, seed=9)


@pytest.mark.parametrize("stall", [0.0, 0.5])
@pytest.mark.parametrize("cols", [3, 5])
def test_next_frame_brings_out_the_last_windows(cols, stall, options):
    # Frames that follow at once take the flush's place, 1-pixel frames included: several ends
    # of frame can be right of the centre at a time.
    rng = np.random.default_rng(cols)
    shapes = [(1, 1), (1, 1), (2, 3), (1, 1), (1, 2), (3, 1)]
    run_and_check([rng.integers(0, 256, s) for s in shapes], cols, options, stall=stall,
                  seed=cols)


def test_init_wrong_shape():
    with pytest.raises(TypeError, match="Shape must be a shape-castable object, not None"):
        PixelManagementUnit(None, cols=3)


@pytest.mark.parametrize("cols, error, message", [
    ("3", TypeError, "Column count must be an integer, not '3'"),
    (1, ValueError, "Column count must be an odd integer of at least 3, not 1"),
    (4, ValueError, "Column count must be an odd integer of at least 3, not 4"),
])
def test_init_wrong_cols(cols, error, message):
    with pytest.raises(error, match=message):
        PixelManagementUnit(unsigned(8), cols=cols)


def test_init_wrong_zero_outside():
    with pytest.raises(TypeError, match="Zeroing outside the line must be a bool, not 0"):
        PixelManagementUnit(unsigned(8), cols=3, zero_outside=0)


def test_init_wrong_fabric():
    with pytest.raises(TypeError, match="Fabric must be a Fabric, not 1"):
        PixelManagementUnit(unsigned(8), cols=3, fabric=1)


def test_init_wrong_flush_from_flip_flop():
    with pytest.raises(TypeError, match="Flush from a flip-flop must be a bool, not 1"):
        PixelManagementUnit(unsigned(8), cols=3, flush_from_flip_flop=1)


def test_properties():
    fabric = Fabric(mask_after_window_registers=True)
    dut = PixelManagementUnit(unsigned(4), cols=5, zero_outside=False, flush_from_flip_flop=True,
                              fabric=fabric)
    assert (dut.shape, dut.cols, dut.zero_outside, dut.flush_from_flip_flop, dut.fabric) == (
        unsigned(4), 5, False, True, fabric)
