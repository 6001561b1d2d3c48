"""The host's side of the serial protocol: frames encoded, the board's records decoded.

The protocol is specified in ``docs/protocol.md``; its constants and byte layouts are those of
:mod:`harris_fpga.wire`, which the board's gateware imports too.
"""

import struct
from dataclasses import dataclass, field
from fractions import Fraction

import numpy as np

from ..config import HarrisConfig
from ..wire import (CORNER, END, FLAG_ALL_MAXIMA, HEADER, MAX_BUDGET, MAX_THRESHOLD, RECORDS,
                    START, STATUS_FRAMING, STATUS_OVERRUN, STATUS_TIMEOUT, SYNC, TAG_CORNER,
                    TAG_END, TAG_START, crc16)

__all__ = [
    "SYNC", "HEADER_SIZE", "TAG_START", "TAG_CORNER", "TAG_END", "RECORD_SIZES",
    "STATUS_TIMEOUT", "STATUS_OVERRUN", "STATUS_FRAMING", "MAX_THRESHOLD",
    "crc16", "encode_header", "encode_frame", "pixel_crc",
    "StartRecord", "Frame", "RecordDecoder", "ProtocolError", "BoardFault",
]

HEADER_SIZE = HEADER.size
RECORD_SIZES = {tag: layout.size for tag, layout in RECORDS.items()}


class ProtocolError(ValueError):
    """A frame that cannot be sent; the message is one line meant for the user."""


class BoardFault(RuntimeError):
    """The board sent what no board running this protocol sends; the message is one line."""


def encode_header(width, height, threshold, budget=0, all_maxima=False):
    """The frame header.

    Raises
    ------
    ProtocolError
        If a field does not fit its place in the header.
    """
    if not 1 <= width <= 0xFFFF or not 1 <= height <= 0xFFFF:
        raise ProtocolError(f"a frame must be 1 to 65535 pixels each way, not {width}×{height}")
    if not 0 <= threshold <= MAX_THRESHOLD:
        raise ProtocolError(f"the threshold must be in 0..{MAX_THRESHOLD}, not {threshold}")
    if not 0 <= budget <= MAX_BUDGET:
        raise ProtocolError(f"the budget must be in 0..{MAX_BUDGET}, not {budget}")
    crc_at = HEADER.offset("crc")
    flags = FLAG_ALL_MAXIMA if all_maxima else 0
    header = HEADER.struct.pack(SYNC, width, height, threshold, budget, flags, 0)[:crc_at]
    return header + struct.pack("<H", crc16(header[len(SYNC):]))


def encode_frame(gray, threshold, budget=0, all_maxima=False):
    """Header and pixels of one frame, ready to write to the port.

    Parameters
    ----------
    gray : numpy.ndarray
        2-D uint8 image.
    threshold, budget, all_maxima
        The frame's run-time parameters (:class:`~harris_fpga.config.HarrisConfig`).

    Returns
    -------
    bytes
    """
    gray = np.asarray(gray)
    if gray.ndim != 2 or gray.dtype != np.uint8:
        raise ProtocolError(f"a frame must be a 2-D uint8 array, not {gray.dtype} {gray.shape}")
    height, width = gray.shape
    return (encode_header(width, height, threshold, budget, all_maxima)
            + np.ascontiguousarray(gray).tobytes())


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
    cell: int
    per_cell: int
    subpixel_bits: int
    budget_unit: int

    def config(self):
        """The elaboration parameters the record announces, as a :class:`HarrisConfig`.

        Raises
        ------
        BoardFault
            If they are parameters no build has (the record was damaged, or the bitstream is
            not this project's): the board's fault, not the user's.
        """
        announced = dict(max_width=self.max_width, gaussian=self.gaussian,
                         k=Fraction(self.k_num, 2 ** self.k_shift), cell=self.cell or None,
                         per_cell=self.per_cell, subpixel=self.subpixel_bits > 0,
                         budget_unit=bool(self.budget_unit))
        # Each parameter alone, so that the line names the one no build has.
        for name, value in announced.items():
            try:
                HarrisConfig(**{name: value})
            except ValueError:
                shown = f"= {self.k_num}/2^{self.k_shift}" if name == "k" else value
                raise BoardFault(f"the board announced {name} {shown}, which no build "
                                 f"has") from None
        return HarrisConfig(**announced)


@dataclass
class Frame:
    """The records of one frame, as received.

    Attributes
    ----------
    start : StartRecord or None
        None if the ``S`` record was lost.
    corners : numpy.ndarray
        N×5 int64 (x, y, score, dx, dy), in the order received (the columns of
        :data:`harris_fpga.model.CORNER_FIELDS`).
    count, threshold, status, pixel_crc, record_crc : int
        The fields of the ``E`` record; ``threshold`` is the one the frame was given.
    crc_ok : bool
        Whether the record CRC matches the bytes received.
    skipped : int
        Bytes that were not part of any record (line noise) since the previous frame.
    """

    start: StartRecord | None
    corners: np.ndarray
    count: int
    threshold: int
    status: int
    pixel_crc: int
    record_crc: int
    crc_ok: bool
    skipped: int = field(default=0)

    def problems(self, expected_pixel_crc=None, sent_size=None):
        """Why the frame must be discarded, one short phrase each; empty when it is good.

        Only a frame whose records all arrived (its start record came, and the record CRC
        matches) is judged by the fields of its end record: in a damaged one they may be
        anything, down to line noise read as a record.

        Parameters
        ----------
        expected_pixel_crc : int, optional
            :func:`pixel_crc` of the frame sent.
        sent_size : (int, int), optional
            Width and height of the frame sent.
        """
        if self.start is None:
            return ["an end record came with no start record before it (lost, or swallowed by "
                    "line noise read as a record), so none of its fields can be trusted"]
        if not self.crc_ok:
            return ["its record CRC does not match: its records were damaged on the way, so "
                    "none of their fields can be trusted"]
        found = []
        size = (self.start.width, self.start.height)
        if sent_size is not None and size != tuple(sent_size):
            found.append("the board announced a {}×{} frame, not the {}×{} sent".format(
                *size, *sent_size))
        if self.count != len(self.corners):
            found.append(f"{len(self.corners)} corner records received, {self.count} announced")
        lost = {STATUS_OVERRUN: "the board's receive buffer overran and lost bytes",
                STATUS_FRAMING: "a byte arrived without its stop bit"}
        causes = [what for bit, what in lost.items() if self.status & bit]
        if self.status & STATUS_TIMEOUT:
            # A lost byte leaves the frame short, so the board also waited and padded it: the
            # loss is what happened, the padding its consequence.
            if causes:
                causes[-1] += ", so the frame came up short and was padded"
            else:
                causes = ["the pixels stopped coming, and the board padded the frame"]
        found += causes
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
                self._start = StartRecord(*START.struct.unpack(record)[1:])
                self._crc = crc16(record)
            elif tag == TAG_CORNER:
                self._corners.append(CORNER.struct.unpack(record)[1:])
                self._crc = crc16(record, self._crc)
            else:
                count, threshold, status, pcrc, rcrc = END.struct.unpack(record)[1:]
                crc = crc16(record[:-2], self._crc)
                corners = np.array(self._corners, dtype=np.int64).reshape(-1, 5)
                frames.append(Frame(self._start, corners, count, threshold, status, pcrc, rcrc,
                                    crc_ok=self._start is not None and crc == rcrc,
                                    skipped=self._skipped))
                self._reset_frame()
                self._skipped = 0
        del buf[:pos]
        return frames
