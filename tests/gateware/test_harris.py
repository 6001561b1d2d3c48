import numpy as np
import pytest
from amaranth.lib import data

from harris_fpga import HarrisConfig, fixedpoint as fx, model
from harris_fpga.gateware.fabric import Fabric
from harris_fpga.gateware.gaussian import Gaussian
from harris_fpga.gateware.harris import HarrisExtractor
from harris_fpga.gateware.multiplier import PipelinedMultiplier
from harris_fpga.gateware.square import Square
from harris_fpga.gateware.xy_gradient import XYGradient
from tests.streams import run_unit


def test_score_lower_upper_intermediate():
    a_max, b_min = fx.G_DIAG_MAX, fx.G_CROSS_MIN
    cases = [(0, 0, 0), (a_max, a_max, 0), (a_max, a_max, a_max), (a_max, a_max, b_min),
             (0, a_max, b_min), (a_max, 0, b_min), (a_max, 0, 0), (1, 1, 1), (1, 0, 0)]
    rng = np.random.default_rng(3)
    cases += [(int(a), int(c), int(b)) for a, c, b in zip(rng.integers(0, a_max + 1, 40),
                                                        rng.integers(0, a_max + 1, 40),
                                                        rng.integers(b_min, a_max + 1, 40))]
    for cfg in (HarrisConfig(), HarrisConfig(k="1/16"), HarrisConfig(k="63/256")):
        layout = Gaussian(Square(XYGradient(rows=5).output_layout, rows=5).output_layout,
                          size=5).output_layout
        dut = HarrisExtractor(layout, config=cfg)
        payloads = [{"value": {"gxx": a, "gyy": c, "gxy": b}, "eol": 0, "eof": 0}
                    for a, c, b in cases]
        out = run_unit(dut, payloads, len(cases), stall=0.3)
        a, c, b = (np.array(v) for v in zip(*cases))
        want = model.response(a, c, b, cfg)
        assert [o.value.score for o in out] == want.tolist()
        lo, hi = fx.score_bounds(cfg)
        assert want.min() == lo and want.max() == hi       # the worst cases were driven
        assert -2 ** 31 <= lo and hi < 2 ** 31
    # The determinant's extremes were driven too, and fit its shape.
    det = [a * c - b * b for a, c, b in cases]
    assert (min(det), max(det)) == (fx.DET_MIN, fx.DET_MAX)
    assert -2 ** (fx.DET_BITS - 1) <= fx.DET_MIN and fx.DET_MAX < 2 ** (fx.DET_BITS - 1)


def _gaussian_layout(taps=False):
    square = Square(XYGradient(rows=3, taps=taps).output_layout, rows=3, taps=taps)
    return Gaussian(square.output_layout, size=3, taps=taps).output_layout


def test_init_wrong_input_layout():
    with pytest.raises(TypeError, match="Input layout must be a StructLayout"):
        HarrisExtractor(None)
    with pytest.raises(ValueError, match="Input layout must have a field 'gxx'"):
        HarrisExtractor(data.StructLayout({"score": fx.SCORE}))


def test_init_wrong_config():
    with pytest.raises(TypeError, match="Configuration must be a HarrisConfig, not 0.05"):
        HarrisExtractor(_gaussian_layout(), config=0.05)


def test_init_wrong_taps():
    with pytest.raises(TypeError, match="Taps must be a bool, not 1"):
        HarrisExtractor(_gaussian_layout(), taps=1)
    with pytest.raises(ValueError, match="Input layout field 'taps' must be"):
        HarrisExtractor(_gaussian_layout(taps=True))


class _FastMultiplier(PipelinedMultiplier):
    latency = 1


def test_init_wrong_multiplier_latency():
    with pytest.raises(ValueError, match="Multiplier latency must be 2, not 1"):
        HarrisExtractor(_gaussian_layout(), fabric=Fabric(multiplier=_FastMultiplier))


def test_properties():
    config = HarrisConfig(k="1/16")
    fabric = Fabric(dsp_multipliers=12)
    dut = HarrisExtractor(_gaussian_layout(taps=True), config=config, taps=True, fabric=fabric)
    assert (dut.config, dut.taps, dut.fabric) == (config, True, fabric)
    assert [name for name, _ in dut.output_layout] == ["score", "taps"]
    assert [name for name, _ in dut.output_layout["taps"].shape] == list(model.STAGES[:9])
