import numpy as np
import pytest
from amaranth.lib import data

from harris_fpga import HarrisConfig, fixedpoint as fx, model
from harris_fpga.gateware.fabric import Fabric
from harris_fpga.gateware.subpixel import SubPixel
from tests.streams import frame_payloads, run_unit

LAYOUT = data.StructLayout({"score": fx.SCORE, "taps": data.StructLayout({})})


def run(scores, stall=0.0, *, fabric=Fabric()):
    """The offsets the hardware gives every pixel, and the scores it passes on."""
    payloads = frame_payloads([[{"score": int(s)} for s in row] for row in scores])
    unit = SubPixel(LAYOUT, max_width=16, fabric=fabric)
    out = run_unit(unit, payloads, len(payloads), stall=stall)
    h, w = scores.shape
    field = lambda name: np.array([getattr(o.value, name) for o in out]).reshape(h, w)
    return field("score"), field("dx"), field("dy")


def every_pixel(scores):
    ys, xs = np.indices(scores.shape)
    dx, dy = model.subpixel_offsets(scores, xs.ravel(), ys.ravel())
    return dx.reshape(scores.shape), dy.reshape(scores.shape)


def frames():
    rng = np.random.default_rng(8)
    lo, hi = fx.score_bounds(HarrisConfig())
    yield "extremes", np.array([[lo, lo, lo], [lo, hi, lo], [lo, hi, lo]])
    yield "ties", rng.integers(-2, 3, (6, 9))
    yield "random", rng.integers(lo, hi, (9, 11), endpoint=True)
    yield "smooth", (rng.normal(0, 1, (10, 12)).cumsum(0).cumsum(1) * 1e6).astype(np.int64)
    yield "column", np.array([[1], [3], [3], [2], [9], [0], [4], [7]])
    yield "line", np.array([[5, 0, 7, 1, 9, 9, 2, 0, 3]])
    yield "plateau", np.array([[5, 5, 5, 1], [5, 5, 0, 1], [0, 0, 0, 9]])
    yield "all negative", np.full((5, 6), lo)
    g = np.random.default_rng(1).integers(0, 256, (12, 16)).astype(np.uint8)
    yield "photo-like", model.harris_stages(g, HarrisConfig(max_width=16))["score"]


@pytest.mark.parametrize("name,scores", list(frames()))
@pytest.mark.parametrize("mask_after", [False, True], ids=["masked_in", "mask_after"])
def test_against_model(name, scores, mask_after):
    # The window's zeroing in its registers or after them gives the same offsets.
    score, dx, dy = run(scores, stall=0.3,
                        fabric=Fabric(mask_after_window_registers=mask_after))
    np.testing.assert_array_equal(score, scores)
    want_dx, want_dy = every_pixel(scores)
    np.testing.assert_array_equal(dx, want_dx)
    np.testing.assert_array_equal(dy, want_dy)


def test_worst_case_sums_and_both_ends_of_the_offset_range():
    # Every score the largest there is: the window's total reaches 144·DET_MAX at its centre,
    # which must fit fixedpoint.TOTAL, and the moments' 108·DET_MAX fixedpoint.MOMENT.
    hi = fx.DET_MAX
    assert 144 * hi < 2 ** fx.TOTAL.width and 108 * hi < 2 ** (fx.MOMENT.width - 1)
    assert 12 * hi < 2 ** fx.VSUM.width and 9 * hi < 2 ** (fx.VMOMENT.width - 1)
    scores = np.full((9, 9), hi)
    score, dx, dy = run(scores)
    np.testing.assert_array_equal(score, scores)
    np.testing.assert_array_equal((dx, dy), every_pixel(scores))
    assert dx[4, 4] == dy[4, 4] == 0
    # All the weight on one side, each way: the largest moments, and offsets of just under a
    # pixel, the largest there are.
    top = (1 << fx.SUBPIXEL_BITS) - 1
    band = np.zeros((9, 9), np.int64)
    band[:, 5:] = hi
    for scores, (x, y), want in [(band, (2, 4), (top, 0)), (band[:, ::-1], (6, 4), (-top, 0)),
                                 (band.T, (4, 2), (0, top)), (band.T[::-1], (4, 6), (0, -top))]:
        scores = np.ascontiguousarray(scores)
        _, dx, dy = run(scores)
        np.testing.assert_array_equal((dx, dy), every_pixel(scores))
        assert (dx[y, x], dy[y, x]) == want
