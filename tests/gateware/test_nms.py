from functools import partial

import numpy as np
import pytest
from amaranth.lib import data

from harris_fpga import fixedpoint as fx, model
from harris_fpga.gateware.fabric import Fabric
from harris_fpga.gateware.line_memory import LineMemory
from harris_fpga.gateware.nms import NonMaxSuppression
from tests.streams import frame_payloads, run_unit

LAYOUT = data.StructLayout({"score": fx.SCORE, "taps": data.StructLayout({})})


def run(scores, stall=0.0):
    dut = NonMaxSuppression(LAYOUT, max_width=16)
    payloads = frame_payloads([[{"score": int(s)} for s in row] for row in scores])
    out = run_unit(dut, payloads, len(payloads), stall=stall)
    h, w = scores.shape
    got = np.array([o.value.is_max for o in out]).reshape(h, w)
    assert [o.value.score for o in out] == scores.ravel().tolist()
    return got


def frames():
    rng = np.random.default_rng(4)
    lo, hi = -2 ** 31, 2 ** 31 - 1
    yield "lower", np.full((4, 5), lo)
    yield "upper", np.full((4, 5), hi)
    yield "plateau", np.array([[5, 5, 5, 1], [5, 5, 0, 1], [0, 0, 0, 9]])
    yield "extremes", np.array([[lo, hi, lo], [hi, lo, hi], [lo, hi, lo]])
    yield "single", np.array([[7]])
    yield "column", np.array([[1], [3], [3], [2]])
    yield "ties", rng.integers(-2, 3, (6, 9))
    yield "random", rng.integers(lo, hi, (7, 11), endpoint=True)


@pytest.mark.parametrize("name,scores", list(frames()))
def test_against_model(name, scores):
    np.testing.assert_array_equal(run(scores, stall=0.3), model.local_max(scores))


def test_tie_keeps_the_first_in_raster_order():
    got = run(np.array([[0, 0, 0, 0], [0, 4, 4, 0], [0, 0, 0, 0]]))
    assert got[1, 1] == 1 and got[1, 2] == 0


def test_init_wrong_input_layout():
    with pytest.raises(TypeError, match="Input layout must be a StructLayout"):
        NonMaxSuppression(fx.SCORE, max_width=16)
    with pytest.raises(ValueError, match="Input layout must have a field 'taps'"):
        NonMaxSuppression(data.StructLayout({"score": fx.SCORE}), max_width=16)
    with pytest.raises(ValueError, match="Input layout field 'score' must be signed"):
        NonMaxSuppression(data.StructLayout({"score": 8, "taps": LAYOUT["taps"].shape}),
                          max_width=16)


@pytest.mark.parametrize("max_width, error, message", [
    ("16", TypeError, "Maximum width must be an integer, not '16'"),
    (0, ValueError, "Maximum width must be a positive integer, not 0"),
])
def test_init_wrong_max_width(max_width, error, message):
    with pytest.raises(error, match=message):
        NonMaxSuppression(LAYOUT, max_width=max_width)


def test_init_wrong_fabric():
    with pytest.raises(TypeError, match="Fabric must be a Fabric, not 'generic'"):
        NonMaxSuppression(LAYOUT, max_width=16, fabric="generic")


def test_properties():
    fabric = Fabric(line_write_from_register=True)
    dut = NonMaxSuppression(LAYOUT, max_width=16, fabric=fabric)
    assert (dut.max_width, dut.fabric) == (16, fabric)
    assert [name for name, _ in dut.output_layout] == ["score", "is_max", "taps"]


@pytest.mark.parametrize("latency", [1, 2])
def test_frames_of_every_shape_back_to_back(latency):
    # Lines of one and two pixels meet the answer buffer's read and write of one column in
    # the same or the next clock; a longer read latency moves them further apart.
    rng = np.random.default_rng(latency)
    shapes = [(1, 1), (3, 1), (1, 5), (2, 4), (5, 2), (6, 7), (4, 16)]
    frames = [rng.integers(-3, 4, shape) for shape in shapes]
    dut = NonMaxSuppression(LAYOUT, max_width=16,
                            fabric=Fabric(line_memory=partial(LineMemory, latency=latency)))
    payloads = [p for f in frames for p in frame_payloads([[{"score": int(s)} for s in row]
                                                           for row in f])]
    out = run_unit(dut, payloads, len(payloads), stall=0.3, seed=latency)
    got = [o.value.is_max for o in out]
    want = [v for f in frames for v in model.local_max(f).ravel().tolist()]
    assert got == want
