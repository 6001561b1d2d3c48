"""Frame parser: finds frame headers in the received bytes and feeds their pixels on."""

from amaranth.hdl import Cat, Module, Mux, Signal, unsigned
from amaranth.lib import crc, data, stream, wiring
from amaranth.lib.wiring import In, Out

from ..gateware.layouts import COORD, Pixel
from ..gateware.stream import datapath
from ..gateware.threshold import THRESHOLD
from ..wire import (END, FLAG_ALL_MAXIMA, HEADER, MAX_THRESHOLD, STATUS_FRAMING, STATUS_OVERRUN,
                    STATUS_TIMEOUT, SYNC)
from .uart import UARTByte

__all__ = ["CRC16", "FrameStart", "FrameSummary", "FrameParser"]

#: CRC-16/CCITT-FALSE (:func:`harris_fpga.wire.crc16`), one byte per clock.
CRC16 = crc.catalog.CRC16_CCITT_FALSE(data_width=8)


class FrameStart(data.Struct):
    """Announces a frame to the serializer, when its first pixel enters the detector."""

    width: COORD
    height: COORD


#: The status bits of a frame (:data:`~harris_fpga.wire.STATUS_TIMEOUT` and the others).
_STATUS = unsigned((STATUS_TIMEOUT | STATUS_OVERRUN | STATUS_FRAMING).bit_length())


class FrameSummary(data.Struct):
    """What the parser knows about a frame once its last pixel has entered the detector."""

    status: _STATUS
    pixel_crc: 8 * END.field_size("pixel_crc")


#: The header after its sync word, as the parser shifts it in.
_HEADER_LAYOUT = data.StructLayout({name: 8 * HEADER.field_size(name)
                                    for name in HEADER.names if name != "sync"})
_HEADER_BYTES = HEADER.size - len(SYNC)
_CRC_BYTES = HEADER.offset("crc") - len(SYNC)      # the bytes the header CRC covers

#: The parser's states, one flip-flop each.
_STATES = ("hunt", "header", "replay", "check", "verdict", "wait", "pixels", "pad", "summary",
           "drain")


