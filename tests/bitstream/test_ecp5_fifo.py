"""The ULX3S receive buffer against the standard library's buffered queue, cycle for cycle."""

import random

import pytest
from amaranth.hdl import Module
from amaranth.lib.fifo import SyncFIFOBuffered
from amaranth.sim import Simulator

from harris_fpga.bitstream.ecp5 import ECP5DistributedFIFO


@pytest.mark.parametrize("depth", [2, 3, 5, 16, 17, 18, 40, 256])
def test_distributed_fifo_is_sync_fifo_buffered(depth):
    m = Module()
    m.submodules.dut = dut = ECP5DistributedFIFO(width=8, depth=depth)
    m.submodules.ref = ref = SyncFIFOBuffered(width=8, depth=depth)
    rng = random.Random(depth)

    async def bench(ctx):
        for cycle in range(2_000):
            # Bursts of writes and of reads, so that the queue fills and empties.
            phase = (cycle // (3 * depth)) % 2
            w_en = rng.random() < (0.8 if phase else 0.3)
            r_en = rng.random() < (0.3 if phase else 0.8)
            data = rng.randrange(256)
            for fifo in (dut, ref):
                ctx.set(fifo.w_en, w_en)
                ctx.set(fifo.w_data, data)
                ctx.set(fifo.r_en, r_en)
            seen = [tuple(ctx.get(s) for s in (f.w_rdy, f.r_rdy, f.level))
                    + ((ctx.get(f.r_data),) if ctx.get(f.r_rdy) else ())
                    for f in (dut, ref)]
            assert seen[0] == seen[1], f"cycle {cycle}"
            await ctx.tick()

    sim = Simulator(m)
    sim.add_clock(1e-6)
    sim.add_testbench(bench)
    sim.run()


def test_distributed_fifo_depth():
    with pytest.raises(ValueError, match="Depth must be at least 2, not 1"):
        ECP5DistributedFIFO(width=8, depth=1)
