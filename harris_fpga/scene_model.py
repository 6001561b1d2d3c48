"""The moving test scene the board makes, bit for bit, and where its checkerboard's junctions lie.

Plain numpy, no Amaranth: the gateware (:mod:`harris_fpga.gateware.scene`) takes its constants
from here and takes the same integer steps; the tests compare the two frame by frame, and check
the detector against :func:`junctions`.

The scene is a pattern on a plane of texels, seen through an affine map that changes every
frame: pixel ``(x, y)`` of a frame shows the texel coordinates

    u = u0 + a·x + b·y,    v = v0 − b·x + a·y    (mod 2**COORD_BITS)

in fixed point with :data:`FRAC_BITS` fraction bits: a rotation by ``atan2(b, a)`` with
``hypot(a, b)`` texels per pixel, the pixels of a line one ``a`` (and ``−b``) apart, the lines
one ``b`` (and ``a``). Both patterns repeat every ``2**TEXTURE_BITS`` texels, so the coordinates
wrap without harm: a sum taken modulo ``2**COORD_BITS`` shows what the exact sum would.

The motion, per frame:

- ``(p, q)`` (:data:`MOTION_FRAC_BITS` fraction bits) steps as ``p −= q >> S1``, then
  ``q += p >> S2`` (:data:`SHEAR_SHIFTS`, floor shifts): two shears, each a bijection of the
  integer plane, so the orbit never grows or decays; it runs round an ellipse whose axes are
  ``2**((S2 − S1)/2)`` apart, so the scene turns about 1/64 rad a frame and its scale swings
  between 1 and 1/2 texel per pixel twice a turn. :func:`motion` starts it at ``(1, 0)``;
  the orbit comes back there after :data:`MOTION_PERIOD` frames, within :data:`P_MAX` and
  :data:`Q_MAX` (the tests walk it). ``a = p >> 4`` and ``b = q >> 4`` drop the fraction bits
  the pixels do not need.
- The pan ``(pan_u, pan_v)``, the texel at the point the scene turns about, moves by
  :data:`PAN_STEP` a frame, modulo ``2**COORD_BITS``.
- The scene turns about ``(2**sx, 2**sy)`` (:func:`centre_shifts`), the powers of two nearest
  the frame's centre, so that the frame's first texel ``u0 = pan_u − a·2**sx − b·2**sy`` (and
  ``v0 = pan_v + b·2**sx − a·2**sy``) takes two shifts and two subtractions, not two
  multiplications.

Coordinates: pixel ``(x, y)`` (column, row) is the point ``(x, y)``, the centre of the square
``[x − ½, x + ½) × [y − ½, y + ½)``, as in :mod:`harris_fpga.bench.checkerboard`.
"""

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["FRAC_BITS", "TEXTURE_BITS", "COORD_BITS", "MOTION_FRAC_BITS", "MOTION_BITS",
           "STEP_BITS", "SHEAR_SHIFTS", "PAN_STEP", "MOTION_PERIOD", "P_MAX", "Q_MAX",
           "SQUARE_BITS", "LEVELS", "CELL_BITS", "EDGE_FRAC_BITS", "PATTERNS",
           "Motion", "START", "advance", "motion", "orbit", "centre_shifts", "Affine", "affine",
           "coordinates", "checkerboard", "cell_hash", "texture", "render", "frame",
           "scene_frames", "junctions"]