class FrameParser(wiring.Component):
    """Finds frame headers in the received bytes and feeds their pixels to the detector.

    Parameters
    ----------
    max_width : int
        Widest frame accepted; a header announcing a wider one is dropped.
    idle_cycles : int
        Clock cycles without a byte, inside a frame's pixels, after which the frame is given up.

    Attributes
    ----------
    i : In(stream.Signature(UARTByte))
        Received bytes.
    o : Out(stream.Signature(Pixel))
        Pixels with their end-of-line and end-of-frame markers, for the detector.
    threshold, budget, all_maxima : Out(unsigned(31)), Out(unsigned(16)), Out(1)
        The current frame's run-time parameters, from its header; they hold while the frame
        lasts.
    start : Out(stream.Signature(FrameStart))
        One item per frame, when its first pixel is taken.
    summary : Out(stream.Signature(FrameSummary))
        One item per frame, after its last pixel is taken.
    hunting : Out(1)
        High while the parser looks for a sync word and holds nothing of a header or a frame:
        where it returns, whatever the bytes, once they stop (proven in ``tests/formal``).
    """

    def __init__(self, *, max_width, idle_cycles):
        widest = (1 << 8 * HEADER.field_size("width")) - 1
        if not isinstance(max_width, int):
            raise TypeError(f"Maximum width must be an integer, not {max_width!r}")
        if not 1 <= max_width <= widest:
            raise ValueError(f"Maximum width must be an integer in 1..{widest}, "
                             f"not {max_width!r}")
        if not isinstance(idle_cycles, int):
            raise TypeError(f"Idle cycles must be an integer, not {idle_cycles!r}")
        if idle_cycles < 1:
            raise ValueError(f"Idle cycles must be a positive integer, not {idle_cycles!r}")
        self._max_width = max_width
        self._idle_cycles = idle_cycles
        super().__init__({
            "i": In(stream.Signature(UARTByte)),
            "o": Out(stream.Signature(Pixel)),
            "threshold": Out(THRESHOLD),
            "budget": Out(8 * HEADER.field_size("budget")),
            "all_maxima": Out(1),
            "start": Out(stream.Signature(FrameStart)),
            "summary": Out(stream.Signature(FrameSummary)),
            "hunting": Out(1),
        })
        datapath(self.o)

    @property
    def max_width(self):
        """Widest frame accepted."""
        return self._max_width

    @property
    def idle_cycles(self):
        """Clock cycles without a byte, inside a frame's pixels, that end the frame."""
        return self._idle_cycles

    def elaborate(self, platform):
        # Recovery, the reason for most of this state machine. Bytes can be corrupted, lost
        # (the receive buffer overran) or stop coming (the host went away mid-frame). A bad
        # header is caught by its CRC and range checks and costs nothing: hunting resumes. Once
        # a frame has started, the detector must see it through to the announced size, since
        # it only recovers at an end-of-frame; so when the pixels stop for `idle_cycles` the
        # rest of the frame is filled with zeros at one pixel per clock, and the frame's status
        # says so. A lost pixel byte makes the frame swallow the next header's first byte; the
        # parser then hunts from there, through that frame's pixels, for a header it accepts.
        #
        # The header register is the frame's width, height and threshold for as long as the
        # frame lasts: hunting only resumes once the serializer has taken the start record,
        # whose payload is read from it.
        #
        # Timing. Everything the handshakes and enables are decided from is a flip-flop: the
        # state is one-hot, the received byte is taken into a register with its comparisons
        # with the sync word's bytes (so `i.ready` is a flip-flop too), the pixel output is a
        # register (`o.valid` and its payload), the CRC takes its input from registers a clock
        # after the byte, and every comparison of a counter with a constant or a header field
        # is made a clock ahead (the idle timeout, end of line, end of frame) or in a state of
        # its own (the header's checks).
        m = Module()
        m.submodules.crc = crc16 = CRC16.create()
        s = _Shared(m, crc16, max_width=self._max_width)
        self._receive(m, s)
        fields = s.fields
        m.d.comb += [
            self.threshold.eq(fields.threshold),
            self.budget.eq(fields.budget),
            self.all_maxima.eq((fields.flags & FLAG_ALL_MAXIMA) != 0),
            self.start.payload.width.eq(fields.width),
            self.start.payload.height.eq(fields.height),
        ]
        for part in (self._idle_timer, self._pixel_output, self._feed, self._find_header,
                     self._accept, self._frame):
            part(m, s)
        return m

    def _receive(self, m, s):
        """The received byte, held until a state takes it, with whether it is each byte of
        the sync word, so that `i.ready` and the sync logic start from flip-flops. A byte
        every other clock is far more than the line brings.
        """
        m.d.comb += self.i.ready.eq(~s.byte_valid)
        with m.If(self.i.valid & ~s.byte_valid):
            m.d.sync += [s.byte_valid.eq(1), s.byte.eq(self.i.payload),
                         s.byte_is.eq(Cat(self.i.payload.data == expected for expected in SYNC))]
        with m.If(s.take):
            m.d.sync += s.byte_valid.eq(0)

    def _idle_timer(self, m, s):
        """The idle timer: cleared or advanced as each state says. The counter follows a
        clock late, from registers, so that the states' conditions stay off its enables;
        `idle_done` is cleared at once, so a timeout never follows a clear, and comes a clock
        later than the counter's last step.
        """
        idle = Signal(range(self._idle_cycles + 1))
        clear_late = Signal()
        step_late = Signal()
        m.d.sync += [clear_late.eq(s.idle_clear), step_late.eq(s.idle_step)]
        with m.If(clear_late):
            m.d.sync += idle.eq(0)
        with m.Elif(step_late):
            m.d.sync += idle.eq(idle + 1)
        with m.If(s.idle_clear):
            m.d.sync += s.idle_done.eq(0)
        with m.Elif(step_late & ~clear_late):
            m.d.sync += s.idle_done.eq(idle == self._idle_cycles - 1)

    def _pixel_output(self, m, s):
        """The pixel output register: loaded with the next pixel (a received byte while the
        frame's pixels come, a zero while it is padded) whenever it is empty. That is a pixel
        every other clock at most, far more than the line brings, and it keeps the detector's
        input ready off the paths into the byte register and the state: whether a byte is
        taken is decided from flip-flops alone. The position flags follow each pixel loaded.
        """
        at = s.at
        pixel_taken = self.o.valid & self.o.ready
        load = Signal()
        m.d.comb += [s.take.eq(s.byte_valid & (at["hunt"] | at["header"]
                                               | at["pixels"] & ~self.o.valid)),
                     load.eq((s.byte_valid & at["pixels"] | at["pad"]) & ~self.o.valid),
                     s.value.eq(Mux(at["pad"], 0, s.byte.data))]
        with m.If(pixel_taken):
            m.d.sync += [self.o.valid.eq(0), s.first.eq(0)]
            with m.If(s.first):
                m.d.sync += self.start.valid.eq(1)
        with m.If(load):
            m.d.sync += [
                self.o.valid.eq(1),
                self.o.payload.data.eq(s.value), self.o.payload.eol.eq(s.at_eol),
                self.o.payload.eof.eq(s.at_eof),
                s.crc_valid.eq(1),
                s.cols_left.eq(s.cols_left - 1), s.cols_is1.eq(s.cols_left == 2),
                s.at_eol.eq(s.cols_is1), s.at_eof.eq(s.cols_is1 & s.last_row),
            ]
            with m.If(s.at_eol):
                m.d.sync += [s.cols_left.eq(s.width_less1), s.cols_is1.eq(s.width_is2),
                             s.at_eol.eq(s.width_is1), s.at_eof.eq(s.width_is1 & s.rows_is1),
                             s.rows_left.eq(s.rows_left - 1), s.rows_is1.eq(s.rows_left == 2),
                             s.last_row.eq(s.rows_is1)]
            with m.If(at["pixels"]):
                m.d.sync += s.status.eq(s.status
                                        | Mux(s.byte.overrun, STATUS_OVERRUN, 0)
                                        | Mux(s.byte.framing_error, STATUS_FRAMING, 0))
            with m.If(s.at_eof):
                s.goto(m, ("pixels", "pad"), "summary")
        with m.If(self.start.valid & self.start.ready):
            m.d.sync += self.start.valid.eq(0)
        with m.If(self.summary.valid & self.summary.ready):
            m.d.sync += self.summary.valid.eq(0)

    def _feed(self, m, s):
        """The byte the sync and header logic see: the received one, or, while a header that
        failed its check is replayed, the oldest byte of the header register; and the CRC's
        input, a register a clock after the byte, so that the CRC starts from flip-flops.
        """
        at = s.at
        m.d.comb += s.feed.eq(Mux(at["replay"], s.header[:8], s.byte.data))
        m.d.comb += s.feed_is.eq(Mux(at["replay"], s.head_is, s.byte_is))
        m.d.sync += s.crc_data.eq(Mux(at["pixels"] | at["pad"], s.value, s.feed))

    def _shift_header(self, m, s):
        """Shift ``feed`` into the header register, with the next oldest byte's comparisons."""
        m.d.sync += [s.header.eq(Cat(s.header[8:], s.feed)),
                     s.head_is.eq(Cat(s.header[8:16] == expected for expected in SYNC))]

    def _hunt(self, m, s, valid):
        """Match ``feed`` against the sync word; True once the whole word has been seen."""
        complete = Signal()
        with m.If(valid):
            with m.Switch(s.matched):
                for n in range(len(SYNC)):
                    with m.Case(n):
                        with m.If(s.feed_is[n]):
                            if n == len(SYNC) - 1:
                                m.d.sync += [s.matched.eq(0), s.count.eq(0), s.crc_start.eq(1)]
                                m.d.comb += complete.eq(1)
                            else:
                                m.d.sync += s.matched.eq(n + 1)
                        with m.Else():
                            m.d.sync += s.matched.eq(s.feed_is[0])
        return complete

    def _find_header(self, m, s):
        """The states that look for a header: hunting for the sync word, taking the header's
        bytes, and replaying a header that failed its check. A sync word or header that stops
        coming is given up after `idle_cycles`, as a frame's pixels are: a partial header
        costs only itself once the line goes idle.
        """
        at, goto = s.at, s.goto
        with m.If(at["hunt"]):
            # The sync word has no prefix that is also its suffix, so on a mismatch the only
            # partial match left is its first byte.
            m.d.comb += self.hunting.eq(~s.matched.any())
            with m.If(self._hunt(m, s, s.byte_valid)):
                goto(m, ("hunt",), "header")
            with m.If(s.byte_valid | ~s.matched.any()):
                m.d.comb += s.idle_clear.eq(1)
            with m.Elif(s.idle_done):
                m.d.comb += s.idle_clear.eq(1)
                m.d.sync += s.matched.eq(0)
            with m.Else():
                m.d.comb += s.idle_step.eq(1)

        with m.If(at["header"]):
            with m.If(s.byte_valid):
                m.d.comb += s.idle_clear.eq(1)
                self._shift_header(m, s)
                m.d.sync += [s.count.eq(s.count + 1), s.crc_valid.eq(s.count < _CRC_BYTES)]
                with m.If(s.count == _HEADER_BYTES - 1):
                    goto(m, ("header",), "check")
            with m.Elif(s.idle_done):
                m.d.comb += s.idle_clear.eq(1)
                goto(m, ("header",), "hunt")
            with m.Else():
                m.d.comb += s.idle_step.eq(1)

        replayed = Signal(range(_HEADER_BYTES))
        found = Signal()                         # a sync word was found in the replay
        with m.If(at["replay"]):
            # The bytes of a header that failed its check are hunted through again, so a good
            # header that began inside them (after a partial one) is not lost. The register
            # rotates once; the bytes after a sync word found in it end up where the header
            # state expects its first `count` bytes.
            self._shift_header(m, s)
            m.d.sync += replayed.eq(replayed + 1)
            complete = self._hunt(m, s, 1)
            with m.If(complete):
                m.d.sync += found.eq(1)
            with m.Elif(found):
                m.d.sync += [s.crc_valid.eq(s.count < _CRC_BYTES), s.count.eq(s.count + 1)]
            with m.If(replayed == _HEADER_BYTES - 1):
                m.d.sync += [replayed.eq(0), found.eq(0)]
                with m.If(found | complete):
                    goto(m, ("replay",), "header")
                with m.Else():
                    goto(m, ("replay",), "hunt")

    def _accept(self, m, s):
        """The states that judge a whole header: its checks, each registered in a state of
        its own so that no comparison meets the verdict's logic, the verdict, and the wait
        for the previous frame's records.
        """
        at, goto, fields = s.at, s.goto, s.fields
        with m.If(at["check"]):
            # Each check is registered before anything acts on it, and the frame's counters
            # are loaded here whatever the verdict: they mean nothing outside a frame.
            m.d.sync += [
                s.checks.eq(Cat(s.crc16.crc == fields.crc,
                                (fields.width >= 1) & (fields.width <= self._max_width),
                                fields.height >= 1,
                                fields.threshold[MAX_THRESHOLD.bit_length():] == 0)),
                s.width_less1.eq(fields.width - 1), s.width_is1.eq(fields.width == 1),
                s.width_is2.eq(fields.width == 2),
                s.cols_left.eq(fields.width - 1), s.cols_is1.eq(fields.width == 2),
                s.at_eol.eq(fields.width == 1),
                s.rows_left.eq(fields.height - 1), s.rows_is1.eq(fields.height == 2),
                s.last_row.eq(fields.height == 1),
                s.at_eof.eq((fields.width == 1) & (fields.height == 1)),
            ]
            goto(m, ("check",), "verdict")

        with m.If(at["verdict"]):
            with m.If(s.checks.all()):
                m.d.comb += s.idle_clear.eq(1)
                m.d.sync += [s.status.eq(0), s.first.eq(1)]
                goto(m, ("verdict",), "wait")
            with m.Else():
                m.d.sync += s.matched.eq(0)
                goto(m, ("verdict",), "replay")

        with m.If(at["wait"]):
            # The previous frame's records must be complete before this frame's start
            # record, so its summary has to have been taken.
            with m.If(~self.summary.valid):
                m.d.sync += s.crc_start.eq(1)
                goto(m, ("wait",), "pixels")

    def _frame(self, m, s):
        """The states of an accepted frame: its pixels (padded with zeros once they stop for
        `idle_cycles`, since the detector only recovers at an end of frame), its summary, and
        the wait for its start record to be taken before hunting resumes.
        """
        at, goto = s.at, s.goto
        with m.If(at["pixels"]):
            with m.If(s.byte_valid):
                m.d.comb += s.idle_clear.eq(1)
            with m.Else():
                m.d.comb += s.idle_step.eq(1)
                with m.If(s.idle_done):
                    # Not while a byte is on offer: it is being taken, or held on offer by
                    # the stream rules until it is.
                    m.d.sync += s.status.eq(s.status | STATUS_TIMEOUT)
                    goto(m, ("pixels",), "pad")

        with m.If(at["summary"]):
            # Once the last pixel has been taken; the CRC register then holds it, since the
            # pixel was loaded at least two clocks ago.
            with m.If(~self.o.valid):
                m.d.sync += [self.summary.valid.eq(1),
                             self.summary.payload.status.eq(s.status),
                             self.summary.payload.pixel_crc.eq(s.crc16.crc)]
                goto(m, ("summary",), "drain")

        with m.If(at["drain"]):
            with m.If(~self.start.valid):
                goto(m, ("drain",), "hunt")


