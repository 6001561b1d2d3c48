import dataclasses

import numpy as np
import pytest
from amaranth.hdl import Module
from amaranth.sim import Simulator

from harris_fpga.dvi import (clock_alignment, decode, decode_symbols, frames, symbols,
                             timing_errors, token_alignment)
from harris_fpga.gateware.tmds import TMDSEncoder
from harris_fpga.gateware.video_timing import VideoTimingGenerator
from harris_fpga.video_modes import MODES
from tests.tmds_reference import TOKENS, reachable_codes

# Data symbols worked out by hand from DVI 1.0's encoding rules, for the running disparity
# before them: 0, positive or negative. Codes are written q_out[9] first.
HAND_CODED = [
    # 0x00: 0 ones, so XOR: q_m = 0000_0000, bit 8 = 1; 0 ones against 8 zeros.
    #   zero: sent as is, bit 9 = ~bit 8 = 0.         positive: not heavy in ones, as is.
    #   negative: heavy in zeros, inverted: 1111_1111, bit 9 = 1.
    (0x00, 0, 0b01_0000_0000), (0x00, +2, 0b01_0000_0000), (0x00, -2, 0b11_1111_1111),
    # 0xFF: 8 ones, so XNOR: q_m = 1111_1111 (each XNOR of two ones is one), bit 8 = 0.
    #   zero: bit 8 = 0 means inverted, 0000_0000, bit 9 = 1.
    #   positive: heavy in ones, inverted.   negative: as is, bit 9 = 0.
    (0xFF, 0, 0b10_0000_0000), (0xFF, +2, 0b10_0000_0000), (0xFF, -2, 0b00_1111_1111),
    # 0x01: 1 one, so XOR: q_m = 1111_1111 (bit 0 = 1 carried up), bit 8 = 1.
    #   zero: as is.   positive: heavy in ones, inverted, bit 9 = 1.   negative: as is.
    (0x01, 0, 0b01_1111_1111), (0x01, +2, 0b11_0000_0000), (0x01, -2, 0b01_1111_1111),
    # 0x10: 1 one, XOR: bits 0-3 stay 0, bit 4 turns the chain to 1: q_m = 1111_0000,
    # bit 8 = 1; four ones, balanced, so sent as is whatever the disparity.
    (0x10, 0, 0b01_1111_0000), (0x10, +2, 0b01_1111_0000), (0x10, -2, 0b01_1111_0000),
    # 0x55 = 0101_0101: 4 ones and bit 0 = 1, so XOR: q_m bits 0..7 = 1,1,0,0,1,1,0,0,
    # q_m = 0011_0011, bit 8 = 1; balanced, as is.
    (0x55, 0, 0b01_0011_0011), (0x55, -2, 0b01_0011_0011),
    # 0xAA = 1010_1010: 4 ones and bit 0 = 0, so XNOR: q_m bits 0..7 = 0,0,1,1,0,0,1,1,
    # q_m = 1100_1100, bit 8 = 0; balanced, so bit 8 = 0 inverts it: 0011_0011, bit 9 = 1.
    (0xAA, 0, 0b10_0011_0011), (0xAA, +2, 0b10_0011_0011),
]


def serialise(words):
    """Symbols as the wire carries them: bit 0 of each first."""
    words = np.asarray(words)
    return ((words[:, None] >> np.arange(10)) & 1).ravel()


def test_control_tokens():
    got = decode_symbols(list(TOKENS.values()))
    assert got.control.all() and got.valid.all()
    assert list(zip(got.c1.tolist(), got.c0.tolist())) == list(TOKENS)


def test_hand_coded_data_symbols():
    got = decode_symbols([code for _, _, code in HAND_CODED])
    assert got.data.tolist() == [byte for byte, _, _ in HAND_CODED]
    assert got.valid.all() and not got.control.any()


