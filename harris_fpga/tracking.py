"""How well corners track over a sequence: the figure a SLAM front end cares about.

A visual odometry front end (VINS-Mono, for one) follows each frame's corners into the next
with pyramidal Lucas–Kanade optical flow and keeps the tracks that land on a corner detected
there. :class:`Tracker` does the same for any detector's points, frame by frame:

- **survival** of a transition: of the previous frame's points, the fraction whose optical
  flow lands within ``eps`` px of a point detected in this frame (one point per detection);
- **tracks**: chains of such matches, a detection continuing at most one track; their lengths
  in frames, of ended and live tracks alike;
- **survival against the truth**, where the true motion is known (the built-in sequence): the
  fraction of previous points whose true position in this frame lies within ``eps`` px of a
  detection, the detector's repeatability along the sequence.

:func:`reference_points` gives the comparison detectors' points on the same frames, and
:func:`tracking_rows` the table of all three.
"""

from collections import Counter

import numpy as np
from scipy.spatial import cKDTree

from .config import HarrisConfig
from .reference import PEAKS, skimage_corners

__all__ = ["EPS", "DETECTORS", "LK_PARAMS", "FLOW_BACK", "GFTT_PARAMS", "follow",
           "match_count", "Tracker", "reference_points", "TrackingComparison",
           "tracking_rows"]

#: A tracked point continues a track when it lands within this many pixels of a detection.
EPS = 1.5

#: The detectors compared: the project's corners, scikit-image's and OpenCV's Shi–Tomasi.
DETECTORS = ("ours", "skimage", "gftt")

#: Pyramidal Lucas–Kanade as VINS-Mono runs it, OpenCV's defaults: a 21×21 window and
#: pyramid levels 0 to 3 (maxLevel 3), at most 30 iterations or 0.01 px per level.
LK_PARAMS = dict(winSize=(21, 21), maxLevel=3, criteria=(3, 30, 0.01))

#: A flow is kept when flowing back from where it lands returns within this many pixels of
#: its start (VINS-Mono's forward-backward check).
FLOW_BACK = 0.5

#: OpenCV's goodFeaturesToTrack as compared: the standard Shi–Tomasi score (not its Harris
#: option), 500 strongest, quality 0.01 of the best. minDistance 1 leaves its 3×3
#: non-maximum suppression alone, as scikit-image's ``min_distance=1``, so that both
#: references are a detector's strongest points, not a spread of them (VINS-Mono's 30 px
#: spacing suits its 150 points, not 500).
GFTT_PARAMS = dict(maxCorners=PEAKS, qualityLevel=0.01, minDistance=1, blockSize=3,
                   useHarrisDetector=False)


def _points(points):
    return np.asarray(points, dtype=np.float64).reshape(-1, 2)


def follow(prev_gray, gray, points):
    """Follow points of ``prev_gray`` into ``gray`` with pyramidal Lucas–Kanade.

    Parameters
    ----------
    prev_gray, gray : numpy.ndarray
        2-D uint8 frames of one size.
    points : numpy.ndarray
        N×2 (x, y) in ``prev_gray``.

    Returns
    -------
    positions : numpy.ndarray
        N×2 (x, y) in ``gray``.
    ok : numpy.ndarray
        N booleans: the flow converged both ways, came back within :data:`FLOW_BACK` px and
        lands inside the frame.
    """
    import cv2
    points = _points(points)
    if not len(points):
        return points, np.zeros(0, bool)
    start = points.astype(np.float32).reshape(-1, 1, 2)
    ahead, found, _ = cv2.calcOpticalFlowPyrLK(prev_gray, gray, start, None, **LK_PARAMS)
    back, returned, _ = cv2.calcOpticalFlowPyrLK(gray, prev_gray, ahead, None, **LK_PARAMS)
    ahead, back = ahead.reshape(-1, 2).astype(np.float64), back.reshape(-1, 2)
    height, width = gray.shape
    ok = ((found.ravel() == 1) & (returned.ravel() == 1)
          & (np.hypot(*(back - points).T) <= FLOW_BACK)
          & (ahead[:, 0] >= 0) & (ahead[:, 1] >= 0)
          & (ahead[:, 0] <= width - 1) & (ahead[:, 1] <= height - 1))
    return ahead, ok


