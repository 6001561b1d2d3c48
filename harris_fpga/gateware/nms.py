"""Non-maximum suppression over the 3×3 neighbourhood of every score."""

from amaranth.hdl import Cat, Module, Mux, Signal, unsigned
from amaranth.lib import data, wiring

from .. import fixedpoint as fx
from .fabric import Fabric, check_fabric
from .layouts import check_layout
from .pmu import PixelManagementUnit
from .stream import Latency, Stage, register, stage
from .stream_buffer import StreamBuffer, column_layout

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
    output register's input. Fields of the input besides the score (the sub-pixel offsets, the
    taps) pass on with their pixel.

    Parameters
    ----------
    input_layout : Layout
    max_width : int
    gated : bool
        Whether the input waits while its line buffer flushes (see
        :class:`~.stream_buffer.StreamBuffer`).
    fabric : Fabric
        Makes the line buffer (see :class:`~.stream_buffer.StreamBuffer`) and the line of
        answers (:attr:`~.fabric.Fabric.line_memory`).

    Attributes
    ----------
    i : In(stream.Signature(framed({score: s32, …, taps})))
    o : Out(stream.Signature(framed({score: s32, is_max: 1, …, taps})))
    """

    def __init__(self, input_layout, *, max_width, gated=True, fabric=Fabric()):
        check_layout(input_layout, {"score": fx.SCORE, "taps": None})
        if not isinstance(max_width, int):
            raise TypeError(f"Maximum width must be an integer, not {max_width!r}")
        if max_width < 1:
            raise ValueError(f"Maximum width must be a positive integer, not {max_width!r}")
        check_fabric(fabric)
        self._input_layout = input_layout
        self._max_width = max_width
        self._fabric = fabric
        taps = input_layout["taps"].shape
        # The fields passed on beside the taps, which keep their place last.
        self._passed = {name: input_layout[name].shape for name, _ in input_layout
                        if name not in ("score", "taps")}
        self._lines = StreamBuffer(input_layout, rows=2, lag=1, max_width=max_width,
                                   gated=gated, fabric=fabric)
        # Each pixel's answers for the row below.
        self._answers = fabric.line_memory(unsigned(len(_DOWN)), max_width)
        self._compared_layout = data.StructLayout({
            "score": fx.SCORE, **self._passed, "taps": taps, "x": range(max_width),
            # The column the answers' read is for: x + 1, or 0 after the line's last pixel.
            "read_x": range(max_width),
            # c ≥ n for each later neighbour, and whether it is in the image.
            "ge": unsigned(len(_LATER)), "later_ok": unsigned(len(_LATER)),
            "west_ok": 1, "east_ok": 1})
        output_layout = data.StructLayout({"score": fx.SCORE, "is_max": 1, **self._passed,
                                           "taps": taps})
        super().__init__(input_layout, output_layout)

    @property
    def max_width(self):
        """Longest line held."""
        return self._max_width

    @property
    def fabric(self):
        """The fabric it is built for."""
        return self._fabric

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
                                                     cols=3, zero_outside=False,
                                                     fabric=self._fabric)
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
            *(getattr(c, name).eq(getattr(centre, name)) for name in self._passed),
        ]
        with m.If(pmu.o.valid & pmu.o.ready):
            m.d.sync += [x.eq(x_next), x_inc.eq(x_next + 1)]

        # The answers: written at the pixel's column, read one column ahead (see above).
        cv = compared.payload.value
        mine = Cat(*(cv.ge[list(_LATER).index(d)] for d in _DOWN))
        m.d.comb += [
            answers.w_addr.eq(cv.x), answers.w_data.eq(mine),
            answers.we.eq(advance & compared.valid),
            answers.r_addr.eq(cv.read_x), answers.en.eq(advance),
        ]

        # Clocks 2 …: the pixel waits for its read with what it has.
        waiting_layout = data.StructLayout({"compared": self._compared_layout,
                                            "own": 1, "mine": unsigned(len(_DOWN))})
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
        north = Signal(len(_DOWN))
        north_west = Signal(len(_DOWN))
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
            *(getattr(out, name).eq(getattr(hc, name)) for name in self._passed),
        ]
        return m
