"""Sub-pixel refinement: the offset of the score's peak from each pixel, per axis."""

from amaranth.hdl import Module, Mux, unsigned
from amaranth.lib import data

from .. import fixedpoint as fx
from .layouts import check_layout
from .stream import Latency, Stage, register, stage

__all__ = ["SubPixel", "neighbours_layout"]

_F = fx.SUBPIXEL_BITS
_NORM = fx.SUBPIXEL_NORM


def neighbours_layout():
    """The four scores beside a pixel, and whether each axis has both inside the image."""
    return data.StructLayout({"west": fx.SCORE, "east": fx.SCORE, "north": fx.SCORE,
                              "south": fx.SCORE, "x_ok": 1, "y_ok": 1})


def _axis(shape):
    return data.StructLayout({"x": shape, "y": shape})


class SubPixel(Stage):
    """Computes, for every pixel, the separable quadratic fit of its 3×3 scores
    (:func:`harris_fpga.model.subpixel_offsets`), in offsets of 1/2**SUBPIXEL_BITS px.

    Every pixel is fitted, one per clock; the offsets only mean something at local maxima,
    which are the only pixels whose offsets are used.

    Attributes
    ----------
    i : In(stream.Signature(framed({score, is_max, nbr: neighbours_layout(), taps})))
    o : Out(stream.Signature(framed({score, is_max, dx: s6, dy: s6, taps})))
    """

    #: Registers: the differences, their groups' top bits, the operands shifted by the top
    #: group, the shifted operands, the divider's operands, one per quotient bit and the
    #: rounded offsets.
    LATENCY = Latency(cycles=5 + (_F + 1) + 1)

    def __init__(self, input_layout):
        check_layout(input_layout, {"score": fx.SCORE, "is_max": None,
                                    "nbr": neighbours_layout(), "taps": None})
        self._taps = input_layout["taps"].shape
        super().__init__(input_layout, data.StructLayout({
            "score": fx.SCORE, "is_max": 1, "dx": fx.OFFSET, "dy": fx.OFFSET,
            "taps": self._taps}))

    @property
    def latency(self):
        return self.LATENCY

    def _stage(self, m, prev, fields, name):
        """A registered stage after ``prev`` carrying ``fields`` and the pass-through ones."""
        layout = data.StructLayout({"score": fx.SCORE, "is_max": 1, "taps": self._taps,
                                    **fields})
        value, nxt = stage(m, prev, layout, name=name)
        pv = prev.payload.value
        m.d.comb += [value.score.eq(pv.score), value.is_max.eq(pv.is_max),
                     value.taps.eq(pv.taps)]
        return nxt, value

    def elaborate(self, platform):
        # The fit per axis is (u − v) / (2·(u + v)) with u = b − a, v = b − c (see
        # fixedpoint). One shift cuts u and v to NORM significant bits, so the divider is a
        # few bits wide; it is a restoring divider with one stage per quotient bit, each stage
        # a (NORM + F + 1)-bit compare and subtract, so it takes a pixel per clock.
        m = Module()
        axes = ("x", "y")
        ok = _axis(1)

        s, v = self._stage(m, self.i, {"u": _axis(fx.DIFF), "v": _axis(fx.DIFF), "ok": ok},
                           "diff")
        n = self.i.payload.value.nbr
        for a, (before, after) in zip(axes, (("west", "east"), ("north", "south"))):
            centre = self.i.payload.value.score
            m.d.comb += [
                v.u[a].eq(centre - getattr(n, before)),
                v.v[a].eq(centre - getattr(n, after)),
                v.ok[a].eq(getattr(n, f"{a}_ok")),
            ]

        # The shift that leaves the operands NORM significant bits (their bit length less
        # NORM, or 0) in three clocks: a priority encoder and a barrel shifter in one clock do
        # not fit 150 MHz, nor do either over the 23 bits at once (the encoder over them
        # stopped a 150 MHz ULX3S build, 7.2 ns, 6 logic levels, and the shifter by its
        # 5-bit amount, 7.1 ns, 6 levels). Bit b of the group of 8 that holds the top bit
        # gives the shift b + 1 − NORM: first each group's top bit and whether it has one,
        # then the shift by the top group's first bit, which picks the operands' copies
        # shifted by a constant, and its top bit's place in it; the last shift is by that
        # place, 0 to 7.
        groups = range(_NORM, fx.DIFF.width, 8)
        near = _NORM + 7                         # bits of an operand shifted by its group
        prev = s
        s, v = self._stage(m, prev, {"u": _axis(fx.DIFF), "v": _axis(fx.DIFF),
                                     "found": _axis(unsigned(len(groups))),
                                     "top": _axis(data.ArrayLayout(range(8), len(groups))),
                                     "ok": ok}, "groups")
        pv = prev.payload.value
        for a in axes:
            either = pv.u[a] | pv.v[a]
            for g, low in enumerate(groups):
                bits = either[low:low + 8]
                m.d.comb += v.found[a][g].eq(bits.any())
                for bit in range(len(bits)):
                    with m.If(bits[bit]):
                        m.d.comb += v.top[a][g].eq(bit)
            m.d.comb += [v.u[a].eq(pv.u[a]), v.v[a].eq(pv.v[a]), v.ok[a].eq(pv.ok[a])]

        prev = s
        s, v = self._stage(m, prev, {"u": _axis(unsigned(near)), "v": _axis(unsigned(near)),
                                     "rest": _axis(range(8)), "ok": ok}, "lead")
        pv = prev.payload.value
        for a in axes:
            m.d.comb += [v.u[a].eq(pv.u[a]), v.v[a].eq(pv.v[a]), v.ok[a].eq(pv.ok[a])]
            for g, low in enumerate(groups):
                with m.If(pv.found[a][g]):
                    m.d.comb += [v.u[a].eq(pv.u[a] >> (low + 1 - _NORM)),
                                 v.v[a].eq(pv.v[a] >> (low + 1 - _NORM)),
                                 v.rest[a].eq(pv.top[a][g])]

        prev = s
        s, v = self._stage(m, prev, {"u": _axis(unsigned(_NORM)), "v": _axis(unsigned(_NORM)),
                                     "ok": ok}, "shift")
        pv = prev.payload.value
        for a in axes:
            m.d.comb += [v.u[a].eq((pv.u[a] >> pv.rest[a])[:_NORM]),
                         v.v[a].eq((pv.v[a] >> pv.rest[a])[:_NORM]), v.ok[a].eq(pv.ok[a])]

        num = unsigned(_NORM + _F)
        prev = s
        s, v = self._stage(m, prev, {"rem": _axis(num), "den": _axis(unsigned(_NORM + 1)),
                                     "neg": _axis(1), "q": _axis(unsigned(_F + 1)), "ok": ok},
                           "norm")
        pv = prev.payload.value
        for a in axes:
            u, w = pv.u[a], pv.v[a]
            m.d.comb += [
                v.rem[a].eq(Mux(u >= w, u - w, w - u) << _F),
                v.den[a].eq(u + w),
                v.neg[a].eq(u < w),
                v.ok[a].eq(pv.ok[a]),
            ]

        # One quotient bit per stage, the highest first: |u′ − v′| ≤ u′ + v′, so the
        # quotient is at most 2**F and its top bit is bit F.
        for bit in reversed(range(_F + 1)):
            prev = s
            s, v = self._stage(m, prev, {"rem": _axis(num), "den": _axis(unsigned(_NORM + 1)),
                                         "neg": _axis(1), "q": _axis(unsigned(_F + 1)),
                                         "ok": ok}, f"div{bit}")
            pv = prev.payload.value
            for a in axes:
                step = pv.den[a] << bit
                fits = pv.rem[a] >= step
                m.d.comb += [
                    v.rem[a].eq(Mux(fits, pv.rem[a] - step, pv.rem[a])),
                    v.den[a].eq(pv.den[a]),
                    v.neg[a].eq(pv.neg[a]),
                    v.q[a].eq(pv.q[a] | (fits << bit)),
                    v.ok[a].eq(pv.ok[a]),
                ]

        out = register(m, s, self.o)
        pv = s.payload.value
        m.d.comb += [out.score.eq(pv.score), out.is_max.eq(pv.is_max), out.taps.eq(pv.taps)]
        for a in axes:
            half = (pv.q[a] + 1) >> 1
            m.d.comb += getattr(out, f"d{a}").eq(Mux(pv.ok[a], Mux(pv.neg[a], -half, half), 0))
        return m
