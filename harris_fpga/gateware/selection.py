"""Grid-bucketed selection: each cell of the frame keeps its strongest corners."""

from amaranth.hdl import Cat, Const, Module, Mux, Signal, Value, unsigned
from amaranth.lib import data, stream, wiring
from amaranth.lib.wiring import In, Out

from .. import fixedpoint as fx
from .fabric import Fabric, check_fabric
from .layouts import COORD, Corner, check_layout
from .line_memory import RegisteredInputs
from .stream import Latency, datapath, framed_stream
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
    fabric : Fabric
        Makes each bank's memory (:attr:`~.fabric.Fabric.line_memory`), with its inputs in
        flip-flops where the fabric asks (:attr:`~.fabric.Fabric.bank_inputs_registered`);
        the fill path and the emitter follow its ``latency``.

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

    def __init__(self, input_layout, *, max_width, cell, per_cell, fabric=Fabric()):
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
        check_fabric(fabric)
        self._fabric = fabric
        self._offsets = "dx" in dict(input_layout)
        entry = {"score": unsigned(fx.SCORE.width - 1), "lx": range(cell), "ly": range(cell)}
        if self._offsets:
            entry.update(dx=fx.OFFSET, dy=fx.OFFSET)
        self._entry = data.StructLayout(entry)
        self._word = data.ArrayLayout(self._entry, per_cell)      # a cell's entries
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
    def fabric(self):
        """The fabric it is built for."""
        return self._fabric

    @property
    def columns(self):
        """Cells across the widest frame: the depth of each band's memory."""
        return -(-self._max_width // self._cell)

    @property
    def band_latency(self):
        """From a band's last pixel taken to its last corner record offered on ``o``, at most,
        with ``o`` always ready (:class:`~.stream.Latency`, in cycles): the fill's stages to the
        write of that pixel's cell, a clock to mark the bank full and one for the emitter to
        start it, then for each cell of the widest band the read of its word (the memory's
        latency and the register after it), a clock to latch the word, one per corner kept
        and one to leave the word; the last record's clock is the output register's. A band
        of full cells takes all of it.
        """
        lat = self._read_latency(self._bank(unsigned(1)))
        return Latency(cycles=lat + 4 + self.columns * (lat + 2 + self._per_cell))

    def _bank(self, shape):
        """A bank's memory of words of ``shape``, its inputs registered where the fabric asks."""
        mem = self._fabric.line_memory(shape, self.columns)
        return RegisteredInputs(mem) if self._fabric.bank_inputs_registered else mem

    @staticmethod
    def _read_latency(bank):
        """Clocks from a bank's address to its word in the fabric register after it."""
        return bank.latency + 1

    def elaborate(self, platform):
        # Two banks of memory, one word of per_cell entries per cell of a band: the band
        # being filled, and the band before it being emitted. A pixel reads its cell's word
        # as it arrives; the word comes `lat` clocks later (the memory's latency and a register
        # after it, for speed), is registered there with the writes the read missed
        # forwarded, compared the next clock, merged the clock after and written the next. As
        # corners are never adjacent in a line, only a frame one cell wide can bring two
        # corners of a cell on consecutive pixels (across a line end), and that case waits a
        # cycle; the corners of a cell two or more pixels ahead are forwarded. The emitter
        # scans a finished bank word by word, sends the kept entries and clears the word
        # behind it.
        m = Module()
        # Each bank's word has a flag above it, set by every write of the fill path: a word it
        # writes holds a corner, strongest first, and the emitter clears the words it reads,
        # so the flag says whether the first entry holds one, as a bit of the read.
        # With 8 entries a word takes 24 of the ECP5's block RAMs, spread over the device, and
        # which side owns a bank reaches every one, through the choice of write data. Where
        # the fabric asks, the bank's inputs are registered, so that choice is made by the
        # owner's flip-flop and the blocks across the device are fed from flip-flops of
        # their own.
        banks = []
        for b in range(2):
            m.submodules[f"bank{b}"] = mem = self._bank(unsigned(self._word.size + 1))
            banks.append(mem)
        s = _Shared(self, banks, m)
        # Each part in a method of its own; they share only what `s` holds.
        for part in (self._take, self._merge, self._forward, self._close_band, self._emitter,
                     self._advance, self._ports, self._output, self._emitter_word):
            part(m, s)
        return m

    def _take(self, m, s):
        """The input: takes a pixel into the fill pipeline, issues the read of its cell and
        claims its bank at the band's end. Apart, because its handshake is the selection's
        input ready, which must stay a LUT of a few flip-flops.
        """
        cell = self._cell
        # Position of the incoming pixel.
        lx = Signal(range(cell))
        ly = Signal(range(cell))
        ly_last = Signal()                          # ly == cell - 1, kept a clock ahead
        x = Signal(COORD)
        y = Signal(COORD)
        band_y = Signal(COORD)
        bank = Signal()
        hazard = Signal()
        p = self.i.payload
        # Whether the fill's bank is claimed is a flip-flop of its own, kept from both next
        # values, so that the input's ready, which enables the skid buffer before the
        # selection, is a LUT of three flip-flops rather than the bank's bit picked from
        # `claimed`.
        bank_claimed = Signal()
        m.d.comb += self.i.ready.eq(s.advance & ~hazard & ~bank_claimed)
        take = self.i.valid & self.i.ready

        # Taking the pixel, and the read of its cell.
        # The band's end, from flip-flops (`ly_last`), so that no comparison of `ly` lies
        # between the input's handshake and the enables of the band's registers.
        band_end = p.eol & (ly_last | p.eof)
        corner = p.value.mask
        taken = Signal(s.f_layout)
        m.d.comb += [
            taken.valid.eq(take),
            taken.cand.eq(corner & ~self.all_maxima),
            taken.bypass.eq(corner & self.all_maxima),
            taken.band_end.eq(band_end),
            taken.eof.eq(p.eof),
            taken.bank.eq(bank),
            taken.col.eq(s.col),
            taken.x.eq(x),
            taken.y.eq(y),
            taken.band_y.eq(band_y),
            taken.entry.score.eq(p.value.score),
            taken.entry.lx.eq(lx),
            taken.entry.ly.eq(ly),
        ]
        if self._offsets:
            m.d.comb += [taken.entry.dx.eq(p.value.dx), taken.entry.dy.eq(p.value.dy)]
        f = s.f
        f[0] = taken
        with m.If(s.advance):
            for j in range(1, s.write_stage + 1):
                m.d.sync += f[j].eq(f[j - 1])
            m.d.sync += s.bypass.eq(s.fm.valid & s.fm.bypass)
        m.d.sync += hazard.eq(take & corner & ~self.all_maxima & p.eol & (s.col == 0)
                              & ~band_end)
        with m.If(take & band_end & (~self.all_maxima | p.eof)):
            m.d.comb += s.claimed_next.bit_select(bank, 1).eq(1)
        with m.If(take):
            m.d.sync += [lx.eq(Mux(lx == cell - 1, 0, lx + 1)), x.eq(x + 1)]
            with m.If(lx == cell - 1):
                m.d.sync += s.col.eq(s.col + 1)
            with m.If(p.eol):
                m.d.sync += [lx.eq(0), s.col.eq(0), x.eq(0), y.eq(y + 1),
                             ly.eq(Mux(ly_last, 0, ly + 1)), ly_last.eq(ly == cell - 2)]
            with m.If(band_end):
                m.d.sync += [bank.eq(~bank), band_y.eq(band_y + cell), ly.eq(0), ly_last.eq(0)]
            with m.If(p.eof):
                m.d.sync += [y.eq(0), band_y.eq(0)]
        bank_next = Mux(take & band_end, ~bank, bank)
        m.d.sync += bank_claimed.eq(s.claimed_next.bit_select(bank_next, 1))

    def _merge(self, m, s):
        """The merge: the new corner goes in at the first place it beats, shifting the rest
        down (entries are sorted, strongest first; empty ones have score 0, below every
        corner). A clock of its own, after the comparisons, so that it is multiplexers alone.
        """
        fm = s.fm
        for k in range(self._per_cell):
            shifted = s.fm_old[k - 1] if k else fm.entry
            after_new = s.fm_gt[k - 1] if k else 0
            m.d.comb += s.merged[k].eq(Mux(s.fm_gt[k], Mux(after_new, shifted, fm.entry),
                                           s.fm_old[k]))

    def _forward(self, m, s):
        """The cell's word as the pixel meets it: the read, or a write the read missed. Apart,
        because the memories' latency makes it the fill path's longest reach back.

        The read issued when a pixel was taken may miss the writes of that clock and the
        `lat` after it, and the one the corner two ahead will make: those of the corners 2 to
        lat + 3 pixels ahead (the one just ahead is never of the same cell). When the word
        comes out, the corner 2 ahead is merging, the one 3 ahead writing and the others in
        the history; whether each is of the same cell is worked out a clock before, into
        `same`.
        """
        k_max, f, lat = self._per_cell, s.f, s.lat
        old = s.word_signal("old")                  # the cell's word, forwarded, at lat + 1
        # The words written in the last `lat` clocks (newest first), which a read may have
        # missed, and the pixels of all but the oldest.
        hist_word = [s.word_signal(f"hist_word{i}") for i in range(1, lat + 1)]
        hist = [Signal(s.f_layout, name=f"hist{i}") for i in range(1, lat)]
        # The choice among them and the read is one-hot, registered, so that the word is an
        # AND-OR of flip-flops, two logic levels, where a priority chain of multiplexers is
        # three; the comparisons are made a clock before that, with the pixels one place
        # behind (the fill moves in step), and the priority from them, so that comparisons
        # and priority are not in one clock.
        ahead = [f[lat + 1], s.fm, s.fw, *hist]
        words = [s.merged, s.fw_word, *hist_word, s.fill_read[:s.word.size]]
        use = Signal(len(words))
        same = Signal(len(ahead))
        here = f[lat - 1]
        early = f[lat - 2]
        with m.If(s.advance):
            for d, other in enumerate([f[lat], *ahead[:-1]]):
                m.d.sync += same[d].eq(other.valid & other.cand & (other.bank == early.bank)
                                       & (other.col == early.col))
            m.d.sync += [use[d].eq(same[d] & ~same[:d].any()) for d in range(len(ahead))]
            m.d.sync += [use[-1].eq(~same.any()),
                         s.fill_read.eq(Mux(here.bank, s.banks[1].r_data, s.banks[0].r_data))]
        forwarded = 0
        for d, candidate in enumerate(words):
            forwarded = forwarded | Mux(use[d], Value.cast(candidate), 0)
        with m.If(s.advance):
            m.d.sync += [old.eq(forwarded), s.fm_old.eq(old), s.fw_word.eq(s.merged),
                         s.fw_write.eq(s.fm.valid & s.fm.cand & s.fm_gt[k_max - 1])]
            # score > old as the sign of old − score: a carry chain alone, where Yosys maps
            # the comparison to a shorter chain with LUTs after it for the top bits.
            for k in range(k_max):
                m.d.sync += s.fm_gt[k].eq((old[k].score - f[lat + 1].entry.score)[-1])
            m.d.sync += [word_.eq(newer)
                         for word_, newer in zip(hist_word, [s.fw_word, *hist_word])]
            m.d.sync += [pixel.eq(newer) for pixel, newer in zip(hist, [s.fw, *hist])]

    def _close_band(self, m, s):
        """Marks a bank full as the band's last pixel is written, with what its emitter needs
        (its first line, its cells, the frame's last pixel): kept per bank, since the fill
        may finish the next band before the emitter has sent this one.
        """
        fw = s.fw
        m.d.comb += s.full_next.eq(s.full)
        m.d.sync += s.full.eq(s.full_next)
        with m.If(fw.valid & fw.band_end & s.advance):
            with m.If(~self.all_maxima | fw.eof):
                m.d.comb += s.full_next.bit_select(fw.bank, 1).eq(1)
            m.d.sync += s.last.bit_select(fw.bank, 1).eq(fw.eof)
            for b in range(2):
                with m.If(fw.bank == b):
                    m.d.sync += [s.bank_y[b].eq(fw.band_y),
                                 s.bank_cols[b].eq(Mux(self.all_maxima, 0, fw.col + 1)),
                                 s.last_x[b].eq(fw.x), s.last_y[b].eq(fw.y)]

    def _emitter(self, m, s):
        """The emitter's scan of a full bank, cell by cell, and the record it offers. Its
        states only set flip-flops that the record, the release and the word's enables read,
        so that no state is decoded on the way to the output register.
        """
        lat, cell = s.lat, self._cell
        e_bank = s.e_bank
        m.d.comb += s.e_bank_next.eq(e_bank)
        m.d.sync += [e_bank.eq(s.e_bank_next),
                     s.e_read.eq(Mux(e_bank, s.banks[1].r_data, s.banks[0].r_data))]
        e_col = s.e_col
        e_x = Signal(COORD)
        e_y = Signal(COORD)
        e_close = Signal()
        e_done = Signal()
        e_record = s.e_record
        cur_y = Mux(e_bank, s.bank_y[1], s.bank_y[0])
        cur_cols = Mux(e_bank, s.bank_cols[1], s.bank_cols[0])
        cur_last = s.last.bit_select(e_bank, 1)

        m.d.sync += s.e_latch.eq(0)
        with m.FSM():
            with m.State("IDLE"):
                with m.If(s.full.bit_select(e_bank, 1)):
                    m.d.sync += [e_col.eq(0), e_x.eq(0)]
                    m.next = "SCAN"
                with m.Elif(s.full.bit_select(~e_bank, 1)):
                    m.d.comb += s.e_bank_next.eq(~e_bank)
                    m.d.sync += [e_col.eq(0), e_x.eq(0)]
                    m.next = "SCAN"
            # The emitter reads its bank at e_col on every clock; the word comes `lat` clocks
            # after SCAN.
            with m.State("SCAN"):
                # The bank's first line, a register, so that the record's sum starts from a
                # flip-flop rather than from the choice by `e_bank`; it holds while the bank
                # is emitted.
                m.d.sync += e_y.eq(cur_y)
                with m.If(e_col == cur_cols):
                    m.d.sync += [e_close.eq(cur_last), e_done.eq(~cur_last)]
                    m.next = "CLOSE_OR_DONE"
                with m.Else():
                    m.next = "WAIT1" if lat > 1 else "LATCH"
                    if lat == 1:
                        m.d.sync += s.e_latch.eq(1)
            for k in range(1, lat):
                with m.State(f"WAIT{k}"):
                    m.next = f"WAIT{k + 1}" if k + 1 < lat else "LATCH"
                    if k + 1 == lat:
                        m.d.sync += s.e_latch.eq(1)
            with m.State("LATCH"):
                m.next = "EMIT"
            with m.State("EMIT"):
                with m.If(~s.e_sending):
                    m.d.sync += [e_col.eq(e_col + 1), e_x.eq(e_x + cell)]
                    m.next = "SCAN"
                with m.Else():
                    m.d.comb += s.e_offer.eq(1)
            with m.State("CLOSE_OR_DONE"):
                with m.If(e_done | s.e_taken):
                    m.next = "IDLE"

        # CLOSE_OR_DONE, as the flip-flops `e_close` (the frame's closing record to send) and
        # `e_done` (none), set as the state is entered: the bank's release, into `claimed`,
        # `full` and the emitter's bank, is then a few gates of flip-flops rather than the
        # state and the bank's `last` decoded.
        with m.If(e_close):
            m.d.comb += s.e_offer.eq(1)
        # The record offered: the word's first entry, or with `e_close` the frame's closing
        # record, whatever the state (it is taken only when offered), so that the sums start
        # from flip-flops, with no state decoded before them.
        entry_k = s.e_word[0]
        m.d.comb += [
            e_record.x.eq(Mux(e_close, Mux(e_bank, s.last_x[1], s.last_x[0]),
                              e_x + entry_k.lx)),
            e_record.y.eq(Mux(e_close, Mux(e_bank, s.last_y[1], s.last_y[0]),
                              e_y + entry_k.ly)),
            e_record.score.eq(Mux(e_close, self.threshold, entry_k.score)),
            e_record.corner.eq(~e_close),
            e_record.eof.eq(e_close),
        ]
        if self._offsets:
            m.d.comb += [e_record.dx.eq(Mux(e_close, 0, entry_k.dx)),
                         e_record.dy.eq(Mux(e_close, 0, entry_k.dy))]
        with m.If(e_done | (e_close & s.out_free & ~s.bypass)):
            m.d.comb += [s.full_next.bit_select(e_bank, 1).eq(0), s.e_bank_next.eq(~e_bank),
                         s.claimed_next.bit_select(e_bank, 1).eq(0)]
            m.d.sync += [e_close.eq(0), e_done.eq(0)]

    def _advance(self, m, s):
        """The fill's `advance`, a flip-flop since it enables every fill register and the
        fill bank's read, worked out from the output register as it will be next clock.
        """
        o_valid_next = Mux(s.out_free, (s.bypass & s.advance) | (s.e_offer & ~s.bypass),
                           self.o.valid)
        m.d.comb += s.advance_next.eq(~(Mux(s.advance, s.fm.valid & s.fm.bypass, s.bypass)
                                        & o_valid_next))
        m.d.sync += s.advance.eq(s.advance_next)

    def _ports(self, m, s):
        """The memory ports: the emitter owns the bank it is emitting, the fill path the
        other. The owner and the read's enable are flip-flops, set from the next clock's
        state, since each reaches every block RAM of a bank.
        """
        fw = s.fw
        mine = Signal(2)
        read_en = Signal(2, init=0b11)
        for b, mem in enumerate(s.banks):
            mine_next = s.full_next.bit_select(s.e_bank_next, 1) & (s.e_bank_next == b)
            m.d.sync += [mine[b].eq(mine_next), read_en[b].eq(mine_next | s.advance_next)]
            m.d.comb += mem.en.eq(read_en[b])
            with m.If(mine[b]):
                m.d.comb += [mem.r_addr.eq(s.e_col),
                             mem.w_addr.eq(s.e_col), mem.we.eq(s.e_clear), mem.w_data.eq(0)]
            with m.Else():
                m.d.comb += [mem.r_addr.eq(s.col),
                             mem.w_addr.eq(fw.col), mem.w_data.eq(Cat(s.fw_word, Const(1, 1))),
                             mem.we.eq(s.fw_write & (fw.bank == b))]

    def _output(self, m, s):
        """The output register: a corner passing straight through, else the emitter's
        record. A passing corner goes first, since the fill path cannot wait on the emitter.
        """
        fw = s.fw
        with m.If(s.out_free):
            m.d.sync += self.o.valid.eq((s.bypass & s.advance) | (s.e_offer & ~s.bypass))
            with m.If(s.bypass):
                m.d.sync += [
                    self.o.payload.x.eq(fw.x),
                    self.o.payload.y.eq(fw.y),
                    self.o.payload.score.eq(fw.entry.score),
                    self.o.payload.corner.eq(1),
                    self.o.payload.eof.eq(0),
                ]
                if self._offsets:
                    m.d.sync += [self.o.payload.dx.eq(fw.entry.dx),
                                 self.o.payload.dy.eq(fw.entry.dy)]
                else:
                    m.d.sync += [self.o.payload.dx.eq(0), self.o.payload.dy.eq(0)]
            with m.Else():
                m.d.sync += self.o.payload.eq(s.e_record)
        m.d.comb += s.e_taken.eq(s.out_free & ~s.bypass & s.e_offer)

    def _emitter_word(self, m, s):
        """The emitter's word: loaded from its bank's read, flag included, and shifted as
        each entry is taken (one mux per entry, not per index). The shift's enable reaches
        every flip-flop of the word, so it is one LUT of flip-flops: `e_go` is `e_sending`
        with no corner passing straight through, kept from both flags' next values rather
        than decoded from `o.valid`, `bypass` and `e_sending`.
        """
        k_max, size = self._per_cell, s.word.size
        e_word = s.e_word
        e_k = Signal(range(k_max + 1))
        e_go = Signal()
        e_sending_next = Signal()
        bypass_next = Mux(s.advance, s.fm.valid & s.fm.bypass, s.bypass)
        m.d.comb += [s.e_clear.eq(s.e_latch), e_sending_next.eq(s.e_sending)]
        m.d.sync += [s.e_sending.eq(e_sending_next), e_go.eq(e_sending_next & ~bypass_next)]
        with m.If(s.e_latch):
            m.d.sync += [e_word.eq(s.e_read[:size]), e_k.eq(0)]
            m.d.comb += e_sending_next.eq(s.e_read[size])
        with m.Elif(e_go & s.out_free):
            m.d.sync += [e_word.eq(e_word.as_value() >> self._entry.size), e_k.eq(e_k + 1)]
            m.d.comb += e_sending_next.eq((e_k != k_max - 1) & (e_word[1].score != 0)
                                          if k_max > 1 else 0)


class _Shared:
    """The signals that more than one part of :class:`GridSelection`'s logic reads or
    drives; each part's own stay in its method, so that what couples the parts is here.
    """

    def __init__(self, selection, banks, m):
        cols = selection.columns
        self.word = word = selection._word
        self.banks = banks
        # The reads are registered once more, in flip-flops: the fill's from the bank of its
        # pixel, enabled with the fill, and the emitter's from its bank, so that the fill's
        # forwarding starts from flip-flops rather than from the block RAMs across the device,
        # and chooses among one word from the memories, not one a bank. The fill path and
        # the emitter follow the latency with it.
        self.fill_read = Signal(word.size + 1, reset_less=True)
        self.e_read = Signal(word.size + 1, reset_less=True)
        self.lat = lat = selection._read_latency(banks[0])
        # Stages after the pixel is taken: the read's `lat`, the forwarded word's register,
        # the comparison, the merge; the last one writes.
        self.write_stage = write_stage = lat + 3
        self.col = Signal(range(cols))              # the incoming pixel's cell

        # Fill pipeline: f[j] is the pixel j clocks after it was taken.
        self.f_layout = f_layout = data.StructLayout({
            "valid": 1, "cand": 1, "bypass": 1, "band_end": 1, "eof": 1, "bank": 1,
            "col": range(cols), "x": COORD, "y": COORD, "band_y": COORD,
            "entry": selection._entry})
        self.f = [None] + [Signal(f_layout, name=f"f{j}") for j in range(1, write_stage + 1)]
        self.fm, self.fw = self.f[write_stage - 1], self.f[write_stage]
        self.fm_old = self.word_signal("fm_old")    # the cell's word at the merge
        self.fm_gt = Signal(selection._per_cell)    # the comparisons, at the merge
        self.merged = self.word_signal("merged")    # the merged word
        self.fw_word = self.word_signal("fw_word")  # and at the write stage
        self.fw_write = Signal()                    # and whether it changed

        # Emitter state, per bank. A bank is claimed as its last pixel is taken, full once it
        # has been written, free again when emitted.
        self.claimed = Signal(2)
        self.claimed_next = Signal(2)
        m.d.comb += self.claimed_next.eq(self.claimed)
        m.d.sync += self.claimed.eq(self.claimed_next)
        self.full = Signal(2)
        self.full_next = Signal(2)                  # for the memories' enables
        self.last = Signal(2)
        self.bank_y = [Signal(COORD, name=f"bank_y{b}") for b in range(2)]
        self.bank_cols = [Signal(range(cols + 1), name=f"bank_cols{b}") for b in range(2)]
        # The frame's last pixel, for its closing record: per bank, as the next frame may end
        # before the emitter has closed this one.
        self.last_x = [Signal(COORD, name=f"last_x{b}") for b in range(2)]
        self.last_y = [Signal(COORD, name=f"last_y{b}") for b in range(2)]
        self.e_bank = Signal()
        self.e_bank_next = Signal()                 # for the memories' enables
        self.e_col = Signal(range(cols + 1))
        self.e_word = self.word_signal("e_word")
        # The emitter's word loads in LATCH and shifts as each entry is taken, on enables
        # from flip-flops alone: `e_latch` is the LATCH state, and `e_sending` is EMIT with an
        # entry left to send (not all sent, the next one not empty), kept as the word loads
        # (its flag) and shifts, rather than the entry's score compared with 0 or the state
        # decoded.
        self.e_latch = Signal()
        self.e_sending = Signal()
        self.e_offer = Signal()
        self.e_record = Signal(Corner)
        self.e_taken = Signal()
        self.e_clear = Signal()

        # The fill path moves unless a corner passing straight through finds the output
        # register taken. `advance` enables every fill register and the fill bank's read, so
        # it is a flip-flop, worked out a clock ahead (`advance_next`); that clock knows the
        # output register's next state but not the ready it will meet, so the fill waits on
        # an output register taken even if it is being read.
        self.out_free = ~selection.o.valid | selection.o.ready
        self.bypass = Signal()                      # fw.valid & fw.bypass, one flip-flop
        self.advance = Signal(init=1)
        self.advance_next = Signal()

    def word_signal(self, name):
        """A word's signal: a plain bit vector seen through the word's layout.

        A signal of an array layout also names each of its entries (`fm_old[2]`, …), and
        Yosys 0.71, reading ABC's mapping back (abc_ops_reintegrate), names bit 2 of `fm_old`
        `fm_old[2]` too, and takes the one for the other: it fails an assertion
        (`GetSize(conn.first) == GetSize(conn.second)`), or, where a single bit of each
        meets, joins the two bits without a word. A plain vector has no entries' names.
        """
        return self.word(Signal(self.word.size, name=name, src_loc_at=1))