#: Fraction bits of the texel coordinates and of their per-pixel steps ``a``, ``b``.
FRAC_BITS = 12
#: Integer bits of a texel coordinate: both patterns repeat every 2**12 texels.
TEXTURE_BITS = 12
#: Width of a texel coordinate (``u``, ``v``, ``u0``, ``v0``, the pan), taken modulo 2**24.
COORD_BITS = FRAC_BITS + TEXTURE_BITS
#: Fraction bits of the motion state ``(p, q)``: 1.0 is 2**16.
MOTION_FRAC_BITS = 16
#: Signed width of ``p`` and ``q``: the orbit stays within ±2**17 (see :data:`P_MAX`).
MOTION_BITS = 18
#: Signed width of the steps ``a = p >> 4`` and ``b = q >> 4``.
STEP_BITS = MOTION_BITS - (MOTION_FRAC_BITS - FRAC_BITS)
#: The shears' shifts: ``p −= q >> 5``, then ``q += p >> 7``.
SHEAR_SHIFTS = (5, 7)
#: The pan per frame, in texels with FRAC_BITS fraction bits: (0.75, 0.5).
PAN_STEP = (3 << (FRAC_BITS - 2), 1 << (FRAC_BITS - 1))
#: Frames until ``(p, q)`` first comes back to its start, and its extremes over the orbit:
#: measured by walking it (``tests/test_scene_model.py`` walks it again).
MOTION_PERIOD = 877_426
P_MAX, Q_MAX = 65_855, 32_913

#: Side of a checkerboard square: 2**5 texels, 32 to 64 pixels as the scale swings.
SQUARE_BITS = 5
#: The checkerboard's dark and light levels.
LEVELS = (32, 224)
#: Side of a texture cell: 2**4 texels, one blob of its own level on a ground of another.
CELL_BITS = 4
#: Fraction bits of a texel that the blobs' edges are drawn with.
EDGE_FRAC_BITS = 2
#: The patterns, in the order the gateware's ``pattern`` input selects them.
PATTERNS = ("checkerboard", "texture")

_MASK = (1 << COORD_BITS) - 1
_DROP = MOTION_FRAC_BITS - FRAC_BITS


@dataclass(frozen=True)
class Motion:
    """The state of the motion in one frame.

    Attributes
    ----------
    p, q : int
        Scale times cosine and sine of the turn, with MOTION_FRAC_BITS fraction bits.
    pan_u, pan_v : int
        The texel at the point the scene turns about, in ``[0, 2**COORD_BITS)``.
    """

    p: int
    q: int
    pan_u: int
    pan_v: int


#: The first frame's motion: upright, one texel per pixel, the pan off the texel grid so that
#: the junctions fall between pixel centres.
START = Motion(p=1 << MOTION_FRAC_BITS, q=0, pan_u=0x80_0000 + 0x1357, pan_v=0x40_0000 + 0x9ACE)


def _shears(p, q):
    """The turn of one frame: ``p −= q >> S1``, then ``q += p >> S2``."""
    p -= q >> SHEAR_SHIFTS[0]
    return p, q + (p >> SHEAR_SHIFTS[1])


def advance(state):
    """The next frame's motion."""
    return Motion(*_shears(state.p, state.q), (state.pan_u + PAN_STEP[0]) & _MASK,
                  (state.pan_v + PAN_STEP[1]) & _MASK)


def motion(frame_index):
    """The motion of frame ``frame_index`` (from 0, :data:`START`).

    Raises
    ------
    TypeError, ValueError
        If ``frame_index`` is not a non-negative integer.
    """
    _check_int("frame_index", frame_index, 0)
    # The turn frame by frame on plain integers (the whole orbit in about a second), the pan
    # in closed form.
    p, q = START.p, START.q
    for _ in range(frame_index):
        p, q = _shears(p, q)
    return Motion(p, q, (START.pan_u + frame_index * PAN_STEP[0]) & _MASK,
                  (START.pan_v + frame_index * PAN_STEP[1]) & _MASK)


def orbit():
    """The motion of frames 0, 1, 2, … up to the last before ``(p, q)`` comes back to its
    start (:data:`MOTION_PERIOD` frames; the pan goes on round its own period).
    """
    state = START
    while True:
        yield state
        state = advance(state)
        if (state.p, state.q) == (START.p, START.q):
            return


def centre_shifts(width, height):
    """``(sx, sy)``: the scene turns about the pixel ``(2**sx, 2**sy)``, each the power of two
    nearest half the frame's side (the smaller of two as near).
    """
    _check_size(width, height)
    return _nearest_power(width / 2), _nearest_power(height / 2)


