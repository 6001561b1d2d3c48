"""The serial protocol between a host and :class:`~harris_fpga.gateware.link.SerialDetector`.

The link is a plain 8N1 UART, with no flow control. Every multi-byte integer is little-endian.
Every CRC is CRC-16/CCITT-FALSE (polynomial 0x1021, initial value 0xFFFF, not reflected, no final
XOR), which is :func:`binascii.crc_hqx` with 0xFFFF as the start value.

Host to board: a frame
======================

======  =====  ==================================================================================
offset  bytes  field
======  =====  ==================================================================================
0       4      sync word ``48 52 49 53`` (ASCII ``HRIS``)
4       2      width, 1 .. the board's ``max_width``
6       2      height, at least 1
8       4      threshold, 0 .. 2**31 − 1: a corner needs ``score > threshold``
12      2      CRC of bytes 4 to 11
14      w·h    the pixels, 8-bit gray, row by row from the top left
======  =====  ==================================================================================

The board hunts for the sync word byte by byte. A header whose CRC or sizes are wrong is
dropped, and hunting starts again after it, so a corrupted or lost byte costs at most the frame
it hits: the board resyncs on the next frame's header.

Board to host: records
======================

Each frame the board accepts gives one ``S`` record, a ``C`` record per corner in raster order,
and one ``E`` record, in that order.

``S``, frame start (11 bytes), sent when the frame's first pixel enters the detector:

======  =====  =================================================
offset  bytes  field
======  =====  =================================================
0       1      ``53`` (ASCII ``S``)
1       2      width
3       2      height
5       2      the board's ``max_width``
7       1      the board's ``gaussian`` (3 or 5)
8       2      numerator of the board's ``k``
10      1      log2 of the denominator of the board's ``k``
======  =====  =================================================

``C``, a corner (9 bytes):

======  =====  =================================================
offset  bytes  field
======  =====  =================================================
0       1      ``43`` (ASCII ``C``)
1       2      x
3       2      y
5       4      score, signed
======  =====  =================================================

``E``, end of frame (10 bytes), after the frame's last corner:

======  =====  ==================================================================================
offset  bytes  field
======  =====  ==================================================================================
0       1      ``45`` (ASCII ``E``)
1       4      number of ``C`` records of the frame
5       1      status: 0 if the frame is good, else the OR of :data:`STATUS_TIMEOUT` (1: the
               pixels stopped coming, the board padded the frame with zeros to its announced size
               and finished it), :data:`STATUS_OVERRUN` (2: a byte was lost because the board's
               receive buffer was full) and :data:`STATUS_FRAMING` (4: a byte had no stop bit)
6       2      CRC of the w·h pixel bytes the detector received (padding included)
8       2      CRC of every byte of this frame's records, from its ``S`` up to this field
======  =====  ==================================================================================

A frame is good when its status is 0, its pixel CRC is the CRC of the pixels sent, its record
CRC matches and its count is the number of ``C`` records received. The host discards the
corners of any other frame.
"""

import binascii
import struct
from dataclasses import dataclass, field

import numpy as np

# The wire constants are defined once, next to the gateware that implements them.
from ..gateware.link import (SYNC, STATUS_FRAMING, STATUS_OVERRUN, STATUS_TIMEOUT, TAG_CORNER,
                             TAG_END, TAG_START)

__all__ = [
    "SYNC", "HEADER_SIZE", "TAG_START", "TAG_CORNER", "TAG_END", "RECORD_SIZES",
    "STATUS_TIMEOUT", "STATUS_OVERRUN", "STATUS_FRAMING", "MAX_THRESHOLD",
    "crc16", "encode_header", "encode_frame", "pixel_crc",
    "StartRecord", "Frame", "RecordDecoder", "ProtocolError",
]

HEADER_SIZE = 14
MAX_THRESHOLD = 2 ** 31 - 1
RECORD_SIZES = {TAG_START: 11, TAG_CORNER: 9, TAG_END: 10}

_HEADER_FIELDS = struct.Struct("<HHI")
_START = struct.Struct("<xHHHBHB")
_CORNER = struct.Struct("<xHHi")
_END = struct.Struct("<xIBHH")


class ProtocolError(ValueError):
    """A frame that cannot be sent; the message is one line meant for the user."""


def crc16(data, crc=0xFFFF):
    """CRC-16/CCITT-FALSE of ``data``, continuing from ``crc``."""
    return binascii.crc_hqx(bytes(data), crc)


