"""The detector behind a UART: frames in, corner records out, on any board.

The byte-level format is that of :mod:`harris_fpga.link.protocol` (documented there byte by
byte); the constants below are its single definition. Board files only add pins, a clock and
LEDs around :class:`SerialDetector`.
"""

from amaranth.hdl import Cat, Const, Module, Signal
from amaranth.lib import crc, data, stream, wiring
from amaranth.lib.fifo import SyncFIFOBuffered
from amaranth.lib.wiring import In, Out

from ..config import HarrisConfig
from .core import HarrisDetector
from .layouts import COORD, Corner, Pixel
from .threshold import THRESHOLD
from .uart import UARTByte, UARTReceiver, UARTTransmitter

__all__ = [
    "SYNC", "TAG_START", "TAG_CORNER", "TAG_END",
    "STATUS_TIMEOUT", "STATUS_OVERRUN", "STATUS_FRAMING",
    "FrameStart", "FrameSummary", "FrameParser", "RecordSerializer", "StreamLatch",
    "SerialDetector",
]

SYNC = b"HRIS"
TAG_START = 0x53     # "S"
TAG_CORNER = 0x43    # "C"
TAG_END = 0x45       # "E"
STATUS_TIMEOUT = 1
STATUS_OVERRUN = 2
STATUS_FRAMING = 4

#: CRC-16/CCITT-FALSE, one byte per clock.
_CRC16 = crc.catalog.CRC16_CCITT_FALSE(data_width=8)


class FrameStart(data.Struct):
    """Announces a frame to the serializer, when its first pixel enters the detector."""
    width: COORD
    height: COORD


