import random

import pytest
from amaranth.hdl import unsigned
from amaranth.sim import Simulator

from harris_fpga.gateware.fork import StreamFork
from tests.streams import stream_get, stream_put


def test_every_output_gets_every_item_once_under_random_stalls():
    dut = StreamFork(unsigned(8), count=3)
    items = list(range(200)) + [255, 0]
    got = [[] for _ in range(3)]

    async def producer(ctx):
        await stream_put(ctx, dut.i, items, rng=random.Random(1), stall=0.3)

    def consumer(k):
        async def run(ctx):
            got[k].extend(await stream_get(ctx, dut.o[k], len(items),
                                           rng=random.Random(10 + k), stall=0.5))
        return run

    sim = Simulator(dut)
    sim.add_clock(1e-8)
    sim.add_testbench(producer, background=True)
    for k in range(3):
        sim.add_testbench(consumer(k))
    sim.run()
    assert got == [items] * 3


def test_init_wrong_count():
    with pytest.raises(ValueError, match="Output count must be an integer of at least 2"):
        StreamFork(unsigned(8), count=1)
