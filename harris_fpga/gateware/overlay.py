"""Corner overlay: the detector's corners drawn as rings on the video it sees, for a DVI output.

The picture is delayed in block RAM until every corner whose marker reaches a line has come
out of the detector, and the markers are drawn into a line buffer the line before it is shown.
:mod:`harris_fpga.overlay_model` is the bit-exact model of what it sends.
"""

from amaranth.hdl import Array, Const, Module, Mux, Signal
from amaranth.lib import data, stream, wiring
from amaranth.lib.memory import Memory
from amaranth.lib.wiring import In, Out
from amaranth.utils import ceil_log2

from .. import fixedpoint as fx
from ..overlay_model import (COLOURS, GRID_COLOUR, GRID_SHIFT, LEVELS, RADIUS, RING,
                             band_capacity, check_levels)
from ..video_modes import VideoMode
from .core import HarrisDetector
from .layouts import Corner
from .video_timing import hsync_start, timing_layout, timing_levels

__all__ = ["RGB", "gray_video_layout", "rgb_video_layout", "Overlay"]

#: The cycle of a line (the input's ``x``) at which the scan starts: the row's bands are
#: worked out from the input's ``y`` in four registered steps from the line's first cycle.
SETUP = 4

#: From a corner record's transfer to the cycle its count includes it: two registers (its
#: colour, then its band), then the count and the store's write.
COUNTED = 3

#: From a scan's read of the store to its write into the line buffer: the store's read, and two
#: registers (the marker's row, then each bank's pixel).
WRITE_LAG = 3

#: Banks of the line buffers, a power of two no smaller than the marker's width: the row of
#: one marker is one pixel in each of a run of banks, all written in one clock.
BANKS = 1 << ceil_log2(len(RING))

#: A pixel of the output, 8 bits a channel as DVI's lanes take them.
RGB = data.StructLayout({"r": 8, "g": 8, "b": 8})


def gray_video_layout(mode):
    """Video as a source gives it, one pixel per clock: the timing of ``mode``
    (:func:`~.video_timing.timing_layout`) and the gray pixel, meaningful where ``de``.
    """
    return data.StructLayout({"timing": timing_layout(mode), "gray": fx.GRAY})


def rgb_video_layout(mode):
    """Video as a DVI transmitter takes it: the timing of ``mode`` and an :data:`RGB` pixel,
    meaningful where ``de``.
    """
    return data.StructLayout({"timing": timing_layout(mode), "rgb": RGB})


