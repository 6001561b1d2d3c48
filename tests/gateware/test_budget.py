from functools import partial

import numpy as np
import pytest
from amaranth.sim import Simulator

from harris_fpga import fixedpoint as fx, model
from harris_fpga.gateware.budget import CornerBudget
from harris_fpga.gateware.fabric import Fabric
from harris_fpga.gateware.line_memory import LineMemory
from tests.streams import run_unit, stream_get, stream_put


def run(frames, stall=0.0, seed=0, latency=1):
    """Each frame: (request target, fallback threshold, corner scores). Returns the
    thresholds answered and the records passed on.
    """
    dut = CornerBudget(fabric=Fabric(line_memory=partial(LineMemory, latency=latency)))
    answers = []
    total = sum(len(scores) + 1 for _, _, scores in frames)

    async def send(ctx, rng):
        for target, threshold, scores in frames:
            await stream_put(ctx, dut.request, [{"target": target, "threshold": threshold}],
                             rng=rng, stall=stall)
            answers.append((await stream_get(ctx, dut.next, 1, rng=rng, stall=stall))[0])
            records = [{"x": k, "y": 1, "score": int(s), "corner": 1, "eof": 0}
                       for k, s in enumerate(scores)]
            records.append({"x": 9, "y": 9, "score": 0, "corner": 0, "eof": 1})
            await stream_put(ctx, dut.i, records, rng=rng, stall=stall)

    passed = run_unit(dut, None, total, stall=stall, seed=seed, send=send)
    return answers, passed


def expected(frames):
    want, prev = [], None
    for target, threshold, scores in frames:
        if prev is None or target == 0:
            t = threshold
        else:
            t = model.budget_threshold(prev[1], prev[0], target)
        want.append(t)
        prev = (t, np.asarray(scores, dtype=np.int64))
    return want


@pytest.mark.parametrize("latency", [1, 2, 3])
def test_rule_against_model(latency):
    rng = np.random.default_rng(2)
    big = 2 ** 31 - 1
    frames = [
        (50, 7, rng.integers(1, 10 ** 6, 300)),         # first frame: its own threshold
        (50, 0, rng.integers(1, 10 ** 6, 40)),          # picked from 300 corners
        (50, 0, rng.integers(1, 10 ** 9, 10)),          # short of the target: lower
        (100, 0, []),                                   # short, ten corners before
        (100, 0, rng.integers(1, 5, 20)),               # no corner before: to 0
        (0, 123, rng.integers(1, big, 70)),             # budget off: the port's threshold
        (65535, 0, np.full(30, big)),                   # the largest target and scores
        (1, 0, np.full(5, 1)),
        (3, 0, []),
    ]
    answers, passed = run(frames, stall=0.3, latency=latency)
    assert answers == expected(frames)
    want = [(int(s), 1, 0) for _, _, scores in frames for s in list(scores) + [None]
            if s is not None]
    got = [(r.score, r.corner, r.eof) for r in passed if not r.eof]
    assert got == want and sum(r.eof for r in passed) == len(frames)


@pytest.mark.parametrize("latency", [1, 2, 3])
@pytest.mark.parametrize("stall", [0.0, 0.5])
def test_back_to_back_corners_of_one_bin_are_all_counted(stall, latency):
    # Equal scores a clock apart: each reads the count its predecessor is writing.
    score = fx.hist_floor(100)
    frames = [(0, 0, np.full(70, score)), (70, 0, np.full(5, score)), (71, 0, [])]
    answers, _ = run(frames, stall=stall, seed=4, latency=latency)
    assert answers == expected(frames)
    assert answers[1] == score - 1 and answers[2] < score - 1


@pytest.mark.parametrize("latency", [1, 2])
def test_an_answer_takes_the_stated_clocks(latency):
    # The detector's frame gate counts on it: a frame's first pixel reaches the thresholding
    # unit after the pipeline's latency, and waits there for whatever the scan takes longer.
    # The scan reads every bin from the top, HIST_BINS - 1 reads after the first, and then
    # the rule; the first request after reset has no bins to read.
    dut = CornerBudget(fabric=Fabric(line_memory=partial(LineMemory, latency=latency)))
    clocks = []

    async def ask(ctx, target):
        ctx.set(dut.request.payload, {"target": target, "threshold": 5})
        ctx.set(dut.request.valid, 1)
        await ctx.tick().until(dut.request.ready)
        ctx.set(dut.request.valid, 0)
        count = 1
        while not ctx.get(dut.next.valid):
            await ctx.tick()
            count += 1
        clocks.append(count)
        await ctx.tick()

    async def tb(ctx):
        ctx.set(dut.next.ready, 1)
        ctx.set(dut.o.ready, 1)
        await ask(ctx, 2)
        records = [{"x": k, "y": 1, "score": 1000 * k, "corner": 1, "eof": 0}
                   for k in range(1, 4)]
        await stream_put(ctx, dut.i, records + [{"x": 9, "y": 9, "eof": 1}])
        await ask(ctx, 2)

    sim = Simulator(dut)
    sim.add_clock(1e-8)
    sim.add_testbench(tb)
    sim.run()
    assert clocks == [1, dut.answer_latency] == [1, fx.HIST_BINS + latency + 9]
