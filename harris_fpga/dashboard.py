"""The live rerun dashboard of a simulation run.

Every stage of the pipeline gets its own image view, which fills in as the simulator's taps come
out. Updates are logged every few rows (about :data:`UPDATES_PER_FRAME` per frame, whatever the
image height) on two timelines, ``cycle`` (the clock cycle at which the last pixel of the row
came out) and ``row``, so the run can be scrubbed back afterwards. The corners are drawn over the
input as they are emitted, next to scikit-image's, with the agreement between the two.

Entities
--------
``input/image``, ``input/grid``, ``input/skimage``, ``input/corners``
    The input frame, the grid selection's cells (faint lines, when the design has them),
    scikit-image's reference corners (cyan) and the hardware's (red), at their refined
    sub-pixel positions.
``stages/<name>``
    One image per name in :data:`harris_fpga.model.STAGES`, false-coloured (see
    :func:`colorize`). While running they are JPEG-compressed previews, at most
    :data:`PREVIEW_SIDE` pixels along a side (every n-th pixel of a larger frame, scaled back
    up by the entity's transform), which keeps the viewer responsive on a 12-megapixel photo;
    the final frame is at full resolution, lossless PNG up to :data:`LOSSLESS_PIXELS` pixels
    and JPEG of quality 95 beyond, where PNG would take seconds per stage.
``agreement``
    A text panel: run status, then precision, recall and F1 against scikit-image.
``stats/corners``, ``stats/cycles_per_pixel``, ``stats/sim_pixels_per_second``
    Time series: corners emitted so far, clock cycles per pixel so far (latency included), and
    the simulator's speed in pixels per wall-clock second.
"""

import io
import math
import os
import time
import uuid
from urllib.parse import quote

import numpy as np
from PIL import Image

from .commands import find_command
from .model import STAGES, refined_positions
from .outputs import temporary_sibling
from .reference import TOLERANCE

__all__ = ["STAGE_TITLES", "UPDATES_PER_FRAME", "PREVIEW_SIDE", "LOSSLESS_PIXELS", "VIEWERS",
           "SERIES", "display_available", "viewer_executable", "display_scales", "colorize",
           "blueprint", "Dashboard"]

#: Viewer modes: the native viewer, rerun's web viewer served over HTTP, or none.
VIEWERS = ("spawn", "web", "none")

#: Partial frames logged per run; the final frame comes on top.
UPDATES_PER_FRAME = 30

#: Longest side of the partial frames logged while a run streams.
PREVIEW_SIDE = 1024

#: Largest final frame logged as lossless PNG.
LOSSLESS_PIXELS = 4_000_000

#: Panel titles: what each stage holds.
STAGE_TITLES = {
    "gray": "gray: input pixel",
    "ix": "Ix: Sobel ∂/∂x",
    "iy": "Iy: Sobel ∂/∂y",
    "ixx": "Ix²",
    "iyy": "Iy²",
    "ixy": "Ix·Iy",
    "gxx": "Gxx: Gaussian of Ix²",
    "gyy": "Gyy: Gaussian of Iy²",
    "gxy": "Gxy: Gaussian of Ix·Iy",
    "score": "score: det − k·trace²",
    "mask": "mask: corners",
}

# How each stage is mapped to colour:
#   linear   0..255 in gray (the pixels themselves)
#   signed   v / hi on a diverging map (the gradients, small enough for a linear scale)
#   log      log(1 + v/c) on a sequential map (non-negative energies spanning ~6 decades)
#   symlog   sign(v)·log(1 + |v|/c) on a diverging map (signed products and the score)
#   binary   white where a corner is
_STYLES = dict(gray="linear", ix="signed", iy="signed", ixx="log", iyy="log", ixy="symlog",
               gxx="log", gyy="log", gxy="symlog", score="symlog", mask="binary")

# Anchor colours of matplotlib's "inferno" (at 0, 0.1, ..., 1) and of Moreland's cool-warm
# diverging map (blue, neutral grey, red); values in between are interpolated linearly.
_INFERNO = np.array([
    0x000004, 0x160B39, 0x420A68, 0x6A176E, 0x932667, 0xBC3754,
    0xDD513A, 0xF37819, 0xFCA50A, 0xF6D746, 0xFCFFA4])
_COOLWARM = np.array([0x3B4CC0, 0x8DB0FE, 0xDDDDDD, 0xF49A7B, 0xB40426])

#: Percentile of the stage's magnitude that maps to the end of the colour scale.
_PERCENTILE = 99.5