def _nearest_power(half):
    below = max(0, math.floor(math.log2(half))) if half >= 1 else 0
    return below if abs(half - (1 << below)) <= abs((2 << below) - half) else below + 1


@dataclass(frozen=True)
class Affine:
    """A frame's map from pixels to texels: ``u = u0 + a·x + b·y``, ``v = v0 − b·x + a·y``,
    modulo ``2**COORD_BITS``, FRAC_BITS fraction bits.

    Attributes
    ----------
    u0, v0 : int
        The texel of pixel (0, 0), in ``[0, 2**COORD_BITS)``.
    a, b : int
        The steps, signed, within STEP_BITS.
    """

    u0: int
    v0: int
    a: int
    b: int


def affine(state, width, height):
    """The map of a frame of ``width`` × ``height`` pixels in the motion ``state``."""
    sx, sy = centre_shifts(width, height)
    a, b = state.p >> _DROP, state.q >> _DROP
    return Affine(u0=(state.pan_u - (a << sx) - (b << sy)) & _MASK,
                  v0=(state.pan_v + (b << sx) - (a << sy)) & _MASK, a=a, b=b)


def coordinates(amap, width, height):
    """``(u, v)``: the texel coordinates of every pixel, height × width int64 arrays."""
    y = np.arange(height, dtype=np.int64)[:, None]
    x = np.arange(width, dtype=np.int64)[None, :]
    return ((amap.u0 + amap.a * x + amap.b * y) & _MASK,
            (amap.v0 - amap.b * x + amap.a * y) & _MASK)


def checkerboard(u, v):
    """The checkerboard's levels: light where the squares' indices along u and v differ in
    parity, a bit of each coordinate XORed.
    """
    shift = FRAC_BITS + SQUARE_BITS
    light = ((u >> shift) ^ (v >> shift)) & 1
    return np.where(light == 1, LEVELS[1], LEVELS[0]).astype(np.uint8)


def cell_hash(cu, cv):
    """16 scrambled bits of a cell's indices (each ``TEXTURE_BITS − CELL_BITS`` = 8 bits): two
    XOR-shifts, a multiplication by 33 (one adder: it carries, which XORs alone cannot) and a
    third XOR-shift, all modulo 2**16.
    """
    h = np.asarray(cu, dtype=np.int64) | (np.asarray(cv, dtype=np.int64) << 8)
    h ^= (h << 7) & 0xFFFF
    h ^= h >> 9
    h = (h + (h << 5)) & 0xFFFF
    return h ^ (h >> 7)


def _edge_distance(w):
    """How far inside its cell a coordinate lies, in 1/2**EDGE_FRAC_BITS texel: 0 at either
    edge, the largest at the middle; the position's bits folded by XOR with their top bit.
    """
    bits = CELL_BITS + EDGE_FRAC_BITS
    local = (w >> (FRAC_BITS - EDGE_FRAC_BITS)) & ((1 << bits) - 1)
    half = (1 << (bits - 1)) - 1
    return (local & half) ^ np.where(local >> (bits - 1) == 1, half, 0)


def texture(u, v):
    """The texture's levels: cells of 2**CELL_BITS texels, each a ground level with one blob
    of another level, a square or a diamond of a size its hash picks: corners of every
    contrast, from the blobs' vertices and where four cells meet.

    From the cell's hash ``h``: ground ``h[0:8]``, blob ``h[8:16]``, square or diamond
    ``h[3]``, threshold ``t = 8 + h[4:8]``; with ``du``, ``dv`` the distances from the cell's
    edges (:func:`_edge_distance`, 0 to 31), the square is ``du ≥ t and dv ≥ t``, the diamond
    ``du + dv ≥ t + 31``.
    """
    shift = FRAC_BITS + CELL_BITS
    cells = (1 << (TEXTURE_BITS - CELL_BITS)) - 1
    h = cell_hash((u >> shift) & cells, (v >> shift) & cells)
    du, dv = _edge_distance(u), _edge_distance(v)
    t = 8 + ((h >> 4) & 0xF)
    half = (1 << (CELL_BITS + EDGE_FRAC_BITS - 1)) - 1
    inside = np.where((h >> 3) & 1 == 1, (du >= t) & (dv >= t), du + dv >= t + half)
    return np.where(inside, h >> 8, h & 0xFF).astype(np.uint8)


