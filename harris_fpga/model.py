"""The golden model: every stage of the pipeline in vectorised integer numpy.

The gateware matches it bit for bit at every stage; the tests, the CLI and the benchmarks all
import it. Widths and the two floor shifts are those of :mod:`harris_fpga.widths`.
"""

import numpy as np

from . import widths as fx
from .config import HarrisConfig
from .widths import STAGES

__all__ = ["STAGES", "CORNER_FIELDS", "harris_stages", "harris_sequence", "harris_frames",
           "maxima_records", "corner_records", "corners_from_stages",
           "sobel", "smooth", "response", "local_max", "subpixel_offsets", "select",
           "budget_threshold", "frame_threshold", "primed_threshold", "refined_positions"]

#: Columns of a corner record array: the integer pixel, the score, the sub-pixel offsets in
#: 1/2**SUBPIXEL_BITS px (the refined position is ``x + dx / 2**SUBPIXEL_BITS``).
CORNER_FIELDS = ("x", "y", "score", "dx", "dy")


def sobel(gray):
    """Sobel Ix, Iy as correlations with zero padding (scipy.ndimage.sobel, mode='constant')."""
    p = np.pad(gray.astype(np.int64), 1)
    dx = p[:, 2:] - p[:, :-2]
    dy = p[2:, :] - p[:-2, :]
    ix = dx[:-2] + 2 * dx[1:-1] + dx[2:]
    iy = dy[:, :-2] + 2 * dy[:, 1:-1] + dy[:, 2:]
    return ix, iy


def _binomial_sum(x, size):
    """Exact separable binomial sum over size×size, products outside the image being zero."""
    w = fx.binomial(size)
    r = size // 2
    h, wd = x.shape
    p = np.pad(x, r)
    v = sum(wi * p[i:i + h, :] for i, wi in enumerate(w))
    return sum(wi * v[:, i:i + wd] for i, wi in enumerate(w))


def local_max(score):
    """3×3 non-maximum suppression with a raster-order tie rule.

    A pixel beats the four neighbours before it in raster order strictly and ties with the four
    after it, so of two equal adjacent maxima the first in raster order is kept (as in
    scikit-image's corner_peaks). Neighbours outside the image do not take part.
    """
    h, w = score.shape
    lowest = np.iinfo(np.int64).min
    p = np.pad(score, 1, constant_values=lowest)
    keep = np.ones(score.shape, dtype=bool)
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            if dy == dx == 0:
                continue
            n = p[1 + dy:1 + dy + h, 1 + dx:1 + dx + w]
            earlier = dy < 0 or (dy == 0 and dx < 0)
            keep &= (score > n) if earlier else (score >= n)
    return keep


def smooth(product, size):
    """A product's binomial window sum, floor-shifted to a weighted mean / 32 (g_shift)."""
    return _binomial_sum(product, size) >> fx.g_shift(size)


def response(gxx, gyy, gxy, config):
    """The Harris score ``det − ((k_num·trace²) >> k_shift)``."""
    trace = gxx + gyy
    return gxx * gyy - gxy * gxy - ((config.k_num * trace * trace) >> config.k_shift)


def _bit_length(v):
    """Elementwise bit length of a non-negative int64 array."""
    n = np.zeros_like(v)
    for k in range(63):
        n = np.where(v >> k != 0, k + 1, n)
    return n


def _taper_sums(w, xs, ys):
    """The centroid's window sums at (xs, ys): total t and first moments mx, my, exact."""
    r = fx.SUBPIXEL_RADIUS
    p = np.pad(w, r)
    t = np.zeros(len(xs), np.int64)
    mx, my = np.zeros_like(t), np.zeros_like(t)
    for dy, ay in enumerate(fx.TAPER):
        for dx, ax in enumerate(fx.TAPER):
            v = ax * ay * p[ys + dy, xs + dx]
            t += v
            mx += (dx - r) * v
            my += (dy - r) * v
    return t, mx, my


