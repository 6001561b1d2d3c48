"""Stream buffer: line buffers that turn a pixel stream into a stream of vertical columns."""

from amaranth.hdl import Cat, Module, Mux, Signal, Value, unsigned
from amaranth.lib import data

from .fabric import Fabric, check_fabric
from .layouts import check_shape
from .stream import Latency, Stage

__all__ = ["StreamBuffer", "column_layout"]


def column_layout(shape, rows):
    """A column of ``rows`` values, top row first, with a per-row "inside the image" flag."""
    return data.StructLayout({"col": data.ArrayLayout(shape, rows), "row_ok": unsigned(rows)})


class StreamBuffer(Stage):
    """Line buffers presenting, for every input pixel, the column of ``rows`` values that ends
    with it, as the column of the pixel ``lag`` lines above it.

    Parameters
    ----------
    shape : ShapeLike
        Shape of one value.
    rows : int
        Column height, at least 2; an odd one 2·R + 1 is centred on its pixel by default.
    max_width : int
        Longest line held.
    lag : int or None
        Lines from the column's pixel down to the input, at most ``rows − 1``: a column is
        output for each pixel ``lag`` lines above the input, and after a frame's last pixel
        ``lag`` lines of zeros are made up to bring out the last lines. None: ``rows // 2``.
    gated : bool
        Whether the input's ready falls while the buffer flushes, so that the next frame may
        follow at once. A user that offers no item between a frame's last and the end of its
        flush (the detector, whose frame gate holds a frame back until the last has left)
        builds it ungated: the ready is then the pipeline's, a wire, and the gate is off the
        pipeline's enable path (docs/timing.md).
    fabric : Fabric
        Makes the lines (:attr:`~.fabric.Fabric.line_memory`, whose latency the buffer
        follows) and says where each column is written back from
        (:attr:`~.fabric.Fabric.line_write_from_register`).
    write_from_register : bool or None
        Where each column is written back from, for this buffer: None takes the fabric's
        choice; True for a buffer whose lines span so many block RAMs that every fabric needs
        the register.

    Attributes
    ----------
    i : In(stream.Signature(framed(shape)))
        The frame in raster order.
    o : Out(stream.Signature(framed(column_layout(shape, rows))))
        One column per pixel of the frame, in raster order of its pixel, top row first: row k
        is ``rows − 1 − lag − k`` lines above the pixel (negative: below). Rows outside the
        image read as zero and have ``row_ok`` clear.
    """

    def __init__(self, shape, *, rows, max_width, lag=None, gated=True, fabric=Fabric(),
                 write_from_register=None):
        check_shape(shape)
        if not isinstance(rows, int):
            raise TypeError(f"Row count must be an integer, not {rows!r}")
        if rows < 2:
            raise ValueError(f"Row count must be an integer of at least 2, not {rows!r}")
        lag = rows // 2 if lag is None else lag
        if not isinstance(lag, int):
            raise TypeError(f"Lag must be an integer or None, not {lag!r}")
        if not 0 <= lag < rows:
            raise ValueError(f"Lag must be an integer in [0, {rows - 1}], not {lag!r}")
        if not isinstance(max_width, int):
            raise TypeError(f"Maximum width must be an integer, not {max_width!r}")
        if max_width < 1:
            raise ValueError(f"Maximum width must be a positive integer, not {max_width!r}")
        if not isinstance(gated, bool):
            raise TypeError(f"Gated must be a bool, not {gated!r}")
        check_fabric(fabric)
        if write_from_register is not None and not isinstance(write_from_register, bool):
            raise TypeError(f"Write from register must be a bool or None, not "
                            f"{write_from_register!r}")
        self._gated = gated
        self._fabric = fabric
        self._from_register = (fabric.line_write_from_register if write_from_register is None
                               else write_from_register)
        self._shape = shape
        self._rows = rows
        self._lag = lag
        self._max_width = max_width
        self._lines = fabric.line_memory(data.ArrayLayout(shape, rows - 1), max_width)
        super().__init__(shape, column_layout(shape, rows))

    @property
    def shape(self):
        """Shape of one value."""
        return self._shape

    @property
    def rows(self):
        """Height of the columns."""
        return self._rows

    @property
    def lag(self):
        """Lines from a column's pixel down to the input."""
        return self._lag

    @property
    def max_width(self):
        """Longest line held."""
        return self._max_width

    @property
    def write_from_register(self):
        """Whether each column is written back from the output register."""
        return self._from_register

    @property
    def gated(self):
        """Whether the input waits while the buffer flushes."""
        return self._gated

    @property
    def fabric(self):
        """The fabric it is built for."""
        return self._fabric

    @property
    def latency(self):
        """``lag`` lines, then the entry register, the memory's read and the output register."""
        return Latency(lines=self._lag, cycles=self._lines.latency + 2)

    def elaborate(self, platform):
        # The memory holds, per column, the 2R lines above the pixel in it (oldest first). A
        # pixel reads its column as it enters, and when the read comes out (after the
        # memory's latency) it emits the column with itself appended as the newest row and
        # writes it back one line older. All of it moves in step with the pipeline, empty
        # clocks included. A column that one of the pixels ahead, still on its way, was about
        # to rewrite when it was read (only lines no longer than the read latency have such a
        # pixel) is taken from that pixel's write instead of the memory. The pixel just ahead
        # is in the output register, whose column less its oldest row is what it wrote: rows
        # zeroed there lie outside the frame for the pixel behind too. Pixels further ahead
        # keep their writes for as many clocks as the read takes. Where the fabric writes from
        # the register (`line_write_from_register`) a pixel writes that register's column when
        # it leaves it, a clock later, so one pixel more ahead may have a write the read missed.
        #
        # A column belongs to the pixel `lag` lines above the input, so nothing comes out for
        # the first `lag` lines of a frame; after the frame's last pixel the buffer makes up
        # `lag` lines of zero pixels on its own ("flush") to bring out the last ones. Rows above
        # the frame's top are recognised by the line count, rows below its bottom by the flush
        # count, and both are zeroed: that is the zero padding of scipy's mode='constant'.
        m = Module()
        n = self._rows
        r = self._lag
        depth = self._max_width
        m.submodules.lines = lines = self._lines
        lat = lines.latency

        x = Signal(range(depth))
        x_inc = Signal(range(depth + 1), init=1)  # x + 1, kept ready
        last_x = Signal(range(depth))            # width − 1 of the current frame
        at_last = Signal()                       # x == last_x, kept ready for the flush
        line = Signal(range(n))                  # input line, saturating at rows − 1
        flush = Signal(range(r + 1))             # flush lines begun; 0 when not flushing
        # flush != 0, a flip-flop of its own, which the step and the counters' enables take in
        # place of `flush`'s bits, so that the pipeline's ready meets a flip-flop there rather
        # than `flush` decoded.
        flushing = Signal()

        advance = self.o.ready                   # in step with the pipeline (stream.register)
        step = Signal()
        m.d.comb += [
            self.i.ready.eq(advance & ~flushing if self._gated else advance),
            step.eq(advance & (self.i.valid | flushing)),
        ]

        # One pixel (or flush zero) on its way: where it is and what its column will be.
        item = data.StructLayout({
            "live": 1, "out": 1, "x": range(depth), "eol": 1, "eof": 1, "ok": unsigned(n),
            "new": self._shape})
        real = ~flushing
        eol = Mux(real, self.i.payload.eol, at_last)
        entry = Signal(item)
        m.d.comb += [
            entry.live.eq(step),
            entry.out.eq(line >= r),
            entry.x.eq(x),
            entry.eol.eq(eol),
            # The frame's output ends with its last flush line, or its last pixel without one.
            entry.eof.eq(eol & (flush == r) if r else self.i.payload.eof),
            # Row k of the column is input line (line − (rows − 1 − k)).
            entry.ok.eq(Cat(*((line >= n - 1 - k) & (flush <= n - 1 - k) for k in range(n)))),
            entry.new.eq(Mux(real, Value.cast(self.i.payload.value), 0)),
        ]
        items = [Signal(item, name=f"item{j}") for j in range(lat + 1)]
        written = data.StructLayout({"live": 1, "x": range(depth),
                                     "word": data.ArrayLayout(self._shape, n - 1)})
        out_live = Signal()
        out_x = Signal(range(depth))
        just_ahead = Signal(written)
        col = self.o.payload.value.col
        m.d.comb += [just_ahead.live.eq(out_live), just_ahead.x.eq(out_x),
                     just_ahead.word.eq(Cat(*(col[k] for k in range(1, n))))]
        from_register = self._from_register
        reach = lat + 1 if from_register else lat   # pixels whose writes a read misses
        ahead = [just_ahead] + [Signal(written, name=f"ahead{d}") for d in range(2, reach + 1)]
        here = items[lat]

        # The column read for the pixel at `here`, or a newer one from a pixel ahead. Whether
        # each pixel ahead rewrites that column is decided a clock early, into `matches`: the
        # pixel next at `here` and those that will then be ahead of it are all in registers
        # already, so the comparisons stay off the path into the output register.
        matches = Signal(len(ahead))
        coming = [here] + ahead[:-1]             # ahead of items[lat − 1], once it is `here`
        column = Signal(data.ArrayLayout(self._shape, n - 1))
        latest = lines.r_data
        for d in reversed(range(len(ahead))):    # the nearest pixel ahead wins
            latest = Mux(matches[d], ahead[d].word, latest)
        m.d.comb += column.eq(latest)
        m.d.comb += [lines.r_addr.eq(items[0].x), lines.en.eq(advance)]
        if from_register:
            # The write repeats while the output register waits, with the same column: its
            # enable is then a flip-flop, off the pipeline's ready.
            m.d.comb += [lines.w_addr.eq(out_x), lines.w_data.eq(just_ahead.word),
                         lines.we.eq(out_live)]
        else:
            m.d.comb += [lines.w_addr.eq(here.x),
                         lines.w_data.eq(Cat(*(column[k] for k in range(1, n - 1)), here.new)),
                         lines.we.eq(advance & here.live)]
        with m.If(advance):
            m.d.sync += items[0].eq(entry)
            m.d.sync += [items[j].eq(items[j - 1]) for j in range(1, lat + 1)]
            m.d.sync += [ahead[d].eq(ahead[d - 1]) for d in range(1, reach)]
            m.d.sync += matches.eq(Cat(*(prior.live & (prior.x == items[lat - 1].x)
                                         for prior in coming)))

            # The output register: the column, top row (oldest line) first, zero outside.
            full = [column[k] for k in range(n - 1)] + [here.new]
            m.d.sync += [
                out_live.eq(here.live), out_x.eq(here.x),
                self.o.valid.eq(here.live & here.out),
                self.o.payload.eol.eq(here.eol),
                self.o.payload.eof.eq(here.eof),
                self.o.payload.value.row_ok.eq(here.ok),
            ]
            m.d.sync += [self.o.payload.value.col[k].eq(Mux(here.ok[k], full[k], 0))
                         for k in range(n)]

        with m.If(step):
            x_next = Mux(eol, 0, x_inc)
            # at_last compares registers only (x_next is 0 or x_inc), then the line end picks.
            m.d.sync += [x.eq(x_next), x_inc.eq(x_next + 1),
                         at_last.eq(Mux(eol, last_x == 0, x_inc == last_x))]
            with m.If(eol):
                m.d.sync += line.eq(Mux(line == n - 1, line, line + 1))
                with m.If(real):
                    m.d.sync += [last_x.eq(x), at_last.eq(x == 0)]
                    with m.If(self.i.payload.eof):
                        m.d.sync += [flush.eq(1), flushing.eq(1)] if r else line.eq(0)
                with m.Elif(flush == r):
                    m.d.sync += [flush.eq(0), flushing.eq(0), line.eq(0)]
                with m.Else():
                    m.d.sync += flush.eq(flush + 1)
        return m
