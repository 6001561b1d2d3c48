"""Pixel management unit: a sliding window of ``cols`` consecutive items of a line."""

from amaranth.hdl import Cat, Const, Module, Mux, Shape, Signal, unsigned
from amaranth.lib import data

from .fabric import Fabric, check_fabric
from .layouts import check_shape
from .stream import REGISTER, Latency, Stage

__all__ = ["PixelManagementUnit", "window_layout"]


def window_layout(shape, cols):
    """``cols`` values, leftmost first, with a per-column "inside the image" flag."""
    return data.StructLayout({"win": data.ArrayLayout(shape, cols), "col_ok": unsigned(cols)})


class PixelManagementUnit(Stage):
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
    zero_outside : bool
        Whether columns outside the line read as zero (a consumer that only looks at
        ``col_ok`` saves the logic).
    flush_from_flip_flop : bool
        Whether "an end of frame is right of the centre and the newest item ends a line",
        from which the unit decides to shift on its own, is kept in a flip-flop, so that the
        shift's enable is a gate of flip-flops rather than decoded from the items' flags (for
        a wide window, whose enable reaches many of them).
    fabric : Fabric
        Whether those columns are zeroed into registers as the items shift, so that the
        window's consumers read flip-flops, or by logic after the shift register
        (:attr:`~.fabric.Fabric.mask_after_window_registers`: on the ECP5, whose flip-flops
        take a synchronous reset only over their enable, zeroing into registers puts the
        pipeline's ready on the zeroing's reset). The window is the same either way.

    Attributes
    ----------
    i : In(stream.Signature(framed(shape)))
    o : Out(stream.Signature(framed(window_layout(shape, cols))))
        One window per input item, in the same order. Columns outside the current line have
        ``col_ok`` clear (and read as zero, with ``zero_outside``).
    """

    def __init__(self, shape, *, cols, zero_outside=True, flush_from_flip_flop=False,
                 fabric=Fabric()):
        check_shape(shape)
        if not isinstance(cols, int):
            raise TypeError(f"Column count must be an integer, not {cols!r}")
        if cols < 3 or cols % 2 == 0:
            raise ValueError(f"Column count must be an odd integer of at least 3, not {cols!r}")
        if not isinstance(zero_outside, bool):
            raise TypeError(f"Zeroing outside the line must be a bool, not {zero_outside!r}")
        if not isinstance(flush_from_flip_flop, bool):
            raise TypeError(f"Flush from a flip-flop must be a bool, "
                            f"not {flush_from_flip_flop!r}")
        check_fabric(fabric)
        self._flush_from_flip_flop = flush_from_flip_flop
        self._shape = shape
        self._cols = cols
        self._zero_outside = zero_outside
        self._fabric = fabric
        super().__init__(shape, window_layout(shape, cols))

    @property
    def shape(self):
        """Shape of one item."""
        return self._shape

    @property
    def cols(self):
        """Width of the window."""
        return self._cols

    @property
    def zero_outside(self):
        """Whether columns outside the line read as zero."""
        return self._zero_outside

    @property
    def flush_from_flip_flop(self):
        """Whether the decision to flush is kept in a flip-flop."""
        return self._flush_from_flip_flop

    @property
    def fabric(self):
        """The fabric it is built for."""
        return self._fabric

    @staticmethod
    def window_latency(cols):
        """R items, then the output register: the window is centred R items behind the input."""
        return Latency(cycles=cols // 2) + REGISTER

    @property
    def latency(self):
        return self.window_latency(self._cols)

    def elaborate(self, platform):
        # A shift register of items, newest on the right; the window is centred R items behind
        # the input, so line ends need no extra cycles: the first items of the next line enter
        # on the right while the last of this one are centred, and are masked out because an
        # end-of-line flag lies between them and the centre. Frame ends work the same way when
        # the next frame follows. While an end of frame is right of the centre, the newest item
        # ends a line and no item comes, the unit shifts in empty items on its own ("flush") to
        # bring out the last R windows; in the middle of the next frame's first line it waits
        # for that line's items instead. Empty items carry an end-of-line flag, so they also
        # mask whatever a previous frame left behind.
        #
        # The unit always takes an item when its output is ready: its ``i.ready`` is a wire
        # from ``o.ready``. A unit that refused items while flushing would put a gate on the
        # ready of every stage before it, and the pipeline's ready reaches thousands of
        # flip-flops (docs/timing.md).
        m = Module()
        n = self._cols
        r = n // 2
        item = data.StructLayout({"value": self._shape, "live": 1, "eol": 1, "eof": 1})
        regs = [Signal(item, name=f"item{j}", init={"eol": 1}) for j in range(n)]
        flushing = Signal()

        def ends(items):
            return Cat(*(e.eof for e in items[r + 1:])).any() & items[-1].eol

        if self._flush_from_flip_flop:
            ended = Signal()                     # ends(regs), following the shift register
            m.d.comb += flushing.eq(ended & ~self.i.valid)
        else:
            m.d.comb += flushing.eq(ends(regs) & ~self.i.valid)

        advance = self.o.ready                   # in step with the pipeline (stream.register)
        step = Signal()
        m.d.comb += [
            self.i.ready.eq(advance),
            step.eq(advance & (self.i.valid | flushing)),
        ]

        incoming = Signal(item)
        with m.If(self.i.valid):
            m.d.comb += [
                incoming.value.eq(self.i.payload.value),
                incoming.live.eq(1),
                incoming.eol.eq(self.i.payload.eol),
                incoming.eof.eq(self.i.payload.eof),
            ]
        with m.Else():
            m.d.comb += incoming.eol.eq(1)
        nxt = regs[1:] + [incoming]

        def crossed(items, j):
            """Whether an end of line lies between column ``j`` and the centre."""
            between = items[j:r] if j < r else items[r:j]
            return Cat(*(e.eol for e in between)).any() if between else Const(0)

        # The window is the shift register itself: the output is decoded from it, so that the
        # items are not held twice (an iCE40 spends a whole logic cell on each copied bit).
        # Columns outside the line are zeroed as the items shift, into registers, so that the
        # window's consumers add flip-flops, not a mask ahead of their carry chains. An item
        # that is not live holds zero (the input's value is zero when it is not valid), so
        # only a line end between a column and the centre masks it. Left of the centre an item
        # is masked in place: the line end it crossed stays between it and the centre as it
        # moves left. Right of the centre it is still to be the centre, so its masked value is
        # a copy, whose mask is the LUT its flip-flop packs with; the copy needs no reset, as
        # every step writes it and no window is valid before a step.
        # With `mask_after_window_registers` the mask is a LUT after the shift register instead.
        masked_in = self._zero_outside and not self._fabric.mask_after_window_registers
        win = [regs[j].value for j in range(n)]
        with m.If(advance):
            m.d.sync += self.o.valid.eq(step & nxt[r].live)
        with m.If(step):
            m.d.sync += [regs[j].eq(nxt[j]) for j in range(n)]
            if self._flush_from_flip_flop:
                m.d.sync += ended.eq(ends(nxt))
            if masked_in:
                for j in range(r):
                    m.d.sync += regs[j].value.eq(Mux(crossed(nxt, j), 0, nxt[j].value))
                for j in range(r + 1, n):
                    win[j] = Signal(Shape.cast(self._shape), name=f"masked{j}",
                                    reset_less=True)
                    m.d.sync += win[j].eq(Mux(crossed(nxt, j), 0, nxt[j].value))
        for j in range(n):
            ok = regs[j].live & ~crossed(regs, j)
            if self._zero_outside and not masked_in:
                win[j] = Mux(ok, win[j], 0)
            m.d.comb += [
                self.o.payload.value.win[j].eq(win[j]),
                self.o.payload.value.col_ok[j].eq(ok),
            ]
        m.d.comb += [
            self.o.payload.eol.eq(regs[r].eol),
            self.o.payload.eof.eq(regs[r].eof),
        ]
        return m