def subpixel_offsets(score, xs, ys):
    """Sub-pixel offsets of the pixels at (xs, ys), in 1/2**SUBPIXEL_BITS px.

    Per axis, the centroid of the positive scores over the 7×7 window around the pixel, each
    weighed by :data:`~harris_fpga.widths.TAPER` along both axes (scores outside the image
    are 0): ``m / t``, with t the weights' total and m their first moment. Both are cut by one
    shift to leave t :data:`~harris_fpga.widths.SUBPIXEL_NORM` significant bits, the quotient
    is rounded half away from zero and the offset limited to less than a pixel. On the
    plateau a Harris score forms around an X-junction the centroid finds the junction, where
    a parabola through the peak's neighbours stays by the peak.
    """
    xs, ys = np.asarray(xs, dtype=np.int64), np.asarray(ys, dtype=np.int64)
    t, mx, my = _taper_sums(np.maximum(np.asarray(score, dtype=np.int64), 0), xs, ys)
    shift = np.maximum(0, _bit_length(t) - fx.SUBPIXEL_NORM)
    t = t >> shift
    f = fx.SUBPIXEL_BITS

    def axis(m):
        mag = np.abs(m) >> shift
        q = np.where(mag < t, (mag << (f + 1)) // np.maximum(t, 1), 1 << (f + 1))
        return np.sign(m) * np.minimum((q + 1) >> 1, (1 << f) - 1)

    return axis(mx), axis(my)


def select(records, config):
    """The grid-bucketed selection: each cell's strongest corners, in the order emitted.

    Cells are ``config.cell`` pixels square, counted from the top left. A cell keeps its
    ``config.per_cell`` corners of highest score; of equal scores the first in raster order
    wins (a later corner replaces a kept one only when strictly greater). A band of cells (one
    row of them) is emitted once its last line has passed, cell by cell from the left, each
    cell's corners strongest first. With the selection switched off or not built, every corner
    passes in raster order.

    Parameters
    ----------
    records : numpy.ndarray
        N×5 corner records (:data:`CORNER_FIELDS`) in raster order, all above the threshold.
    config : HarrisConfig
    """
    if not config.selects:
        return records
    x, y, score = records[:, 0], records[:, 1], records[:, 2]
    band, col = y // config.cell, x // config.cell
    order = np.lexsort((np.arange(len(records)), -score, col, band))
    key = (band * (1 << 16) + col)[order]
    first = np.r_[True, key[1:] != key[:-1]]
    start = np.maximum.accumulate(np.where(first, np.arange(len(key)), 0))
    rank = np.arange(len(key)) - start
    return records[order[rank < config.per_cell]]


def budget_threshold(kept_scores, threshold, target):
    """The next frame's threshold under a budget of ``target`` corners.

    The scores of the corners a frame kept at threshold t, counted in the log-spaced bins of
    :func:`~harris_fpga.widths.hist_bin`, give the exact count that any higher threshold
    would have kept: a threshold applied before the cells only removes members of a cell, never
    promotes a weaker corner, so the set kept at t′ > t is the set kept at t less the scores
    ≤ t′. Hence:

    - if the frame kept at least ``target`` corners, the next threshold is the highest bin
      edge that keeps at least ``target`` of them (``hist_floor(j) − 1`` for the highest bin j
      whose count from the top reaches the target): on a still scene the next frame keeps
      between ``target`` and ``target`` plus one bin's worth (bins are 1/8 octave);
    - if it kept fewer, n, nothing is known below t, so the threshold drops by four times as
      many bins as separate n from the target on the same log scale (at least one; to 0 when
      n = 0). That assumes the count grows as t**−¼: Harris counts on photos grow slower than
      1/t, and a drop too far costs one frame (the next picks exactly, and the cells cap the
      count), where one too short costs a frame each time.

    Parameters
    ----------
    kept_scores : numpy.ndarray
        Scores of the corners the frame emitted.
    threshold : int
        The frame's threshold.
    target : int
        Corners wanted per frame, 1 to 65 535.
    """
    kept_scores = np.asarray(kept_scores, dtype=np.int64)
    bins = fx.hist_bin(kept_scores) if len(kept_scores) else np.zeros(0, np.int64)
    counts = np.bincount(bins, minlength=fx.HIST_BINS)
    from_top = np.cumsum(counts[::-1])[::-1]
    reached = np.nonzero(from_top[1:] >= target)[0]
    if len(reached):
        return fx.hist_floor(int(reached[-1]) + 1) - 1
    if len(kept_scores) == 0:
        return 0
    deficit = max(1, (fx.hist_bin(target) - fx.hist_bin(len(kept_scores))) << fx.BUDGET_STEP)
    return fx.hist_floor(max(1, fx.hist_bin(threshold + 1) - deficit)) - 1


def _stages(gray, config, threshold):
    gray = np.asarray(gray)
    if gray.ndim != 2 or gray.dtype != np.uint8:
        raise ValueError(f"gray must be a 2-D uint8 array, not {gray.dtype} of shape {gray.shape}")
    ix, iy = sobel(gray)
    ixx, iyy, ixy = ix * ix, iy * iy, ix * iy
    gxx, gyy, gxy = (smooth(p, config.gaussian) for p in (ixx, iyy, ixy))
    score = response(gxx, gyy, gxy, config)
    mask = (local_max(score) & (score > threshold)).astype(np.int64)
    return dict(gray=gray.astype(np.int64), ix=ix, iy=iy, ixx=ixx, iyy=iyy, ixy=ixy,
                gxx=gxx, gyy=gyy, gxy=gxy, score=score, mask=mask)


def harris_stages(gray: np.ndarray, config: HarrisConfig = HarrisConfig()
                  ) -> dict[str, np.ndarray]:
    """Run every stage of the pipeline on an image, at ``config.threshold``.

    Parameters
    ----------
    gray : numpy.ndarray
        2-D uint8 image.
    config : HarrisConfig

    Returns
    -------
    dict[str, numpy.ndarray]
        One int64 array per name in :data:`STAGES`, each the shape of ``gray``; ``mask`` is 1
        at every local maximum above the threshold.
    """
    return _stages(gray, config, config.threshold)


def maxima_records(stages, config):
    """Every local maximum above the threshold as N×5 records (:data:`CORNER_FIELDS`) in
    raster order, sub-pixel offsets included (0 without ``config.subpixel``): what enters the
    grid selection.
    """
    ys, xs = np.nonzero(stages["mask"])
    score = np.asarray(stages["score"], dtype=np.int64)
    if config.subpixel:
        dx, dy = subpixel_offsets(score, xs, ys)
    else:
        dx = dy = np.zeros(len(xs), np.int64)
    return np.stack([xs, ys, score[ys, xs], dx, dy], axis=1).astype(np.int64).reshape(-1, 5)


def corner_records(stages, config):
    """The records the corner stream emits for a frame's stages: N×5 (:data:`CORNER_FIELDS`),
    :func:`maxima_records` selected by the grid (:func:`select`) in its emission order.
    """
    return select(maxima_records(stages, config), config)


def harris_sequence(frames):
    """Run frames back to back, as the hardware does, budget included.

    Parameters
    ----------
    frames : list of (numpy.ndarray, HarrisConfig)
        Each frame with the run-time parameters presented with it (the elaboration parameters
        must be the same throughout).

    Returns
    -------
    list of dict
        Per frame: ``stages`` (as :func:`harris_stages`), ``corners`` (as
        :func:`corner_records`) and ``threshold``. A frame's threshold is its own
        ``threshold`` for the first frame after reset or when its ``budget`` is 0; otherwise
        :func:`budget_threshold` of the previous frame's kept corners, with its ``budget``
        (:func:`frame_threshold`).
    """
    return list(harris_frames(frames))


def harris_frames(frames):
    """:func:`harris_sequence` one frame at a time: yields each frame's dict as the frame is
    taken from the iterable ``frames``, keeping nothing of the frames before but the last
    one's corners and threshold, so that a long sequence is checked in the memory of a frame.
    """
    prev = None
    for gray, config in frames:
        threshold = frame_threshold(config, None if prev is None
                                    else (prev["corners"], prev["threshold"]))
        stages = _stages(gray, config, threshold)
        out = dict(stages=stages, corners=corner_records(stages, config), threshold=threshold)
        yield out
        prev = dict(corners=out["corners"], threshold=threshold)


def frame_threshold(config, previous=None):
    """The threshold of a frame presented with ``config`` in a sequence, as the hardware
    sets it.

    Parameters
    ----------
    config : HarrisConfig
        The frame's run-time parameters.
    previous : tuple of (numpy.ndarray, int), optional
        The previous frame's kept corner records and its threshold; None for the first frame
        after reset.

    Returns
    -------
    int
        ``config.threshold`` for the first frame or without a budget, else the budget's pick
        from the previous frame (:func:`budget_threshold`).
    """
    if previous is None or not config.budget:
        return config.threshold
    corners, threshold = previous
    return budget_threshold(np.asarray(corners).reshape(-1, 5)[:, 2], threshold, config.budget)


def primed_threshold(gray, config):
    """The threshold a budgeted frame gets when the same image came just before it.

    A single image has no previous frame, so the command lines start the hardware at this
    threshold: its corners are then those of the second frame of a still scene.
    """
    if not config.budget:
        return config.threshold
    return budget_threshold(corner_records(harris_stages(gray, config), config)[:, 2],
                            config.threshold, config.budget)


def refined_positions(records):
    """N×2 float (x, y) of corner records: the pixel plus its sub-pixel offset."""
    records = np.asarray(records).reshape(-1, 5)
    return records[:, :2] + records[:, 3:5] / (1 << fx.SUBPIXEL_BITS)


def corners_from_stages(stages: dict[str, np.ndarray]) -> np.ndarray:
    """The every-local-maximum records (x, y, score) in raster order, without offsets."""
    y, x = np.nonzero(stages["mask"])
    return np.stack([x, y, stages["score"][y, x]], axis=1).astype(np.int64)
