from dataclasses import replace

import numpy as np
import pytest
from amaranth.sim import Simulator
from skimage import data

from harris_fpga import HarrisConfig
from harris_fpga.boards.fabrics import ICE40_UP5K
from harris_fpga.gateware.fabric import Fabric
from harris_fpga.link.protocol import (RecordDecoder, StartRecord, encode_frame, encode_header,
                                       pixel_crc)
from harris_fpga.link.simlink import SimulatedLink, uart_reader, uart_write
from harris_fpga.model import corner_records, harris_stages, harris_sequence, primed_threshold
from harris_fpga.serial.serializer import board_fields
from harris_fpga.serial.top import SerialDetector
from harris_fpga.wire import CORNER, END, HEADER, START, STATUS_FRAMING, STATUS_TIMEOUT
from tests.streams import monitored_board

CONFIG = HarrisConfig(max_width=24, gaussian=3)


def _crop(y, x, h=16, w=20):
    return np.ascontiguousarray(data.camera()[y:y + h, x:x + w])


def _model_corners(gray, config, threshold=0):
    config = replace(config, threshold=threshold)
    return corner_records(harris_stages(gray, config), config)


def _assert_exact(frame, gray, config, threshold=0, expected=None):
    assert frame.problems(pixel_crc(gray)) == []
    assert frame.start == StartRecord(gray.shape[1], gray.shape[0], **board_fields(config))
    expected = _model_corners(gray, config, threshold) if expected is None else expected
    assert len(expected) > 0
    np.testing.assert_array_equal(frame.corners, expected)
    assert frame.threshold == threshold


# The whole board top, UART bit level included.

def test_link_corners_equal_the_model():
    gray = _crop(100, 200)
    link = SimulatedLink(CONFIG, wrap=monitored_board)
    frames, _cycles, _ = link.run([encode_frame(gray, 0)], frames=1)
    assert len(frames) == 1
    _assert_exact(frames[0], gray, CONFIG)
    assert not link.error


def test_link_5x5_window():
    config = HarrisConfig(max_width=20, gaussian=5)
    gray = _crop(300, 260, h=14)
    link = SimulatedLink(config, wrap=monitored_board)
    frames, _, _ = link.run([encode_frame(gray, 0)], frames=1)
    _assert_exact(frames[0], gray, config)


def test_link_selection_subpixel_and_a_budget_change():
    # The ULX3S build's units, two frames back to back with the budget changing between them.
    config = HarrisConfig(max_width=24, gaussian=3, cell=8, per_cell=2, subpixel=True,
                          budget_unit=True)
    a, b = _crop(120, 180), _crop(200, 100)
    start = primed_threshold(a, config.at(budget=10))
    runs = [(a, config.at(budget=10, threshold=start)), (b, config.at(budget=6)),
            (a, config.at(all_maxima=True, threshold=500))]
    sent = b"".join(encode_frame(g, c.threshold, c.budget, c.all_maxima) for g, c in runs)
    frames, _, _ = SimulatedLink(config).run([sent], frames=3)
    for frame, (gray, _), want in zip(frames, runs, harris_sequence(runs)):
        _assert_exact(frame, gray, config, threshold=want["threshold"],
                      expected=want["corners"])
    assert frames[1].threshold != frames[0].threshold
    assert np.any(frames[0].corners[:, 3:] != 0)


def test_link_two_frames_back_to_back_with_new_sizes_and_thresholds():
    a, b, tiny = _crop(120, 180), _crop(40, 60, h=10, w=24), _crop(0, 0, h=2, w=2)
    frames, _, _ = SimulatedLink(CONFIG, wrap=monitored_board).run(
        [encode_frame(a, 0) + encode_frame(b, 20_000) + encode_frame(tiny, 0)], frames=3)
    _assert_exact(frames[0], a, CONFIG)
    _assert_exact(frames[1], b, CONFIG, threshold=20_000)
    assert frames[2].problems(pixel_crc(tiny)) == [] and frames[2].start.width == 2


def test_link_single_line_column_and_pixel_frames():
    # The parser's end-of-line and end-of-frame lookahead at its smallest sizes.
    grays = [_crop(50, 50, h=1, w=7), _crop(50, 50, h=6, w=1), _crop(50, 50, h=1, w=1)]
    link = SimulatedLink(CONFIG, wrap=monitored_board)
    frames, _, _ = link.run([b"".join(encode_frame(g, 0) for g in grays)],
                                             frames=3)
    assert len(frames) == 3
    for frame, gray in zip(frames, grays):
        assert frame.problems(pixel_crc(gray)) == []
        assert (frame.start.width, frame.start.height) == (gray.shape[1], gray.shape[0])
        np.testing.assert_array_equal(frame.corners, _model_corners(gray, CONFIG))


