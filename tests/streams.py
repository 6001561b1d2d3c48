"""Stream test helpers shared by the gateware tests: seeded random valid and ready, and a
protocol monitor for every stream port of the unit under test.

The monitor is gateware: :class:`StreamRules` states Amaranth's transfer rules as ``Assert``
statements in the ``sync`` domain, which Amaranth's simulator checks at every clock edge, and the
formal harnesses (``tests/formal``) put the very same statements on their ports, as assertions on
the outputs and assumptions on the inputs. So the rules are written once, and what the simulation
watches is what the proofs prove. Checking at the clock edge sees settled values only, where a
combinational check would also see the simulator's intermediate ones.
"""

import itertools
import random

from amaranth.hdl import Assert, Assume, Elaboratable, Format, Module, Signal, Value
from amaranth.lib import data, stream
from amaranth.sim import Simulator

__all__ = ["StreamRules", "Monitored", "monitored", "monitored_board", "stream_ports",
           "stream_put", "stream_get", "run_unit", "frame_payloads"]


def _framing(payload):
    """The ``eol`` and ``eof`` fields of a payload view, or None where it has no such pair."""
    shape = getattr(payload, "shape", lambda: None)()
    try:
        layout = data.Layout.cast(shape)
    except TypeError:
        return None
    if isinstance(layout, data.StructLayout) and {"eol", "eof"} <= set(dict(layout)):
        return payload.eol, payload.eof
    return None


class StreamRules(Elaboratable):
    """Amaranth's stream rules on one port, checked at every clock edge.

    - Once ``valid`` is high it stays high, with the payload unchanged, until the transfer.
    - Where the payload carries ``eol`` and ``eof`` (a framed stream or :class:`Pixel`), every
      ``eof`` is also an ``eol`` and every line of a frame is as long as its first.

    That ``valid`` never waits on ``ready`` cannot be seen in one trace; the formal checks prove
    it (``tests/formal``).

    Parameters
    ----------
    port : stream.Interface
    name : str
        Named in every message, with the cycle.
    cycle : Value or None
        The cycle count to report; None leaves it out (the formal harnesses, where a counter
        would only add state).
    kind : "assert" or "assume"
        Check the port (its producer is under test) or constrain it (a formal harness's input).
    framing : bool
        Also check the frame markers. The formal harnesses check framing exactly, against the
        frames that went in, and leave this out.
    """

    def __init__(self, port, name, *, cycle=None, kind="assert", framing=True):
        if kind not in ("assert", "assume"):
            raise ValueError(f"Kind must be 'assert' or 'assume', not {kind!r}")
        self.port = port
        self.name = name
        self.cycle = cycle
        self.kind = kind
        self.framing = framing

    def _check(self, m, test, what):
        if self.kind == "assume":
            m.d.sync += Assume(test)
            return
        if self.cycle is None:
            message = Format(f"stream {self.name}: {what}")
        else:
            message = Format(f"stream {self.name}: {what}, at cycle {{}}", self.cycle)
        m.d.sync += Assert(test, message)

    def elaborate(self, platform):
        m = Module()
        port = self.port
        payload = Value.cast(port.payload)
        pending = Signal(name="pending")                # offered and not taken, last cycle
        held = Signal(payload.shape(), name="held")     # what was offered then
        m.d.sync += [pending.eq(port.valid & ~port.ready), held.eq(payload)]
        with m.If(pending):
            self._check(m, port.valid, "valid fell before its transfer")
            self._check(m, payload == held, "payload changed while offered")

        framing = _framing(port.payload) if self.framing else None
        if framing is not None:
            eol, eof = framing
            x = Signal(16, name="x")                    # items of the line so far
            width = Signal(16, name="width")            # length of the frame's first line
            first = Signal(init=1, name="first_line")
            with m.If(port.valid & port.ready):
                self._check(m, ~eof | eol, "eof without eol")
                m.d.sync += x.eq(x + 1)
                with m.If(eol):
                    with m.If(~first):
                        self._check(m, x + 1 == width, "line length differs from the frame's first")
                    m.d.sync += [x.eq(0), width.eq(x + 1), first.eq(eof)]
        return m


