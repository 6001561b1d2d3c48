"""What a sequence run does with each frame the simulator hands back.

Each :class:`~harris_fpga.sim.result.FrameResult` is checked against the golden model (its
corner stream and threshold, its stages when they were captured), compared with scikit-image,
tracked beside scikit-image's and OpenCV's corners, written to the outputs and logged to the
dashboard, and then dropped: what is kept per frame is its line of figures, so a sequence of
any length runs in the memory of a few frames.
"""

import math
import time

import numpy as np

from ..model import refined_positions
from ..outputs import agreement_dict
from ..reference import PEAKS, TOLERANCE, agreements
from ..tracking import DETECTORS, EPS, Tracker, reference_points, tracking_rows
from .golden import SequenceChecker

__all__ = ["SequenceRun", "DETECTOR_NAMES"]

#: How the tracking table names the detectors.
DETECTOR_NAMES = {"ours": "ours (hardware)", "skimage": "scikit-image Harris",
                  "gftt": "OpenCV goodFeaturesToTrack"}

#: Digits kept of the figures in the report.
_DIGITS = 4


def _rounded(figures):
    """Figures rounded for the report, NaN (no transition to measure) as None."""
    return {key: (None if math.isnan(value) else round(value, _DIGITS))
            if isinstance(value, float) else value for key, value in figures.items()}


class _Lines:
    """The last ``frames`` positions of each of our tracks, for the dashboard's polylines."""

    def __init__(self, frames):
        self._frames = frames
        self._tracks = []

    def add(self, points, matches):
        rows, cols = matches
        tracks = [[p] for p in points]
        for i, j in zip(rows.tolist(), cols.tolist()):
            tracks[j] = (self._tracks[i] + tracks[j])[-self._frames:]
        self._tracks = tracks
        return [np.array(track) for track in tracks if len(track) > 1]


class SequenceRun:
    """The per-frame work of a sequence run, and its figures.

    Parameters
    ----------
    config : HarrisConfig
        The run-time parameters every frame is presented with (the first frame's threshold
        primed).
    writer : harris_fpga.sequence_outputs.SequenceWriter
    dashboard : harris_fpga.sequence_dashboard.SequenceDashboard or None
    truth : callable, optional
        ``truth(i, j, points)``: the true motion between frames i and j (the built-in
        sequence's ``ground_truth``); with it, every detector's survival is also measured
        against the truth.
    progress : optional
        ``update(pixels_done)``, as :class:`.cli._Progress`.
    """

    def __init__(self, config, *, writer, dashboard=None, truth=None, progress=None):
        self._config = config
        self._writer = writer
        self._dashboard = dashboard
        self._progress = progress
        self._held = {}
        self._checker = SequenceChecker()
        self._trackers = {name: Tracker(EPS, truth) for name in DETECTORS}
        self._lines = None if dashboard is None else _Lines(_track_frames())
        self._pixels = 0
        self._previous = None           # how many of our points the previous frame had
        self.frames = []
        self.started = time.perf_counter()

    def hold(self, position, index, name, gray):
        """Keep a frame the engine has taken until its result comes back."""
        self._held[position] = (index, name, gray)

    def add(self, result, *, last):
        """Take the engine's next result; ``last`` for the sequence's last frame."""
        index, name, gray = self._held.pop(result.index)
        config = self._config
        differs = self._checker.check(gray, config, result.corners, result.threshold,
                                      result.stages)
        corners = np.asarray(result.corners).reshape(-1, 5)
        figures = agreements(gray, corners, config)
        ours = refined_positions(corners[np.argsort(-corners[:, 2], kind="stable")[:PEAKS]])
        matches = self._trackers["ours"].add(gray, ours, index)
        self._trackers["skimage"].add(gray, reference_points(gray, "skimage", PEAKS, config),
                                      index)
        self._trackers["gftt"].add(gray, reference_points(gray, "gftt", PEAKS), index)
        # The tracker's own figure for this transition (it keeps one per transition).
        survival = len(matches[0]) / self._previous if self._previous else None
        self._previous = len(ours)
        frame = dict(frame=int(index), name=str(name), threshold=int(result.threshold),
                     corners=int(len(corners)), cycles=int(result.cycles),
                     start_cycle=int(result.start_cycle), end_cycle=int(result.end_cycle),
                     input_stalls=int(result.input_stalls),
                     first_stall_cycle=result.first_stall_cycle,
                     stages_checked=result.stages is not None, bit_exact=not differs,
                     differs=differs, wall_s=float(result.wall_s),
                     survival=None if survival is None else round(survival, _DIGITS),
                     reference={key: agreement_dict(value) for key, value in figures.items()})
        self.frames.append(frame)
        self._writer.add(index, gray, corners, threshold=result.threshold, cycles=result.cycles,
                         input_stalls=result.input_stalls, bit_exact=not differs)
        if self._dashboard is not None:
            self._dashboard.frame(
                index, gray, corners, end_cycle=result.end_cycle, threshold=result.threshold,
                tracks=self._lines.add(ours, matches), survival=frame["survival"],
                sim_s=result.wall_s, stages=result.stages, last=last, text=_markdown(frame))
        self._pixels += gray.size
        if self._progress is not None:
            self._progress.update(self._pixels)
        return frame

    def tracking(self):
        """The tracking table: a row per detector (:func:`harris_fpga.tracking.
        tracking_rows`), named as :data:`DETECTOR_NAMES`.
        """
        rows = tracking_rows(self._trackers)
        for row in rows:
            row["detector"] = DETECTOR_NAMES[row["detector"]]
        return [_rounded(row) for row in rows]


def _track_frames():
    from ..sequence_dashboard import TRACK_FRAMES
    return TRACK_FRAMES


def _markdown(frame):
    strongest, same = frame["reference"]["strongest"], frame["reference"]["same_rule"]
    status = "yes" if frame["bit_exact"] else f"**NO** ({', '.join(frame['differs'])})"
    return (f"**Frame {frame['frame']}** ({frame['name']}): {frame['corners']} corners, "
            f"threshold {frame['threshold']}, {frame['cycles']:,} cycles, "
            f"{frame['input_stalls']} input stalls.\n\n"
            f"Against scikit-image, within {TOLERANCE} px: **F1 {strongest['f1']:.3f}** for "
            f"the {strongest['ours']} strongest against its {strongest['n']} strongest; "
            f"**F1 {same['f1']:.3f}** for all {same['ours']} against its {same['n']} kept "
            f"by the hardware's grid rule.\n\n"
            f"Bit exact against the golden model: {status}.\n")
