import numpy as np
import pytest

from harris_fpga import fixedpoint as fx
from harris_fpga.gateware.square import Square
from harris_fpga.gateware.xy_gradient import XYGradient
from tests.streams import run_unit

ROWS = 5


@pytest.mark.parametrize("lut_squares", [0, 4, 2 * ROWS])
def test_products_lower_upper_intermediate_and_masked(lut_squares):
    rng = np.random.default_rng(2)
    pairs = [(0, 0), (1020, 1020), (-1020, 1020), (1020, -1020), (-1020, -1020), (1, -1)]
    pairs += [tuple(rng.integers(-1020, 1021, 2)) for _ in range(30)]
    cases = []
    for n in range(0, len(pairs), ROWS):
        chunk = (pairs[n:n + ROWS] * ROWS)[:ROWS]
        ok = int(rng.integers(0, 1 << ROWS))
        cases.append((chunk, ok))
    layout = XYGradient(rows=ROWS, taps=True).output_layout
    dut = Square(layout, rows=ROWS, lut_squares=lut_squares, taps=True)
    assert dut.lut_squares == lut_squares
    payloads = [{"value": {"ix": [a for a, _ in c], "iy": [b for _, b in c], "row_ok": ok,
                           "taps": {"gray": 7}}, "eol": 0, "eof": 0} for c, ok in cases]
    out = run_unit(dut, payloads, len(cases), stall=0.3)
    for (chunk, ok), got in zip(cases, out):
        for k, (a, b) in enumerate(chunk):
            on = ok >> k & 1
            assert got.value.ixx[k] == a * a * on
            assert got.value.iyy[k] == b * b * on
            assert got.value.ixy[k] == a * b * on
        assert (got.value.taps.ix, got.value.taps.iy) == chunk[ROWS // 2]
    assert max(got.value.ixx[k] for got in out for k in range(ROWS)) == fx.SQUARE_MAX
    assert min(got.value.ixy[k] for got in out for k in range(ROWS)) == -fx.SQUARE_MAX


@pytest.mark.parametrize("lut_squares", [-1, 2 * ROWS + 1, 1.5])
def test_init_wrong_lut_squares(lut_squares):
    with pytest.raises(ValueError, match="LUT square count must be an integer"):
        Square(XYGradient(rows=ROWS).output_layout, rows=ROWS, lut_squares=lut_squares)
