"""The files a simulation run leaves in its output directory.

======================  =================================================================
``corners.csv``         the corner stream, header ``x,y,score``, in emission order
``stages.npz``          every stage captured from the hardware, keyed as
                        :data:`harris_fpga.model.STAGES`
``overlay.png``         the corners drawn over the input image
``report.json``         the run's figures (see :func:`make_report`)
======================  =================================================================

Every file is first written in full to a temporary file in the same directory and then renamed
over its final name, and the renames only start once all four are written: a run that fails or
is interrupted leaves the previous run's files untouched, never a truncated one.
"""

import csv
import io
import json
import os
import tempfile
from dataclasses import asdict

import numpy as np
from PIL import Image, ImageDraw

from .config import HarrisConfig

__all__ = ["OUTPUT_FILES", "config_dict", "make_report", "overlay_image", "write_outputs",
           "temporary_sibling"]

#: The files :func:`write_outputs` writes, in the order it renames them.
OUTPUT_FILES = ("corners.csv", "stages.npz", "overlay.png", "report.json")

#: Overlay marker: outline colour and radius in pixels.
_MARKER_COLOUR = (255, 40, 40)
_MARKER_RADIUS = 2


def config_dict(config):
    """A JSON-ready dict of a configuration that ``HarrisConfig(**d)`` turns back into it.

    k is written as the exact fraction string (``"13/256"``), which ``Fraction`` parses.
    """
    if not isinstance(config, HarrisConfig):
        raise TypeError(f"config must be a HarrisConfig, not {config!r}")
    d = asdict(config)
    d["k"] = str(config.k)
    return d


def make_report(*, result, config, bit_exact, reference, wall_s):
    """The contents of ``report.json``.

    Parameters
    ----------
    result : harris_fpga.sim.result.SimResult
    config : HarrisConfig
    bit_exact : bool
        Whether every captured stage equals the golden model's.
    reference : dict
        ``{precision, recall, f1, n}`` of the 500 strongest corners against scikit-image, as
        :func:`harris_fpga.reference.agreement` returns it.
    wall_s : float
        Wall-clock seconds of the simulation.

    Returns
    -------
    dict
    """
    height, width = result.stages["gray"].shape
    return dict(
        width=int(width),
        height=int(height),
        backend=result.backend,
        config=config_dict(config),
        cycles=int(result.cycles),
        pixels=result.pixels,
        cycles_per_pixel=float(result.cycles_per_pixel),
        corners=int(len(result.corners)),
        bit_exact=bool(bit_exact),
        reference={key: reference[key] for key in ("precision", "recall", "f1", "n")},
        wall_s=float(wall_s),
    )


def overlay_image(gray, corners):
    """The input image in gray with a small red circle around every corner.

    Parameters
    ----------
    gray : numpy.ndarray
        2-D uint8 input image.
    corners : numpy.ndarray
        N×3 (x, y, score) records.

    Returns
    -------
    PIL.Image.Image
        An RGB image the size of ``gray``.
    """
    image = Image.fromarray(np.asarray(gray, dtype=np.uint8), mode="L").convert("RGB")
    draw = ImageDraw.Draw(image)
    r = _MARKER_RADIUS
    for x, y in np.asarray(corners).reshape(-1, 3)[:, :2].tolist():
        draw.ellipse((x - r, y - r, x + r, y + r), outline=_MARKER_COLOUR)
    return image


def corners_csv(corners):
    """The bytes of ``corners.csv``: header ``x,y,score``, one corner a line."""
    text = io.StringIO()
    writer = csv.writer(text, lineterminator="\n")
    writer.writerow(("x", "y", "score"))
    writer.writerows(np.asarray(corners, dtype=np.int64).reshape(-1, 3).tolist())
    return text.getvalue().encode()


def _stages_npz(stages):
    data = io.BytesIO()
    np.savez_compressed(data, **{name: np.asarray(a) for name, a in stages.items()})
    return data.getvalue()


def _overlay_png(gray, corners):
    data = io.BytesIO()
    overlay_image(gray, corners).save(data, format="PNG")
    return data.getvalue()


def _report_json(report):
    return (json.dumps(report, indent=2) + "\n").encode()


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


def _write_temp(directory, name, payload):
    """Write ``payload`` to a new temporary file next to ``name``; return its path."""
    fd, path = temporary_sibling(os.path.join(directory, name))
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(payload)
            f.flush()
            os.fsync(f.fileno())
    except BaseException:
        os.unlink(path)
        raise
    return path


def write_outputs(out_dir, *, gray, result, report):
    """Write :data:`OUTPUT_FILES` into ``out_dir``, all or none.

    Parameters
    ----------
    out_dir : str or os.PathLike
        Created if missing.
    gray : numpy.ndarray
        The input image, for the overlay.
    result : harris_fpga.sim.result.SimResult
    report : dict
        From :func:`make_report`.

    Returns
    -------
    list[str]
        The paths written.

    Raises
    ------
    OSError
        If the directory cannot be created or written; earlier outputs are then left as they
        were.
    """
    out_dir = os.fspath(out_dir)
    # Encode everything before touching the disk, so an encoding error writes nothing at all.
    payloads = {
        "corners.csv": corners_csv(result.corners),
        "stages.npz": _stages_npz(result.stages),
        "overlay.png": _overlay_png(gray, result.corners),
        "report.json": _report_json(report),
    }
    return write_files(out_dir, {name: payloads[name] for name in OUTPUT_FILES})


def write_files(out_dir, payloads):
    """Write ``{name: bytes}`` into ``out_dir``, all or none: every file goes to a temporary
    sibling first, and only once all are written are they renamed into place.

    Returns
    -------
    list[str]
        The paths written.
    """
    out_dir = os.fspath(out_dir)
    os.makedirs(out_dir, exist_ok=True)
    temps = {}
    try:
        for name, payload in payloads.items():
            temps[name] = _write_temp(out_dir, name, payload)
    except BaseException:
        for path in temps.values():
            os.unlink(path)
        raise
    written = []
    for name, temp in temps.items():
        final = os.path.join(out_dir, name)
        os.replace(temp, final)
        written.append(final)
    return written
