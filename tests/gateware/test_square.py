import numpy as np
import pytest
from amaranth.lib import data
from amaranth.sim import Simulator

from harris_fpga import fixedpoint as fx
from harris_fpga.gateware.fabric import Fabric
from harris_fpga.gateware.multiplier import PipelinedMultiplier
from harris_fpga.gateware.square import LogicSquare, Square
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


@pytest.mark.parametrize("lut_squares, error", [(-1, ValueError), (2 * ROWS + 1, ValueError),
                                                (1.5, TypeError)])
def test_init_wrong_lut_squares(lut_squares, error):
    with pytest.raises(error, match="LUT square count must be an integer"):
        Square(XYGradient(rows=ROWS).output_layout, rows=ROWS, lut_squares=lut_squares)


def test_init_wrong_input_layout():
    with pytest.raises(TypeError, match="Input layout must be a StructLayout, not 8"):
        Square(8, rows=ROWS)
    with pytest.raises(ValueError, match="Input layout must have a field 'ix'"):
        Square(data.StructLayout({"iy": 1}), rows=ROWS)
    with pytest.raises(ValueError, match="Input layout field 'ix' must be"):
        Square(XYGradient(rows=3).output_layout, rows=ROWS)
    with pytest.raises(ValueError, match="Input layout field 'taps' must be"):
        Square(XYGradient(rows=ROWS, taps=True).output_layout, rows=ROWS)


@pytest.mark.parametrize("rows, error, message", [
    ("5", TypeError, "Row count must be an integer, not '5'"),
    (4, ValueError, "Row count must be an odd positive integer, not 4"),
])
def test_init_wrong_rows(rows, error, message):
    with pytest.raises(error, match=message):
        Square(XYGradient(rows=ROWS).output_layout, rows=rows)


def test_init_wrong_taps():
    with pytest.raises(TypeError, match="Taps must be a bool, not None"):
        Square(XYGradient(rows=ROWS).output_layout, rows=ROWS, taps=None)


class _SlowMultiplier(PipelinedMultiplier):
    latency = 3


def test_init_wrong_multiplier_latency():
    # The logic squares and the row flags beside the products take two clocks.
    with pytest.raises(ValueError, match="Multiplier latency must be 2, not 3"):
        Square(XYGradient(rows=ROWS).output_layout, rows=ROWS,
               fabric=Fabric(multiplier=_SlowMultiplier))


def test_properties():
    fabric = Fabric(dsp_multipliers=3)
    dut = Square(XYGradient(rows=ROWS).output_layout, rows=ROWS, lut_squares=3, fabric=fabric)
    assert (dut.rows, dut.lut_squares, dut.taps, dut.fabric) == (ROWS, 3, False, fabric)
    assert [name for name, _ in dut.output_layout] == ["ixx", "iyy", "ixy", "taps"]


def test_logic_square_every_input():
    """Every 11-bit input whose square fits 20 bits (the Sobel bounds ±1020 and beyond), so
    every word of the three tables and every boundary between their parts (``|x| = 32``,
    ``h = −32``) is read, one input a clock.
    """
    dut, inputs, got = LogicSquare(), range(-1023, 1024), []

    async def bench(ctx):
        ctx.set(dut.en, 1)
        for n, x in enumerate([*inputs, *[0] * (dut.latency - 1)]):
            ctx.set(dut.x, x)
            await ctx.tick()
            if n >= dut.latency - 1:
                got.append(ctx.get(dut.p))

    sim = Simulator(dut)
    sim.add_clock(1e-6)
    sim.add_testbench(bench)
    sim.run()
    assert got == [x * x for x in inputs]
