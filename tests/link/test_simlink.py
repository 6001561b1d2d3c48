"""The simulated link's host side: how long it waits, and what a frame's status says."""

import numpy as np
import pytest

from harris_fpga import HarrisConfig
from harris_fpga.link.protocol import (STATUS_FRAMING, STATUS_OVERRUN, STATUS_TIMEOUT, Frame,
                                       StartRecord, encode_frame, encode_header, pixel_crc)
from harris_fpga.link.simlink import SimulatedLink, _largest_frame
from harris_fpga.model import harris_sequence
from harris_fpga.serial.serializer import board_fields
from harris_fpga.wire import HEADER

CONFIG = HarrisConfig(max_width=16, gaussian=3)


def test_patience_counts_only_headers_the_board_accepts():
    noise = np.random.default_rng(1).integers(0, 256, 50, dtype=np.uint8).tobytes()
    assert _largest_frame([noise + b"HRIS" + b"\xff" * 4 + bytes(9)], 16) == 0
    assert _largest_frame([encode_header(16, 9, 0)], 16) == 16 * 9
    assert _largest_frame([encode_header(17, 9, 0)], 16) == 0        # wider than the board
    assert _largest_frame([encode_header(8, 3, 0), 100, encode_header(4, 40, 7)], 16) == 160


def test_sync_like_noise_does_not_stall_the_run():
    gray = np.arange(48, dtype=np.uint8).reshape(6, 8)
    noise = np.random.default_rng(1).integers(0, 256, 50, dtype=np.uint8).tobytes()
    link = SimulatedLink(CONFIG)
    frames, cycles, _ = link.run([noise + b"HRIS\x01\x02" + encode_frame(gray, 0)], frames=2)
    # It gives up on the second frame soon after the line goes quiet: the bytes sent take
    # about 20 cycles each, and the wait is bounded by the board's width, not by the noise.
    assert cycles < 20 * (50 + 6 + 17 + 48) + 200_000
    assert len(frames) <= 1


@pytest.mark.parametrize("status, says, not_says", [
    (STATUS_TIMEOUT, "the pixels stopped coming, and the board padded the frame", "overran"),
    (STATUS_TIMEOUT | STATUS_OVERRUN, "overran and lost bytes, so the frame came up short",
     "stopped coming"),
    (STATUS_OVERRUN, "receive buffer overran", "padded"),
    (STATUS_TIMEOUT | STATUS_FRAMING, "without its stop bit, so the frame came up short",
     "stopped coming"),
])
def test_status_names_what_happened(status, says, not_says):
    start = StartRecord(8, 6, **board_fields(CONFIG))
    frame = Frame(start=start, corners=np.zeros((0, 5), np.int64), count=0, threshold=0,
                  status=status, pixel_crc=0, record_crc=0, crc_ok=True)
    text = "; ".join(frame.problems())
    assert says in text and not_says not in text


def test_a_lost_byte_then_pixels_holding_a_header_make_a_frame_the_host_did_not_send():
    # What docs/protocol.md promises for frames sent back to back: a frame short of a byte
    # takes the next header's first byte as its last pixel, and the board hunts from the
    # second one, through the next frame's pixels, for a header it accepts. There these pixels
    # hold one (an encoded 2×2 frame), which the board takes for a frame of its own; it then
    # hunts on, and finds the third frame's header. The host tells the extra frame by its size.
    rng = np.random.default_rng(5)
    short, carrier, good = (rng.integers(0, 256, (6, 8), dtype=np.uint8) for _ in range(3))
    inside = encode_frame(np.full((2, 2), 9, np.uint8), 0)
    carrier.ravel()[10:10 + len(inside)] = np.frombuffer(inside, np.uint8)
    sent = bytearray(encode_frame(short, 0))
    del sent[HEADER.size + 20]
    chunks = [bytes(sent) + encode_frame(carrier, 0) + encode_frame(good, 0)]
    frames, _, _ = SimulatedLink(CONFIG).run(chunks, frames=3)
    assert [(f.start.width, f.start.height) for f in frames] == [(8, 6), (2, 2), (8, 6)]
    assert frames[0].problems(pixel_crc(short), (8, 6)) == [
        "the pixels the board received differ from those sent"]
    assert frames[1].problems(pixel_crc(carrier), (8, 6)) == [
        "the board announced a 2×2 frame, not the 8×6 sent",
        "the pixels the board received differ from those sent"]
    assert frames[1].pixel_crc == pixel_crc(np.full((2, 2), 9, np.uint8))
    assert frames[2].problems(pixel_crc(good), (8, 6)) == []
    want = harris_sequence([(good, CONFIG)])[0]["corners"]
    np.testing.assert_array_equal(frames[2].corners, want)