class _Shared:
    """The signals that more than one part of :class:`FrameParser`'s logic reads or drives:
    the state, the header register, the frame's position, the CRC's inputs and the received
    byte; each part's own stay in its method, so that what couples the parts is here.
    """

    def __init__(self, m, crc16, *, max_width):
        self.crc16 = crc16
        # The state, one-hot: each state's flip-flop is set by the moves into it and kept
        # until a move out of it, so each is a gate or two of the conditions that move.
        self.state = state = Signal(len(_STATES), init=1)
        self.at = {name: state[n] for n, name in enumerate(_STATES)}
        self.into = {name: Signal(name=f"into_{name}") for name in _STATES}
        self.out_of = {name: Signal(name=f"out_of_{name}") for name in _STATES}
        m.d.sync += [state[n].eq(self.into[name] | self.at[name] & ~self.out_of[name])
                     for n, name in enumerate(_STATES)]

        self.matched = Signal(range(len(SYNC)))
        self.header = Signal(8 * _HEADER_BYTES)
        self.count = Signal(range(_HEADER_BYTES))
        self.fields = data.View(_HEADER_LAYOUT, self.header)

        # Where the next pixel lies, as the columns and lines left in the frame after it and
        # flags for "last of its line", "in the last line" and "last of the frame", all
        # registers, with the header's width and height less one for the reloads. The column
        # count is only as wide as `max_width` needs (a wider frame is refused), so that its
        # decrement's carry chain is no longer than it must be.
        self.cols_left = Signal(range(max_width))
        self.rows_left = Signal(COORD)
        self.at_eol = Signal()
        self.last_row = Signal()
        self.at_eof = Signal()
        self.width_less1 = Signal(range(max_width))
        self.width_is1 = Signal()
        self.width_is2 = Signal()
        self.cols_is1 = Signal()                # cols_left == 1, and rows_left == 1: kept
        self.rows_is1 = Signal()                # ready a clock ahead (rule 6)
        self.status = Signal(_STATUS)
        self.idle_clear = Signal()              # the idle timer's commands, from the states
        self.idle_step = Signal()
        self.idle_done = Signal()               # idle == idle_cycles, a clock ahead
        self.first = Signal()
        self.checks = Signal(4)                 # the header's checks, each registered

        self.crc_start = Signal()
        self.crc_valid = Signal()
        self.crc_data = Signal(8, reset_less=True)
        m.d.comb += [crc16.start.eq(self.crc_start), crc16.valid.eq(self.crc_valid),
                     crc16.data.eq(self.crc_data)]
        m.d.sync += [self.crc_start.eq(0), self.crc_valid.eq(0)]

        self.byte = Signal(UARTByte, reset_less=True)
        self.byte_valid = Signal()
        self.byte_is = Signal(len(SYNC), reset_less=True)
        self.take = Signal()
        self.value = Signal(8)                  # the next pixel's value
        self.feed = Signal(8)
        # Whether the fed byte is each byte of the sync word: for the oldest header byte,
        # compared as the header shifts, so that the sync logic is a gate away from
        # flip-flops.
        self.head_is = Signal(len(SYNC))
        self.feed_is = Signal(len(SYNC))

    def goto(self, m, here, there):
        """Move from the states ``here`` into ``there``."""
        m.d.comb += [self.out_of[name].eq(1) for name in here] + [self.into[there].eq(1)]
