"""The serial link in Amaranth's simulator: a host that drives and reads the UART lines bit by bit.

The board top, :class:`~harris_fpga.serial.top.SerialDetector`, is simulated whole: the host
side here toggles its ``rx`` line with start, data and stop bits and decodes its ``tx`` line the
same way, so the simulation covers the UART, the parser, the detector and the serializer.

The simulated clock is :data:`SIM_CLK_FREQ` with the UART at :data:`SIM_BAUD`: two clock cycles
per bit, the fewest the receiver accepts, because the simulator's speed is what limits a run.
Times measured in simulated seconds are therefore those of a real 3 Mbaud link whose detector
runs at 6 MHz; the link, not the detector, sets the frame rate either way.
"""

import time

from amaranth.sim import Simulator

from ..serial.top import SerialDetector
from ..wire import HEADER
from .protocol import HEADER_SIZE, SYNC, RecordDecoder, crc16

__all__ = ["SIM_CLK_FREQ", "SIM_BAUD", "uart_write", "uart_reader", "quiet_patience",
           "SimulatedLink"]

SIM_CLK_FREQ = 6_000_000
SIM_BAUD = 3_000_000


async def uart_write(ctx, line, data, divisor, *, bit_cycles=None, stop_bit=1):
    """Send ``data`` on ``line`` as 8N1 frames, one bit every ``divisor`` clock cycles.

    Parameters
    ----------
    bit_cycles : callable or None
        ``bit_cycles(k)`` gives the clock cycle at which the k-th bit edge of a byte falls,
        for testing a sender whose rate differs from the receiver's; by default ``k·divisor``.
    stop_bit : int
        Level of the stop bit (0 makes a framing error).

    Returns
    -------
    int
        Clock cycles spent.
    """
    edges = bit_cycles or (lambda k: k * divisor)
    cycles = 0
    for byte in data:
        bits = [0] + [(byte >> i) & 1 for i in range(8)] + [stop_bit]
        for k, bit in enumerate(bits):
            ctx.set(line, bit)
            n = max(1, edges(k + 1) - edges(k))
            await ctx.tick().repeat(n)
            cycles += n
        if stop_bit == 0:
            ctx.set(line, 1)
            await ctx.tick().repeat(divisor)
            cycles += divisor
    return cycles


def uart_reader(line, divisor, sink):
    """A testbench that decodes 8N1 bytes from ``line`` forever, appending them to ``sink``.

    Add it with ``background=True``: it samples each bit in its middle, as a receiver would.
    """
    async def testbench(ctx):
        while True:
            await ctx.negedge(line)
            await ctx.tick().repeat(max(1, divisor // 2))
            byte = 0
            for i in range(8):
                await ctx.tick().repeat(divisor)
                byte |= ctx.get(line) << i
            await ctx.tick().repeat(divisor)
            if ctx.get(line):
                sink.append(byte)
    return testbench


def _largest_frame(chunks, max_width):
    """Pixels of the largest frame the board can have taken from ``chunks``.

    Only a header the board accepts counts (its CRC matches and its width fits the board): bytes
    that merely look like a sync word do not start a frame, and must not make the host wait
    for one.
    """
    largest = 0
    for chunk in chunks:
        if isinstance(chunk, int):
            continue
        at = chunk.find(SYNC)
        while 0 <= at <= len(chunk) - HEADER_SIZE:
            header = HEADER.struct.unpack_from(chunk, at)
            width, height, crc = header[1], header[2], header[-1]
            covered = chunk[at + len(SYNC):at + HEADER.offset("crc")]
            if crc == crc16(covered) and 1 <= width <= max_width and height >= 1:
                largest = max(largest, width * height)
            at = chunk.find(SYNC, at + 1)
    return largest


def quiet_patience(board, chunks, *, whole=False):
    """Clock cycles the board's ``tx`` line can stay quiet, once ``chunks`` are sent, before
    no more records can come: the idle timeout, padding the largest frame announced, the
    detector's latency, and a record in flight. ``whole``: the chunks are whole frames, so
    none waits for the idle timeout to be padded, and only the latency and a record count.
    """
    padding = 0 if whole else board.idle_cycles + _largest_frame(chunks, board.config.max_width)
    return padding + 8 * board.config.max_width + 200 * board.divisor


class SimulatedLink:
    """Runs byte streams through a simulated :class:`SerialDetector` and decodes the replies.

    Parameters
    ----------
    config : HarrisConfig
        The detector's elaboration parameters.
    idle_timeout : float
        Simulated seconds of silence that end a frame early (see :class:`SerialDetector`).
    wrap : callable or None
        ``wrap(board)`` gives what to simulate in the board top's place, e.g. the board with
        protocol monitors around it (the tests do this).

    Attributes
    ----------
    wall_s : float
        Wall-clock seconds of the last :meth:`run`.
    error : bool
        The board's error output at the end of the last :meth:`run`.
    """

    def __init__(self, config, *, idle_timeout=1e-3, wrap=None):
        self.dut = SerialDetector(config=config, clk_freq=SIM_CLK_FREQ, baud=SIM_BAUD,
                                  idle_timeout=idle_timeout)
        self._wrap = wrap

    def run(self, chunks, *, frames, progress=None):
        """Send the chunks in order, then wait until ``frames`` end records have come back, or
        until the board has been silent for longer than a frame can take to finish.

        Parameters
        ----------
        chunks : list[bytes or int]
            Bytes to write back to back, or a number of clock cycles to leave the line idle.
        frames : int
            End records to wait for.
        progress : callable or None
            ``progress(bytes_sent)`` is called every 64 bytes sent.

        Returns
        -------
        tuple[list[harris_fpga.link.protocol.Frame], int, bytes]
            The decoded frames, the clock cycles the run took, and the raw bytes received.
        """
        dut = self.dut
        divisor = dut.divisor
        received = []
        decoder = RecordDecoder()
        decoded = []
        state = {"cycles": 0}

        async def host(ctx):
            ctx.set(dut.rx, 1)
            await ctx.tick().repeat(4 * divisor)
            cycles = 4 * divisor
            sent = 0
            for chunk in chunks:
                if isinstance(chunk, int):
                    await ctx.tick().repeat(chunk)
                    cycles += chunk
                    continue
                for offset in range(0, len(chunk), 64):
                    piece = chunk[offset:offset + 64]
                    cycles += await uart_write(ctx, dut.rx, piece, divisor)
                    sent += len(piece)
                    if progress is not None:
                        progress(sent)
            patience = quiet_patience(dut, chunks)
            consumed = quiet = 0
            while len(decoded) < frames and quiet < patience:
                await ctx.tick().repeat(10 * divisor)
                cycles += 10 * divisor
                quiet = quiet + 10 * divisor if len(received) == consumed else 0
                decoded.extend(decoder.feed(bytes(received[consumed:])))
                consumed = len(received)
            state["cycles"] = cycles
            state["error"] = ctx.get(dut.error)

        sim = Simulator(dut if self._wrap is None else self._wrap(dut))
        sim.add_clock(1 / SIM_CLK_FREQ)
        sim.add_testbench(host)
        sim.add_testbench(uart_reader(dut.tx, divisor, received), background=True)
        start = time.perf_counter()
        sim.run()
        self.wall_s = time.perf_counter() - start
        self.error = bool(state["error"])
        return decoded, state["cycles"], bytes(received)