def stream_ports(dut):
    """``(name, interface)`` of every stream member of ``dut``'s signature, arrays included."""
    for name, member in dut.signature.members.items():
        if not (member.is_signature and isinstance(member.signature, stream.Signature)):
            continue
        value = getattr(dut, name)
        for index in itertools.product(*(range(n) for n in member.dimensions)):
            port = value
            for k in index:
                port = port[k]
            yield name + "".join(f"[{k}]" for k in index), port


class Monitored(Elaboratable):
    """``dut`` with a :class:`StreamRules` monitor on each of its stream ports.

    Simulate this in place of the unit: the testbench drives and reads the unit's own ports, and
    a broken rule stops the simulation with an ``AssertionError`` naming the port and the cycle.
    """

    def __init__(self, dut, *, ports=None):
        self.dut = dut
        self.ports = list(stream_ports(dut) if ports is None else ports)

    def elaborate(self, platform):
        m = Module()
        m.submodules.dut = self.dut
        cycle = Signal(32, name="monitor_cycle")
        m.d.sync += cycle.eq(cycle + 1)
        for n, (name, port) in enumerate(self.ports):
            m.submodules[f"monitor_{n}"] = StreamRules(port, name, cycle=cycle)
        return m


def monitored(dut, *, ports=None):
    """``Monitored(dut)``: the unit with its stream ports watched (see :class:`Monitored`)."""
    return Monitored(dut, ports=ports)


def monitored_board(board):
    """A :class:`~harris_fpga.serial.top.SerialDetector` with its UART byte streams and the
    detector's pixel and corner streams watched.
    """
    return Monitored(board, ports=[
        ("uart rx", board.receiver.o), ("uart tx", board.transmitter.i),
        ("detector i", board.detector.i), ("detector corners", board.detector.corners),
    ])


async def stream_put(ctx, stream, payloads, *, rng=None, stall=0.0):
    """Send ``payloads`` on ``stream``, with an input bubble before each with chance ``stall``."""
    for payload in payloads:
        while rng is not None and rng.random() < stall:
            ctx.set(stream.valid, 0)
            await ctx.tick()
        ctx.set(stream.payload, payload)
        ctx.set(stream.valid, 1)
        await ctx.tick().until(stream.ready)
    ctx.set(stream.valid, 0)


async def stream_get(ctx, stream, count, *, rng=None, stall=0.0):
    """Receive ``count`` payloads from ``stream``, refusing each cycle with chance ``stall``."""
    received = []
    while len(received) < count:
        ready = rng is None or rng.random() >= stall
        ctx.set(stream.ready, ready)
        _, _, valid, payload = await ctx.tick().sample(stream.valid, stream.payload)
        if valid and ready:
            received.append(payload)
    ctx.set(stream.ready, 0)
    return received


def run_unit(dut, payloads, count, *, stall=0.0, seed=0, setup=None, cycle_limit=None,
             send=None):
    """Drive ``dut.i`` with ``payloads`` and collect ``count`` payloads of ``dut.o``, with every
    stream port of ``dut`` monitored.

    ``send``, an async ``send(ctx, rng)``, replaces the sending of ``payloads`` for a unit
    with more inputs than ``i``; it draws its stalls from ``rng``, the input side's generator.
    Returns the received payloads (as ``data.Const`` views for struct layouts).
    """
    rng_in, rng_out = random.Random(seed), random.Random(seed + 1)
    result = []

    async def producer(ctx):
        if setup is not None:
            setup(ctx)
        if send is not None:
            await send(ctx, rng_in)
        else:
            await stream_put(ctx, dut.i, payloads, rng=rng_in, stall=stall)

    async def consumer(ctx):
        result.extend(await stream_get(ctx, dut.o, count, rng=rng_out, stall=stall))

    sim = Simulator(monitored(dut))
    sim.add_clock(1e-8)
    sim.add_testbench(producer, background=True)
    sim.add_testbench(consumer)
    if cycle_limit is not None:
        sim.run_until(cycle_limit * 1e-8)
    else:
        sim.run()
    return result


def frame_payloads(values, *, key="value"):
    """Framed payload dicts of a 2-D array of values, with eol and eof markers."""
    h = len(values)
    out = []
    for y, row in enumerate(values):
        for x, v in enumerate(row):
            last = x == len(row) - 1
            out.append({key: v, "eol": last, "eof": last and y == h - 1})
    return out
