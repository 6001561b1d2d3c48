"""The live rerun dashboard of a sequence run.

The layout is the single image's (:func:`harris_fpga.dashboard.blueprint`): the input with
its corners on the left, a panel per stage and the time series in a grid. Each frame is
logged once, when it comes out of the simulator, on three timelines: ``frame`` (its number in
the sequence), ``row`` (rows out of the simulator since the first frame) and ``cycle`` (the
clock cycle at which its closing record came out). Drag the time bar to replay the sequence.

Entities
--------
``input/image``, ``input/corners``, ``input/tracks``, ``input/grid``
    Every frame (JPEG but the last, and a preview of every n-th pixel beyond
    :data:`~harris_fpga.dashboard.PREVIEW_SIDE`, as the stages), the hardware's corners at
    their refined positions (red), the tracks through them over the last
    :data:`TRACK_FRAMES` frames (polylines, yellow), and the grid's cells (static).
``stages/<name>``
    The stages of the frames whose taps were captured (those checked against the golden model
    or picked for display): previews for large frames, the last frame at full resolution.
``stats/corners``, ``stats/threshold``, ``stats/track_survival``,
``stats/sim_pixels_per_second``
    Per frame: corners emitted, the frame's threshold, the share of the previous frame's
    tracks that continue into it, and the simulator's speed on it in pixels per wall-clock
    second (from the frame before's coming out to its own, the run's checks included; the
    first frame's include elaboration).
``agreement``
    A text panel: the frame, its agreement with scikit-image and whether it is bit exact.

Everything but the grid and the preview's scale is logged on the timelines, so the viewer and
the web viewer's data server can drop the oldest frames: they keep at most
:data:`MEMORY_LIMIT` whatever the sequence's length, and a viewer opened late shows the last
frames.
"""

import numpy as np

from .dashboard import (_GRID_COLOUR, _HARDWARE_COLOUR, PREVIEW_SIDE, Dashboard, _encoded,
                        _grid_lines, blueprint)
from .model import refined_positions

__all__ = ["SEQUENCE_SERIES", "TRACK_FRAMES", "MEMORY_LIMIT", "SequenceDashboard"]

#: The time series: entity and title.
SEQUENCE_SERIES = (("stats/corners", "corners per frame"), ("stats/threshold", "threshold"),
                   ("stats/track_survival", "tracks continued from the previous frame"),
                   ("stats/sim_pixels_per_second", "simulated pixels per second"))

#: Frames of each track drawn.
TRACK_FRAMES = 10

#: The most a viewer, or the web viewer's data server, keeps of a run.
MEMORY_LIMIT = "512MiB"

_TRACK_COLOUR = (255, 210, 0)


class SequenceDashboard(Dashboard):
    """A rerun recording of a sequence run, shown live and/or saved.

    Parameters
    ----------
    gray : numpy.ndarray
        The first frame (2-D uint8): the size of every frame.
    scales, viewer, save_rrd, web_port, grpc_port, cell
        As for :class:`~harris_fpga.dashboard.Dashboard`.
    """

    def __init__(self, *, gray, scales, viewer="none", save_rrd=None, web_port=9090,
                 grpc_port=9876, cell=None):
        super().__init__(gray=gray, scales=scales, viewer=viewer, save_rrd=save_rrd,
                         web_port=web_port, grpc_port=grpc_port, cell=cell)
        self._pixels = 0

    def start(self):
        """Connect the viewer and/or file and log the grid."""
        import rerun as rr
        self._connect(blueprint(SEQUENCE_SERIES, timeline="frame",
                                inputs="corners (red) and their tracks (yellow)"),
                      memory_limit=MEMORY_LIMIT)
        height, width = self._gray.shape
        if self._cell is not None:
            self._log("input/grid", rr.LineStrips2D(
                _grid_lines(width, height, self._cell), colors=_GRID_COLOUR,
                radii=rr.Radius.ui_points(0.5), draw_order=5), static=True)
        if self._stride > 1:
            self._log("input/image", rr.Transform3D(scale=[self._stride, self._stride, 1]),
                      static=True)

    def frame(self, index, gray, corners, *, end_cycle, threshold, tracks, survival, sim_s,
              stages=None, last=False, text=""):
        """Log one frame as it comes out of the simulator.

        Parameters
        ----------
        index : int
            The frame's number in the sequence.
        gray : numpy.ndarray
            The frame.
        corners : numpy.ndarray
            N×5 records the hardware emitted.
        end_cycle : int
            The cycle of its closing record.
        threshold : int
        tracks : list of numpy.ndarray
            K×2 (x, y) positions of each track through the frame, oldest first.
        survival : float or None
            The share of the previous frame's tracks continued (None for the first frame).
        sim_s : float
            The engine's seconds on the frame.
        stages : dict[str, numpy.ndarray], optional
            Its captured stages, if any.
        last : bool
            The sequence's last frame: its stages at full resolution.
        text : str
            Markdown for the text panel.
        """
        import rerun as rr
        height, width = gray.shape
        self._pixels += height * width
        for rec in self._streams():
            rec.set_time("frame", sequence=int(index))
            rec.set_time("row", sequence=int(self._pixels // width))
            rec.set_time("cycle", sequence=int(end_cycle))
        # JPEG but for the last frame: the server's memory then holds more frames.
        step = self._stride
        self._log("input/image", _encoded(np.ascontiguousarray(gray[::step, ::step]),
                                          final=last and step == 1))
        # A pixel's centre is at +0.5 in the image's coordinates.
        self._log("input/corners", rr.Points2D(
            refined_positions(corners) + 0.5, colors=_HARDWARE_COLOUR,
            radii=rr.Radius.ui_points(2.0), draw_order=20))
        self._log("input/tracks", rr.LineStrips2D(
            [np.asarray(t, np.float32)[-TRACK_FRAMES:] + 0.5 for t in tracks],
            colors=_TRACK_COLOUR, radii=rr.Radius.ui_points(1.0), draw_order=15))
        if stages is not None:
            self._log_stages(stages, height, final=last or max(height, width) <= PREVIEW_SIDE)
        self._log("stats/corners", rr.Scalars(len(corners)))
        self._log("stats/threshold", rr.Scalars(int(threshold)))
        if survival is not None:
            self._log("stats/track_survival", rr.Scalars(float(survival)))
        self._log("stats/sim_pixels_per_second", rr.Scalars(gray.size / max(sim_s, 1e-9)))
        self._log("agreement", rr.TextDocument(text, media_type=rr.MediaType.MARKDOWN))