def _matches(positions, detections, eps):
    """One-to-one matches within ``eps`` px, nearest pairs first: index arrays (i, j) of
    ``positions`` and ``detections``.
    """
    if not len(positions) or not len(detections):
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    near = cKDTree(detections).query_ball_point(positions, r=eps)
    pairs = [(np.hypot(*(positions[i] - detections[j])), i, j)
             for i, js in enumerate(near) for j in js]
    pairs.sort()
    taken_i, taken_j, rows, cols = set(), set(), [], []
    for _, i, j in pairs:
        if i not in taken_i and j not in taken_j:
            taken_i.add(i)
            taken_j.add(j)
            rows.append(i)
            cols.append(j)
    return np.array(rows, np.int64), np.array(cols, np.int64)


def match_count(positions, detections, eps=EPS):
    """How many of ``positions`` land within ``eps`` px of a detection, one per detection."""
    return len(_matches(_points(positions), _points(detections), eps)[0])


def _median(counts):
    """The median of values given as a Counter of value → multiplicity (numpy's rule)."""
    if not counts:
        return float("nan")
    values = np.array(sorted(counts))
    ends = np.cumsum([counts[v] for v in values])
    n = ends[-1]
    kth = lambda k: values[np.searchsorted(ends, k, side="right")]
    return float((kth((n - 1) // 2) + kth(n // 2)) / 2)


class Tracker:
    """Tracks one detector's points along a sequence, a frame at a time.

    Memory holds the previous frame, its points and their tracks' lengths, one survival figure
    per transition and a count of ended tracks per length: nothing grows with the frames but
    those figures.

    Parameters
    ----------
    eps : float
        Pixels within which a followed point must land on a detection.
    truth : callable, optional
        ``truth(i, j, points) -> points``: where N×2 points of frame i truly lie in frame j
        (:meth:`harris_fpga.frames.BuiltinSequence.ground_truth`). With it, survival against
        the truth is measured too.

    Raises
    ------
    TypeError, ValueError
        If ``eps`` is not a positive number or ``truth`` not callable.
    """

    def __init__(self, eps=EPS, truth=None):
        if not isinstance(eps, (int, float)) or isinstance(eps, bool):
            raise TypeError(f"eps must be a number, not {eps!r}")
        if not eps > 0:
            raise ValueError(f"eps must be positive, not {eps!r}")
        if truth is not None and not callable(truth):
            raise TypeError(f"truth must be callable or None, not {truth!r}")
        self._eps = float(eps)
        self._truth = truth
        self._prev = None          # (index, gray, points, lengths of their tracks)
        self._frames = 0
        self._survival = []
        self._truth_survival = []
        self._ended = Counter()

    @property
    def eps(self) -> float:
        """Matching distance in pixels."""
        return self._eps

    def add(self, gray, points, index=None):
        """Take the next frame and its detections.

        Parameters
        ----------
        gray : numpy.ndarray
            2-D uint8 frame, of the previous frame's size.
        points : numpy.ndarray
            N×2 (x, y) detected in it.
        index : int, optional
            The frame's index in its sequence, for ``truth``; by default the number of frames
            added before.

        Returns
        -------
        tuple of (numpy.ndarray, numpy.ndarray)
            The tracks continued into this frame: indices of the previous frame's points and
            of the detections here that continue them (empty for the first frame).
        """
        gray = np.asarray(gray)
        if gray.ndim != 2 or gray.dtype != np.uint8:
            raise ValueError(f"gray must be a 2-D uint8 array, not {gray.dtype} of shape "
                             f"{gray.shape}")
        points = _points(points)
        index = self._frames if index is None else index
        lengths = np.ones(len(points), np.int64)
        rows = cols = np.zeros(0, np.int64)
        if self._prev is not None:
            prev_index, prev_gray, prev_points, prev_lengths = self._prev
            if prev_gray.shape != gray.shape:
                raise ValueError(f"frame {index} is {gray.shape[1]}×{gray.shape[0]}, the one "
                                 f"before {prev_gray.shape[1]}×{prev_gray.shape[0]}")
            ahead, ok = follow(prev_gray, gray, prev_points)
            rows, cols = _matches(ahead[ok], points, self._eps)
            rows = np.nonzero(ok)[0][rows]
            lengths[cols] = prev_lengths[rows] + 1
            ended = np.ones(len(prev_points), bool)
            ended[rows] = False
            self._ended.update(prev_lengths[ended].tolist())
            if len(prev_points):
                self._survival.append(len(rows) / len(prev_points))
                if self._truth is not None:
                    true = _points(self._truth(prev_index, index, prev_points))
                    self._truth_survival.append(
                        match_count(true, points, self._eps) / len(prev_points))
        self._prev = (index, gray.copy(), points, lengths)
        self._frames += 1
        return rows, cols

    @property
    def frames(self) -> int:
        """Frames added."""
        return self._frames

    @property
    def survival(self) -> np.ndarray:
        """Per transition from a frame with points: the fraction of its points that survive."""
        return np.array(self._survival)

    @property
    def truth_survival(self) -> np.ndarray | None:
        """Per transition: the fraction of points whose true position lands on a detection;
        None without ``truth``.
        """
        return None if self._truth is None else np.array(self._truth_survival)

    def _lengths(self):
        counts = Counter(self._ended)
        if self._prev is not None:
            counts.update(self._prev[3].tolist())
        return counts

    @property
    def track_lengths(self) -> np.ndarray:
        """Lengths in frames of every track, ended or live, shortest first."""
        counts = self._lengths()
        return np.repeat(sorted(counts), [counts[v] for v in sorted(counts)]).astype(np.int64)

    @property
    def median_track_length(self) -> float:
        """Median of :attr:`track_lengths` (NaN before any point)."""
        return _median(self._lengths())

    def summary(self) -> dict:
        """The tracking figures: ``survival_mean``, ``survival_median``, ``transitions``,
        ``tracks``, ``median_track_length`` and, with ``truth``, ``truth_survival_mean`` and
        ``truth_survival_median`` (NaN where there is no transition).
        """
        def stats(values, name):
            values = np.asarray(values, dtype=float)
            if not len(values):
                return {f"{name}_mean": float("nan"), f"{name}_median": float("nan")}
            return {f"{name}_mean": float(values.mean()),
                    f"{name}_median": float(np.median(values))}

        row = dict(stats(self._survival, "survival"), transitions=len(self._survival),
                   tracks=int(sum(self._lengths().values())),
                   median_track_length=self.median_track_length)
        if self._truth is not None:
            row.update(stats(self._truth_survival, "truth_survival"))
        return row


def reference_points(gray, method, n=PEAKS, config=HarrisConfig()):
    """A comparison detector's ``n`` strongest points on a frame, as N×2 float (x, y).

    Parameters
    ----------
    gray : numpy.ndarray
        2-D uint8 frame.
    method : str
        ``"skimage"``: scikit-image's Harris corners exactly as the single-image reference
        (:func:`harris_fpga.reference.skimage_corners`, with ``config``'s k and window);
        ``"gftt"``: OpenCV's ``goodFeaturesToTrack`` with :data:`GFTT_PARAMS`.
    n : int
        How many points at most.
    config : HarrisConfig
    """
    if method == "skimage":
        return skimage_corners(gray, config, n).astype(np.float64)
    if method == "gftt":
        import cv2
        found = cv2.goodFeaturesToTrack(gray, **dict(GFTT_PARAMS, maxCorners=n))
        return np.zeros((0, 2)) if found is None else found.reshape(-1, 2).astype(np.float64)
    raise ValueError(f"method must be skimage or gftt, not {method!r}")


class TrackingComparison:
    """One :class:`Tracker` per detector of :data:`DETECTORS`, fed the same frames.

    Parameters
    ----------
    eps : float
    truth : callable, optional
        As for :class:`Tracker`.
    config : HarrisConfig
        The design's, for scikit-image's k and window.
    n : int
        How many points the reference detectors give per frame.
    """

    def __init__(self, eps=EPS, truth=None, config=HarrisConfig(), n=PEAKS):
        self._config, self._n = config, n
        self.trackers = {name: Tracker(eps, truth) for name in DETECTORS}

    def add(self, gray, ours, index=None):
        """Take the next frame with our detector's N×2 (x, y) points on it."""
        self.trackers["ours"].add(gray, ours, index)
        for name in DETECTORS[1:]:
            self.trackers[name].add(gray, reference_points(gray, name, self._n, self._config),
                                    index)

    def rows(self) -> list[dict]:
        """:func:`tracking_rows` of the trackers."""
        return tracking_rows(self.trackers)


def tracking_rows(trackers):
    """The tracking table: one row per detector, ``{"detector": name, **summary}`` in the
    order given (see :meth:`Tracker.summary`).

    Parameters
    ----------
    trackers : dict[str, Tracker]
    """
    return [dict(detector=name, **tracker.summary()) for name, tracker in trackers.items()]
