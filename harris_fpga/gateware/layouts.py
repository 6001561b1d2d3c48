"""Payload layouts of the detector's external streams.

Framing is carried in-band so that the frame size can change at run time: ``eol`` marks the
last pixel of a line and ``eof`` the last pixel of the frame (it is also an ``eol``). The first
pixel after an ``eof``, or after reset, starts the next frame.
"""

from amaranth.hdl import Cat, Shape, unsigned
from amaranth.lib import data

from .. import fixedpoint as fx
from ..widths import STAGES

__all__ = ["Pixel", "Corner", "COORD", "STAGE_SHAPES", "tap_layout", "taps_layout",
           "carry_taps", "check_shape", "check_layout"]

#: Width of the x and y coordinates in corner records: frames up to 65 535 × 65 535.
COORD = unsigned(16)


class Pixel(data.Struct):
    """One input pixel."""

    data: fx.GRAY
    eol: 1
    eof: 1


class Corner(data.Struct):
    """One record of the corner stream.

    A record with ``corner`` set is a corner at the pixel (x, y) with its score; the peak of
    the score lies at (x + dx/2**F, y + dy/2**F) with F = SUBPIXEL_BITS (dx = dy = 0 in a
    detector built without sub-pixel refinement). Every frame closes with exactly one record
    that has ``eof`` set, at the frame's last pixel (width − 1, height − 1), never a corner:
    a corner at the last pixel comes just before it. Its ``score`` is the frame's threshold.
    """

    x: COORD
    y: COORD
    score: fx.SCORE
    dx: fx.OFFSET
    dy: fx.OFFSET
    corner: 1
    eof: 1


#: The shape of every stage's value, by the stage names of :data:`harris_fpga.widths.STAGES`.
STAGE_SHAPES = {
    "gray": fx.GRAY,
    "ix": fx.GRAD, "iy": fx.GRAD,
    "ixx": fx.SQUARE, "iyy": fx.SQUARE, "ixy": fx.CROSS,
    "gxx": fx.G_DIAG, "gyy": fx.G_DIAG, "gxy": fx.G_CROSS,
    "score": fx.SCORE,
    "mask": 1,
}
assert tuple(STAGE_SHAPES) == STAGES


def tap_layout():
    """Per-pixel taps of every stage, aligned to the same pixel, for tests and visualisation:
    one field per name of :data:`~harris_fpga.model.STAGES`, then the frame markers.
    """
    return data.StructLayout(STAGE_SHAPES | {"eol": 1, "eof": 1})


def taps_layout(stage, enabled):
    """The taps a stage carries along: every stage of :data:`~harris_fpga.model.STAGES`
    before ``stage``, or nothing when taps are disabled.
    """
    names = STAGES[:STAGES.index(stage)] if enabled else ()
    return data.StructLayout({name: STAGE_SHAPES[name] for name in names})


def carry_taps(taps, earlier, **new):
    """Statements filling the taps ``taps`` by name: the taps ``earlier`` carried along, and
    the stages ``new`` added to them. Without taps (an empty ``taps``) there are none.

    Raises
    ------
    ValueError
        If those are not exactly the fields of ``taps``.
    """
    names = [name for name, _ in taps.shape()]
    if not names:
        return []
    given = [name for name, _ in earlier.shape()] + list(new)
    if sorted(names) != sorted(given):
        raise ValueError(f"Taps {names} cannot be made from {given}")
    # One assignment of the whole struct, its fields looked up by name: the simulator runs
    # one statement much faster than one per field.
    return [taps.eq(Cat(*(new[name] if name in new else earlier[name] for name in names)))]


def check_shape(shape):
    """Raise :exc:`TypeError` unless ``shape`` is shape-castable."""
    try:
        Shape.cast(shape)
    except TypeError:
        raise TypeError(f"Shape must be a shape-castable object, not {shape!r}") from None


def check_layout(layout, fields, *, what="Input layout"):
    """Check a stage's input layout: a :class:`~amaranth.lib.data.StructLayout` with the
    ``fields`` it reads, given as name to shape (or None where any shape serves).

    Raises
    ------
    TypeError
        If ``layout`` is not a StructLayout.
    ValueError
        If a field is missing or has another shape.
    """
    if not isinstance(layout, data.StructLayout):
        raise TypeError(f"{what} must be a StructLayout, not {layout!r}")
    for name, shape in fields.items():
        if name not in layout.members:
            raise ValueError(f"{what} must have a field {name!r}, not only "
                             f"{', '.join(layout.members) or 'none'}")
        if shape is not None and layout.members[name] != shape:
            raise ValueError(f"{what} field {name!r} must be {shape!r}, "
                             f"not {layout.members[name]!r}")