class FrameSummary(data.Struct):
    """What the parser knows about a frame once its last pixel has entered the detector."""
    status: 3
    pixel_crc: 16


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
    threshold : Out(unsigned(31))
        The current frame's threshold, from its header; it holds while the frame lasts.
    start : Out(stream.Signature(FrameStart))
        One item per frame, when its first pixel is taken.
    summary : Out(stream.Signature(FrameSummary))
        One item per frame, after its last pixel is taken.
    """

    def __init__(self, *, max_width, idle_cycles):
        if not isinstance(max_width, int) or not 1 <= max_width <= 0xFFFF:
            raise ValueError(f"Maximum width must be an integer in 1..65535, not {max_width!r}")
        if not isinstance(idle_cycles, int) or idle_cycles < 1:
            raise ValueError(f"Idle cycles must be a positive integer, not {idle_cycles!r}")
        self._max_width = max_width
        self._idle_cycles = idle_cycles
        super().__init__({
            "i": In(stream.Signature(UARTByte)),
            "o": Out(stream.Signature(Pixel)),
            "threshold": Out(THRESHOLD),
            "start": Out(stream.Signature(FrameStart)),
            "summary": Out(stream.Signature(FrameSummary)),
        })

    def elaborate(self, platform):
        # Recovery, the reason for most of this state machine. Bytes can be corrupted, lost
        # (the receive buffer overran) or stop coming (the host went away mid-frame). A bad
        # header is caught by its CRC and range checks and costs nothing: hunting resumes. Once
        # a frame has started, the detector must see it through to the announced size, since
        # it only recovers at an end-of-frame; so when the pixels stop for `idle_cycles` the
        # rest of the frame is filled with zeros at one pixel per clock, and the frame's status
        # says so. A lost pixel byte makes the frame swallow the next header's first bytes;
        # the parser then hunts through that frame's pixels and locks on the header after it.
        #
        # The header register is the frame's width, height and threshold for as long as the
        # frame lasts: hunting only resumes once the serializer has taken the start record,
        # whose payload is read from it.
        m = Module()
        m.submodules.crc = crc16 = _CRC16.create()

        matched = Signal(range(len(SYNC)))
        header = Signal(10 * 8)
        count = Signal(range(10))
        fields = data.View(data.StructLayout({
            "width": 16, "height": 16, "threshold": 32, "crc": 16}), header)

        x = Signal(COORD)
        y = Signal(COORD)
        status = Signal(3)
        idle = Signal(range(self._idle_cycles + 1))
        first = Signal()

        byte = self.i.payload
        # Compared as x + 1 == width: the incrementer is there anyway, a decrement is not.
        x_next = (x + 1)[:16]
        y_next = (y + 1)[:16]
        eol = x_next == fields.width
        m.d.comb += [
            self.o.payload.eol.eq(eol),
            self.o.payload.eof.eq(eol & (y_next == fields.height)),
            self.threshold.eq(fields.threshold),
            self.start.payload.width.eq(fields.width),
            self.start.payload.height.eq(fields.height),
            crc16.data.eq(byte.data),
        ]

        pixel_taken = self.o.valid & self.o.ready
        with m.If(pixel_taken):
            m.d.sync += [x.eq(x_next), first.eq(0)]
            with m.If(eol):
                m.d.sync += [x.eq(0), y.eq(y_next)]
            with m.If(first):
                m.d.sync += self.start.valid.eq(1)
        with m.If(self.start.valid & self.start.ready):
            m.d.sync += self.start.valid.eq(0)
        with m.If(self.summary.valid & self.summary.ready):
            m.d.sync += self.summary.valid.eq(0)

        with m.FSM():
            with m.State("Hunt"):
                # The sync word has no prefix that is also its suffix, so on a mismatch the
                # only partial match left is its first byte.
                m.d.comb += self.i.ready.eq(1)
                with m.If(self.i.valid):
                    with m.Switch(matched):
                        for n, expected in enumerate(SYNC):
                            with m.Case(n):
                                with m.If(byte.data == expected):
                                    if n == len(SYNC) - 1:
                                        m.d.sync += [matched.eq(0), count.eq(0)]
                                        m.d.comb += crc16.start.eq(1)
                                        m.next = "Header"
                                    else:
                                        m.d.sync += matched.eq(n + 1)
                                with m.Else():
                                    m.d.sync += matched.eq(byte.data == SYNC[0])

            with m.State("Header"):
                m.d.comb += [self.i.ready.eq(1),
                             crc16.valid.eq(self.i.valid & (count < 8))]
                with m.If(self.i.valid):
                    m.d.sync += [header.eq(Cat(header[8:], byte.data)), count.eq(count + 1)]
                    with m.If(count == 9):
                        m.next = "Check"

            with m.State("Check"):
                good = ((crc16.crc == fields.crc)
                        & (fields.width >= 1) & (fields.width <= self._max_width)
                        & (fields.height >= 1) & ~fields.threshold[31])
                with m.If(good):
                    m.d.sync += [x.eq(0), y.eq(0), status.eq(0), idle.eq(0), first.eq(1)]
                    m.next = "Wait"
                with m.Else():
                    m.next = "Hunt"

            with m.State("Wait"):
                # The previous frame's records must be complete before this frame's start
                # record, so its summary has to have been taken.
                with m.If(~self.summary.valid):
                    m.d.comb += crc16.start.eq(1)
                    m.next = "Pixels"

            with m.State("Pixels"):
                m.d.comb += [
                    self.o.valid.eq(self.i.valid),
                    self.o.payload.data.eq(byte.data),
                    self.i.ready.eq(self.o.ready),
                    crc16.valid.eq(pixel_taken),
                ]
                with m.If(self.i.valid):
                    m.d.sync += idle.eq(0)
                with m.Else():
                    m.d.sync += idle.eq(idle + 1)
                with m.If(pixel_taken):
                    m.d.sync += status.eq(status
                                          | Cat(Const(0), byte.overrun, byte.framing_error))
                    with m.If(self.o.payload.eof):
                        m.next = "Summary"
                with m.Elif(idle == self._idle_cycles):
                    m.d.sync += status.eq(status | STATUS_TIMEOUT)
                    m.next = "Pad"

            with m.State("Pad"):
                m.d.comb += [
                    self.o.valid.eq(1),
                    self.o.payload.data.eq(0),
                    crc16.data.eq(0),
                    crc16.valid.eq(pixel_taken),
                ]
                with m.If(pixel_taken & self.o.payload.eof):
                    m.next = "Summary"

            with m.State("Summary"):
                # The CRC register holds the last pixel one cycle after it was taken.
                m.d.sync += [self.summary.valid.eq(1),
                             self.summary.payload.status.eq(status),
                             self.summary.payload.pixel_crc.eq(crc16.crc)]
                m.next = "Drain"

            with m.State("Drain"):
                with m.If(~self.start.valid):
                    m.next = "Hunt"

        return m


class RecordSerializer(wiring.Component):
    """Turns the detector's corner stream into ``S``, ``C`` and ``E`` records, byte by byte.

    Parameters
    ----------
    config : HarrisConfig
        Its ``max_width``, ``gaussian`` and ``k`` go into every ``S`` record.

    Attributes
    ----------
    start : In(stream.Signature(FrameStart))
    corners : In(stream.Signature(Corner))
        The detector's output.
    summary : In(stream.Signature(FrameSummary))
        Taken, with the frame's closing corner record, as the E record's last byte goes.
    o : Out(stream.Signature(8))
        Bytes for the transmitter.
    """

    def __init__(self, *, config):
        if not isinstance(config, HarrisConfig):
            raise TypeError(f"Configuration must be a HarrisConfig, not {config!r}")
        if config.max_width > 0xFFFF or config.k_num > 0xFFFF or config.k_shift > 0xFF:
            raise ValueError(f"Configuration {config!r} does not fit the start record")
        self._config = config
        super().__init__({
            "start": In(stream.Signature(FrameStart)),
            "corners": In(stream.Signature(Corner)),
            "summary": In(stream.Signature(FrameSummary)),
            "o": Out(stream.Signature(8)),
        })

    def elaborate(self, platform):
        # Each record is sent straight from the stream payload it comes from, byte by byte, and
        # that item is only taken with the record's last byte, so nothing is copied. A frame's
        # closing corner record yields a C record if its pixel is a corner, then the E record;
        # the two bytes after the E record are the CRC of everything sent for the frame, and are
        # the only bytes not fed back into it.
        m = Module()
        cfg = self._config
        m.submodules.crc = crc16 = _CRC16.create()

        start, corner, summary = self.start.payload, self.corners.payload, self.summary.payload
        # Non-maximum suppression leaves at most one corner per 2×2 block of pixels.
        count = Signal(((cfg.max_width + 1) // 2 * 0x8000).bit_length())
        records = {
            "S": [Const(TAG_START, 8), start.width, start.height, Const(cfg.max_width, 16),
                  Const(cfg.gaussian, 8), Const(cfg.k_num, 16), Const(cfg.k_shift, 8)],
            "C": [Const(TAG_CORNER, 8), corner.x, corner.y, corner.score],
            "E": [Const(TAG_END, 8), count, Const(0, 32 - len(count)),
                  summary.status.as_unsigned(), Const(0, 5), summary.pixel_crc],
            "CRC": [crc16.crc],
        }
        records = {kind: Cat(*fields) for kind, fields in records.items()}
        kinds = list(records)

        kind = Signal(range(len(kinds)))
        index = Signal(range(11))
        last = Signal()
        corner_sent = Signal()
        crc_next = Signal()

        sent = self.o.valid & self.o.ready
        with m.Switch(kind):
            for n, name in enumerate(kinds):
                with m.Case(n):
                    value = records[name]
                    with m.Switch(index):
                        for i in range(len(value) // 8):
                            with m.Case(i):
                                m.d.comb += self.o.payload.eq(value[8 * i:8 * i + 8])
                    m.d.comb += last.eq(index == len(value) // 8 - 1)
        m.d.comb += [
            crc16.data.eq(self.o.payload),
            crc16.valid.eq(sent & (kind != kinds.index("CRC"))),
            crc16.start.eq(sent & (kind == kinds.index("S")) & (index == 0)),
        ]

        with m.If(sent):
            m.d.sync += index.eq(index + 1)
            with m.If(last):
                m.d.sync += [self.o.valid.eq(0), index.eq(0)]
                with m.Switch(kind):
                    with m.Case(kinds.index("S")):
                        m.d.comb += self.start.ready.eq(1)
                    with m.Case(kinds.index("C")):
                        m.d.sync += count.eq(count + 1)
                        with m.If(corner.eof):
                            m.d.sync += corner_sent.eq(1)
                        with m.Else():
                            m.d.comb += self.corners.ready.eq(1)
                    with m.Case(kinds.index("E")):
                        m.d.comb += [self.corners.ready.eq(1), self.summary.ready.eq(1)]
                        m.d.sync += [corner_sent.eq(0), crc_next.eq(1)]

        with m.If(~self.o.valid):
            with m.If(crc_next):
                m.d.sync += [kind.eq(kinds.index("CRC")), self.o.valid.eq(1), crc_next.eq(0)]
            with m.Elif(self.start.valid):
                m.d.sync += [kind.eq(kinds.index("S")), self.o.valid.eq(1), count.eq(0)]
            with m.Elif(self.corners.valid):
                with m.If(corner.corner & ~corner_sent):
                    m.d.sync += [kind.eq(kinds.index("C")), self.o.valid.eq(1)]
                with m.Elif(corner.eof):
                    with m.If(self.summary.valid):
                        m.d.sync += [kind.eq(kinds.index("E")), self.o.valid.eq(1)]
                with m.Else():
                    m.d.comb += self.corners.ready.eq(1)  # neither a corner nor an end: no record

        return m


class StreamLatch(wiring.Component):
    """A one-item stream register whose ``ready`` is a flip-flop.

    It takes at most one item every other cycle, which costs nothing on either side of the
    detector (bytes arrive every ten bit times, corner records are sparse), and both its
    ``valid`` and its ``ready`` come from flip-flops, so no combinational path crosses it.

    Parameters
    ----------
    shape : shape-castable
        The payload.
    """

    def __init__(self, shape):
        super().__init__({
            "i": In(stream.Signature(shape)),
            "o": Out(stream.Signature(shape)),
        })

    def elaborate(self, platform):
        m = Module()
        m.d.comb += self.i.ready.eq(~self.o.valid)
        with m.If(self.o.valid & self.o.ready):
            m.d.sync += self.o.valid.eq(0)
        with m.If(self.i.valid & self.i.ready):
            m.d.sync += [self.o.valid.eq(1), self.o.payload.eq(self.i.payload)]
        return m


class SerialDetector(wiring.Component):
    """A :class:`~.core.HarrisDetector` fed and read over one UART.

    UART receiver → receive buffer → :class:`StreamLatch` → :class:`FrameParser` → detector →
    :class:`StreamLatch` → :class:`RecordSerializer` → UART transmitter. The latches keep the
    block RAM's slow output and the serializer's decoding off the detector's timing paths. The receive buffer absorbs the input while the detector waits, either
    between frames or while the transmitter is behind on a burst of corners.

    Parameters
    ----------
    config : HarrisConfig
        The detector's elaboration parameters.
    clk_freq : int or float
        Frequency of the ``sync`` domain, in Hz.
    baud : int or float
        UART bit rate.
    rx_depth : int
        Bytes the receive buffer holds. 256 bytes is one iCE40 block RAM and covers the gap
        between frames at any width (a few lines of latency at one pixel per clock, against one
        byte per ten bit times).
    idle_timeout : float
        Seconds without a byte, inside a frame's pixels, after which the frame is padded out
        with zeros, finished and reported with :data:`STATUS_TIMEOUT`.
    dsp_multipliers : int or None
        Passed to the detector: how many of its multipliers may land on DSP blocks.

    Attributes
    ----------
    rx : In(1)
        From the host (idle high).
    tx : Out(1)
        To the host.
    busy : Out(1)
        High from a frame's first pixel until its end record starts to go out (an activity LED).
    error : Out(1)
        High when the last finished frame was bad, until a good one finishes (an error LED).
    """

    def __init__(self, *, config, clk_freq, baud, rx_depth=256, idle_timeout=0.1,
                 dsp_multipliers=None):
        if not isinstance(config, HarrisConfig):
            raise TypeError(f"Configuration must be a HarrisConfig, not {config!r}")
        if not isinstance(rx_depth, int) or rx_depth < 2:
            raise ValueError(f"Receive buffer depth must be an integer of at least 2, "
                             f"not {rx_depth!r}")
        if not isinstance(idle_timeout, (int, float)) or idle_timeout <= 0:
            raise ValueError(f"Idle timeout must be a positive number of seconds, "
                             f"not {idle_timeout!r}")
        self._config = config
        self._detector = HarrisDetector(config, dsp_multipliers=dsp_multipliers)
        self._rx = UARTReceiver(clk_freq=clk_freq, baud=baud)
        self._tx = UARTTransmitter(clk_freq=clk_freq, baud=baud)
        self._clk_freq = clk_freq
        self._baud = baud
        self._rx_depth = rx_depth
        self._idle_cycles = max(1, round(idle_timeout * clk_freq))
        super().__init__({
            "rx": In(1, init=1),
            "tx": Out(1),
            "busy": Out(1),
            "error": Out(1),
        })

    @property
    def config(self):
        return self._config

    @property
    def divisor(self):
        """Clock cycles per UART bit."""
        return self._rx.divisor

    @property
    def idle_cycles(self):
        """Clock cycles of silence that end a frame early."""
        return self._idle_cycles

    def elaborate(self, platform):
        m = Module()
        cfg = self._config
        m.submodules.rx = rx = self._rx
        m.submodules.rx_buffer = fifo = SyncFIFOBuffered(width=UARTByte.as_shape().size,
                                                         depth=self._rx_depth)
        m.submodules.rx_latch = rx_latch = StreamLatch(UARTByte)
        m.submodules.parser = parser = FrameParser(max_width=cfg.max_width,
                                                   idle_cycles=self._idle_cycles)
        m.submodules.detector = detector = self._detector
        m.submodules.corner_latch = corner_latch = StreamLatch(Corner)
        m.submodules.serializer = serializer = RecordSerializer(config=cfg)
        m.submodules.tx = tx = self._tx

        m.d.comb += [
            rx.rx.eq(self.rx),
            fifo.w_data.eq(rx.o.payload),
            fifo.w_en.eq(rx.o.valid),
            rx.o.ready.eq(fifo.w_rdy),
            rx_latch.i.payload.eq(fifo.r_data),
            rx_latch.i.valid.eq(fifo.r_rdy),
            fifo.r_en.eq(rx_latch.i.ready),
            detector.threshold.eq(parser.threshold),
            self.tx.eq(tx.tx),
        ]
        wiring.connect(m, parser.o, detector.i)
        wiring.connect(m, parser.start, serializer.start)
        wiring.connect(m, parser.summary, serializer.summary)
        wiring.connect(m, rx_latch.o, parser.i)
        wiring.connect(m, detector.corners, corner_latch.i)
        wiring.connect(m, corner_latch.o, serializer.corners)
        wiring.connect(m, serializer.o, tx.i)

        # Status for LEDs.
        with m.If(parser.start.valid & parser.start.ready):
            m.d.sync += self.busy.eq(1)
        with m.If(serializer.summary.valid & serializer.summary.ready):
            m.d.sync += [self.busy.eq(0), self.error.eq(serializer.summary.payload.status != 0)]

        return m