def test_corrupted_pixel_byte_spoils_only_its_own_frame():
    bad, good = _crop(100, 200), _crop(200, 100)
    sent = bytearray(encode_frame(bad, 0))
    sent[HEADER.size + 150] ^= 0x5A
    link = SimulatedLink(CONFIG, wrap=monitored_board)
    frames, _, _ = link.run([bytes(sent) + encode_frame(good, 0)], frames=2)
    assert frames[0].problems(pixel_crc(bad)) == [
        "the pixels the board received differ from those sent"]
    _assert_exact(frames[1], good, CONFIG)


def test_lost_pixel_byte_costs_the_next_header_then_resyncs():
    # The short frame eats the next header's first byte, so the board hunts through that
    # frame's pixels and locks onto the third header.
    short, eaten, good = _crop(100, 200), _crop(10, 10), _crop(200, 100)
    sent = bytearray(encode_frame(short, 0))
    del sent[HEADER.size + 77]
    link = SimulatedLink(CONFIG, wrap=monitored_board)
    frames, _, _ = link.run([bytes(sent) + encode_frame(eaten, 0) + encode_frame(good, 0)],
                            frames=2)
    assert frames[0].problems(pixel_crc(short))
    _assert_exact(frames[1], good, CONFIG)
    assert not link.error


def test_frame_that_stops_is_padded_reported_and_does_not_wedge():
    cut, good = _crop(100, 200), _crop(200, 100)
    link = SimulatedLink(CONFIG, idle_timeout=200 / 6e6, wrap=monitored_board)
    frames, _, _ = link.run([encode_frame(cut, 0)[:HEADER.size + 100], 400], frames=1)
    assert frames[0].status == STATUS_TIMEOUT
    padded = cut.copy()
    padded.ravel()[100:] = 0
    assert frames[0].pixel_crc == pixel_crc(padded)
    assert link.error
    frames, _, _ = link.run([encode_frame(cut, 0)[:HEADER.size + 100], 400,
                             encode_frame(good, 0)],
                            frames=2)
    _assert_exact(frames[1], good, CONFIG)
    assert not link.error


@pytest.mark.parametrize("pause", [0, 400])
def test_partial_header_costs_at_most_itself(pause):
    # The first frame's header is cut short: with a pause after it the board gives it up on
    # the idle timeout; without one it takes the next header's first bytes, fails its check
    # and is hunted through again. Either way the next two frames come back whole.
    cut, b, c = _crop(100, 200, 6, 8), _crop(40, 60, 6, 8), _crop(200, 100, 5, 7)
    head = encode_frame(cut, 0)[:8]
    rest = encode_frame(b, 0) + encode_frame(c, 0)
    link = SimulatedLink(CONFIG, idle_timeout=200 / 6e6, wrap=monitored_board)
    frames, _, _ = link.run([head, pause, rest] if pause else [head + rest], frames=2)
    assert len(frames) == 2
    for frame, gray in zip(frames, (b, c)):
        assert frame.problems(pixel_crc(gray)) == []
        assert (frame.start.width, frame.start.height) == (gray.shape[1], gray.shape[0])
        np.testing.assert_array_equal(frame.corners, _model_corners(gray, CONFIG))


@pytest.mark.parametrize("damage", ["crc", "width", "sync"])
def test_bad_header_is_ignored(damage):
    dropped, good = _crop(100, 200), _crop(200, 100)
    sent = bytearray(encode_frame(dropped, 0))
    if damage == "crc":
        sent[HEADER.offset("crc")] ^= 1
    elif damage == "width":
        sent[:HEADER.size] = encode_header(CONFIG.max_width + 1, 16, 0)
    else:
        sent[2] = 0
    link = SimulatedLink(CONFIG, wrap=monitored_board)
    frames, _, _ = link.run([bytes(sent) + encode_frame(good, 0)], frames=1)
    assert len(frames) == 1
    _assert_exact(frames[0], good, CONFIG)