def test_valid_words_are_exactly_those_an_encoder_sends():
    # The decoder's rule against the flow chart run for every byte from every disparity: the
    # 460 data symbols, each decoding to its byte, and nothing else but the tokens.
    sent = reachable_codes()
    got = decode_symbols(np.arange(1024))
    valid = set(np.flatnonzero(got.valid & ~got.control).tolist())
    assert valid == sent and len(sent) == 460
    assert set(np.flatnonzero(got.control).tolist()) == set(TOKENS.values())
    assert {code for _, _, code in HAND_CODED} <= sent
    # A balanced word inverted (0x11 chains to the balanced 0000_1111), never sent.
    assert not decode_symbols([0b11_1111_0000]).valid[0]


def test_bit_order():
    # The control token for (0, 0), 0b1101010100, goes out 0,0,1,0,1,0,1,0,1,1.
    assert symbols([0, 0, 1, 0, 1, 0, 1, 0, 1, 1], 0).tolist() == [0b1101010100]
    assert serialise([0b1101010100]).tolist() == [0, 0, 1, 0, 1, 0, 1, 0, 1, 1]


@pytest.mark.parametrize("token", list(TOKENS.values()))
def test_a_run_of_one_token_aligns_only_at_its_boundaries(token):
    bits = serialise([token] * 20)
    assert [np.isin(symbols(bits, k), list(TOKENS.values())).sum() for k in range(10)] == \
        [20] + [0] * 9
    for offset in (3, 9):
        assert token_alignment(np.concatenate([np.ones(offset, int), bits])) == offset


@pytest.mark.parametrize("offset", [0, 4, 9])
def test_clock_alignment(offset):
    bits = np.concatenate([np.zeros(offset, int), serialise([0b0000011111] * 6)])
    assert clock_alignment(bits) == offset
    with pytest.raises(ValueError, match="shows its word 0b0000011111 at no alignment"):
        clock_alignment(serialise([0b0000111111] * 6))


