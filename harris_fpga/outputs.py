"""The files a run leaves in its output directory, and their all-or-nothing replacement.

======================  =================================================================
``corners.csv``         the corner stream in emission order: the refined position ``x,y``
                        (decimal), the integer ``pixel_x,pixel_y`` and the ``score``
``stages.npz``          every stage captured from the hardware, keyed as
                        :data:`harris_fpga.model.STAGES`, each in its narrowest integer
                        type, stored uncompressed (writing and reading it take a second even
                        for a 12-megapixel frame, where deflate took minutes)
``overlay.png``         the corners drawn over the input image
``report.json``         the run's figures (see :func:`make_report`)
======================  =================================================================

A run writes into a fresh directory beside ``--out`` (:class:`OutputDir`) and swaps it in
whole once every file is complete; the earlier directory is kept until that swap. Where
``--out`` cannot be swapped (a mount point), the fresh directory is inside it and each file is
renamed over its earlier version, ``report.json`` last. An interrupted or failed run leaves
the earlier outputs exactly as they were and no temporary file behind (but for a rename that
fails part of the way through the files, which leaves ``--out`` without a ``report.json``).
"""

import contextlib
import ctypes
import errno
import json
import os
import shutil
import signal
import tempfile
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from PIL import Image, ImageDraw

from . import widths as fx
from .model import refined_positions
from .reference import TOLERANCE

__all__ = ["OUTPUT_FILES", "CSV_HEADER", "LAST_FILE", "OutputDir", "OutputError",
           "make_report", "agreement_dict", "overlay_image", "corners_csv",
           "corner_rows", "read_corners_csv", "write_outputs", "temporary_sibling",
           "written_so_far"]

#: Columns of ``corners.csv``.
CSV_HEADER = ("x", "y", "pixel_x", "pixel_y", "score")

#: The files a simulation run writes (the board link writes all but ``stages.npz``).
OUTPUT_FILES = ("corners.csv", "stages.npz", "overlay.png", "report.json")

#: Overlay marker: outline colour and radius in pixels.
_MARKER_COLOUR = (255, 40, 40)
_MARKER_RADIUS = 2

#: Digits kept of the agreement figures in ``report.json``.
_AGREEMENT_DIGITS = 4


def make_report(*, result, config, bit_exact, reference, wall_s, timings=None, files=None,
                same_rule=None):
    """The contents of ``report.json``.

    Parameters
    ----------
    result : harris_fpga.sim.result.SimResult
    config : HarrisConfig
    bit_exact : bool
        Whether every captured stage equals the golden model's.
    reference : dict
        ``{precision, recall, f1, n}`` of the strongest corners against scikit-image, as
        :func:`harris_fpga.reference.agreement` returns it; the three figures are rounded
        to {_AGREEMENT_DIGITS} digits.
    wall_s : float
        Wall-clock seconds of the simulation.
    timings : dict[str, float], optional
        Where the run's seconds went (the engine's ``SimResult.timings`` and the command's
        own steps), written rounded to milliseconds.
    files : tuple[str, ...], optional
        The names the run leaves in its directory (:attr:`OutputDir.files`), by which a later
        run knows them for a command's own.
    same_rule : dict, optional
        Every corner against scikit-image's chosen by the hardware's rule, as ``reference``
        (:func:`harris_fpga.reference.same_rule_reference`), written as
        ``reference_same_rule``.

    Returns
    -------
    dict
    """
    height, width = result.stages["gray"].shape
    return dict(
        width=int(width),
        height=int(height),
        backend=result.backend,
        config=config.to_json(),
        cycles=int(result.cycles),
        pixels=result.pixels,
        cycles_per_pixel=float(result.cycles_per_pixel),
        corners=int(len(result.corners)),
        bit_exact=bool(bit_exact),
        reference=agreement_dict(reference),
        **({} if same_rule is None else {"reference_same_rule": agreement_dict(same_rule)}),
        threshold=result.threshold,
        wall_s=float(wall_s),
        **({} if timings is None else
           {"timings": {key: round(float(value), 3) for key, value in timings.items()}}),
        **({} if files is None else {"files": list(files)}),
    )