def encode_header(width, height, threshold):
    """The 14-byte frame header.

    Raises
    ------
    ProtocolError
        If a field does not fit its place in the header.
    """
    if not 1 <= width <= 0xFFFF or not 1 <= height <= 0xFFFF:
        raise ProtocolError(f"a frame must be 1 to 65535 pixels each way, not {width}×{height}")
    if not 0 <= threshold <= MAX_THRESHOLD:
        raise ProtocolError(f"the threshold must be in 0..{MAX_THRESHOLD}, not {threshold}")
    fields = _HEADER_FIELDS.pack(width, height, threshold)
    return SYNC + fields + struct.pack("<H", crc16(fields))


def encode_frame(gray, threshold):
    """Header and pixels of one frame, ready to write to the port.

    Parameters
    ----------
    gray : numpy.ndarray
        2-D uint8 image.
    threshold : int

    Returns
    -------
    bytes
    """
    gray = np.asarray(gray)
    if gray.ndim != 2 or gray.dtype != np.uint8:
        raise ProtocolError(f"a frame must be a 2-D uint8 array, not {gray.dtype} {gray.shape}")
    height, width = gray.shape
    return encode_header(width, height, threshold) + np.ascontiguousarray(gray).tobytes()


def pixel_crc(gray):
    """The pixel CRC the board reports for ``gray`` when it arrived intact."""
    return crc16(np.ascontiguousarray(gray, dtype=np.uint8).tobytes())


@dataclass(frozen=True)
class StartRecord:
    """An ``S`` record: the frame's size and the board's elaboration parameters."""
    width: int
    height: int
    max_width: int
    gaussian: int
    k_num: int
    k_shift: int


@dataclass
class Frame:
    """The records of one frame, as received.

    Attributes
    ----------
    start : StartRecord or None
        None if the ``S`` record was lost.
    corners : numpy.ndarray
        N×3 int64 (x, y, score), in the order received.
    count, status, pixel_crc, record_crc : int
        The fields of the ``E`` record.
    crc_ok : bool
        Whether the record CRC matches the bytes received.
    skipped : int
        Bytes that were not part of any record (line noise) since the previous frame.
    """
    start: StartRecord | None
    corners: np.ndarray
    count: int
    status: int
    pixel_crc: int
    record_crc: int
    crc_ok: bool
    skipped: int = field(default=0)

    def problems(self, expected_pixel_crc=None):
        """Why the frame must be discarded, one short phrase each; empty when it is good."""
        found = []
        if self.start is None:
            found.append("its start record was lost")
        if not self.crc_ok:
            found.append("its record CRC does not match")
        if self.count != len(self.corners):
            found.append(f"{len(self.corners)} corner records received, {self.count} announced")
        for bit, what in ((STATUS_TIMEOUT, "the pixels stopped coming (padded)"),
                          (STATUS_OVERRUN, "the board lost bytes (receive overrun)"),
                          (STATUS_FRAMING, "a byte arrived without its stop bit")):
            if self.status & bit:
                found.append(what)
        if expected_pixel_crc is not None and self.pixel_crc != expected_pixel_crc:
            found.append("the pixels the board received differ from those sent")
        return found


class RecordDecoder:
    """Turns the byte stream from the board into :class:`Frame` objects, incrementally.

    Bytes that do not start a known record are skipped one at a time, so the decoder finds its
    place again after line noise; the record CRC then flags the frame it hit.
    """

    def __init__(self):
        self._buffer = bytearray()
        self._reset_frame()
        self._skipped = 0

    def _reset_frame(self):
        self._start = None
        self._corners = []
        self._crc = 0xFFFF

    def feed(self, data):
        """Add received bytes; return the frames they complete (a list, often empty)."""
        self._buffer += data
        frames = []
        pos = 0
        buf = self._buffer
        while pos < len(buf):
            tag = buf[pos]
            size = RECORD_SIZES.get(tag)
            if size is None:
                self._skipped += 1
                pos += 1
                continue
            if len(buf) - pos < size:
                break
            record = bytes(buf[pos:pos + size])
            pos += size
            if tag == TAG_START:
                self._reset_frame()
                self._start = StartRecord(*_START.unpack(record))
                self._crc = crc16(record)
            elif tag == TAG_CORNER:
                self._corners.append(_CORNER.unpack(record))
                self._crc = crc16(record, self._crc)
            else:
                count, status, pcrc, rcrc = _END.unpack(record)
                crc = crc16(record[:-2], self._crc)
                corners = np.array(self._corners, dtype=np.int64).reshape(-1, 3)
                frames.append(Frame(self._start, corners, count, status, pcrc, rcrc,
                                    crc_ok=self._start is not None and crc == rcrc,
                                    skipped=self._skipped))
                self._reset_frame()
                self._skipped = 0
        del buf[:pos]
        return frames