def transmit(mode, images):
    """The three lanes' symbols of a timing generator and three TMDS encoders, one frame of
    ``images`` after another, each pixel's colour set from the generator's x and y.
    """
    m = Module()
    m.submodules.timing = timing = VideoTimingGenerator(mode)
    lanes = [TMDSEncoder() for _ in range(3)]
    for k, lane in enumerate(lanes):
        m.submodules[f"lane{k}"] = lane
        m.d.comb += lane.de.eq(timing.o.de)
    m.d.comb += [lanes[0].c0.eq(timing.o.hsync), lanes[0].c1.eq(timing.o.vsync)]
    cycles = len(images) * mode.frame_cycles
    out = []

    async def bench(ctx):
        # The symbol of cycle c is there after the clock that ends cycle c + latency − 1.
        for cycle in range(cycles + lanes[0].latency - 1):
            o = ctx.get(timing.o)
            if o.de and cycle < cycles:
                pixel = images[cycle // mode.frame_cycles][o.y, o.x]
                for lane, colour in zip(lanes, pixel[::-1]):    # blue, green, red
                    ctx.set(lane.data, int(colour))
            await ctx.tick()
            out.append([ctx.get(lane.symbol) for lane in lanes])

    sim = Simulator(m)
    sim.add_clock(1e-8)
    sim.add_testbench(bench)
    sim.run()
    return np.array(out[lanes[0].latency - 1:]).T


NEGATIVE = dataclasses.replace(MODES["test"], h_positive=False, v_positive=False)


@pytest.fixture(scope="module", params=["test", "negative syncs"])
def capture(request):
    """Three frames of random pixels through the gateware, serialised, the capture starting
    seven bits into the first symbol, with the clock lane beside them.
    """
    mode = MODES["test"] if request.param == "test" else NEGATIVE
    rng = np.random.default_rng(5)
    images = rng.integers(0, 256, (3, mode.height, mode.width, 3), dtype=np.uint8)
    words = transmit(mode, images)
    lanes = [serialise(w)[7:] for w in words]
    clock = serialise([0b0000011111] * len(words[0]))[7:]
    return mode, images, lanes, clock


@pytest.mark.parametrize("with_clock", [False, True])
def test_end_to_end(capture, with_clock):
    mode, images, lanes, clock = capture
    got = decode(lanes, clock if with_clock else None)
    assert got.offset == 3
    assert not got.invalid.any()
    # The first frame's first symbol is cut; the last two are whole, between vsync pulses.
    out = frames(got)
    assert len(out) == 2
    for image, want in zip(out, images[1:]):
        np.testing.assert_array_equal(image, want)
    assert timing_errors(got, mode) == []


def test_timing_errors_name_what_differs(capture):
    mode, _, lanes, _ = capture
    got = decode(lanes)
    inverted = dataclasses.replace(got, hsync=1 - got.hsync)
    errors = timing_errors(inverted, mode)
    assert any(e.startswith("hsync is active") for e in errors)
    assert any(e.startswith("hsync differs") for e in errors)

    # One pixel lost in the middle of an active line of the second frame.
    k = np.flatnonzero(got.de)[(mode.height + 5) * mode.width + 7]
    short = dataclasses.replace(got, **{name: np.delete(getattr(got, name), k, axis=0)
                                        for name in ("de", "hsync", "vsync", "rgb", "invalid")})
    errors = timing_errors(short, mode)
    assert f"active runs of [{mode.width - 1}, {mode.width}] pixels; " \
        f"{mode.name}'s lines have {mode.width}" in errors
    assert f"hsync pulses [{mode.h_total - 1}, {mode.h_total}] pixels apart; " \
        f"{mode.name}'s lines are {mode.h_total}" in errors
    with pytest.raises(ValueError, match=rf"lines differ in length: \[{mode.width - 1}, "):
        frames(short)

    # The sync a pixel later than the capture's.
    later = dataclasses.replace(mode, h_front=mode.h_front + 1, h_back=mode.h_back - 1)
    errors = timing_errors(got, later)
    assert [e.split()[:2] for e in errors] == [["hsync", "differs"], ["vsync", "differs"]]
    # The frame a line taller.
    taller = dataclasses.replace(mode, height=mode.height + 1, v_back=mode.v_back - 1)
    assert any(e.startswith("de differs") for e in timing_errors(got, taller))
    with pytest.raises(TypeError, match="Mode must be a VideoMode, not 'test'"):
        timing_errors(got, "test")


def test_invalid_symbols_are_flagged(capture):
    mode, _, lanes, _ = capture
    k = 3 * mode.h_total + 5                 # an active pixel of the fourth line
    bad = [lane.copy() for lane in lanes]
    bad[1][3 + 10 * k:][:10] = serialise([0b11_1111_0000])       # a balanced word inverted
    bad[2][3 + 10 * (k + 1):][:10] = serialise([TOKENS[0, 0]])    # a token amid data
    got = decode(bad)
    assert np.flatnonzero(got.invalid).tolist() == [k, k + 1]


def test_decode_rejects_bad_captures(capture):
    _, _, lanes, clock = capture
    with pytest.raises(ValueError, match="DVI has three data lanes, not 2"):
        decode(lanes[:2])
    with pytest.raises(ValueError, match="one-dimensional array of 0 and 1"):
        decode([lanes[0], lanes[1], lanes[2] * 2])
    with pytest.raises(ValueError, match=r"Lane 2's control tokens align at bit 4, "
                                         r"the symbols at bit 3: the lanes are skewed"):
        decode([lanes[0], lanes[1], lanes[2][9:]])
    with pytest.raises(ValueError, match="Lane 2 holds no control token"):
        decode([lanes[0], lanes[1], np.zeros_like(lanes[2])])
    with pytest.raises(ValueError, match="at no alignment"):
        decode(lanes, np.zeros_like(clock))