def agreement_dict(figures):
    """An agreement (:func:`harris_fpga.reference.agreement`) as ``report.json`` holds it:
    the three figures rounded to :data:`_AGREEMENT_DIGITS` digits, the counts and the
    tolerance.
    """
    return dict({key: round(float(figures[key]), _AGREEMENT_DIGITS)
                 for key in ("precision", "recall", "f1")},
                n=int(figures["n"]), ours=int(figures["ours"]), tolerance_px=TOLERANCE)


def _records(corners):
    """Corner records as N×5 (:data:`harris_fpga.model.CORNER_FIELDS`); N×3 (x, y, score)
    ones have no offsets.
    """
    corners = np.asarray(corners, dtype=np.int64)
    if corners.ndim == 2 and corners.shape[1] == 3:
        corners = np.hstack([corners, np.zeros((len(corners), 2), np.int64)])
    return corners.reshape(-1, 5)


def overlay_image(gray, corners):
    """The input image in gray with a small red circle around every corner, centred on the
    pixel nearest its refined position.

    Parameters
    ----------
    gray : numpy.ndarray
        2-D uint8 input image.
    corners : numpy.ndarray
        N×5 corner records (:data:`harris_fpga.model.CORNER_FIELDS`), or N×3 (x, y, score).

    Returns
    -------
    PIL.Image.Image
        An RGB image the size of ``gray``.
    """
    gray = np.asarray(gray, dtype=np.uint8)
    rgb = np.repeat(gray[..., None], 3, axis=2)
    h, w = gray.shape
    xy = np.rint(refined_positions(_records(corners))).astype(np.int64)
    # One marker stamped at every corner at once (half a million on a noisy 12-megapixel
    # photo), clipped at the borders.
    for dx, dy in _marker_offsets():
        x, y = xy[:, 0] + dx, xy[:, 1] + dy
        inside = (0 <= x) & (x < w) & (0 <= y) & (y < h)
        rgb[y[inside], x[inside]] = _MARKER_COLOUR
    return Image.fromarray(rgb, mode="RGB")


def _marker_offsets():
    """The pixels of Pillow's circle outline of radius :data:`_MARKER_RADIUS`, as offsets."""
    r = _MARKER_RADIUS
    stamp = Image.new("1", (2 * r + 1, 2 * r + 1))
    ImageDraw.Draw(stamp).ellipse((0, 0, 2 * r, 2 * r), outline=1)
    dy, dx = np.nonzero(np.asarray(stamp))
    return list(zip((dx - r).tolist(), (dy - r).tolist()))


def corners_csv(corners):
    """The bytes of ``corners.csv``: header ``x,y,pixel_x,pixel_y,score``, one corner a line;
    ``x``, ``y`` are the refined position in decimal (exact: offsets are in 1/32 px).
    """
    return (",".join(CSV_HEADER) + "\n").encode() + corner_rows(corners)


def corner_rows(corners, frame=None):
    """The lines of :func:`corners_csv` without its header; with ``frame``, each line starts
    with that frame number, as in a sequence's ``corners.csv``.
    """
    records = _records(corners)
    table = np.column_stack([refined_positions(records), records[:, :3]])
    # One %-format over all the rows: four times faster than the csv module.
    line = "%.5f,%.5f,%d,%d,%d\n" if frame is None else f"{int(frame)},%.5f,%.5f,%d,%d,%d\n"
    return (line * len(table) % tuple(table.ravel().tolist())).encode()


def read_corners_csv(text):
    """The N×5 corner records of a ``corners.csv`` (its text), offsets recovered exactly."""
    lines = text.splitlines()
    if not lines or tuple(lines[0].split(",")) != CSV_HEADER:
        raise ValueError(f"not a corners.csv: its header is not {','.join(CSV_HEADER)}")
    unit = 1 << fx.SUBPIXEL_BITS
    records = []
    for line in lines[1:]:
        x, y, px, py, score = line.split(",")
        records.append((int(px), int(py), int(score), round((float(x) - int(px)) * unit),
                        round((float(y) - int(py)) * unit)))
    return np.array(records, dtype=np.int64).reshape(-1, 5)


