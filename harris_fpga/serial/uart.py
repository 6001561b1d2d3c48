"""An 8N1 UART: a receiver and a transmitter with stream ports.

Both count a fixed number of clock cycles per bit, ``divisor = round(clk_freq / baud)``, chosen
at elaboration. A divisor that misses the requested rate by more than 2 % is refused: an 8N1
receiver samples the stop bit 9.5 bits after the start edge, so the two ends together may drift
by at most half a bit over 9.5 (about 5 %), and each end gets half of that budget.
"""

from amaranth.hdl import Cat, Module, Signal
from amaranth.lib import data, stream, wiring
from amaranth.lib.cdc import FFSynchronizer
from amaranth.lib.wiring import In, Out

__all__ = ["UARTByte", "UARTReceiver", "UARTTransmitter", "uart_divisor"]

#: Largest accepted relative difference between the requested and the generated bit rate.
MAX_BAUD_ERROR = 0.02


def uart_divisor(clk_freq, baud):
    """Clock cycles per bit for ``baud`` at ``clk_freq``.

    Raises
    ------
    TypeError
        If either rate is not a number.
    ValueError
        If either rate is not positive, if the divisor would be below 2 (the receiver needs a
        cycle at mid-bit that is not an edge), or if the rate it gives is more than 2 % off.
    """
    for what, rate in (("Clock frequency", clk_freq), ("Baud rate", baud)):
        if not isinstance(rate, (int, float)) or isinstance(rate, bool):
            raise TypeError(f"{what} must be a number, not {rate!r}")
        if rate <= 0:
            raise ValueError(f"{what} must be a positive number, not {rate!r}")
    divisor = round(clk_freq / baud)
    if divisor < 2:
        raise ValueError(f"Baud rate {baud} is too high for a {clk_freq} Hz clock: "
                         f"a bit needs at least 2 clock cycles")
    error = abs(clk_freq / divisor - baud) / baud
    if error > MAX_BAUD_ERROR:
        raise ValueError(f"Baud rate {baud} is {error:.1%} off at {clk_freq} Hz "
                         f"(divisor {divisor}); at most {MAX_BAUD_ERROR:.0%} is reliable")
    return divisor


class UARTByte(data.Struct):
    """One received byte.

    ``framing_error`` is set when the stop bit was low: the byte is delivered anyway, so that a
    consumer counting bytes keeps its place, but its value is suspect. ``overrun`` is set when at
    least one byte before this one was dropped because the consumer was not ready in time.
    """

    data: 8
    framing_error: 1
    overrun: 1


class _UARTSide(wiring.Component):
    """What both sides share: a bit time of :attr:`divisor` clock cycles.

    Parameters
    ----------
    clk_freq : int or float
        Frequency of the ``sync`` domain, in Hz.
    baud : int or float
        Bit rate, in bit/s (checked by :func:`uart_divisor`).
    """

    def __init__(self, signature, *, clk_freq, baud):
        self._divisor = uart_divisor(clk_freq, baud)
        super().__init__(signature)

    @property
    def divisor(self):
        """Clock cycles per bit."""
        return self._divisor


