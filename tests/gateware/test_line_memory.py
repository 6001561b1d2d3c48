import numpy as np
import pytest
from amaranth.sim import Simulator

from harris_fpga.gateware.line_memory import LineMemory, RegisteredInputs


@pytest.mark.parametrize("registered", [False, True])
@pytest.mark.parametrize("latency", [1, 2, 3])
def test_reads_latency_clocks_later_and_holds(latency, registered):
    rng = np.random.default_rng(latency)
    depth = 5
    dut = LineMemory(8, depth, latency=latency)
    if registered:
        dut = RegisteredInputs(dut)
        assert dut.latency == latency + 1
    mem = [0] * depth
    seen = []

    async def bench(ctx):
        pending = []
        waiting = None          # with registered inputs, the address not yet read
        for _ in range(300):
            w_addr, r_addr = (int(a) for a in rng.integers(depth, size=2))
            # A read of the word written in the same clock is left undefined; registered,
            # the read is made at the next enabled clock, and the write a clock later.
            we = bool(rng.integers(2)) and w_addr not in (r_addr, waiting)
            en = bool(rng.random() < 0.7)
            data = int(rng.integers(256))
            for port, value in (("w_addr", w_addr), ("w_data", data), ("we", we),
                                ("r_addr", r_addr), ("en", en)):
                ctx.set(getattr(dut, port), value)
            await ctx.tick()
            if en:
                pending = (pending + [mem[r_addr]])[-dut.latency:]
                waiting = r_addr if registered else None
            if we:
                mem[w_addr] = data
            if len(pending) == dut.latency:
                seen.append((ctx.get(dut.r_data), pending[0]))

    sim = Simulator(dut)
    sim.add_clock(1e-6)
    sim.add_testbench(bench)
    sim.run()
    assert len(seen) > 150 and all(got == want for got, want in seen)


@pytest.mark.parametrize("kwargs, error, message", [
    (dict(depth=0), ValueError, "Depth must be a positive integer, not 0"),
    (dict(depth=4.0), TypeError, "Depth must be an integer, not 4.0"),
    (dict(depth=4, latency=0), ValueError, "Latency must be a positive integer, not 0"),
    (dict(depth=4, latency="2"), TypeError, "Latency must be an integer, not '2'"),
])
def test_init_wrong(kwargs, error, message):
    with pytest.raises(error, match=message):
        LineMemory(8, **kwargs)


def test_init_wrong_shape():
    with pytest.raises(TypeError, match="Shape must be a shape-castable object, not None"):
        LineMemory(None, 4)


def test_registered_inputs_wrong_inner():
    with pytest.raises(TypeError, match="Inner memory must be a LineMemory, not 4"):
        RegisteredInputs(4)