def _umask():
    mask = os.umask(0)
    os.umask(mask)
    return mask


def temporary_sibling(path):
    """Create an empty temporary file in the directory of ``path``, to be renamed over it.

    A rename within one directory is atomic, so readers of ``path`` see either the old file or
    the complete new one. The file gets the permissions a plain ``open()`` would give it, not
    mkstemp's private 0600.

    Returns
    -------
    tuple[int, str]
        An open file descriptor and the temporary file's path.
    """
    path = os.path.abspath(os.fspath(path))
    fd, temp = tempfile.mkstemp(dir=os.path.dirname(path),
                                prefix=f".{os.path.basename(path)}.", suffix=".tmp")
    os.fchmod(fd, 0o666 & ~_umask())
    return fd, temp


_RENAME_EXCHANGE = 2


def _exchange(a, b):
    """Swap two directory entries atomically (Linux ``renameat2``); False where unsupported."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError):
        return False
    at_fdcwd = -100
    if renameat2(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    code = ctypes.get_errno()
    if code in (errno.EINVAL, errno.ENOSYS, errno.ENOTSUP):
        return False
    raise OSError(code, os.strerror(code), a)


@contextlib.contextmanager
def _signals_held():
    """Hold SIGINT and SIGTERM back while a swap or a clean-up must not be cut short."""
    held = {signal.SIGINT, signal.SIGTERM}
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, held)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


#: The file renamed into place last when a directory's files are replaced one at a time (an
#: earlier one is removed first), so that the directory holds it only beside its run's files.
LAST_FILE = "report.json"

#: What ``rename`` says when a directory cannot be swapped where it is: a mount point.
_CANNOT_SWAP = (errno.EBUSY, errno.EXDEV)

#: Errors of writing a file that say nothing of the run's own code: a full disk or quota, a
#: read-only file system, permissions changed under the run, a failing disk.
_WRITE_ERRORS = (errno.ENOSPC, errno.EDQUOT, errno.EFBIG, errno.EROFS, errno.EACCES,
                 errno.EPERM, errno.EIO)


class OutputError(ValueError):
    """An output directory that cannot be used or written; the message is one line for the
    user, which says, when the run's files could not be written, what became of the earlier
    ones.
    """


class OutputDir:
    """A run's output directory, built aside and swapped in whole.

    Parameters
    ----------
    path : str or os.PathLike
        The output directory, or a symbolic link to one (the link stays, the directory it
        points to is replaced). Its parent must exist; it may exist itself, holding only files
        a run writes: :data:`OUTPUT_FILES`, ``names``, ``extra`` and those the earlier run's
        ``report.json`` lists under ``files``, all of which the run replaces.
    names : tuple[str, ...]
        The files this command writes.
    extra : tuple[str, ...]
        Further files this run writes into the directory (a recording, a waveform); empty
        names are left out.

    Use :meth:`check` before any work, then enter the object: inside, write the files into
    :attr:`staging`; leaving normally puts them in place, leaving by an exception (or an
    interrupt) deletes them.

    The staging directory is a sibling of the directory, and swapped with it in one rename.
    Where the directory cannot be swapped (a mount point, or a parent the user cannot write),
    it is staged inside the directory instead and its files are renamed over the earlier ones
    one at a time: each file is then the earlier or the new one, never part of one, and
    :data:`LAST_FILE` is removed first and renamed in last.

    Attributes
    ----------
    given : str
        The path as given, for messages.
    path : str
        The directory, symbolic links resolved.
    files : tuple[str, ...]
        The names the run leaves in the directory, for its ``report.json``.
    written : bool
        Whether the files are in place.
    """

    def __init__(self, path, *, names=OUTPUT_FILES, extra=()):
        self.given = os.fspath(path)
        self.path = os.path.realpath(self.given) if self.given else ""
        self.files = tuple(names) + tuple(n for n in extra if n and n not in names)
        self.staging = None
        self.written = False
        self._earlier = set()
        self._inside = False
        self._existed = False
        self._temporary = []

    def check(self):
        """Raise :class:`OutputError` if the directory cannot be replaced."""
        given, path = self.given, self.path
        if not given:
            raise OutputError("the output directory is an empty path")
        parent = os.path.dirname(path)
        if os.path.lexists(path) and not os.path.isdir(path):
            raise OutputError(f"{given}: exists and is not a directory")
        if not os.path.isdir(parent):
            raise OutputError(f"{given}: {parent} does not exist")
        if not os.path.isdir(path):
            if not os.access(parent, os.W_OK | os.X_OK):
                raise OutputError(f"{given}: cannot write to {parent}")
            self._earlier = set()
            return
        if not os.access(path, os.W_OK | os.X_OK):
            raise OutputError(f"{given}: cannot write to {given}")
        allowed = set(OUTPUT_FILES) | set(self.files) | _listed_files(path)
        earlier = set()
        for entry in sorted(os.scandir(path), key=lambda e: e.name):
            if entry.name not in allowed:
                raise OutputError(
                    f"{given}: holds {entry.name}, which this command does not write; "
                    f"the directory is replaced whole, so use a new or empty one")
            if entry.is_dir(follow_symlinks=False):
                raise OutputError(f"{given}: {entry.name} is a directory, not a file of an "
                                  f"earlier run")
            earlier.add(entry.name)
        self._earlier = earlier

    def _swappable(self):
        """Whether the directory can be swapped with a sibling (see the class's docstring)."""
        return not (os.path.ismount(self.path)
                    or not os.access(os.path.dirname(self.path), os.W_OK | os.X_OK))

    def __enter__(self):
        self.check()
        self.written = False
        self._existed = os.path.isdir(self.path)
        self._inside = self._existed and not self._swappable()
        parent, name = os.path.split(self.path)
        try:
            self.staging = tempfile.mkdtemp(prefix=f".{name}.", suffix=".new",
                                            dir=self.path if self._inside else parent)
            self._temporary = [self.staging]
            if not self._inside:
                os.chmod(self.staging, (os.stat(self.path).st_mode if self._existed
                                        else 0o777 & ~_umask()) & 0o7777)
        except OSError as e:
            self._remove_temporary()
            raise self._error(e) from None
        return self

    def __exit__(self, kind, value, traceback):
        with _signals_held():
            try:
                if kind is None:
                    self._put_in_place()
                    self.written = True
            except OSError as e:
                raise self._error(e) from None
            finally:
                self._remove_temporary()
        if kind is not None and issubclass(kind, OSError) and value.errno in _WRITE_ERRORS:
            raise self._error(value) from None
        return False

    def _remove_temporary(self):
        for temporary in self._temporary:
            shutil.rmtree(temporary, ignore_errors=True)
        self._temporary = []
        self.staging = None

    def _error(self, error, *, replacing=False):
        if replacing:
            kept = f"{self.given} is left without {LAST_FILE} until a run completes"
        elif self._existed:
            kept = "the earlier outputs are kept"
        else:
            kept = "nothing written"
        return OutputError(f"{self.given}: cannot write the outputs: "
                           f"{error.strerror or error}; {kept}")

    def _put_in_place(self):
        if self._inside:
            self._replace_files(self.staging)
        elif not self._existed:
            os.rename(self.staging, self.path)
        else:
            try:
                self._swap()
            except OSError as e:
                if e.errno not in _CANNOT_SWAP:
                    raise
                # A mount point that ismount cannot see (a bind mount of a folder of the
                # same file system).
                self._replace_files(self._moved_inside())

    def _swap(self):
        if _exchange(self.staging, self.path):
            return
        # Two renames: the only moment without the directory is between them, with the signals
        # held.
        old = self.staging + ".old"
        os.rename(self.path, old)
        self._temporary.append(old)
        try:
            os.rename(self.staging, self.path)
        except OSError:
            os.rename(old, self.path)
            raise

    def _moved_inside(self):
        """The staged files moved (or, from another file system, copied) into a staging
        directory inside the directory, from which a rename replaces each.
        """
        inside = tempfile.mkdtemp(prefix=f".{os.path.basename(self.path)}.", suffix=".new",
                                  dir=self.path)
        self._temporary.append(inside)
        for name in os.listdir(self.staging):
            source, target = os.path.join(self.staging, name), os.path.join(inside, name)
            try:
                os.rename(source, target)
            except OSError as e:
                if e.errno != errno.EXDEV:
                    raise
                shutil.copy2(source, target)
        return inside

    def _replace_files(self, source):
        """Rename the files in ``source`` over the directory's, :data:`LAST_FILE` last, and
        remove the earlier run's others.
        """
        new = sorted(os.listdir(source), key=lambda name: name == LAST_FILE)
        stale = sorted(self._earlier - set(new))
        last = new.pop() if new and new[-1] == LAST_FILE else None
        replacing = False
        try:
            if last is not None and LAST_FILE in self._earlier:
                replacing = True
                os.unlink(os.path.join(self.path, LAST_FILE))
            for name in new:
                replacing = True
                os.replace(os.path.join(source, name), os.path.join(self.path, name))
            for name in stale:
                with contextlib.suppress(FileNotFoundError):
                    os.unlink(os.path.join(self.path, name))
            if last is not None:
                os.replace(os.path.join(source, last), os.path.join(self.path, last))
        except OSError as e:
            raise self._error(e, replacing=replacing) from None

    def file(self, name):
        """The path of ``name`` inside the staging directory."""
        return os.path.join(self.staging, name)

    @contextlib.contextmanager
    def writing(self):
        """Turn any ``OSError`` of the block, which writes outputs, into an :class:`OutputError`."""
        try:
            yield
        except OSError as e:
            raise self._error(e) from None

    def write(self, name, data):
        """Write the bytes ``data`` as the file ``name`` of the staging directory."""
        with self.writing(), open(self.file(name), "wb") as f:
            f.write(data)


def written_so_far(out):
    """What a run cut short by a signal leaves, for the command's line: "nothing written", or,
    once ``out`` (an :class:`OutputDir`, or None before there is one) has put the run's files
    in place, where they are.
    """
    if out is not None and out.written:
        return f"the outputs were already written to {out.given}"
    return "nothing written"


def _listed_files(path):
    """The names an earlier run's ``report.json`` in ``path`` lists as its own."""
    try:
        with open(os.path.join(path, "report.json"), "rb") as f:
            files = json.load(f).get("files")
    except (OSError, ValueError, AttributeError, RecursionError):
        return set()
    return {name for name in files if isinstance(name, str)} if isinstance(files, list) else set()


def _stages_npz(path, stages):
    np.savez(path, **{name: np.asarray(a) for name, a in stages.items()})


def _overlay_png(path, gray, corners):
    # The lowest zlib level: a third of the time of the default for 10% more bytes.
    overlay_image(gray, corners).save(path, format="PNG", compress_level=1)


def write_outputs(out, *, gray, result, report):
    """Write :data:`OUTPUT_FILES` into ``out``'s staging directory.

    Parameters
    ----------
    out : OutputDir
        Entered; the files appear in its directory when it is left.
    gray : numpy.ndarray
        The input image, for the overlay.
    result : harris_fpga.sim.result.SimResult
    report : dict
        From :func:`make_report`.

    Returns
    -------
    list[str]
        The paths the files will have.

    Raises
    ------
    OutputError
        If a file cannot be written (a full disk, say).
    """
    # The small text outputs are encoded first: a bad record fails before anything is written.
    text = {"corners.csv": corners_csv(result.corners),
            "report.json": (json.dumps(report, indent=2) + "\n").encode()}
    # PNG encoding and writing the stages both let go of the GIL: one runs beside the other.
    with out.writing(), ThreadPoolExecutor(1) as pool:
        overlay = pool.submit(_overlay_png, out.file("overlay.png"), gray, result.corners)
        _stages_npz(out.file("stages.npz"), result.stages)
        for name, data in text.items():
            out.write(name, data)
        overlay.result()
    return [os.path.join(out.path, name) for name in OUTPUT_FILES]
