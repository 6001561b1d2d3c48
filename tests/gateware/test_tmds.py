import itertools
import random

import pytest
from amaranth.sim import Simulator

from harris_fpga.gateware.tmds import TMDSEncoder
from tests.tmds_reference import TOKENS, reference_encode, shortest_paths


def reference_stream(inputs):
    """The symbols for a sequence of ``(de, data, c0, c1)``, the disparity reset in blanking."""
    cnt, out = 0, []
    for de, data, c0, c1 in inputs:
        if de:
            symbol, cnt = reference_encode(data, cnt)
        else:
            symbol, cnt = TOKENS[c1, c0], 0
        out.append(symbol)
    return out


def disparity(symbol):
    return 2 * bin(symbol).count("1") - 10


def running_disparities(inputs, out):
    """The lane's disparity before each symbol, read off the symbols sent since the last
    blanking.
    """
    running, before = 0, []
    for (de, *_), symbol in zip(inputs, out):
        before.append(running)
        running = running + disparity(symbol) if de else 0
    return before


def transitions(symbol, bits):
    return sum(((symbol >> i) ^ (symbol >> (i + 1))) & 1 for i in range(bits - 1))


def run_encoder(inputs):
    """The encoder's symbols for ``inputs``, one per clock, aligned with them."""
    dut = TMDSEncoder()
    out = []

    async def bench(ctx):
        assert ctx.get(dut.symbol) == TOKENS[0, 0]        # after reset
        # The symbol of input k is there after the clock that ends cycle k + latency − 1.
        for k in range(len(inputs) + dut.latency - 1):
            if k < len(inputs):
                de, data, c0, c1 = inputs[k]
                ctx.set(dut.de, de)
                ctx.set(dut.data, data)
                ctx.set(dut.c0, c0)
                ctx.set(dut.c1, c1)
            await ctx.tick()
            if k >= dut.latency - 1:
                out.append(ctx.get(dut.symbol))

    sim = Simulator(dut)
    sim.add_clock(1e-8)
    sim.add_testbench(bench)
    sim.run()
    return out


@pytest.fixture(scope="module")
def every_byte_from_every_disparity():
    """Every byte sent from every reachable disparity, in one data period: before each, the
    shortest byte sequence that takes the lane from where it is to that disparity, so that
    every symbol after the first also shows the disparity the one before left.
    """
    paths = {cnt: shortest_paths(cnt) for cnt in shortest_paths(0)}
    inputs, cases, cnt = [(0, 0, 0, 0)], [], 0
    for start, byte in itertools.product(sorted(paths), range(256)):
        inputs += [(1, b, 0, 0) for b in paths[cnt][start]]
        cases.append((start, byte, len(inputs)))
        inputs.append((1, byte, 0, 0))
        cnt = reference_encode(byte, start)[1]
    return inputs, cases, run_encoder(inputs)


def test_running_disparity_reaches_exactly_minus_8_to_8():
    # The true bound, derived by exhausting the flow chart: every even value in [−8, 8].
    assert sorted(shortest_paths(0)) == list(range(-8, 9, 2))


def test_every_byte_from_every_disparity(every_byte_from_every_disparity):
    inputs, cases, out = every_byte_from_every_disparity
    assert out == reference_stream(inputs)
    before = running_disparities(inputs, out)
    for start, byte, k in cases:
        assert before[k] == start
        assert out[k] == reference_encode(byte, start)[0]


def test_transition_minimisation(every_byte_from_every_disparity):
    # At most 3 transitions among the 8 data bits of every data symbol (XOR where the byte has
    # few ones, XNOR where it has many), so at most 5 over all 10 bits; the control tokens have
    # 7 or 8, which is how a receiver tells them apart.
    inputs, _, out = every_byte_from_every_disparity
    data = [s for s, (de, *_) in zip(out, inputs) if de]
    assert max(transitions(s, 8) for s in data) == 3
    assert max(transitions(s, 10) for s in data) == 5
    assert [transitions(t, 10) for t in TOKENS.values()] == [7, 7, 8, 8]


def test_control_tokens_and_disparity_reset():
    # A heavy byte twice leaves the lane at +2, where a third would be inverted; after each
    # token, the byte goes out as from zero.
    inputs = [(1, 0x01, 0, 0)]
    for c1, c0 in TOKENS:
        inputs += [(0, 0, c0, c1), (1, 0x01, 0, 0), (1, 0x01, 0, 0)]
    out = run_encoder(inputs)
    assert out == reference_stream(inputs)
    assert out[1::3] == list(TOKENS.values())
    # Tokens 10 and 11 are not balanced, and the disparity does not count them.
    assert [disparity(t) for t in TOKENS.values()] == [0, 0, -2, 2]
    assert out[2::3] == [reference_encode(0x01, 0)[0]] * 4
    assert reference_encode(0x01, reference_encode(0x01, 8)[1])[0] != out[2]


@pytest.mark.parametrize("seed", [1, 2])
def test_random_pixels_with_blanking_stay_dc_balanced(seed):
    rng = random.Random(seed)
    inputs = []
    while len(inputs) < 3000:
        # Data periods of 1 to 200 pixels, some of runs of one value, between blanking periods
        # of 1 to 20 symbols of random (c1, c0).
        value = rng.randrange(256) if rng.random() < 0.3 else None
        inputs += [(1, rng.randrange(256) if value is None else value, 0, 0)
                   for _ in range(rng.randint(1, 200))]
        inputs += [(0, 0, rng.randrange(2), rng.randrange(2)) for _ in range(rng.randint(1, 20))]
    out = run_encoder(inputs)
    assert out == reference_stream(inputs)
    assert max(abs(d) for d in running_disparities(inputs, out)) <= 8
