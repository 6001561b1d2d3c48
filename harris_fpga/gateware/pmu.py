"""Pixel management unit: a sliding window of ``cols`` consecutive items of a line."""

from amaranth.hdl import Module, Signal, Mux, Cat, Const, unsigned
from amaranth.lib import data, wiring
from amaranth.lib.wiring import In, Out

from .framing import framed_stream

__all__ = ["PixelManagementUnit", "window_layout"]


def window_layout(shape, cols):
    """``cols`` values, leftmost first, with a per-column "inside the image" flag."""
    return data.StructLayout({"win": data.ArrayLayout(shape, cols), "col_ok": unsigned(cols)})


class PixelManagementUnit(wiring.Component):
    """Presents, for every item of a line, the ``cols`` items centred on it.

    Fed with the columns of a :class:`~.stream_buffer.StreamBuffer`, it makes the N×N window of
    the seed design (its ``win[0].col[0]`` is p1, the top left). Fed with single values it is
    the row pass of a separable filter.

    Parameters
    ----------
    shape : ShapeLike
        Shape of one item.
    cols : int
        Odd window width, 2·R + 1.

    Attributes
    ----------
    i : In(framed(shape))
    o : Out(framed(window_layout(shape, cols)))
        One window per input item, in the same order. Columns outside the current line read as
        zero and have ``col_ok`` clear.
    """

    def __init__(self, shape, *, cols):
        if not isinstance(cols, int) or cols < 3 or cols % 2 == 0:
            raise ValueError(f"Column count must be an odd integer of at least 3, not {cols!r}")
        self._shape = shape
        self._cols = cols
        super().__init__({
            "i": In(framed_stream(shape)),
            "o": Out(framed_stream(window_layout(shape, cols))),
        })

    @property
    def cols(self):
        return self._cols

    def elaborate(self, platform):
        # A shift register of items, newest on the right; the window is centred R items behind
        # the input, so line ends need no extra cycles: the first items of the next line enter
        # on the right while the last of this one are centred, and are masked out because an
        # end-of-line flag lies between them and the centre. After the frame's last item the
        # unit shifts in R empty items on its own to bring out the last R windows. Empty items
        # carry an end-of-line flag, so they also mask whatever a previous frame left behind.
        m = Module()
        n = self._cols
        r = n // 2
        item = data.StructLayout({"value": self._shape, "live": 1, "eol": 1, "eof": 1})
        regs = [Signal(item, name=f"item{j}", init={"eol": 1}) for j in range(n)]
        flushing = Signal()

        advance = ~self.o.valid | self.o.ready
        step = Signal()
        m.d.comb += [
            self.i.ready.eq(advance & ~flushing),
            step.eq(advance & (self.i.valid | flushing)),
        ]

        incoming = Signal(item)
        with m.If(~flushing):
            m.d.comb += [
                incoming.value.eq(self.i.payload.value),
                incoming.live.eq(1),
                incoming.eol.eq(self.i.payload.eol),
                incoming.eof.eq(self.i.payload.eof),
            ]
        with m.Else():
            m.d.comb += incoming.eol.eq(1)
        nxt = regs[1:] + [incoming]

        ok = []
        for j in range(n):
            between = nxt[j:r] if j < r else nxt[r:j]
            crossed = Cat(*(e.eol for e in between)).any() if between else Const(0)
            ok.append(nxt[j].live & ~crossed)

        with m.If(advance):
            m.d.sync += self.o.valid.eq(step & nxt[r].live)
            with m.If(step):
                for j in range(n):
                    m.d.sync += [
                        regs[j].eq(nxt[j]),
                        self.o.payload.value.win[j].eq(Mux(ok[j], nxt[j].value, 0)),
                        self.o.payload.value.col_ok[j].eq(ok[j]),
                    ]
                m.d.sync += [
                    self.o.payload.eol.eq(nxt[r].eol),
                    self.o.payload.eof.eq(nxt[r].eof),
                ]

        with m.If(step):
            with m.If(~flushing & self.i.payload.eof):
                m.d.sync += flushing.eq(1)
            with m.Elif(flushing & nxt[r].eof):
                m.d.sync += flushing.eq(0)
        return m

