"""Payload layouts of the detector's external streams.

Framing is carried in-band so that the frame size can change at run time: ``eol`` marks the
last pixel of a line and ``eof`` the last pixel of the frame (it is also an ``eol``). The first
pixel after an ``eof``, or after reset, starts the next frame.
"""

from amaranth.hdl import unsigned
from amaranth.lib import data

from .. import fixedpoint as fx

__all__ = ["Pixel", "Corner", "COORD", "tap_layout", "taps_layout"]

#: Width of the x and y coordinates in corner records: frames up to 65 535 × 65 535.
COORD = unsigned(16)


class Pixel(data.Struct):
    """One input pixel."""
    data: fx.GRAY
    eol: 1
    eof: 1


class Corner(data.Struct):
    """One record of the corner stream.

    A record with ``corner`` set is a corner at (x, y) with its score. Every frame closes with
    exactly one record that has ``eof`` set, at the frame's last pixel (width − 1, height − 1);
    its ``corner`` flag says whether that pixel is itself a corner.
    """
    x: COORD
    y: COORD
    score: fx.SCORE
    corner: 1
    eof: 1


def tap_layout():
    """Per-pixel taps of every stage, aligned to the same pixel, for tests and visualisation."""
    return data.StructLayout({
        "gray": fx.GRAY,
        "ix": fx.GRAD, "iy": fx.GRAD,
        "ixx": fx.SQUARE, "iyy": fx.SQUARE, "ixy": fx.CROSS,
        "gxx": fx.G_DIAG, "gyy": fx.G_DIAG, "gxy": fx.G_CROSS,
        "score": fx.SCORE,
        "mask": 1,
        "eol": 1, "eof": 1,
    })


def taps_layout(names, enabled):
    """The tap fields ``names`` carried along a stage, or nothing when taps are disabled."""
    full = dict(tap_layout())
    return data.StructLayout({n: full[n].shape for n in names} if enabled else {})
