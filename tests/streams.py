"""Stream test helpers shared by the gateware tests: seeded random valid and ready."""

import random

from amaranth.sim import Simulator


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


def run_unit(dut, payloads, count, *, stall=0.0, seed=0, setup=None, cycle_limit=None):
    """Drive ``dut.i`` with ``payloads`` and collect ``count`` payloads of ``dut.o``.

    Returns the received payloads (as ``data.Const`` views for struct layouts).
    """
    rng_in, rng_out = random.Random(seed), random.Random(seed + 1)
    result = []

    async def producer(ctx):
        if setup is not None:
            setup(ctx)
        await stream_put(ctx, dut.i, payloads, rng=rng_in, stall=stall)

    async def consumer(ctx):
        result.extend(await stream_get(ctx, dut.o, count, rng=rng_out, stall=stall))

    sim = Simulator(dut)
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