class UARTReceiver(_UARTSide):
    """8N1 receiver sampling each bit in its middle, at ``clk_freq`` Hz and ``baud`` bit/s.

    Attributes
    ----------
    rx : In(1)
        The serial line (idle high). It is synchronised here, so it may come straight from a pin.
    o : Out(stream.Signature(UARTByte))
        Received bytes. A UART cannot be paused: when a byte completes while the previous one is
        still waiting, the new one is dropped and the next delivered byte has ``overrun`` set.
    """

    def __init__(self, *, clk_freq, baud):
        super().__init__({
            "rx": In(1, init=1),
            "o": Out(stream.Signature(UARTByte)),
        }, clk_freq=clk_freq, baud=baud)

    def elaborate(self, platform):
        m = Module()
        d = self._divisor

        # Two flip-flops take the asynchronous line into the clock domain.
        line = Signal(init=1)
        m.submodules.rx_sync = FFSynchronizer(self.rx, line, init=1)

        timer = Signal(range(d))
        bits = Signal(range(8))
        shreg = Signal(8)
        lost = Signal()

        with m.If(self.o.valid & self.o.ready):
            m.d.sync += self.o.valid.eq(0)

        with m.If(timer != 0):
            m.d.sync += timer.eq(timer - 1)

        with m.FSM():
            with m.State("Idle"):
                with m.If(~line):
                    # Half a bit from the falling edge is the middle of the start bit.
                    m.d.sync += timer.eq(d // 2 - 1)
                    m.next = "Start"
            with m.State("Start"):
                with m.If(timer == 0):
                    with m.If(line):
                        m.next = "Idle"  # a glitch, not a start bit
                    with m.Else():
                        m.d.sync += [timer.eq(d - 1), bits.eq(0)]
                        m.next = "Data"
            with m.State("Data"):
                with m.If(timer == 0):
                    m.d.sync += [shreg.eq(Cat(shreg[1:], line)),
                                 timer.eq(d - 1), bits.eq(bits + 1)]
                    with m.If(bits == 7):
                        m.next = "Stop"
            with m.State("Stop"):
                with m.If(timer == 0):
                    with m.If(self.o.valid & ~self.o.ready):
                        m.d.sync += lost.eq(1)
                    with m.Else():
                        m.d.sync += [
                            self.o.valid.eq(1),
                            self.o.payload.data.eq(shreg),
                            self.o.payload.framing_error.eq(~line),
                            self.o.payload.overrun.eq(lost),
                            lost.eq(0),
                        ]
                    # After a framing error the line may be held low (a break): wait for it
                    # to go idle rather than reading the low level as further start bits.
                    with m.If(line):
                        m.next = "Idle"
                    with m.Else():
                        m.next = "Wait"
            with m.State("Wait"):
                with m.If(line):
                    m.next = "Idle"

        return m


class UARTTransmitter(_UARTSide):
    """8N1 transmitter at ``clk_freq`` Hz and ``baud`` bit/s.

    Attributes
    ----------
    i : In(stream.Signature(8))
        Bytes to send; one is taken each time the previous stop bit has been sent.
    tx : Out(1)
        The serial line, driven from a flip-flop (idle high).
    """

    def __init__(self, *, clk_freq, baud):
        super().__init__({
            "i": In(stream.Signature(8)),
            "tx": Out(1),
        }, clk_freq=clk_freq, baud=baud)

    def elaborate(self, platform):
        m = Module()
        d = self._divisor

        # Stop bit, 8 data bits LSB first, start bit: shifted out from bit 0.
        shreg = Signal(10, init=1)
        bits = Signal(range(11))
        timer = Signal(range(d))

        # The next byte is taken as the stop bit ends, so back-to-back bytes leave no gap:
        # ``ready`` is ``(bits == 0) | (bits == 1) & (timer == 0)``, kept in a flip-flop set a
        # clock ahead, since the sender's whole state machine hangs on it.
        ready = Signal(init=1)
        m.d.comb += [self.i.ready.eq(ready), self.tx.eq(shreg[0])]

        with m.If(self.i.valid & self.i.ready):
            m.d.sync += [
                shreg.eq(1 << 9 | self.i.payload << 1),
                bits.eq(10),
                timer.eq(d - 1),
                ready.eq(0),
            ]
        with m.Elif(bits != 0):
            with m.If(timer == 0):
                m.d.sync += [shreg.eq(1 << 9 | shreg >> 1), bits.eq(bits - 1), timer.eq(d - 1),
                             ready.eq(bits == 1)]
            with m.Else():
                m.d.sync += [timer.eq(timer - 1), ready.eq((bits == 1) & (timer == 1))]

        return m
