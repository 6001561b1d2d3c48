"""The corner overlay's golden model: each frame's corners drawn on its gray image as rings
coloured by score, pixel for pixel as :class:`harris_fpga.gateware.overlay.Overlay` shows them.

Plain numpy. The marker, the colours, the grid's tint and the rule of which corners are drawn
are defined here once, and the gateware imports them.

The overlay delays the whole video, its syncs included, so each frame it sends is one input
frame whole: the delay shows nowhere in a frame. Before the first input frame after reset it
sends black (with the grid's tint, if on).
"""

import numpy as np

from .config import HarrisConfig

__all__ = ["RING", "RADIUS", "LEVELS", "COLOURS", "GRID_COLOUR", "GRID_SHIFT", "check_levels",
           "score_bin", "band_capacity", "drawn", "overlay_frame", "overlay_frames"]

#: The marker, centred on the corner's pixel: ``#`` is drawn, ``.`` shows the picture.
RING = (
    "..###..",
    ".#...#.",
    "#.....#",
    "#.....#",
    "#.....#",
    ".#...#.",
    "..###..",
)

#: Rows and columns the marker reaches on each side of its corner.
RADIUS = len(RING) // 2

#: Score bounds of the colours: a corner of score s takes ``COLOURS[score_bin(s)]``. They lie
#: near the quartiles of the scores the default front end keeps on the bundled photo (7 521,
#: 237 086 and 1 334 057), so that each colour marks about a quarter of its corners.
LEVELS = (1 << 13, 1 << 18, 1 << 20)

#: Marker colours (R, G, B), weakest corners first: blue, green, yellow, red.
COLOURS = ((0, 128, 255), (0, 255, 0), (255, 255, 0), (255, 0, 0))

#: The grid's tint: a pixel on a cell's top or left edge keeps 3/4 of its gray and takes 1/4
#: of this colour (``GRID_SHIFT`` = 2), faint enough to leave the picture readable.
GRID_COLOUR = (0, 255, 255)
GRID_SHIFT = 2


def check_levels(levels):
    """``levels`` as a tuple, checked: ``len(COLOURS) − 1`` strictly increasing integers in
    [1, 2**31).

    Raises
    ------
    TypeError
        If ``levels`` is not a sequence of integers.
    ValueError
        If their count or order is wrong, or one is out of range.
    """
    try:
        levels = tuple(levels)
    except TypeError:
        raise TypeError(f"Levels must be a sequence of integers, not {levels!r}") from None
    if not all(isinstance(v, int) and not isinstance(v, bool) for v in levels):
        raise TypeError(f"Levels must be integers, not {levels!r}")
    if len(levels) != len(COLOURS) - 1:
        raise ValueError(f"Levels must be {len(COLOURS) - 1}, one between each two of the "
                         f"{len(COLOURS)} colours, not {len(levels)}")
    if not all(1 <= v < 2 ** 31 for v in levels) or list(levels) != sorted(set(levels)):
        raise ValueError(f"Levels must increase strictly within [1, 2**31), not {levels!r}")
    return levels


def score_bin(score, levels=LEVELS):
    """The colour of a score: how many of ``levels`` it reaches."""
    return sum(int(score) >= level for level in levels)


def band_capacity(config, width):
    """Corners the overlay draws per band of ``config``'s cells on a frame ``width`` wide: what
    the grid selection can keep there (``per_cell`` in each of its cells). Only
    ``all_maxima`` can send more; the overlay then draws the band's first ones.
    """
    return -(-width // config.cell) * config.per_cell


def drawn(records, config, width):
    """The records the overlay draws, in their order: of each band, the first
    :func:`band_capacity`.

    Raises
    ------
    ValueError
        If the records' bands go down: the overlay takes them band by band, as the detector
        sends them.
    """
    bands = records[:, 1] // config.cell
    if np.any(np.diff(bands) < 0):
        raise ValueError("Corner records must come band by band, as the detector sends them")
    first = np.searchsorted(bands, bands)                  # the index of each band's first
    return records[np.arange(len(records)) - first < band_capacity(config, width)]


def _check(gray, records, config):
    """The frame and its records, checked."""
    if not isinstance(config, HarrisConfig) or config.cell is None:
        raise ValueError(f"The overlay needs the grid selection: a HarrisConfig with a cell, "
                         f"not {config!r}")
    gray = np.asarray(gray)
    if gray.ndim != 2 or gray.dtype != np.uint8:
        raise ValueError(f"A frame must be a 2-D uint8 array, not {gray.dtype} of shape "
                         f"{gray.shape}")
    records = np.asarray(records, dtype=np.int64)
    if records.size == 0:
        records = records.reshape(0, 5)
    if records.ndim != 2 or records.shape[1] < 3:
        raise ValueError(f"Corner records must be rows of x, y and score, not an array of "
                         f"shape {records.shape}")
    h, w = gray.shape
    xs, ys = records[:, 0], records[:, 1]
    if np.any((xs < 0) | (xs >= w) | (ys < 0) | (ys >= h)):
        raise ValueError(f"A corner lies outside the {w}×{h} frame")
    return gray, records


def overlay_frame(gray, records, config, *, levels=LEVELS, grid=False):
    """One frame as the overlay sends it.

    Parameters
    ----------
    gray : numpy.ndarray
        The frame, 2-D uint8.
    records : array_like
        Its corner records in the order the detector sent them, N × 5 (x, y, score, dx, dy,
        as :func:`harris_fpga.model.corner_records` gives them; only x, y and score are read),
        the closing record left out.
    config : HarrisConfig
        The detector's, with its grid selection (``cell``, ``per_cell``).
    levels : sequence of int
        The score bounds of the colours (:data:`LEVELS`).
    grid : bool
        Whether the cells' top and left edges are tinted (:data:`GRID_COLOUR`).

    Returns
    -------
    numpy.ndarray
        ``(height, width, 3)`` uint8 RGB: the gray frame, the grid if asked, and over it the
        :data:`RING` of every drawn corner (:func:`drawn`), in the records' order, each
        overwriting the ones before it; parts outside the frame are cut off.

    Raises
    ------
    ValueError
        For a frame that is not 2-D uint8, records outside it or out of band order, a
        configuration without a grid, or bad ``levels``.
    """
    levels = check_levels(levels)
    gray, records = _check(gray, records, config)
    h, w = gray.shape
    rgb = np.repeat(gray[:, :, None], 3, axis=2)
    if grid:
        ys, xs = np.indices((h, w))
        edge = (ys % config.cell == 0) | (xs % config.cell == 0)
        tint = gray[:, :, None] - (gray[:, :, None] >> GRID_SHIFT) + (
            np.array(GRID_COLOUR, np.uint8) >> GRID_SHIFT)
        rgb = np.where(edge[:, :, None], tint, rgb)
    dy, dx = np.nonzero(np.array([[c == "#" for c in row] for row in RING]))
    for x, y, score in drawn(records, config, w)[:, :3]:
        py, px = y + dy - RADIUS, x + dx - RADIUS
        inside = (py >= 0) & (py < h) & (px >= 0) & (px < w)
        rgb[py[inside], px[inside]] = COLOURS[score_bin(score, levels)]
    return rgb


def overlay_frames(frames, records, config, *, levels=LEVELS, grid=False):
    """:func:`overlay_frame` of each frame with its records: the frames the overlay sends."""
    return [overlay_frame(gray, recs, config, levels=levels, grid=grid)
            for gray, recs in zip(frames, records, strict=True)]