def test_framing_error_is_reported():
    gray = _crop(0, 0, h=4, w=6)
    dut = SerialDetector(config=CONFIG, clk_freq=6e6, baud=3e6)
    sent = encode_frame(gray, 0)
    received = []

    async def host(ctx):
        ctx.set(dut.rx, 1)
        await ctx.tick().repeat(8)
        await uart_write(ctx, dut.rx, sent[:20], 2)
        await uart_write(ctx, dut.rx, sent[20:21], 2, stop_bit=0)
        await uart_write(ctx, dut.rx, sent[21:], 2)
        while not RecordDecoder().feed(bytes(received)):
            await ctx.tick().repeat(40)

    sim = Simulator(monitored_board(dut))
    sim.add_clock(1 / 6e6)
    sim.add_testbench(host)
    sim.add_testbench(uart_reader(dut.tx, 2, received), background=True)
    sim.run()
    frame, = RecordDecoder().feed(bytes(received))
    assert frame.status == STATUS_FRAMING
    assert frame.pixel_crc == pixel_crc(gray)  # the byte itself arrived intact


def test_busy_and_error_follow_the_start_and_end_records():
    # busy rises as the S record's last byte goes to the transmitter and falls as the E
    # record's (only the record CRC is left); error is set by a bad frame's E record.
    good = _crop(100, 200)
    dut = SerialDetector(config=CONFIG, clk_freq=6e6, baud=3e6)
    received, edges = [], []

    async def host(ctx):
        ctx.set(dut.rx, 1)
        await ctx.tick().repeat(8)
        for sent, stop_bit in ((encode_frame(good, 0), 1), (encode_frame(good, 0), 0)):
            done = len(RecordDecoder().feed(bytes(received)))
            await uart_write(ctx, dut.rx, sent[:-1], dut.divisor)
            await uart_write(ctx, dut.rx, sent[-1:], dut.divisor, stop_bit=stop_bit)
            while len(RecordDecoder().feed(bytes(received))) == done:
                await ctx.tick().repeat(40)

    async def watch(ctx):
        state = (0, 0)
        while True:
            _, _, busy, error = await ctx.tick().sample(dut.busy, dut.error)
            if (busy, error) != state:
                edges.append((busy, error, len(received)))
                state = (busy, error)

    sim = Simulator(monitored_board(dut))
    sim.add_clock(1 / 6e6)
    sim.add_testbench(host)
    sim.add_testbench(uart_reader(dut.tx, dut.divisor, received), background=True)
    sim.add_testbench(watch, background=True)
    sim.run()
    corners = len(_model_corners(good, CONFIG))
    frame = START.size + corners * CORNER.size + END.size
    end = START.size + corners * CORNER.size + END.offset("record_crc") - 1
    assert edges == [(1, 0, START.size - 1), (0, 0, end),
                     (1, 0, frame + START.size - 1), (0, 1, frame + end)]


@pytest.mark.parametrize("kwargs, error, message", [
    (dict(config=None), TypeError, "Configuration must be a HarrisConfig"),
    (dict(rx_depth=2.0), TypeError, "Receive buffer depth must be an integer, not 2.0"),
    (dict(rx_depth=1), ValueError, "Receive buffer depth must be an integer of at least 2"),
    (dict(idle_timeout="0.1"), TypeError, "Idle timeout must be a number of seconds"),
    (dict(idle_timeout=0), ValueError, "Idle timeout must be a positive number"),
    (dict(clk_freq=None), TypeError, "Clock frequency must be a number, not None"),
    (dict(baud=2.5e6), ValueError, "off at 6000000.0 Hz"),
    (dict(fabric=Fabric(dsp_multipliers=2)), ValueError,
     "The fabric's DSP multipliers must be at least 6"),
    (dict(fabric=None), TypeError, "Fabric must be a Fabric, not None"),
])
def test_init_wrong_serial_detector(kwargs, error, message):
    args = dict(config=CONFIG, clk_freq=6e6, baud=3e6) | kwargs
    with pytest.raises(error, match=message):
        SerialDetector(**args)


def test_properties():
    dut = SerialDetector(config=CONFIG, clk_freq=6e6, baud=3e6, rx_depth=64, fabric=ICE40_UP5K)
    assert (dut.config, dut.clk_freq, dut.baud, dut.rx_depth) == (CONFIG, 6e6, 3e6, 64)
    assert dut.fabric is dut.detector.fabric is ICE40_UP5K
    assert (dut.divisor, dut.idle_cycles) == (2, 600_000)
