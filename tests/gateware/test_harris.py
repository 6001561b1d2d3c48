import numpy as np

from harris_fpga import HarrisConfig, fixedpoint as fx, model
from harris_fpga.gateware.gaussian import Gaussian
from harris_fpga.gateware.harris import HarrisExtractor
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
