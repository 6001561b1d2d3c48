"""How well the detector finds corners: against scikit-image on photos, and against the exact
corners of a synthetic checkerboard.

The corners are the golden model's. The RTL is bit-exact to it at every stage (the test suite
checks every stage of frames of many sizes, thresholds and stall patterns, and the benchmark's
own simulation-speed runs check it again), so these are the hardware's corners.
"""

import numpy as np

from ..config import HarrisConfig
from ..model import corners_from_stages, harris_stages
from ..reference import PEAKS, TOLERANCE, agreement, skimage_corners, strongest
from .checkerboard import localisation, render_checkerboard
from .frames import PHOTOS, centre_crop, photo

__all__ = ["photo_agreement", "checkerboard_accuracy"]

#: Samples per pixel along each axis when rendering the checkerboard.
SUPERSAMPLE = 8


def photo_agreement(*, gaussians, crop=None, log):
    """Precision, recall and F1 against scikit-image on every photo in :data:`PHOTOS`.

    Parameters
    ----------
    gaussians : list of int
        Window sizes to measure (scikit-image gets the matching sigma).
    crop : (int, int), optional
        Use only a centre crop of this (width, height) of each photo.
    log : callable(str)

    Returns
    -------
    list of dict
        Per photo: ``photo``, ``size`` and per window ``"g5"``/``"g3"``: ``precision``,
        ``recall``, ``f1``, ``n``; or ``error`` if scikit-image cannot load it here.
    """
    rows = []
    for name in PHOTOS:
        try:
            gray = photo(name)
        except (ImportError, OSError, ValueError) as e:
            # Some scikit-image builds leave images out and would download them.
            rows.append(dict(photo=name, error=f"{type(e).__name__}: {e}".splitlines()[0]))
            continue
        if crop is not None:
            gray = centre_crop(gray, *crop)
        log(f"agreement: {name} {gray.shape[1]}×{gray.shape[0]}")
        row = dict(photo=name, size=[gray.shape[1], gray.shape[0]])
        for gaussian in gaussians:
            config = HarrisConfig(max_width=max(gray.shape[1], 2), gaussian=gaussian)
            ours = strongest(corners_from_stages(harris_stages(gray, config)), PEAKS)
            ref = skimage_corners(gray, config, num_peaks=PEAKS)
            row[f"g{gaussian}"] = agreement(ours, ref, tolerance=TOLERANCE)
        rows.append(row)
    return rows


def _skimage_scored(gray, config):
    """scikit-image's NMS corners with their responses, as N×3 (x, y, response)."""
    from skimage.feature import corner_harris, corner_peaks
    response = corner_harris(gray, k=float(config.k), sigma=config.sigma)
    rc = corner_peaks(response, min_distance=1, threshold_rel=0, exclude_border=False)
    return np.column_stack([rc[:, 1], rc[:, 0], response[rc[:, 0], rc[:, 1]]])


def checkerboard_accuracy(*, size, square, angles, gaussians, margin, log):
    """Detection rate and localisation error on rotated checkerboards, beside scikit-image.

    Parameters
    ----------
    size : (int, int)
        Frame (width, height).
    square : float
        Square side in pixels.
    angles : list of float
        Board rotations in degrees.
    gaussians : list of int
    margin : float
        Border band left out of the scoring (see
        :func:`harris_fpga.bench.checkerboard.localisation`).
    log : callable(str)

    Returns
    -------
    dict
        The board's parameters and ``rows``: per angle and window, ``ours`` and ``skimage``
        summaries from :func:`~harris_fpga.bench.checkerboard.localisation`.
    """
    width, height = size
    rows = []
    for angle in angles:
        # A fixed, irrational-looking offset keeps the junctions off the pixel grid's
        # symmetric points at every angle.
        gray, junctions = render_checkerboard(width, height, square=square, angle_deg=angle,
                                              centre_offset=(0.37, 0.21),
                                              supersample=SUPERSAMPLE)
        log(f"checkerboard: {angle:g}°")
        for gaussian in gaussians:
            config = HarrisConfig(max_width=width, gaussian=gaussian)
            ours = corners_from_stages(harris_stages(gray, config))
            rows.append(dict(
                angle_deg=angle, gaussian=gaussian,
                ours=localisation(ours, junctions, gray.shape, margin=margin,
                                  tolerance=TOLERANCE),
                skimage=localisation(_skimage_scored(gray, config), junctions, gray.shape,
                                     margin=margin, tolerance=TOLERANCE)))
    return dict(size=[width, height], square=square, margin=margin, tolerance=TOLERANCE,
                supersample=SUPERSAMPLE, rows=rows)