def render(state, width, height, pattern):
    """A frame of ``width`` × ``height`` in the motion ``state``: height × width uint8.

    Raises
    ------
    ValueError
        If ``pattern`` is not one of :data:`PATTERNS`.
    """
    if pattern not in PATTERNS:
        raise ValueError(f"pattern must be one of {', '.join(PATTERNS)}, not {pattern!r}")
    u, v = coordinates(affine(state, width, height), width, height)
    return checkerboard(u, v) if pattern == "checkerboard" else texture(u, v)


def frame(frame_index, width, height, pattern="checkerboard"):
    """Frame ``frame_index`` of the moving scene (:func:`render` of :func:`motion`)."""
    _check_size(width, height)
    return render(motion(frame_index), width, height, pattern)


def scene_frames(width, height, controls, *, first_frame=0):
    """The frames the gateware makes, one per ``(pattern, freeze)`` of ``controls``, the two
    inputs as it samples them on each frame's first pixel: ``pattern`` (an index into
    :data:`PATTERNS`) draws the frame; with ``freeze`` set the next frame keeps its motion.

    Parameters
    ----------
    width, height : int
        The frame's size.
    controls : iterable of (int, bool)
    first_frame : int
        The motion after reset, as :func:`motion` numbers it.

    Yields
    ------
    numpy.ndarray
        height × width uint8.
    """
    _check_size(width, height)
    state = motion(first_frame)
    for pattern, freeze in controls:
        if pattern not in range(len(PATTERNS)):
            raise ValueError(f"pattern must be 0 to {len(PATTERNS) - 1}, not {pattern!r}")
        yield render(state, width, height, PATTERNS[pattern])
        if not freeze:
            state = advance(state)


def junctions(frame_index, width, height):
    """Every checkerboard junction inside frame ``frame_index``: where lines of constant u and
    constant v at multiples of the square meet, solved exactly from the frame's integer map.

    Returns
    -------
    numpy.ndarray
        N×2 float (x, y), each in ``[−½, width − ½) × [−½, height − ½)``, in no set order.
    """
    _check_size(width, height)
    amap = affine(motion(frame_index), width, height)
    square = 1 << (FRAC_BITS + SQUARE_BITS)
    corners = [(x, y) for x in (-0.5, width - 0.5) for y in (-0.5, height - 0.5)]
    # The lattice lines that cross the frame: those between the coordinates' extremes over
    # its corners, with u and v unwrapped (u0 and v0 as they are, the sums exact).
    us = [amap.u0 + amap.a * x + amap.b * y for x, y in corners]
    vs = [amap.v0 - amap.b * x + amap.a * y for x, y in corners]
    m = np.arange(math.floor(min(us) / square), math.ceil(max(us) / square) + 1)
    n = np.arange(math.floor(min(vs) / square), math.ceil(max(vs) / square) + 1)
    du = (m[:, None] * square - amap.u0).astype(float)
    dv = (n[None, :] * square - amap.v0).astype(float)
    # a·x + b·y = du and −b·x + a·y = dv: a rotation and a scale, inverted.
    det = float(amap.a * amap.a + amap.b * amap.b)
    x = ((amap.a * du - amap.b * dv) / det).ravel()
    y = ((amap.b * du + amap.a * dv) / det).ravel()
    inside = (x >= -0.5) & (x < width - 0.5) & (y >= -0.5) & (y < height - 0.5)
    return np.stack([x[inside], y[inside]], axis=1)


def _check_int(name, value, least):
    if not isinstance(value, int) or isinstance(value, bool):
        raise TypeError(f"{name} must be an integer, not {value!r}")
    if value < least:
        raise ValueError(f"{name} must be at least {least}, not {value!r}")


def _check_size(width, height):
    _check_int("width", width, 1)
    _check_int("height", height, 1)