# Rows that have not come out yet.
_PENDING = (24, 24, 28)

_APP_ID = "harris_fpga_sim"

# How long closing waits for a viewer to take the last updates.
_VIEWER_FLUSH_S = 10.0

_HARDWARE_COLOUR = (255, 50, 50)
_GRID_COLOUR = (255, 255, 255, 60)
_SKIMAGE_COLOUR = (0, 220, 255)


def _lut(anchors, n=256):
    rgb = np.stack([(anchors >> s) & 0xFF for s in (16, 8, 0)], axis=1).astype(float)
    at = np.linspace(0, 1, len(anchors))
    t = np.linspace(0, 1, n)
    lut = np.stack([np.interp(t, at, rgb[:, c]) for c in range(3)], axis=1)
    return lut.round().astype(np.uint8)


_SEQUENTIAL_LUT = _lut(_INFERNO)
_DIVERGING_LUT = _lut(_COOLWARM)


def display_available(environ=os.environ):
    """Whether a native window can be opened (an X11 or Wayland display is set)."""
    return bool(environ.get("DISPLAY") or environ.get("WAYLAND_DISPLAY"))


def viewer_executable(environ=os.environ):
    """The native viewer's command, ``rerun``, on ``PATH`` or beside the running interpreter
    (where the rerun-sdk wheel installs it), or None: rerun itself looks only on ``PATH``, which
    holds a virtual environment's commands only while it is activated.
    """
    return find_command("rerun", environ)


def display_scales(stages):
    """The colour scale of every stage, fixed for the whole run.

    They are taken from a complete frame (the golden model's, known before the simulation
    starts) so that colours do not shift while the image fills in.

    Parameters
    ----------
    stages : dict[str, numpy.ndarray]
        A complete frame of every stage.

    Returns
    -------
    dict[str, tuple[float, float]]
        ``(c, hi)`` per stage: ``c`` is the knee of the log scales (the median magnitude, at
        least 1) and ``hi`` the magnitude mapped to the end of the scale.
    """
    scales = {}
    for name in STAGES:
        magnitude = np.abs(np.asarray(stages[name], dtype=np.float64))
        c = max(1.0, float(np.median(magnitude)))
        hi = max(1.0, float(np.percentile(magnitude, _PERCENTILE)))
        scales[name] = (c, hi)
    return scales


def colorize(name, values, scale):
    """False-colour one stage for display.

    Parameters
    ----------
    name : str
        Stage name, as in :data:`harris_fpga.model.STAGES`.
    values : numpy.ndarray
        H×W integer stage values.
    scale : tuple[float, float]
        ``(c, hi)`` from :func:`display_scales`.

    Returns
    -------
    numpy.ndarray
        H×W×3 uint8.
    """
    style = _STYLES[name]
    v = np.asarray(values)
    if style == "linear":
        gray = np.clip(v, 0, 255).astype(np.uint8)
        return np.repeat(gray[..., None], 3, axis=2)
    if style == "binary":
        return np.where((v != 0)[..., None], np.uint8(255), np.uint8(0)).repeat(3, axis=2)
    lut = _SEQUENTIAL_LUT if style == "log" else _DIVERGING_LUT
    # The colour index is a step function of the value: find each value's step among the
    # values where the index changes, without a floating-point copy of the frame.
    return lut[np.searchsorted(_steps(style, scale, len(lut)), v, side="right")]


def _steps(style, scale, n):
    """The values at which the colour index goes from k − 1 to k, k = 1 … n − 1: where the
    scale's position t = (k − ½)/(n − 1) (nearest colour).

    t is v / hi mapped to [0, 1] (signed), log(1 + v/c) / log(1 + hi/c) (log), and the
    signed version of the latter about ½ (symlog).
    """
    c, hi = scale
    t = (np.arange(1, n) - 0.5) / (n - 1)
    if style == "signed":
        return (2 * t - 1) * hi
    span = math.log1p(hi / c)
    if style == "log":
        return c * np.expm1(t * span)
    u = 2 * t - 1
    return np.sign(u) * c * np.expm1(np.abs(u) * span)


#: The time series of a single image's run: entity and title.
SERIES = (("stats/corners", "corners emitted"), ("stats/cycles_per_pixel", "cycles per pixel"),
          ("stats/sim_pixels_per_second", "simulator pixels per second"))


