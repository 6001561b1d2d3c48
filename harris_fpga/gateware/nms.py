"""Non-maximum suppression over the 3×3 neighbourhood of every score."""

from amaranth.hdl import Cat, Module, Mux, Signal, unsigned
from amaranth.lib import data, wiring

from .. import fixedpoint as fx
from .layouts import check_layout
from .line_memory import LineMemory
from .pmu import PixelManagementUnit
from .stream import Latency, Stage, register, stage
from .stream_buffer import StreamBuffer, column_layout
from .subpixel import neighbours_layout

__all__ = ["NonMaxSuppression"]

#: The neighbours after a pixel in raster order, which it compares itself with (x, y offsets).
_LATER = {"e": (1, 0), "sw": (-1, 1), "s": (0, 1), "se": (1, 1)}
#: The relations a pixel keeps for the line below: with its south-west, south and south-east.
_DOWN = ("sw", "s", "se")


class NonMaxSuppression(Stage):
    """Flags each pixel whose score is the maximum of its 3×3 neighbourhood.

    Ties are broken in raster order, as scikit-image's corner_peaks does: a pixel must beat
    the four neighbours before it (the row above, and its left) strictly, and at least equal
    the four after it, so of two equal adjacent maxima only the first is kept. Neighbours
    outside the image do not take part. Scores are compared exactly.

    Each pair of neighbours is compared once, by the first of the two in raster order: a
    pixel works out ``c ≥ n`` for each neighbour after it (east, and the three below), and
    for a neighbour before it the answer it needs, ``c > n``, is "no" to the comparison that
    neighbour made the other way round. So each pixel takes four 32-bit comparisons, not
    eight; the buffers hold one line of scores (the row below is the input) and one line of
    the three comparisons each pixel made with the row below, for that row's use. One clock
    compares, the memory's read of the row above's answers follows, and their AND is the
    output register's input. With ``neighbours`` it also passes on the four scores beside the
    centre, which the sub-pixel fit needs: the north one is stored beside the answers for the
    row below.

    Parameters
    ----------
    input_layout : Layout
    max_width : int
    line_memory : callable
        Makes the buffers' lines (see :class:`~.stream_buffer.StreamBuffer`).
    neighbours : bool
        Also output ``nbr``, the scores beside the centre.
    gated : bool
        Whether the input waits while its line buffer flushes (see
        :class:`~.stream_buffer.StreamBuffer`).

    Attributes
    ----------
    i : In(stream.Signature(framed({score: s32, taps})))
    o : Out(stream.Signature(framed({score: s32, is_max: 1, nbr: neighbours_layout(), taps})))
        ``nbr`` only with ``neighbours``.
    """

    def __init__(self, input_layout, *, max_width, line_memory=LineMemory, neighbours=False,
                 gated=True):
        check_layout(input_layout, {"score": fx.SCORE, "taps": None})
        if not isinstance(max_width, int):
            raise TypeError(f"Maximum width must be an integer, not {max_width!r}")
        if max_width < 1:
            raise ValueError(f"Maximum width must be a positive integer, not {max_width!r}")
        self._input_layout = input_layout
        self._max_width = max_width
        self._neighbours = bool(neighbours)
        taps = input_layout["taps"].shape
        self._lines = StreamBuffer(input_layout, rows=2, lag=1, max_width=max_width,
                                   line_memory=line_memory, gated=gated)
        # Each pixel's answers for the row below, and with the neighbours its own score.
        self._answer_bits = len(_DOWN) + (fx.SCORE.width if self._neighbours else 0)
        self._answers = line_memory(unsigned(self._answer_bits), max_width)
        beside = {"west": fx.SCORE, "east": fx.SCORE, "south": fx.SCORE} if neighbours else {}
        self._compared_layout = data.StructLayout({
            "score": fx.SCORE, "taps": taps, "x": range(max_width),
            # The column the answers' read is for: x + 1, or 0 after the line's last pixel.
            "read_x": range(max_width),
            # c ≥ n for each later neighbour, and whether it is in the image.
            "ge": unsigned(len(_LATER)), "later_ok": unsigned(len(_LATER)),
            "west_ok": 1, "east_ok": 1, **beside})
        fields = {"score": fx.SCORE, "is_max": 1}
        if self._neighbours:
            fields["nbr"] = neighbours_layout()
        output_layout = data.StructLayout({**fields, "taps": taps})
        super().__init__(input_layout, output_layout)

    @property
    def max_width(self):
        """Longest line held."""
        return self._max_width

    @property
    def neighbours(self):
        """Whether the scores beside the centre are output."""
        return self._neighbours

    @property
    def latency(self):
        """Its line buffer, its window, the comparisons, the answers' read and the output
        register.
        """
        return (self._lines.latency + PixelManagementUnit.window_latency(3)
                + Latency(cycles=2 + self._answers.latency))

    def elaborate(self, platform):
        # The answers a pixel gives the row below are written at its column when it has
        # compared. The answers of the row above that a pixel needs (from its north-west,
        # north and north-east neighbours) are read one column ahead, from the north-east;
        # the two others are the reads of the two pixels before it. The last pixel of a line
        # reads column 0 instead, which is the north neighbour of the next line's first pixel;
        # in a 1-pixel line that is the column it writes in the same clock, so it takes its
        # own answers.
        m = Module()
        m.submodules.lines = lines = self._lines
        m.submodules.pmu = pmu = PixelManagementUnit(column_layout(self._input_layout, 2),
                                                     cols=3, zero_outside=False)
        m.submodules.answers = answers = self._answers
        wiring.connect(m, wiring.flipped(self.i), lines.i)
        wiring.connect(m, lines.o, pmu.i)
        advance = self.o.ready
        lat = answers.latency

        # Clock 1: the four comparisons with the later neighbours.
        win = pmu.o.payload.value.win
        col_ok = pmu.o.payload.value.col_ok
        centre = win[1].col[0]
        x = Signal(range(self._max_width))        # the centre's column
        x_inc = Signal(range(self._max_width + 1), init=1)  # x + 1, kept ready (rule 6)
        x_next = Mux(pmu.o.payload.eol, 0, x_inc)
        c, compared = stage(m, pmu.o, self._compared_layout, name="compared")
        for k, (dx, dy) in enumerate(_LATER.values()):
            n = win[1 + dx].col[dy]
            ok = win[1 + dx].row_ok[dy] & (col_ok[1 + dx] if dx else 1)
            m.d.comb += [c.ge[k].eq(centre.score >= n.score), c.later_ok[k].eq(ok)]
        m.d.comb += [
            c.score.eq(centre.score), c.taps.eq(centre.taps), c.x.eq(x), c.read_x.eq(x_next),
            c.west_ok.eq(col_ok[0]), c.east_ok.eq(col_ok[2]),
        ]
        if self._neighbours:
            m.d.comb += [c.west.eq(win[0].col[0].score), c.east.eq(win[2].col[0].score),
                         c.south.eq(win[1].col[1].score)]
        with m.If(pmu.o.valid & pmu.o.ready):
            m.d.sync += [x.eq(x_next), x_inc.eq(x_next + 1)]

        # The answers: written at the pixel's column, read one column ahead (see above).
        cv = compared.payload.value
        mine = Cat(*(cv.ge[list(_LATER).index(d)] for d in _DOWN),
                   *([cv.score] if self._neighbours else []))
        m.d.comb += [
            answers.w_addr.eq(cv.x), answers.w_data.eq(mine),
            answers.we.eq(advance & compared.valid),
            answers.r_addr.eq(cv.read_x), answers.en.eq(advance),
        ]

        # Clocks 2 …: the pixel waits for its read with what it has.
        waiting_layout = data.StructLayout({"compared": self._compared_layout,
                                            "own": 1, "mine": unsigned(self._answer_bits)})
        waiting = compared
        for k in range(lat):
            w, waiting_next = stage(m, waiting, waiting_layout, name=f"waiting{k}")
            if k == 0:
                m.d.comb += [w.compared.eq(cv), w.mine.eq(mine),
                             w.own.eq(compared.payload.eol & (cv.x == 0))]
            else:
                m.d.comb += w.eq(waiting.payload.value)
            waiting = waiting_next
        here = waiting.payload.value
        hc = here.compared

        # The answers of the row above: north-east (this read), north and north-west (the two
        # reads before, held while no pixel passes).
        north_east = Mux(here.own, here.mine, answers.r_data)
        north = Signal(self._answer_bits)
        north_west = Signal(self._answer_bits)
        west_ge = Signal()                          # the west neighbour's answer to "≥ east"
        above = Signal()                            # a row above this pixel's exists
        with m.If(advance & waiting.valid):
            m.d.sync += [north.eq(north_east), north_west.eq(north), west_ge.eq(hc.ge[0])]
            with m.If(waiting.payload.eol):
                m.d.sync += above.eq(~waiting.payload.eof)

        def answer(bits, name):
            return bits[_DOWN.index(name)]

        beats = [hc.ge[k] | ~hc.later_ok[k] for k in range(len(_LATER))] + [
            ~west_ge | ~hc.west_ok,
            ~answer(north, "s") | ~above,
            ~answer(north_west, "se") | ~(above & hc.west_ok),
            ~answer(north_east, "sw") | ~(above & hc.east_ok),
        ]
        out = register(m, waiting, self.o)
        m.d.comb += [
            out.score.eq(hc.score),
            out.is_max.eq(Cat(*beats).all()),
            out.taps.eq(hc.taps),
        ]
        if self._neighbours:
            m.d.comb += [
                out.nbr.west.eq(hc.west), out.nbr.east.eq(hc.east),
                out.nbr.north.eq(north[len(_DOWN):]), out.nbr.south.eq(hc.south),
                out.nbr.x_ok.eq(hc.west_ok & hc.east_ok),
                out.nbr.y_ok.eq(above & hc.later_ok[list(_LATER).index("s")]),
            ]
        return m
