import struct
from fractions import Fraction

import numpy as np
import pytest
from amaranth.lib.crc.catalog import CRC16_CCITT_FALSE

from harris_fpga import HarrisConfig
from harris_fpga.config import FRONT_END
from harris_fpga.link.protocol import (STATUS_OVERRUN, STATUS_TIMEOUT, BoardFault,
                                       ProtocolError, RecordDecoder, StartRecord, crc16,
                                       encode_frame, encode_header, pixel_crc)
from harris_fpga.serial.serializer import board_fields


CONFIG = (640, 3, 13, 8, 32, 8, 5, 1)    # max_width, gaussian, k, cell, per_cell, F, budget


def _board_bytes(width, height, corners, *, status=0, pcrc=0x1234, threshold=77,
                 config=CONFIG):
    """The records a board sends for one frame, packed field by field as documented."""
    body = struct.pack("<BHHHBHBHBBB", 0x53, width, height, *config)
    for x, y, score, dx, dy in corners:
        body += struct.pack("<BHHibb", 0x43, x, y, score, dx, dy)
    body += struct.pack("<BIIBH", 0x45, len(corners), threshold, status, pcrc)
    return body + struct.pack("<H", crc16(body))


def test_crc_is_ccitt_false_as_the_gateware_computes_it():
    data = bytes(range(256)) * 3
    assert crc16(data) == CRC16_CCITT_FALSE(data_width=8).compute(data)
    assert crc16(b"123456789") == 0x29B1   # the catalogue's check value


def test_header_bytes():
    header = encode_header(640, 480, 70_000, budget=500, all_maxima=True)
    assert header[:4] == b"HRIS"
    assert header[4:15] == bytes([0x80, 0x02, 0xE0, 0x01, 0x70, 0x11, 0x01, 0x00, 0xF4, 0x01,
                                  0x01])
    assert header[15:] == struct.pack("<H", crc16(header[4:15]))
    assert len(header) == 17
    assert encode_header(4, 4, 0)[12:15] == bytes(3)   # no budget, the grid selection


def test_frame_is_header_then_raster_pixels():
    gray = np.arange(12, dtype=np.uint8).reshape(3, 4)
    frame = encode_frame(gray, 5, 9)
    assert frame[:17] == encode_header(4, 3, 5, 9)
    assert frame[17:] == bytes(range(12))
    assert pixel_crc(gray) == crc16(bytes(range(12)))


@pytest.mark.parametrize("args, message", [
    ((0, 4, 0), "1 to 65535 pixels each way"),
    ((4, 70000, 0), "1 to 65535 pixels each way"),
    ((4, 4, -1), r"threshold must be in 0..2147483647"),
    ((4, 4, 2 ** 31), r"threshold must be in 0..2147483647"),
    ((4, 4, 0, 65536), r"budget must be in 0..65535"),
])
def test_header_refuses_fields_that_do_not_fit(args, message):
    with pytest.raises(ProtocolError, match=message):
        encode_header(*args)


def test_frame_refuses_anything_but_2d_uint8():
    with pytest.raises(ProtocolError, match="2-D uint8"):
        encode_frame(np.zeros((4, 4), dtype=np.uint16), 0)
    with pytest.raises(ProtocolError, match="2-D uint8"):
        encode_frame(np.zeros(16, dtype=np.uint8), 0)


def test_decoder_reads_frames_fed_in_any_pieces():
    corners = [(1, 2, 300, -16, 16), (639, 479, -7, 0, 3), (0, 65535, 2 ** 31 - 1, 5, -5)]
    stream = _board_bytes(640, 480, corners) + _board_bytes(8, 8, [], status=STATUS_TIMEOUT)
    whole = RecordDecoder().feed(stream)
    decoder = RecordDecoder()
    pieces = [f for i in range(len(stream)) for f in decoder.feed(stream[i:i + 1])]
    for frames in (whole, pieces):
        first, second = frames
        assert first.start == StartRecord(640, 480, *CONFIG)
        assert first.corners.tolist() == [list(c) for c in corners]
        assert (first.count, first.threshold, first.status, first.pixel_crc, first.crc_ok) == (
            3, 77, 0, 0x1234, True)
        assert first.problems(0x1234) == []
        assert second.corners.shape == (0, 5)
        assert second.problems() == ["the pixels stopped coming, and the board padded the frame"]