def blueprint(series=SERIES, *, timeline="row",
              inputs="corners: hardware (red), scikit-image (cyan)"):
    """The layout: input and corners on the left, every stage and the time series in a grid.

    Side panels are collapsed so that all views show at once. ``series`` are the time series
    as ``(entity, title)``, ``timeline`` the one the time panel shows, ``inputs`` the title
    of the input's view.
    """
    import rerun.blueprint as rrb
    series = rrb.Vertical(*(rrb.TimeSeriesView(origin=f"/{entity}", name=title)
                            for entity, title in series))
    grid = rrb.Grid(
        *(rrb.Spatial2DView(origin=f"/stages/{name}", name=STAGE_TITLES[name]) for name in STAGES),
        series, grid_columns=4)
    left = rrb.Vertical(
        rrb.Spatial2DView(origin="/input", name=inputs),
        rrb.TextDocumentView(origin="/agreement", name="agreement with scikit-image"),
        row_shares=[3, 1])
    # Following the newest data, a viewer opened after the run shows its final frame with the
    # time cursor at the end, and one opened during the run follows it; the collapsed time
    # panel keeps the scrub bar for the replay.
    time_panel = rrb.TimePanel(state="collapsed", timeline=timeline, play_state="following")
    return rrb.Blueprint(rrb.Horizontal(left, grid, column_shares=[1, 2.4]), time_panel,
                         collapse_panels=True)


def _encoded(rgb, *, final):
    import rerun as rr
    data = io.BytesIO()
    if final and rgb.shape[0] * rgb.shape[1] <= LOSSLESS_PIXELS:
        Image.fromarray(rgb).save(data, format="PNG", compress_level=1)
        return rr.EncodedImage(contents=data.getvalue(), media_type="image/png")
    Image.fromarray(rgb).save(data, format="JPEG", quality=95 if final else 90)
    return rr.EncodedImage(contents=data.getvalue(), media_type="image/jpeg")


def _agreement_markdown(agreement, *, bit_exact, corners):
    return (
        f"**F1 {agreement['f1']:.3f}** · precision {agreement['precision']:.3f} · "
        f"recall {agreement['recall']:.3f}\n\n"
        f"The {agreement['ours']} strongest hardware corners against scikit-image's "
        f"{agreement['n']} "
        f"(`corner_peaks(corner_harris(...))`), matched within {TOLERANCE} px. "
        f"{corners} corners in all; bit exact against the golden model: "
        f"**{'yes' if bit_exact else 'NO'}**.\n")


def _grid_lines(width, height, cell):
    """The cell borders inside a width × height frame, as line segments (image coordinates)."""
    columns = [[(x, 0), (x, height)] for x in range(cell, width, cell)]
    rows = [[(0, y), (width, y)] for y in range(cell, height, cell)]
    return np.array(columns + rows, dtype=np.float32).reshape(-1, 2, 2)


