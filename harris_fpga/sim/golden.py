"""The golden model beside a simulation, a band of rows at a time.

The model of a whole 12-megapixel frame holds about a gigabyte of int64 intermediates; in bands
of :data:`BAND_ROWS` rows it holds a few dozen megabytes, and gives the same values: each band
is computed with :func:`halo` extra rows above and below, the reach of a pixel's outputs into
the rows around it, and those rows are then dropped.
"""

import threading
import time

import numpy as np

from .. import widths as fx
from ..model import (STAGES, budget_threshold, frame_threshold, harris_stages, maxima_records,
                     select)

__all__ = ["BAND_ROWS", "halo", "model_bands", "model_corners", "primed_threshold",
           "mismatches", "BandChecker", "check_frame", "SequenceChecker", "sample_stages"]

#: Rows per band.
BAND_ROWS = 256

#: How often the band checker looks for newly finished rows.
_POLL_S = 0.01


def halo(config):
    """Rows of input on each side that a band's outputs depend on: the Sobel's one, the
    Gaussian's radius, and the suppression's one or the sub-pixel window's radius.
    """
    return config.radius + 1 + (fx.SUBPIXEL_RADIUS if config.subpixel else 1)


def _band(gray, config, y0, y1, *, records=False):
    """The model's stages on rows y0..y1, and with ``records`` also the band's local maxima
    above the threshold (:func:`~harris_fpga.model.maxima_records`, y in frame rows).
    """
    top, bottom = max(0, y0 - halo(config)), min(gray.shape[0], y1 + halo(config))
    stages = harris_stages(gray[top:bottom], config)
    band = {name: stages[name][y0 - top:y1 - top] for name in STAGES}
    if not records:
        return band
    # Offsets on the band with its halo: a band row's neighbours are then the frame's.
    found = maxima_records(stages, config)
    found = found[(found[:, 1] >= y0 - top) & (found[:, 1] < y1 - top)]
    found[:, 1] += top
    return band, found


def _bands(height, rows):
    """``(y0, y1)`` of consecutive bands of ``rows`` rows over a frame ``height`` high."""
    return [(y0, min(height, y0 + rows)) for y0 in range(0, height, rows)]


def _check_band(gray, config, y0, y1, stages, bad):
    """The band's local maxima above the threshold; adds to ``bad`` the stages whose rows
    y0..y1 in ``stages`` (None: none compared) differ from the model's.
    """
    band, found = _band(gray, config, y0, y1, records=True)
    if stages is not None:
        bad.update(name for name in STAGES if name not in bad
                   and not np.array_equal(stages[name][y0:y1], band[name]))
    return found


def _selected(found, config):
    """The corner stream of a frame from its bands' local maxima."""
    found = np.concatenate(found) if found else np.zeros((0, 5), np.int64)
    return select(found, config)


def model_corners(gray, config, rows=BAND_ROWS):
    """:func:`harris_fpga.model.corner_records` of the whole frame, band by band."""
    return _selected([_check_band(gray, config, y0, y1, None, set())
                      for y0, y1 in _bands(gray.shape[0], rows)], config)


def primed_threshold(gray, config, rows=BAND_ROWS):
    """:func:`harris_fpga.model.primed_threshold`, band by band: the same value, in the memory
    of a band rather than of the frame.
    """
    if not config.budget:
        return config.threshold
    return budget_threshold(model_corners(gray, config, rows)[:, 2], config.threshold,
                            config.budget)


def model_bands(gray, config, rows=BAND_ROWS):
    """Yield ``(y0, y1, stages)`` for consecutive bands of the model's frame."""
    for y0, y1 in _bands(gray.shape[0], rows):
        yield y0, y1, _band(gray, config, y0, y1)


def mismatches(result, gray, config, rows=BAND_ROWS):
    """Names of the stages (and ``corners``) where a simulation differs from the model."""
    checker = BandChecker(gray, config, rows)
    checker.advance(gray.shape[0], result.stages)
    return checker.finish(result.corners)


