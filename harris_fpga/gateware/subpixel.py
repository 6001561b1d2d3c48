"""Sub-pixel refinement: the centroid of the scores around each pixel, per axis."""

from amaranth.hdl import Module, Mux, Signal, unsigned
from amaranth.lib import data, wiring

from .. import fixedpoint as fx
from .arith import Minus, shifted_terms, sum_stages, tree_depth
from .fabric import Fabric, check_fabric
from .layouts import check_layout
from .pmu import PixelManagementUnit
from .stream import Latency, SkidBuffer, Stage, datapath, framed, framed_stream, register, stage
from .stream_buffer import StreamBuffer

__all__ = ["SubPixel"]

_F = fx.SUBPIXEL_BITS
_NORM = fx.SUBPIXEL_NORM
_R = fx.SUBPIXEL_RADIUS
_SIZE = 2 * _R + 1
#: |m| ≤ 3·t, a magnitude one bit narrower than the signed moment.
_MAG = unsigned(fx.MOMENT_BITS - 1)
#: The groups of 8 bits of t, from bit NORM up, that the normalising shift looks for the top
#: bit in.
_GROUPS = range(_NORM, fx.TOTAL.width, 8)
_NEAR = _NORM + 7                                # bits of t shifted by its top bit's group
_AXES = ("x", "y")
#: Terms added a clock: the sums are up to 38 bits wide, and three terms a clock at that width
#: do not fit 150 MHz on an ECP5-6.
_PER_CLOCK = 2


def _axis(shape):
    return data.StructLayout({"x": shape, "y": shape})


def _weighted(values, weights):
    """The shifted terms of ``Σ weights[k]·values[k]``, negative weights subtracted."""
    terms = []
    for value, weight in zip(values, weights):
        terms += shifted_terms(value, abs(weight)) if weight > 0 else [
            Minus(t) for t in shifted_terms(value, -weight)]
    return terms


def _moment(weights):
    return [a * (k - _R) for k, a in enumerate(weights)]


