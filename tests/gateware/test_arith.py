import random

import pytest
from amaranth.hdl import Module
from amaranth.lib import data

from harris_fpga.gateware.arith import Minus, sum_stages, tree_depth
from harris_fpga.gateware.stream import Stage, register
from tests.streams import run_unit

_IN = data.StructLayout({"t": data.ArrayLayout(range(0, 256), 5)})


class _Sums(Stage):
    """t0 − t1 − t2 − t3 + t4, and the sum of the four subtracted, two terms a clock."""

    def __init__(self):
        super().__init__(_IN, data.StructLayout({"mixed": range(-765, 511),
                                                 "minus": range(-765, 256)}))

    def elaborate(self, platform):
        m = Module()
        t = self.i.payload.value.t
        sums = sum_stages(m, self.i, {
            "mixed": ([t[0], Minus(t[1]), Minus(t[2]), Minus(t[3]), t[4]], range(-765, 511)),
            # Added last: the subtracted terms' partial sums are kept as magnitudes until then.
            "minus": ([Minus(t[0]), Minus(t[1]), Minus(t[2]), t[4]], range(-765, 766)),
        }, name="s", per_clock=2)
        sv = sums.payload.value
        out = register(m, sums, self.o)
        m.d.comb += [out.mixed.eq(sv.mixed[0]), out.minus.eq(sv.minus[0])]
        return m


def test_subtracted_terms_at_their_extremes():
    rng = random.Random(1)
    cases = [[0] * 5, [255] * 5, [255, 0, 0, 0, 255], [0, 255, 255, 255, 0]]
    cases += [[rng.randrange(256) for _ in range(5)] for _ in range(30)]
    out = run_unit(_Sums(), [{"value": {"t": c}, "eol": 0, "eof": 0} for c in cases],
                   len(cases), stall=0.3)
    assert [o.value.mixed for o in out] == [a - b - c - d + e for a, b, c, d, e in cases]
    assert [o.value.minus for o in out] == [e - a - b - c for a, b, c, d, e in cases]


def test_a_group_needs_a_term_that_is_added():
    m = Module()
    with pytest.raises(ValueError, match="Group 'g' must have a term that is added"):
        sum_stages(m, _Sums().i, {"g": ([Minus(1), Minus(2)], range(-3, 1))}, name="s")


def test_depth_by_terms_per_clock():
    assert [tree_depth(n, 2) for n in (1, 2, 3, 4, 5, 8, 9)] == [1, 1, 2, 2, 3, 3, 4]
    assert [tree_depth(n) for n in (1, 3, 4, 9, 10)] == [1, 1, 2, 2, 3]
