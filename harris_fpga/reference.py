"""scikit-image's Harris corners and the agreement measure the project reports against them."""

import numpy as np
from scipy.spatial import cKDTree

from .config import HarrisConfig

__all__ = ["PEAKS", "TOLERANCE", "skimage_corners", "strongest", "agreement"]

#: The agreement measure: the strongest corners of each side, matched within 2 pixels.
PEAKS = 500
TOLERANCE = 2


def skimage_corners(gray, config=HarrisConfig(), num_peaks=PEAKS):
    """The reference: ``corner_peaks(corner_harris(gray, k, sigma), min_distance=1, ...)``.

    sigma is the standard deviation of the configured binomial window (1 for 5×5, √0.5 for
    3×3). Returns an N×2 array of (x, y), strongest first.
    """
    from skimage.feature import corner_harris, corner_peaks
    response = corner_harris(gray, k=float(config.k), sigma=config.sigma)
    rc = corner_peaks(response, min_distance=1, num_peaks=num_peaks, threshold_rel=0,
                      exclude_border=False)
    return rc[:, ::-1].astype(np.int64)


def strongest(corners, n=PEAKS):
    """The ``n`` highest-scoring (x, y, score) records as (x, y), ties kept in raster order."""
    corners = np.asarray(corners).reshape(-1, 3)
    order = np.argsort(-corners[:, 2], kind="stable")[:n]
    return corners[order, :2]


def agreement(ours, reference, tolerance=TOLERANCE):
    """Precision, recall and F1 of two (x, y) point sets, matched within a Chebyshev distance.

    A point counts as found when the other set has a point within ``tolerance`` pixels along
    both axes.
    """
    ours = np.asarray(ours, dtype=float).reshape(-1, 2)
    reference = np.asarray(reference, dtype=float).reshape(-1, 2)
    if len(ours) == 0 or len(reference) == 0:
        return dict(precision=0.0, recall=0.0, f1=0.0, n=int(len(reference)))
    near = lambda a, b: cKDTree(b).query(a, p=np.inf)[0] <= tolerance
    precision = float(near(ours, reference).mean())
    recall = float(near(reference, ours).mean())
    f1 = 0.0 if precision + recall == 0 else 2 * precision * recall / (precision + recall)
    return dict(precision=precision, recall=recall, f1=f1, n=int(len(reference)))
