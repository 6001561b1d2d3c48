"""The detector behind a UART: frames in, corner records out, on any board.

Board files only add pins, a clock and LEDs around :class:`SerialDetector`. The byte format is
that of :mod:`harris_fpga.wire`.
"""

from amaranth.hdl import Module, Shape
from amaranth.lib import wiring
from amaranth.lib.fifo import SyncFIFOBuffered
from amaranth.lib.wiring import In, Out

from ..config import HarrisConfig
from ..gateware.core import HarrisDetector
from ..gateware.fabric import Fabric
from ..gateware.layouts import Corner
from .parser import FrameParser
from .serializer import RecordSerializer
from .uart import UARTByte, UARTReceiver, UARTTransmitter

__all__ = ["SerialDetector"]


def _latch(shape):
    """A one-item queue whose ``valid`` and ``ready`` both come from one flip-flop, so that no
    combinational path crosses it. It takes an item every other cycle at most, which costs
    nothing after the detector: corner records are sparse.
    """
    return SyncFIFOBuffered(width=Shape.cast(shape).width, depth=1)


class SerialDetector(wiring.Component):
    """A :class:`~.core.HarrisDetector` fed and read over one UART.

    UART receiver → receive buffer → :class:`~.parser.FrameParser` → detector → latch →
    :class:`~.serializer.RecordSerializer` → UART transmitter. The latch keeps the serializer's
    decoding off the detector's timing paths; the parser needs none before it, since it takes
    each byte into a register and its ready is a flip-flop. The receive
    buffer absorbs the input while the detector waits, either between frames or while the
    transmitter is behind on a burst of corners.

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
        with zeros, finished and reported with :data:`~harris_fpga.wire.STATUS_TIMEOUT`.
    fabric : Fabric
        How the board's FPGA builds it: the detector's (see
        :class:`~harris_fpga.gateware.core.HarrisDetector`), and the receive buffer's FIFO
        class (:attr:`~harris_fpga.gateware.fabric.Fabric.receive_buffer`).

    Attributes
    ----------
    rx : In(1)
        From the host (idle high).
    tx : Out(1)
        To the host.
    busy : Out(1)
        Rises once the frame's ``S`` record has been handed to the transmitter, a few byte
        times after its first pixel, and falls once its ``E`` record has (only the record CRC
        follows): an activity LED.
    error : Out(1)
        Set as a bad frame's ``E`` record goes, cleared as a good one's does: an error LED.
    """

    def __init__(self, *, config, clk_freq, baud, rx_depth=256, idle_timeout=0.1,
                 fabric=Fabric()):
        if not isinstance(config, HarrisConfig):
            raise TypeError(f"Configuration must be a HarrisConfig, not {config!r}")
        if not isinstance(rx_depth, int):
            raise TypeError(f"Receive buffer depth must be an integer, not {rx_depth!r}")
        if rx_depth < 2:
            raise ValueError(f"Receive buffer depth must be an integer of at least 2, "
                             f"not {rx_depth!r}")
        if not isinstance(idle_timeout, (int, float)) or isinstance(idle_timeout, bool):
            raise TypeError(f"Idle timeout must be a number of seconds, not {idle_timeout!r}")
        if idle_timeout <= 0:
            raise ValueError(f"Idle timeout must be a positive number of seconds, "
                             f"not {idle_timeout!r}")
        self._config = config
        self._detector = HarrisDetector(config, fabric=fabric)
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
        """The detector's elaboration parameters."""
        return self._config

    @property
    def fabric(self):
        """How the board's FPGA builds it."""
        return self._detector.fabric

    @property
    def clk_freq(self):
        """Frequency of the ``sync`` domain, in Hz."""
        return self._clk_freq

    @property
    def baud(self):
        """The UART bit rate asked for; :attr:`divisor` gives the one generated."""
        return self._baud

    @property
    def rx_depth(self):
        """Bytes the receive buffer holds."""
        return self._rx_depth

    @property
    def divisor(self):
        """Clock cycles per UART bit."""
        return self._rx.divisor

    @property
    def receiver(self):
        """The UART receiver, whose ``o`` stream carries the received bytes."""
        return self._rx

    @property
    def transmitter(self):
        """The UART transmitter, whose ``i`` stream takes the bytes to send."""
        return self._tx

    @property
    def detector(self):
        """The core behind the link."""
        return self._detector

    @property
    def idle_cycles(self):
        """Clock cycles of silence that end a frame early."""
        return self._idle_cycles

    def elaborate(self, platform):
        m = Module()
        cfg = self._config
        m.submodules.rx = rx = self._rx
        m.submodules.rx_buffer = rx_buffer = self.fabric.receive_buffer(
            width=Shape.cast(UARTByte).width, depth=self._rx_depth)
        m.submodules.parser = parser = FrameParser(max_width=cfg.max_width,
                                                   idle_cycles=self._idle_cycles)
        m.submodules.detector = detector = self._detector
        m.submodules.corner_latch = corner_latch = _latch(Corner)
        m.submodules.serializer = serializer = RecordSerializer(config=cfg)
        m.submodules.tx = tx = self._tx

        m.d.comb += [
            rx.rx.eq(self.rx),
            detector.threshold.eq(parser.threshold),
            self.tx.eq(tx.tx),
        ]
        if cfg.budget_unit:
            m.d.comb += detector.budget.eq(parser.budget)
        if cfg.cell is not None:
            m.d.comb += detector.all_maxima.eq(parser.all_maxima)
        wiring.connect(m, rx.o, rx_buffer.w_stream)
        wiring.connect(m, rx_buffer.r_stream, parser.i)
        wiring.connect(m, parser.o, detector.i)
        wiring.connect(m, parser.start, serializer.start)
        wiring.connect(m, parser.summary, serializer.summary)
        wiring.connect(m, detector.corners, corner_latch.w_stream)
        wiring.connect(m, corner_latch.r_stream, serializer.corners)
        wiring.connect(m, serializer.o, tx.i)

        # Status for LEDs.
        with m.If(parser.start.valid & parser.start.ready):
            m.d.sync += self.busy.eq(1)
        with m.If(serializer.summary.valid & serializer.summary.ready):
            m.d.sync += [self.busy.eq(0), self.error.eq(serializer.summary.payload.status != 0)]

        return m
