"""Grid-bucketed selection: each cell of the frame keeps its strongest corners."""

from amaranth.hdl import Module, Mux, Signal, unsigned
from amaranth.lib import data, stream, wiring
from amaranth.lib.memory import Memory
from amaranth.lib.wiring import In, Out

from .. import fixedpoint as fx
from .layouts import COORD, Corner, check_layout
from .stream import datapath, framed_stream
from .threshold import THRESHOLD

__all__ = ["GridSelection"]


class GridSelection(wiring.Component):
    """Keeps the ``per_cell`` strongest corners of every ``cell``×``cell`` cell and emits each
    band of cells once its last line has passed (:func:`harris_fpga.model.select`).

    A corner replaces a kept one only when its score is strictly greater, so of equal scores
    the first in raster order stays. A band is emitted cell by cell from the left, each cell's
    corners strongest first, then the frame closes with a record that has ``eof`` set. With
    ``all_maxima`` every corner passes at once, in raster order.

    Parameters
    ----------
    input_layout : Layout
        ``{score, mask, dx, dy, …}``: the thresholded pixels; ``dx``, ``dy`` are optional.
        Corners are never horizontally adjacent (the suppression guarantees it).
    max_width : int
    cell : int
    per_cell : int

    Attributes
    ----------
    i : In(framed(input_layout))
    all_maxima : In(1)
        Held for the whole frame.
    threshold : In(unsigned(31))
        The frame's threshold, held until its closing record has gone; that record carries
        it in ``score``.
    o : Out(stream.Signature(Corner))
        Corner records, then the frame's closing record (``eof`` set, ``corner`` clear).
    """

    def __init__(self, input_layout, *, max_width, cell, per_cell):
        check_layout(input_layout, {"score": fx.SCORE, "mask": None})
        for name, value in (("Maximum width", max_width), ("Cell size", cell),
                            ("Corners per cell", per_cell)):
            if not isinstance(value, int) or isinstance(value, bool):
                raise TypeError(f"{name} must be an integer, not {value!r}")
        if max_width < 1:
            raise ValueError(f"Maximum width must be a positive integer, not {max_width!r}")
        if cell < 2:
            raise ValueError(f"Cell size must be an integer of at least 2, not {cell!r}")
        if per_cell < 1:
            raise ValueError(f"Corners per cell must be a positive integer, not {per_cell!r}")
        self._input_layout = input_layout
        self._max_width = max_width
        self._cell = cell
        self._per_cell = per_cell
        self._offsets = "dx" in dict(input_layout)
        entry = {"score": unsigned(fx.SCORE.width - 1), "lx": range(cell), "ly": range(cell)}
        if self._offsets:
            entry.update(dx=fx.OFFSET, dy=fx.OFFSET)
        self._entry = data.StructLayout(entry)
        super().__init__({
            "i": In(framed_stream(input_layout)),
            "all_maxima": In(1),
            "threshold": In(THRESHOLD),
            "o": Out(stream.Signature(Corner)),
        })
        datapath(self.o)

    @property
    def cell(self):
        """Side of a cell in pixels."""
        return self._cell

    @property
    def per_cell(self):
        """Corners each cell keeps."""
        return self._per_cell

    @property
    def columns(self):
        """Cells across the widest frame: the depth of each band's memory."""
        return -(-self._max_width // self._cell)

    def elaborate(self, platform):
        # Two banks of memory, one word of per_cell entries per cell of a band: the band
        # being filled, and the band before it being emitted. A corner reads its cell's word
        # as it arrives, compares the next cycle and writes the merged word the cycle after,
        # where the read port's transparency hands it to a corner that reads the same cell in
        # that cycle; as corners are never adjacent in a line, only a frame one cell wide can
        # bring two corners of a cell on consecutive pixels (across a line end), and that case
        # waits a cycle. The emitter scans a finished bank word by word, sends the kept entries
        # and clears the word behind it.
        m = Module()
        cell, k_max, cols = self._cell, self._per_cell, self.columns
        entry = self._entry
        word = data.ArrayLayout(entry, k_max)
        banks = []
        for b in range(2):
            mem = Memory(shape=word, depth=cols, init=[])
            m.submodules[f"bank{b}"] = mem
            wr = mem.write_port()
            banks.append((wr, mem.read_port(transparent_for=(wr,))))

        # Position of the incoming pixel.
        lx = Signal(range(cell))
        ly = Signal(range(cell))
        col = Signal(range(cols))
        x = Signal(COORD)
        y = Signal(COORD)
        band_y = Signal(COORD)
        bank = Signal()

        # Fill pipeline: F1 (the word is read), F2 (compared, merged and written).
        f_layout = data.StructLayout({
            "valid": 1, "cand": 1, "bypass": 1, "band_end": 1, "eof": 1, "bank": 1,
            "col": range(cols), "x": COORD, "y": COORD, "band_y": COORD, "entry": entry})
        f1 = Signal(f_layout)
        f2 = Signal(f_layout)
        f2_old = Signal(word)
        f2_gt = Signal(k_max)

        # Emitter state, per bank.
        full = Signal(2)
        last = Signal(2)
        bank_y = [Signal(COORD, name=f"bank_y{b}") for b in range(2)]
        bank_cols = [Signal(range(cols + 1), name=f"bank_cols{b}") for b in range(2)]
        # The frame's last pixel, for its closing record: per bank, as the next frame may end
        # before the emitter has closed this one.
        last_x = [Signal(COORD, name=f"last_x{b}") for b in range(2)]
        last_y = [Signal(COORD, name=f"last_y{b}") for b in range(2)]

        out_free = ~self.o.valid | self.o.ready
        stall = f2.valid & f2.bypass & ~out_free
        hazard = Signal()
        advance = ~stall
        p = self.i.payload
        m.d.comb += self.i.ready.eq(advance & ~hazard & ~full.bit_select(bank, 1))
        take = self.i.valid & self.i.ready

        # F0: take the pixel, issue the read of its cell.
        band_end = p.eol & ((ly == cell - 1) | p.eof)
        corner = p.value.mask
        with m.If(advance):
            m.d.sync += [
                f1.valid.eq(take),
                f1.cand.eq(corner & ~self.all_maxima),
                f1.bypass.eq(corner & self.all_maxima),
                f1.band_end.eq(band_end),
                f1.eof.eq(p.eof),
                f1.bank.eq(bank),
                f1.col.eq(col),
                f1.x.eq(x),
                f1.y.eq(y),
                f1.band_y.eq(band_y),
                f1.entry.score.eq(p.value.score),
                f1.entry.lx.eq(lx),
                f1.entry.ly.eq(ly),
            ]
            if self._offsets:
                m.d.sync += [f1.entry.dx.eq(p.value.dx), f1.entry.dy.eq(p.value.dy)]
        m.d.sync += hazard.eq(take & corner & ~self.all_maxima & p.eol & (col == 0) & ~band_end)
        with m.If(take):
            m.d.sync += [lx.eq(Mux(lx == cell - 1, 0, lx + 1)), x.eq(x + 1)]
            with m.If(lx == cell - 1):
                m.d.sync += col.eq(col + 1)
            with m.If(p.eol):
                m.d.sync += [lx.eq(0), col.eq(0), x.eq(0), y.eq(y + 1),
                             ly.eq(Mux(ly == cell - 1, 0, ly + 1))]
            with m.If(band_end):
                m.d.sync += [bank.eq(~bank), band_y.eq(band_y + cell), ly.eq(0)]
            with m.If(p.eof):
                m.d.sync += [y.eq(0), band_y.eq(0)]

        # F1: compare with the cell's kept entries (sorted, strongest first; empty ones have
        # score 0, below every corner).
        read_word = Signal(word)
        m.d.comb += read_word.eq(Mux(f1.bank, banks[1][1].data, banks[0][1].data))
        with m.If(advance):
            m.d.sync += [f2.eq(f1), f2_old.eq(read_word)]
            for k in range(k_max):
                m.d.sync += f2_gt[k].eq(f1.entry.score > read_word[k].score)

        # F2: merge the new corner in at the first place it beats, shifting the rest down.
        merged = Signal(word)
        for k in range(k_max):
            shifted = f2_old[k - 1] if k else f2.entry
            after_new = f2_gt[k - 1] if k else 0
            m.d.comb += merged[k].eq(Mux(f2_gt[k], Mux(after_new, shifted, f2.entry),
                                         f2_old[k]))
        write_fill = f2.valid & f2.cand & f2_gt[k_max - 1]
        with m.If(f2.valid & f2.band_end & advance):
            with m.If(~self.all_maxima | f2.eof):
                m.d.sync += full.bit_select(f2.bank, 1).eq(1)
            m.d.sync += last.bit_select(f2.bank, 1).eq(f2.eof)
            for b in range(2):
                with m.If(f2.bank == b):
                    m.d.sync += [bank_y[b].eq(f2.band_y),
                                 bank_cols[b].eq(Mux(self.all_maxima, 0, f2.col + 1)),
                                 last_x[b].eq(f2.x), last_y[b].eq(f2.y)]

        # Emitter.
        e_bank = Signal()
        e_col = Signal(range(cols + 1))
        e_x = Signal(COORD)
        e_word = Signal(word)
        e_k = Signal(range(k_max + 1))
        e_offer = Signal()
        e_record = Signal(Corner)
        e_taken = Signal()
        cur_y = Mux(e_bank, bank_y[1], bank_y[0])
        cur_cols = Mux(e_bank, bank_cols[1], bank_cols[0])
        cur_last = last.bit_select(e_bank, 1)
        e_read = Signal()
        e_clear = Signal()

        with m.FSM():
            with m.State("IDLE"):
                with m.If(full.bit_select(e_bank, 1)):
                    m.d.sync += [e_col.eq(0), e_x.eq(0)]
                    m.next = "SCAN"
                with m.Elif(full.bit_select(~e_bank, 1)):
                    m.d.sync += [e_bank.eq(~e_bank), e_col.eq(0), e_x.eq(0)]
                    m.next = "SCAN"
            with m.State("SCAN"):
                with m.If(e_col == cur_cols):
                    m.next = "CLOSE_OR_DONE"
                with m.Else():
                    m.d.comb += e_read.eq(1)
                    m.next = "LATCH"
            with m.State("LATCH"):
                m.d.comb += e_clear.eq(1)
                m.d.sync += [e_word.eq(Mux(e_bank, banks[1][1].data, banks[0][1].data)),
                             e_k.eq(0)]
                m.next = "EMIT"
            with m.State("EMIT"):
                entry_k = e_word[0]
                with m.If((e_k == k_max) | (e_word[0].score == 0)):
                    m.d.sync += [e_col.eq(e_col + 1), e_x.eq(e_x + cell)]
                    m.next = "SCAN"
                with m.Else():
                    m.d.comb += [
                        e_offer.eq(1),
                        e_record.x.eq(e_x + entry_k.lx),
                        e_record.y.eq(cur_y + entry_k.ly),
                        e_record.score.eq(entry_k.score),
                        e_record.corner.eq(1),
                    ]
                    if self._offsets:
                        m.d.comb += [e_record.dx.eq(entry_k.dx), e_record.dy.eq(entry_k.dy)]
                    with m.If(e_taken):
                        # Shift the next entry into place: one mux per entry, not per index.
                        m.d.sync += [e_word.eq(e_word.as_value() >> entry.size),
                                     e_k.eq(e_k + 1)]
            with m.State("CLOSE_OR_DONE"):
                with m.If(cur_last):
                    m.d.comb += [
                        e_offer.eq(1),
                        e_record.x.eq(Mux(e_bank, last_x[1], last_x[0])),
                        e_record.y.eq(Mux(e_bank, last_y[1], last_y[0])),
                        e_record.score.eq(self.threshold),
                        e_record.eof.eq(1),
                    ]
                    with m.If(e_taken):
                        m.d.sync += full.bit_select(e_bank, 1).eq(0)
                        m.d.sync += e_bank.eq(~e_bank)
                        m.next = "IDLE"
                with m.Else():
                    m.d.sync += [full.bit_select(e_bank, 1).eq(0), e_bank.eq(~e_bank)]
                    m.next = "IDLE"

        # Memory ports: the emitter owns the bank it is emitting, the fill path the other.
        emitting = Signal()
        m.d.comb += emitting.eq(full.bit_select(e_bank, 1))
        for b, (wr, rd) in enumerate(banks):
            mine = emitting & (e_bank == b)
            with m.If(mine):
                m.d.comb += [rd.addr.eq(e_col), rd.en.eq(e_read),
                             wr.addr.eq(e_col), wr.en.eq(e_clear), wr.data.eq(0)]
            with m.Else():
                m.d.comb += [rd.addr.eq(col), rd.en.eq(advance),
                             wr.addr.eq(f2.col), wr.data.eq(merged),
                             wr.en.eq(write_fill & (f2.bank == b))]

        # Output register: a corner passing straight through, else the emitter's record.
        bypass = f2.valid & f2.bypass
        with m.If(out_free):
            m.d.sync += self.o.valid.eq(bypass | e_offer)
            with m.If(bypass):
                m.d.sync += [
                    self.o.payload.x.eq(f2.x),
                    self.o.payload.y.eq(f2.y),
                    self.o.payload.score.eq(f2.entry.score),
                    self.o.payload.corner.eq(1),
                    self.o.payload.eof.eq(0),
                ]
                if self._offsets:
                    m.d.sync += [self.o.payload.dx.eq(f2.entry.dx),
                                 self.o.payload.dy.eq(f2.entry.dy)]
                else:
                    m.d.sync += [self.o.payload.dx.eq(0), self.o.payload.dy.eq(0)]
            with m.Else():
                m.d.sync += self.o.payload.eq(e_record)
        m.d.comb += e_taken.eq(out_free & ~bypass & e_offer)
        return m