def test_decoder_skips_noise_and_flags_damage():
    good = _board_bytes(16, 16, [(3, 4, 5, 1, 2)])
    damaged = bytearray(good)
    damaged[18] ^= 0x01    # inside the corner record
    frames = RecordDecoder().feed(b"\x00\xff" + bytes(damaged) + good)
    assert frames[0].skipped == 2
    assert frames[0].problems() == [_UNTRUSTED_CRC]
    assert frames[1].problems() == []


def test_problems_name_every_reason():
    stream = _board_bytes(16, 16, [(3, 4, 5, 0, 0)], status=STATUS_OVERRUN | 4, pcrc=0x1234)
    frame, = RecordDecoder().feed(stream)
    assert frame.problems(0x4321, (16, 12)) == [
        "the board announced a 16×16 frame, not the 16×12 sent",
        "the board's receive buffer overran and lost bytes",
        "a byte arrived without its stop bit",
        "the pixels the board received differ from those sent",
    ]
    miscounted = bytearray(stream)
    miscounted[28] += 1                                        # the E record's count, CRC kept
    miscounted[-2:] = struct.pack("<H", crc16(miscounted[:-2]))
    frame, = RecordDecoder().feed(bytes(miscounted))
    assert "1 corner records received, 2 announced" in frame.problems()


# What arrived of a frame decides what its line may say: of records that did not all arrive,
# no field is trusted, whatever it holds.
_UNTRUSTED_START = ("an end record came with no start record before it (lost, or swallowed by "
                    "line noise read as a record), so none of its fields can be trusted")
_UNTRUSTED_CRC = ("its record CRC does not match: its records were damaged on the way, so none "
                  "of their fields can be trusted")


def test_a_lost_record_leaves_no_field_trusted():
    stream = _board_bytes(16, 16, [(3, 4, 5, 0, 0)], status=STATUS_OVERRUN)
    frame, = RecordDecoder().feed(stream[16:])                           # the S record lost
    assert frame.problems(0x4321, (16, 16)) == [_UNTRUSTED_START]
    frame, = RecordDecoder().feed(stream[:16] + stream[27:])             # a C record lost
    assert frame.problems(0x4321, (16, 16)) == [_UNTRUSTED_CRC]


def test_a_stray_end_byte_before_a_frame_makes_no_claim_from_its_bytes():
    # The stray E takes the S record's first 13 bytes for an end record's fields (a corner
    # count made of the S tag, the width and a byte of the height; a status; a pixel CRC):
    # none of that is said. The frame's own end record then comes without its start record.
    good = _board_bytes(640, 480, [(1, 2, 300, 0, 0)])
    frames = RecordDecoder().feed(b"E" + good)
    assert len(frames) == 2
    assert frames[0].count == struct.unpack_from("<I", good)[0]     # the nonsense held
    for frame in frames:
        assert frame.problems(0x1234, (640, 480)) == [_UNTRUSTED_START]


@pytest.mark.parametrize("fields, says", [
    (dict(gaussian=7), "the board announced gaussian 7, which no build has"),
    (dict(k_num=13, k_shift=40), "the board announced k = 13/2^40, which no build has"),
    (dict(k_num=0), "the board announced k = 0/2^8, which no build has"),
    (dict(cell=1), "the board announced cell 1, which no build has"),
    (dict(per_cell=17), "the board announced per_cell 17, which no build has"),
])
def test_a_start_record_no_build_has_is_a_board_fault(fields, says):
    start = StartRecord(16, 16, **dict(zip(_FIELDS, CONFIG)) | fields)
    with pytest.raises(BoardFault) as caught:
        start.config()
    assert str(caught.value) == says


def test_a_start_record_gives_the_boards_configuration():
    start = StartRecord(16, 16, **dict(zip(_FIELDS, CONFIG)))
    assert start.config() == HarrisConfig(max_width=640, gaussian=3, k=Fraction(13, 256),
                                          cell=32, per_cell=8, subpixel=True, budget_unit=True)
    for config in (HarrisConfig(), FRONT_END.hardware):
        assert StartRecord(4, 4, **board_fields(config)).config() == config.hardware


_FIELDS = ("max_width", "gaussian", "k_num", "k_shift", "cell", "per_cell", "subpixel_bits",
           "budget_unit")