class SubPixel(Stage):
    """Refines every pixel's position to the tapered centroid of the positive scores in its
    7×7 window (:func:`harris_fpga.model.subpixel_offsets`), in 1/2**SUBPIXEL_BITS px.

    It stands before the suppression, one pixel per clock, and hands each pixel's score on
    with its offsets: they only mean something at the local maxima the suppression then
    picks, the only pixels whose offsets are used. The window is separable: line buffers give
    each pixel its column of seven scores, whose weighted sum and first moment a
    :class:`~.pmu.PixelManagementUnit` then sums across the line; one shift leaves the total
    NORM significant bits, and a restoring divider, one stage per quotient bit, divides.

    Parameters
    ----------
    input_layout : Layout
        ``{score: s32, taps}``.
    max_width : int
    gated : bool
        Whether the input waits while its line buffer flushes (see
        :class:`~.stream_buffer.StreamBuffer`).
    fabric : Fabric
        Makes the buffers' lines (see :class:`~.stream_buffer.StreamBuffer`, which writes
        from its register here on every fabric) and says where the window zeroes the columns
        outside the line (see :class:`~.pmu.PixelManagementUnit`); the offsets are the same.

    Attributes
    ----------
    i : In(stream.Signature(framed({score: s32, taps})))
    o : Out(stream.Signature(framed({score: s32, dx: s6, dy: s6, taps})))
    """

    def __init__(self, input_layout, *, max_width, gated=True, fabric=Fabric()):
        check_layout(input_layout, {"score": fx.SCORE, "taps": None})
        check_fabric(fabric)
        self._input_layout = input_layout
        self._fabric = fabric
        # Six lines of scores span many block RAMs: their columns are written back from a
        # register, so that a read does not cross the device through the forwarding into
        # another block's write in one clock.
        self._lines = StreamBuffer(input_layout, rows=_SIZE, max_width=max_width, gated=gated,
                                   fabric=fabric, write_from_register=True)
        self._taps = input_layout["taps"].shape
        super().__init__(input_layout, data.StructLayout({
            "score": fx.SCORE, "dx": fx.OFFSET, "dy": fx.OFFSET, "taps": self._taps}))

    @property
    def max_width(self):
        """Longest line held."""
        return self._lines.max_width

    @property
    def fabric(self):
        """The fabric it is built for."""
        return self._fabric

    @property
    def latency(self):
        """The line buffers, the weights' register, the column sums, the window and its
        register, the row sums, the skid buffer after them, the magnitudes, two clocks of
        shift, the divider's operands, one clock per quotient bit, the rounding and the
        offsets' register.
        """
        sums = tree_depth(len(_weighted(range(_SIZE), _moment(fx.TAPER))), _PER_CLOCK)
        return (self._lines.latency + PixelManagementUnit.window_latency(_SIZE)
                + SkidBuffer.LATENCY + Latency(cycles=2 + 2 * sums + 4 + (_F + 1) + 2))

    def _stage(self, m, prev, fields, name):
        """A registered stage after ``prev`` carrying ``fields`` and the centre pixel."""
        layout = data.StructLayout({"centre": self._input_layout, **fields})
        value, nxt = stage(m, prev, layout, name=name)
        m.d.comb += value.centre.eq(prev.payload.value.centre)
        return nxt, value

    def elaborate(self, platform):
        m = Module()
        m.submodules.lines = lines = self._lines
        wiring.connect(m, wiring.flipped(self.i), lines.i)
        centre_layout = self._input_layout

        # The weights: each score of the column, or 0 where it is negative (rows outside the
        # frame read as 0).
        col = lines.o.payload.value.col
        w, weights = stage(m, lines.o, data.StructLayout({
            "w": data.ArrayLayout(fx.WEIGHT, _SIZE), "centre": centre_layout}), name="weights")
        m.d.comb += w.centre.eq(col[_R])
        for k in range(_SIZE):
            m.d.comb += w.w[k].eq(Mux(col[k].score[-1], 0, col[k].score[:fx.WEIGHT.width]))

        # Down the column: the tapered sum v0 and first moment v1.
        vsum_layout = data.StructLayout({"v0": fx.VSUM, "v1": fx.VMOMENT,
                                         "centre": centre_layout})
        vsum = datapath(framed_stream(vsum_layout).create(path=("vsum",)))
        ws = weights.payload.value.w
        sum_stages(m, weights, {"v0": (_weighted(ws, fx.TAPER), fx.VSUM),
                                "v1": (_weighted(ws, _moment(fx.TAPER)), fx.VMOMENT)},
                   (weights.payload.value.centre, centre_layout), name="vertical",
                   into=(vsum, lambda out, sums, centre: [
                       out.v0.eq(sums["v0"]), out.v1.eq(sums["v1"]), out.centre.eq(centre)]),
                   per_clock=_PER_CLOCK)

        # Across the window of column sums, zeroed outside the line: t, mx and my.
        m.submodules.pmu = pmu = PixelManagementUnit(vsum_layout, cols=_SIZE,
                                                     flush_from_flip_flop=True,
                                                     fabric=self._fabric)
        wiring.connect(m, vsum, pmu.i)
        # The window, zeroed outside the line (in the unit's registers, or by logic after
        # them), is registered before it is summed, so that the zeroing and an adder are not
        # in one clock.
        column = data.StructLayout({"v0": fx.VSUM, "v1": fx.VMOMENT})
        w, window = stage(m, pmu.o, data.StructLayout({
            "win": data.ArrayLayout(column, _SIZE), "centre": centre_layout}), name="window")
        m.d.comb += w.centre.eq(pmu.o.payload.value.win[_R].centre)
        for j, c in enumerate(pmu.o.payload.value.win):
            m.d.comb += [w.win[j].v0.eq(c.v0), w.win[j].v1.eq(c.v1)]
        win = window.payload.value.win
        sums_layout = data.StructLayout({"t": fx.TOTAL, "m": _axis(fx.MOMENT),
                                         "centre": centre_layout})
        sums = datapath(framed_stream(sums_layout).create(path=("sums",)))
        v0s, v1s = [c.v0 for c in win], [c.v1 for c in win]
        sum_stages(m, window, {"t": (_weighted(v0s, fx.TAPER), fx.TOTAL),
                              "mx": (_weighted(v0s, _moment(fx.TAPER)), fx.MOMENT),
                              "my": (_weighted(v1s, fx.TAPER), fx.MOMENT)},
                   (window.payload.value.centre, centre_layout), name="horizontal",
                   into=(sums, lambda out, s, centre: [
                       out.t.eq(s["t"]), out.m.x.eq(s["mx"]), out.m.y.eq(s["my"]),
                       out.centre.eq(centre)]),
                   per_clock=_PER_CLOCK)

        # A skid buffer between the sums and the divider gives each half a ready of its own, a
        # flip-flop: the unit's line buffers and the stages after them spread over the device,
        # and one ready reaching them all would be routed across it.
        m.submodules.sums_skid = sums_skid = SkidBuffer(framed(sums_layout))
        wiring.connect(m, sums, sums_skid.i)
        sums = sums_skid.o

        # The moments' magnitudes and signs, and the group of 8 bits of t that holds its top
        # bit with that bit's place in it: the shift that leaves t NORM significant bits (its
        # bit length less NORM, or 0) is then taken in two clocks, first by the group's
        # constant, then by the place, 0 to 7 (a priority encoder and a barrel shifter in one
        # clock do not fit 150 MHz).
        s, v = self._stage(m, sums, {
            "t": fx.TOTAL, "mag": _axis(_MAG), "neg": _axis(1), "nz": _axis(1),
            "found": unsigned(len(_GROUPS)), "top": data.ArrayLayout(range(8), len(_GROUPS))},
            "magnitudes")
        sv = sums.payload.value
        m.d.comb += v.t.eq(sv.t)
        for a in _AXES:
            moment = sv.m[a]
            m.d.comb += [v.mag[a].eq(Mux(moment[-1], -moment, moment)),
                         v.neg[a].eq(moment[-1]), v.nz[a].eq(moment.any())]
        for g, low in enumerate(_GROUPS):
            bits = sv.t[low:low + 8]
            m.d.comb += v.found[g].eq(bits.any())
            for bit in range(len(bits)):
                with m.If(bits[bit]):
                    m.d.comb += v.top[g].eq(bit)
        signs = {"neg": _axis(1), "nz": _axis(1)}

        def keep_signs(v, pv):
            m.d.comb += [v.neg.eq(pv.neg), v.nz.eq(pv.nz)]

        prev = s
        s, v = self._stage(m, prev, {"t": unsigned(_NEAR), "mag": _axis(unsigned(_NEAR + 2)),
                                     "rest": range(8), **signs}, "lead")
        pv = prev.payload.value
        keep_signs(v, pv)
        m.d.comb += [v.t.eq(pv.t), v.mag.x.eq(pv.mag.x), v.mag.y.eq(pv.mag.y)]
        for g, low in enumerate(_GROUPS):
            with m.If(pv.found[g]):
                m.d.comb += [v.t.eq(pv.t >> (low + 1 - _NORM)), v.rest.eq(pv.top[g])]
                m.d.comb += [v.mag[a].eq(pv.mag[a] >> (low + 1 - _NORM)) for a in _AXES]

        prev = s
        s, v = self._stage(m, prev, {"t": unsigned(_NORM), "mag": _axis(unsigned(_NORM + 2)),
                                     **signs}, "shift")
        pv = prev.payload.value
        keep_signs(v, pv)
        m.d.comb += v.t.eq((pv.t >> pv.rest)[:_NORM])
        m.d.comb += [v.mag[a].eq((pv.mag[a] >> pv.rest)[:_NORM + 2]) for a in _AXES]

        # The divider's operands: m′·2**(F+1) over t′, where m′ < t′; a moment m′ ≥ t′ puts
        # the centroid a pixel or more away, and its offset is the largest there is.
        num = unsigned(_NORM + _F + 1)
        div = {"rem": _axis(num), "den": unsigned(_NORM), "big": _axis(1),
               "q": _axis(unsigned(_F + 1)), **signs}
        prev = s
        s, v = self._stage(m, prev, div, "operands")
        pv = prev.payload.value
        keep_signs(v, pv)
        m.d.comb += v.den.eq(pv.t)
        for a in _AXES:
            m.d.comb += [v.rem[a].eq(pv.mag[a][:_NORM] << (_F + 1)),
                         v.big[a].eq(pv.mag[a] >= pv.t)]

        # One quotient bit per stage, the highest first; the step fits where the difference's
        # borrow is clear, so each stage is one carry chain, where a comparison and a
        # subtraction would be two.
        for bit in reversed(range(_F + 1)):
            prev = s
            s, v = self._stage(m, prev, div, f"div{bit}")
            pv = prev.payload.value
            keep_signs(v, pv)
            m.d.comb += [v.den.eq(pv.den), v.big.eq(pv.big)]
            step = pv.den << bit
            for a in _AXES:
                diff = Signal(num.width + 1, name=f"diff{bit}_{a}")
                m.d.comb += diff.eq(pv.rem[a] - step)
                fits = ~diff[-1]
                m.d.comb += [v.rem[a].eq(Mux(fits, diff[:num.width], pv.rem[a])),
                             v.q[a].eq(pv.q[a] | (fits << bit))]

        # The quotient rounded and limited, then given its sign: a carry chain a clock.
        prev = s
        s, v = self._stage(m, prev, {"size": _axis(unsigned(_F)), **signs}, "rounded")
        pv = prev.payload.value
        keep_signs(v, pv)
        for a in _AXES:
            rounded = (pv.q[a] + 1) >> 1
            m.d.comb += v.size[a].eq(Mux(pv.big[a] | rounded[_F], (1 << _F) - 1, rounded))

        out = register(m, s, self.o)
        pv = s.payload.value
        m.d.comb += [out.score.eq(pv.centre.score), out.taps.eq(pv.centre.taps)]
        for a in _AXES:
            m.d.comb += getattr(out, f"d{a}").eq(
                Mux(pv.nz[a], Mux(pv.neg[a], -pv.size[a], pv.size[a]), 0))
        return m