def _divider(divisor, limit):
    """``(multiplier, shift)`` with ``n · multiplier >> shift == n // divisor`` for every ``n``
    below ``limit``: a division by a constant as a multiplication (a shift alone for a power of
    two), the smallest shift that is exact over the range.
    """
    for shift in range(64):
        multiplier = -(-(1 << shift) // divisor)
        if all((n * multiplier) >> shift == n // divisor for n in range(limit)):
            return multiplier, shift
    raise AssertionError("a 64-bit shift divides every 32-bit value")


def _delay_lines(mode, cell, corner_latency, lag):
    """Lines of delay after which every corner of a band is counted before the scan of the
    first line its markers reach.

    The last corner of band k is offered at most ``corner_latency`` after the detector takes
    the pixel ``lines`` rows below the band's last pixel, which it takes at most ``lag``
    cycles after the overlay sees it, and is counted :data:`COUNTED` cycles later. Its markers
    reach up to :data:`~harris_fpga.overlay_model.RADIUS` rows above the band: that row is
    scanned in the line before it is shown, D lines after it came in, from cycle
    :data:`SETUP` + 1. (At the frame's foot the detector flushes its last rows faster than
    the video's lines come, so the bound holds there too.)
    """
    w, h, period = mode.width, mode.height, mode.h_total
    need = 1
    for k in range(-(-h // cell)):
        last = min(h, (k + 1) * cell) - 1
        counted = ((last + corner_latency.lines) * period + w - 1 + lag
                   + corner_latency.cycles + COUNTED)
        first = max(0, k * cell - RADIUS)
        # (first + D − 1) · period + SETUP + 1 ≥ counted
        need = max(need, -(-(counted - SETUP - 1) // period) - first + 1)
    return need


def _slot_count(mode, cell, delay):
    """The fewest slots of the corner store, band k of each frame in slot ``k mod S``, such
    that a slot is free before its next band can bring a corner: no corner of a band comes
    before the band's first pixel is seen, and a band's slot is needed until the scan of the
    last row its markers reach, the line before that row is shown.

    Raises
    ------
    ValueError
        If no number of slots leaves a band its slot until it is shown: a frame shorter than
        the delay.
    """
    h, period = mode.height, mode.h_total
    bands = -(-h // cell)
    frame = mode.v_total * period

    def released(k):
        return (min(h - 1, (k + 1) * cell - 1 + RADIUS) + delay) * period

    def earliest(k):
        return k * cell * period

    for slots in range(1, bands + 1):
        if all(released(k) <= (earliest(k + slots) if k + slots < bands
                                else frame + earliest(k % slots)) for k in range(bands)):
            return slots
    raise ValueError(f"{mode.name}'s frames are too short for a delay of {delay} lines: a "
                     f"band's corners are needed until after the next frame's have come")


def _bands_per_row(height, cell):
    """The most bands the markers reaching one row can come from."""
    return max(min(height - 1, y + RADIUS) // cell - max(0, y - RADIUS) // cell + 1
               for y in range(height))


class Overlay(wiring.Component):
    """Draws the detector's corners on the video it sees, delayed until they are known.

    The video comes in at the pixel clock, as a source gives it (:func:`gray_video_layout`);
    the detector sees the same active pixels, each at most ``lag`` clocks later. The output
    (:func:`rgb_video_layout`) is the input delayed by :attr:`delay` lines and two clocks,
    its syncs included, so that each output frame is one input frame whole, and on it each
    corner of that frame is a :data:`~harris_fpga.overlay_model.RING` coloured by its score;
    :func:`harris_fpga.overlay_model.overlay_frame` gives every pixel. Before the first frame
    after reset the output is black (with the grid, if on).

    The corners go into a store of :attr:`slots` bands of :attr:`capacity` entries (the most
    the grid selection keeps in a band; with ``all_maxima`` a band's first ones). In the line
    before each output line, the scan reads every corner of the bands whose markers can reach
    it and draws that line's part of each into one of two line buffers, in :data:`BANKS`
    banks so that a marker's row takes one clock; the other buffer is shown, and cleared
    behind the display. The scan ends within :attr:`scan_cycles` of the line's start.

    Parameters
    ----------
    mode : VideoMode
        The video timing; frames fill its active area.
    detector : HarrisDetector
        The detector the corners come from, built with the grid selection (``cell``): its
        configuration and :attr:`~.core.HarrisDetector.corner_latency` set the delay.
    lag : int
        Clocks by which the detector may take a pixel after the overlay sees it, in every line
        but a frame's first (a queue between the video and the detector's input adds its
        latency, and holds more wherever the detector waits: with the budget unit, a frame
        too narrow to cover the budget's scan waits for its threshold).
    levels : sequence of int
        The score bounds of the colours (:data:`~harris_fpga.overlay_model.LEVELS`).

    Attributes
    ----------
    i : In(gray_video_layout(mode))
    corners : In(stream.Signature(Corner))
        The detector's records; always ready, as nothing may stall the video.
    grid : In(1)
        Tint the cells' top and left edges (:data:`~harris_fpga.overlay_model.GRID_COLOUR`).
    o : Out(rgb_video_layout(mode))

    Raises
    ------
    TypeError
        If an argument has the wrong type.
    ValueError
        If the detector has no grid selection or is narrower than the mode, if ``lag`` is
        negative, if the levels are wrong, if a line is too short for the scan or a frame for
        the delay.
    """

    def __init__(self, mode, detector, *, lag=0, levels=LEVELS):
        if not isinstance(mode, VideoMode):
            raise TypeError(f"Mode must be a VideoMode, not {mode!r}")
        if not isinstance(detector, HarrisDetector):
            raise TypeError(f"Detector must be a HarrisDetector, not {detector!r}")
        if not isinstance(lag, int) or isinstance(lag, bool):
            raise TypeError(f"Lag must be an integer, not {lag!r}")
        config = detector.config
        if config.cell is None:
            raise ValueError("The overlay needs the detector's grid selection (a cell): its "
                             "cells bound the corners a line can need")
        if mode.width > config.max_width:
            raise ValueError(f"The detector takes lines of up to {config.max_width} pixels, "
                             f"not {mode.name}'s {mode.width}")
        if lag < 0:
            raise ValueError(f"Lag must be a non-negative integer, not {lag!r}")
        self._levels = check_levels(levels)
        self._mode = mode
        self._config = config
        self._capacity = band_capacity(config, mode.width)
        self._delay = _delay_lines(mode, config.cell, detector.corner_latency, lag)
        self._slots = _slot_count(mode, config.cell, self._delay)
        bands = _bands_per_row(mode.height, config.cell)
        self._scan_cycles = SETUP + bands * (self._capacity + 1) + WRITE_LAG
        if self._scan_cycles > mode.h_total:
            raise ValueError(
                f"A line of {mode.name} lasts {mode.h_total} cycles; the scan of {bands} "
                f"bands of {self._capacity} corners needs {self._scan_cycles}")
        super().__init__({
            "i": In(gray_video_layout(mode)),
            "corners": In(stream.Signature(Corner)),
            "grid": In(1),
            "o": Out(rgb_video_layout(mode)),
        })

    @property
    def mode(self):
        """The video timing."""
        return self._mode

    @property
    def config(self):
        """The detector's configuration."""
        return self._config

    @property
    def delay(self):
        """Lines by which the output follows the input (plus two clocks)."""
        return self._delay

    @property
    def capacity(self):
        """Corners drawn per band of cells."""
        return self._capacity

    @property
    def slots(self):
        """Bands the corner store holds at once."""
        return self._slots

    @property
    def scan_cycles(self):
        """Cycles of a line the scan takes at most, from the line's start to its last write:
        :data:`SETUP`, one per corner of each band a row's markers can come from and one per
        band, then :data:`WRITE_LAG`.
        """
        return self._scan_cycles

    def elaborate(self, platform):
        m = Module()
        mode, cell = self._mode, self._config.cell
        w, h, period, lines = mode.width, mode.height, mode.h_total, mode.v_total
        delay, capacity, slots = self._delay, self._capacity, self._slots
        bands = -(-h // cell)
        t = self.i.timing
        x, y = t.x, t.y
        line_end = x == period - 1

        # The picture, `delay` lines late: a ring of that many lines of active pixels, each
        # read as the pixel `delay` lines later is written in its place.
        depth = delay * w
        m.submodules.picture = picture = Memory(shape=fx.GRAY, depth=depth, init=[])
        p_write = picture.write_port()
        p_read = picture.read_port()
        line_base = Signal(range(depth))
        with m.If(line_end):
            m.d.sync += line_base.eq(Mux(line_base == depth - w, 0, line_base + w))
        m.d.comb += [
            p_write.addr.eq(line_base + x), p_write.data.eq(self.i.gray), p_write.en.eq(t.de),
            p_read.addr.eq(line_base + x),
        ]

        # The output's position and sync levels, two registers behind the input's like the
        # pixel: the line `delay` earlier, at the same x.
        shift = delay % lines
        out_y = Signal(range(lines))
        m.d.comb += out_y.eq(Mux(y >= shift, y - shift, y + lines - shift))
        sync_line = Mux(x >= hsync_start(mode), out_y, Mux(out_y == 0, lines - 1, out_y - 1))
        timing = Signal(timing_layout(mode))
        m.d.sync += [getattr(timing, name).eq(level)
                     for name, level in timing_levels(mode, x, out_y, sync_line).items()]
        m.d.sync += self.o.timing.eq(timing)

        # The grid: x and the output's y modulo the cell, counted.
        grid_x = Signal(range(cell))
        grid_y = Signal(range(cell), init=(-delay) % lines % cell)
        with m.If(line_end):
            m.d.sync += [grid_x.eq(0),
                         grid_y.eq(Mux((out_y == lines - 1) | (grid_y == cell - 1), 0,
                                       grid_y + 1))]
        with m.Else():
            m.d.sync += grid_x.eq(Mux(grid_x == cell - 1, 0, grid_x + 1))
        on_grid = Signal()
        m.d.sync += on_grid.eq(self.grid & ((grid_x == 0) | (grid_y == 0)))

        # The corner store: band k of a frame in slot k mod `slots`, `capacity` entries a slot,
        # each slot's count kept beside it. The writer fills the counts, the scan empties them.
        entry = data.StructLayout({"x": range(w), "y": range(h), "bin": range(len(COLOURS))})
        m.submodules.store = store = Memory(shape=entry, depth=slots * capacity, init=[])
        s_write = store.write_port()
        s_read = store.read_port()
        slot_of = Array(Const(k % slots, range(slots)) for k in range(bands))
        base_of = Array(Const(k % slots * capacity, range(slots * capacity))
                        for k in range(bands))
        counts = [Signal(range(capacity + 1), name=f"count{s}") for s in range(slots)]
        count_of = Array(counts)

        # Writer: a record's colour, then its band, then its entry.
        m.d.comb += self.corners.ready.eq(1)
        record = self.corners.payload
        w1 = Signal(data.StructLayout({"valid": 1, "entry": entry}))
        m.d.sync += [
            w1.valid.eq(self.corners.valid & record.corner),
            w1.entry.x.eq(record.x), w1.entry.y.eq(record.y),
            w1.entry.bin.eq(sum(record.score >= level for level in self._levels)),
        ]
        w2 = Signal(data.StructLayout({"valid": 1, "entry": entry, "band": range(bands)}))
        multiplier, divide_shift = _divider(cell, h + 1)
        m.d.sync += [w2.valid.eq(w1.valid), w2.entry.eq(w1.entry),
                     w2.band.eq((w1.entry.y * multiplier) >> divide_shift)]
        w_slot = slot_of[w2.band]
        w_count = count_of[w_slot]
        write = w2.valid & (w_count < capacity)
        m.d.comb += [s_write.addr.eq(base_of[w2.band] + w_count), s_write.data.eq(w2.entry),
                     s_write.en.eq(write)]

        # The scan's row: the output line shown next, the rows whose markers reach it, their
        # bands, and whether the first band's last use is this row (the row `RADIUS` below its
        # last) or every band's (the frame's last row); a step a clock from the input's y.
        ahead = (1 - delay) % lines
        row = Signal(range(lines))
        m.d.sync += row.eq(Mux(y >= lines - ahead, y - (lines - ahead), y + ahead))
        top = Signal(range(h + 1))
        bottom = Signal(range(h))
        flags = data.StructLayout({"active": 1, "last": 1, "deep": 1})
        f1, f2 = Signal(flags), Signal(flags)
        m.d.sync += [
            top.eq(Mux(row >= RADIUS, row - RADIUS, 0)),
            bottom.eq(Mux(row + RADIUS >= h, h - 1, row + RADIUS)),
            f1.active.eq(row < h), f1.last.eq(row == h - 1), f1.deep.eq(row >= RADIUS),
        ]
        first_band, last_band, below_band = (Signal(range(bands), name=name)
                                             for name in ("first_band", "last_band",
                                                          "below_band"))
        m.d.sync += [first_band.eq((top * multiplier) >> divide_shift),
                     last_band.eq((bottom * multiplier) >> divide_shift),
                     below_band.eq(((top + 1) * multiplier) >> divide_shift),
                     f2.eq(f1)]
        start, end = Signal(range(bands)), Signal(range(bands))
        go, free_first, free_all = Signal(), Signal(), Signal()
        m.d.sync += [start.eq(first_band), end.eq(last_band), go.eq(f2.active),
                     free_first.eq(f2.last | (f2.deep & (below_band != first_band))),
                     free_all.eq(f2.last)]

        # The scan: every entry of each band from `start` to `end`, one a clock, then a clock
        # to step to the next band, where the band's slot is freed after its last use.
        scanning = Signal()
        band = Signal(range(bands))
        index = Signal(range(capacity + 1))
        first = Signal()
        freeing_first, freeing_all = Signal(), Signal()
        slot = Signal(range(slots))
        base = Signal(range(slots * capacity))
        more = index < count_of[slot]
        step = scanning & ~more
        free = step & (freeing_all | (first & freeing_first))
        with m.If(x == SETUP):
            m.d.sync += [scanning.eq(go), band.eq(start), index.eq(0), first.eq(1),
                         freeing_first.eq(free_first), freeing_all.eq(free_all),
                         slot.eq(slot_of[start]), base.eq(base_of[start])]
        with m.Elif(scanning & more):
            m.d.sync += index.eq(index + 1)
        with m.Elif(step):
            with m.If(band == end):
                m.d.sync += scanning.eq(0)
            with m.Else():
                m.d.sync += [band.eq(band + 1), index.eq(0), first.eq(0),
                             slot.eq(slot_of[band + 1]), base.eq(base_of[band + 1])]
        m.d.comb += s_read.addr.eq(base + index)
        for s, count in enumerate(counts):
            with m.If(free & (slot == s)):
                m.d.sync += count.eq(0)
            with m.Elif(write & (w_slot == s)):
                m.d.sync += count.eq(count + 1)

        # Each entry read: the marker's row at this line (in RING, if it reaches the line) and
        # its left edge, then the pixel it sets in each bank (a run of len(RING) consecutive
        # pixels is one in each bank), cut at the frame's sides.
        read_valid = Signal()
        m.d.sync += read_valid.eq(scanning & more)
        got = s_read.data
        left_shape = range(-RADIUS, w)
        marker = Signal(data.StructLayout({
            "valid": 1, "row": range(-h, lines + 2 * RADIUS), "left": left_shape,
            "colour": range(len(COLOURS) + 1)}))
        m.d.sync += [marker.valid.eq(read_valid), marker.row.eq(row + RADIUS - got.y),
                     marker.left.eq(got.x - RADIUS), marker.colour.eq(got.bin + 1)]
        ring_rows = Array(Const(sum(1 << i for i, c in enumerate(text) if c == "#"), len(RING))
                          for text in RING)
        ring_bits = Signal(len(RING))
        m.d.comb += ring_bits.eq(ring_rows[marker.row[:ceil_log2(len(RING))]])
        reaches = marker.valid & (marker.row >= 0) & (marker.row < len(RING))
        bank_bits = ceil_log2(BANKS)
        bank_depth = -(-w // BANKS)
        paint = Signal(BANKS)
        paint_addr = [Signal(range(bank_depth), name=f"paint_addr{k}") for k in range(BANKS)]
        paint_colour = Signal(range(len(COLOURS) + 1))
        for k in range(BANKS):
            offset = (k - marker.left)[:bank_bits]
            px = Signal(left_shape, name=f"paint_x{k}")
            m.d.comb += px.eq(marker.left + offset)
            m.d.sync += [
                paint[k].eq(reaches & (offset < len(RING)) & ring_bits.bit_select(offset, 1)
                            & (px >= 0) & (px < w)),
                paint_addr[k].eq(px[bank_bits:]),
            ]
        m.d.sync += paint_colour.eq(marker.colour)

        # The line buffers: one is shown this line (`shown`), read at each x and cleared there,
        # the other painted for the next; they swap at each line's end.
        shown = Signal()
        with m.If(line_end):
            m.d.sync += shown.eq(~shown)
        reads = []
        for b in range(2):
            banks = []
            for k in range(BANKS):
                mem = Memory(shape=paint_colour.shape(), depth=bank_depth, init=[])
                m.submodules[f"line{b}_bank{k}"] = mem
                l_write = mem.write_port()
                l_read = mem.read_port()
                showing = shown == b
                m.d.comb += [
                    l_read.addr.eq(x[bank_bits:]),
                    l_write.addr.eq(Mux(showing, x[bank_bits:], paint_addr[k])),
                    l_write.data.eq(Mux(showing, 0, paint_colour)),
                    l_write.en.eq(Mux(showing, (x < w) & (x[:bank_bits] == k), paint[k])),
                ]
                banks.append(l_read.data)
            reads.append(Array(banks))

        # The pixel: a marker's colour, else the gray, tinted on the grid.
        shown_then = Signal()
        bank_then = Signal(bank_bits)
        m.d.sync += [shown_then.eq(shown), bank_then.eq(x[:bank_bits])]
        colour = Signal(paint_colour.shape())
        m.d.comb += colour.eq(Mux(shown_then, reads[1][bank_then], reads[0][bank_then]))
        gray = p_read.data
        for channel, name in enumerate("rgb"):
            palette = Array(Const(c[channel], 8) for c in ((0, 0, 0), *COLOURS))
            tinted = gray - (gray >> GRID_SHIFT) + (GRID_COLOUR[channel] >> GRID_SHIFT)
            m.d.sync += getattr(self.o.rgb, name).eq(
                Mux(colour != 0, palette[colour], Mux(on_grid, tinted, gray)))
        return m