class Dashboard:
    """A rerun recording of one simulation run, shown live and/or saved.

    Parameters
    ----------
    gray : numpy.ndarray
        2-D uint8 input image.
    scales : dict
        Colour scales from :func:`display_scales`.
    viewer : str
        ``"spawn"``, ``"web"`` or ``"none"`` (see :data:`VIEWERS`). ``spawn`` needs a display
        and :func:`viewer_executable`.
    save_rrd : str or os.PathLike or None
        Also save the recording to this file. It is written under a temporary name and renamed
        by :meth:`close` after a complete run, so a failed run leaves no half-written file.
    web_port, grpc_port : int
        Ports of the web viewer and of the gRPC server it reads from (``web`` only; ``spawn``
        uses ``grpc_port`` for the native viewer).
    updates : int
        Partial frames to log over the run.
    cell : int or None
        Side of the grid selection's cells, drawn faintly over the input; None draws none.

    Raises
    ------
    ValueError
        If an argument is out of range.
    """

    def __init__(self, *, gray, scales, viewer="none", save_rrd=None, web_port=9090,
                 grpc_port=9876, updates=UPDATES_PER_FRAME, cell=None):
        gray = np.asarray(gray)
        if gray.ndim != 2 or gray.dtype != np.uint8:
            raise ValueError(f"gray must be a 2-D uint8 array, not {gray.dtype} of shape "
                             f"{gray.shape}")
        if set(scales) != set(STAGES):
            raise ValueError(f"scales must have one entry per stage {STAGES}, not {sorted(scales)}")
        if viewer not in VIEWERS:
            raise ValueError(f"viewer must be one of {', '.join(VIEWERS)}, not {viewer!r}")
        if viewer == "none" and save_rrd is None:
            raise ValueError("with viewer 'none' a dashboard needs save_rrd")
        for what, port in (("web_port", web_port), ("grpc_port", grpc_port)):
            if not isinstance(port, int) or not 0 < port < 65536:
                raise ValueError(f"{what} must be an integer in 1..65535, not {port!r}")
        if not isinstance(updates, int) or updates < 1:
            raise ValueError(f"updates must be a positive integer, not {updates!r}")
        if cell is not None and (not isinstance(cell, int) or cell < 1):
            raise ValueError(f"cell must be None or a positive integer, not {cell!r}")
        self._cell = cell
        self._gray = gray
        self._scales = scales
        self._viewer = viewer
        self._save_rrd = None if save_rrd is None else os.fspath(save_rrd)
        self._web_port = web_port
        self._grpc_port = grpc_port
        height, width = gray.shape
        self._stride = max(1, math.ceil(max(height, width) / PREVIEW_SIDE))
        self._rows_per_update = max(1, math.ceil(height / updates))
        self._next_row = self._rows_per_update
        self._live = None
        self._file = None
        self._rrd_temp = None
        self._started = None
        self.has_reference = False

    @property
    def url(self):
        """The web viewer's address (``web`` only), to open in a browser."""
        if self._viewer != "web":
            return None
        grpc = f"rerun+http://127.0.0.1:{self._grpc_port}/proxy"
        return f"http://127.0.0.1:{self._web_port}/?url={quote(grpc, safe='')}"

    def start(self, reference_corners=None):
        """Connect the viewer and/or file and log what is known before the simulation.

        Parameters
        ----------
        reference_corners : numpy.ndarray, optional
            N×2 (x, y) scikit-image corners, drawn over the input (see
            :meth:`show_reference` for corners that come later).
        """
        import rerun as rr
        self._connect(blueprint())
        height, width = self._gray.shape
        self._log("input/image", rr.Image(self._gray), static=True)
        if self._cell is not None:
            self._log("input/grid", rr.LineStrips2D(
                _grid_lines(width, height, self._cell), colors=_GRID_COLOUR,
                radii=rr.Radius.ui_points(0.5), draw_order=5), static=True)
        if reference_corners is not None:
            self.show_reference(reference_corners)
        self._set_time(row=0, cycle=0)
        self._log("agreement", rr.TextDocument(
            f"Simulating {width}×{height} pixels…", media_type=rr.MediaType.MARKDOWN))
        self._started = time.perf_counter()

    def _connect(self, layout, memory_limit=None):
        """Open the viewer's stream and the file's, with ``layout`` as their blueprint.

        ``memory_limit`` (e.g. ``"512MiB"``), when given, is the most a viewer or the web
        viewer's data server keeps; beyond it the oldest data is dropped (static data never).
        """
        import rerun as rr
        # The viewer and the file get a stream each (same recording): the file can then be
        # closed, which writes its footer, while a web viewer goes on being served.
        recording_id = uuid.uuid4()
        if self._viewer != "none":
            self._live = rr.RecordingStream(_APP_ID, recording_id=recording_id)
            limit = {} if memory_limit is None else {"memory_limit": memory_limit}
            if self._viewer == "spawn":
                rr.spawn(port=self._grpc_port, default_blueprint=layout, recording=self._live,
                         executable_path=viewer_executable(), **limit)
            else:
                self._live.serve_grpc(grpc_port=self._grpc_port, default_blueprint=layout,
                                      **{f"server_{k}": v for k, v in limit.items()})
                rr.serve_web_viewer(web_port=self._web_port, open_browser=False)
        if self._save_rrd is not None:
            fd, self._rrd_temp = temporary_sibling(self._save_rrd)
            os.close(fd)
            self._file = rr.RecordingStream(_APP_ID, recording_id=recording_id)
            self._file.save(self._rrd_temp, default_blueprint=layout)

    def show_reference(self, corners):
        """Draw scikit-image's corners (N×2 x, y) over the input, for the whole run."""
        import rerun as rr
        self._log("input/skimage", rr.Points2D(
            np.asarray(corners, dtype=np.float64).reshape(-1, 2) + 0.5,
            colors=_SKIMAGE_COLOUR, radii=rr.Radius.ui_points(4.0), draw_order=10), static=True)
        self.has_reference = True

    def progress(self, rows_done, partial):
        """Log a partial frame every few rows; a ``progress`` callback for ``simulate``.

        Parameters
        ----------
        rows_done : int
            Rows of taps complete so far.
        partial : harris_fpga.sim.result.SimResult
            Arrays filled up to ``rows_done``.
        """
        height = self._gray.shape[0]
        if rows_done < self._next_row or rows_done >= height:
            # The last row is left to finish(), which logs it losslessly.
            return
        self._next_row = (rows_done // self._rows_per_update + 1) * self._rows_per_update
        self._log_frame(rows_done, partial, final=False)

    def finish(self, result, agreement, bit_exact):
        """Log the complete frame at full resolution and the agreement with scikit-image.

        Parameters
        ----------
        result : harris_fpga.sim.result.SimResult
        agreement : dict
            ``{precision, recall, f1, n, ours}``, as :func:`harris_fpga.reference.agreement`.
        bit_exact : bool
        """
        import rerun as rr
        self._log_frame(self._gray.shape[0], result, final=True)
        self._log("agreement", rr.TextDocument(
            _agreement_markdown(agreement, bit_exact=bit_exact, corners=len(result.corners)),
            media_type=rr.MediaType.MARKDOWN))

    def close_recording(self, *, keep):
        """Finish the saved recording: move it into place, or delete it after a failed run.

        The viewer, if any, stays connected (see :meth:`close`).
        """
        if self._file is None:
            return
        self._file.flush()
        self._file.disconnect()
        self._file = None
        if keep:
            os.replace(self._rrd_temp, self._save_rrd)
        else:
            os.unlink(self._rrd_temp)
        self._rrd_temp = None

    def close(self, *, keep_recording=True):
        """Close the recording (see :meth:`close_recording`) and disconnect the viewer.

        A native viewer keeps what it received; a web viewer stops being served.
        """
        self.close_recording(keep=keep_recording)
        if self._live is not None:
            try:
                self._live.flush(timeout_sec=_VIEWER_FLUSH_S)
            except RuntimeError:
                # The viewer never came up or has gone (a native viewer that could not open a
                # window, a server already shut down): nothing more can be delivered.
                pass
            self._live.disconnect()
            self._live = None

    def _streams(self):
        return [rec for rec in (self._live, self._file) if rec is not None]

    def _log(self, path, archetype, *, static=False):
        for rec in self._streams():
            rec.log(path, archetype, static=static)

    def _set_time(self, *, row, cycle):
        for rec in self._streams():
            rec.set_time("row", sequence=int(row))
            rec.set_time("cycle", sequence=int(cycle))

    def _log_frame(self, rows, result, *, final):
        import rerun as rr
        height, width = self._gray.shape
        last_cycle = int(result.pixel_cycles[rows - 1, width - 1])
        self._set_time(row=rows, cycle=last_cycle)
        self._log_stages(result.stages, rows, final=final)
        corners = np.asarray(result.corners).reshape(-1, 5)
        # A pixel's centre is at +0.5 in the image's coordinates.
        self._log("input/corners", rr.Points2D(
            refined_positions(corners) + 0.5, colors=_HARDWARE_COLOUR,
            radii=rr.Radius.ui_points(2.0), draw_order=20))
        elapsed = max(time.perf_counter() - self._started, 1e-9)
        self._log("stats/corners", rr.Scalars(len(corners)))
        self._log("stats/cycles_per_pixel", rr.Scalars((last_cycle + 1) / (rows * width)))
        self._log("stats/sim_pixels_per_second", rr.Scalars(rows * width / elapsed))
        if not final:
            self._log("agreement", rr.TextDocument(
                f"Simulating: row {rows} of {height}, {len(corners)} corners so far…",
                media_type=rr.MediaType.MARKDOWN))

    def _log_stages(self, stages, rows, *, final):
        """Log the first ``rows`` rows of every stage, the rest dark: at full resolution when
        ``final``, else as a preview of every n-th pixel of a large frame.
        """
        import rerun as rr
        height = self._gray.shape[0]
        step = 1 if final else self._stride
        shown = -(-rows // step)
        for name in STAGES:
            values = stages[name][:rows:step, ::step]
            rgb = np.empty((-(-height // step), values.shape[1], 3), np.uint8)
            rgb[:shown] = colorize(name, values, self._scales[name])
            rgb[shown:] = _PENDING
            if self._stride > 1:
                # A preview pixel stands for step × step pixels of the frame.
                self._log(f"stages/{name}", rr.Transform3D(scale=[step, step, 1]))
            self._log(f"stages/{name}", _encoded(rgb, final=final))