class BandChecker:
    """Compares a simulation's stages with the model band by band, in a thread, as the rows
    come out: the model's seconds on a large frame overlap the simulation's.

    Call :meth:`advance` with the live stage arrays as rows complete, :meth:`finish` with the
    corner stream at the end (or :meth:`stop` to give up).
    """

    def __init__(self, gray, config, rows=BAND_ROWS):
        self._gray, self._config, self._rows = gray, config, rows
        self._done, self._stages, self._stopped = 0, None, False
        self._bad, self._corners, self._error = set(), [], None
        self._thread = threading.Thread(target=self._work, daemon=True)
        self._thread.start()

    def advance(self, rows_done, stages):
        """``rows_done`` rows of ``stages`` (arrays filled in place) are final."""
        # Plain assignments, no lock: a Ctrl-C raised in the caller's thread at any point
        # cannot leave anything held.
        self._stages, self._done = stages, rows_done

    def stop(self):
        self._stopped = True
        self._thread.join()

    def finish(self, corners):
        """Names of the stages (and ``corners``: records, offsets and emission order) that
        differ from the model.
        """
        self.advance(self._gray.shape[0], self._stages)
        self._thread.join()
        if self._error is not None:
            raise self._error
        return _names(self._bad, corners, _selected(self._corners, self._config))

    def _work(self):
        try:
            for y0, y1 in _bands(self._gray.shape[0], self._rows):
                while not (self._stopped or self._done >= y1):
                    time.sleep(_POLL_S)
                if self._stopped:
                    return
                self._corners.append(_check_band(self._gray, self._config, y0, y1,
                                                 self._stages, self._bad))
        except Exception as e:          # raised again in the caller's thread by finish()
            self._error = e


def _names(bad, corners, model):
    """The stages in ``bad`` in pipeline order, and ``corners`` if the stream differs."""
    names = [name for name in STAGES if name in bad]
    if not np.array_equal(np.asarray(corners).reshape(-1, 5), model):
        names.append("corners")
    return names


def check_frame(gray, config, corners, stages=None, rows=BAND_ROWS):
    """Compare one frame's corner stream, and its stages if given, with the model's.

    Returns
    -------
    tuple of (list of str, numpy.ndarray)
        The names that differ (as :meth:`BandChecker.finish`) and the model's corner records.
    """
    bad = set()
    found = [_check_band(gray, config, y0, y1, stages, bad)
             for y0, y1 in _bands(gray.shape[0], rows)]
    model = _selected(found, config)
    return _names(bad, corners, model), model


class SequenceChecker:
    """Frames checked in order against :func:`harris_fpga.model.harris_sequence`, one at a
    time and band by band, so that a long sequence needs the memory of one band.

    The model's thresholds follow from the model's own corners, frame after frame, as in
    ``harris_sequence``; a hardware threshold that differs is reported as ``threshold``.
    """

    def __init__(self, rows=BAND_ROWS):
        self._rows = rows
        self._previous = None

    def check(self, gray, config, corners, threshold, stages=None):
        """Names of what differs in the next frame: ``threshold``, the stages (only when
        ``stages`` is given), ``corners``.

        Parameters
        ----------
        gray : numpy.ndarray
            The frame.
        config : HarrisConfig
            The run-time parameters it was presented with.
        corners : numpy.ndarray
            N×5 records the hardware emitted for it.
        threshold : int
            The threshold from its closing record.
        stages : dict[str, numpy.ndarray], optional
            Its captured stages.
        """
        want = frame_threshold(config, self._previous)
        bad, model = check_frame(gray, config.at(threshold=want), corners, stages, self._rows)
        self._previous = (model, want)
        return (["threshold"] if threshold != want else []) + bad


def sample_stages(gray, config, pixels=1 << 20):
    """The model's stages on the whole frame, or on evenly spaced bands of about ``pixels``
    pixels in all where the frame is larger: enough to set display scales from.
    """
    h, w = gray.shape
    if h * w <= pixels:
        return harris_stages(gray, config)
    count = max(1, pixels // (BAND_ROWS * w))
    rows = min(BAND_ROWS, max(1, pixels // (count * w)))
    starts = np.linspace(0, h - rows, count).round().astype(int)
    bands = [_band(gray, config, y0, y0 + rows) for y0 in starts]
    return {name: np.concatenate([band[name] for band in bands]) for name in STAGES}
