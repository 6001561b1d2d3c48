"""The files a sequence run leaves in its output directory, written frame by frame.

=================  ========================================================================
``corners.csv``    every frame's corner stream in emission order, header
                   ``frame,x,y,pixel_x,pixel_y,score`` (the columns of a single image's
                   ``corners.csv`` after the frame's number)
``frames.csv``     one line per frame: ``frame,threshold,corners,cycles,input_stalls,
                   bit_exact``
``overlay.mp4``    H.264, one video frame per frame, the corners drawn as in
                   ``overlay.png``
``report.json``    the per-frame summary and the sequence's totals
=================  ========================================================================

Each frame's lines and video frame are written as the frame comes out of the simulation, so
a sequence of any length needs the memory of a frame; the files go into the staging folder of
an :class:`~harris_fpga.outputs.OutputDir`, which swaps them in together at the end.
"""

import json
from fractions import Fraction

import numpy as np

from .outputs import CSV_HEADER, corner_rows, overlay_image

__all__ = ["SEQUENCE_FILES", "CORNERS_HEADER", "FRAMES_HEADER", "h264_encoder",
           "OverlayVideo", "SequenceWriter"]

#: The files a sequence run writes.
SEQUENCE_FILES = ("corners.csv", "frames.csv", "overlay.mp4", "report.json")

#: Columns of a sequence's ``corners.csv``.
CORNERS_HEADER = ("frame",) + CSV_HEADER

#: Columns of ``frames.csv``.
FRAMES_HEADER = ("frame", "threshold", "corners", "cycles", "input_stalls", "bit_exact")

#: H.264 encoders that take ``crf``, in order of preference (FFmpeg's names).
_ENCODERS = ("libx264", "libopenh264")

#: libx264's constant rate factor: visually lossless, so that 1-pixel markers stay sharp.
_CRF = "17"


def h264_encoder():
    """The name of an H.264 encoder in PyAV's FFmpeg, or None when it has none."""
    import av
    for name in _ENCODERS:
        try:
            av.codec.Codec(name, "w")
        except ValueError:              # UnknownCodecError: not in this build
            continue
        return name
    return None


class OverlayVideo:
    """An H.264 MP4 of overlay frames, encoded as they come.

    Parameters
    ----------
    path : str
        The file to write.
    width, height : int
        The frames' size. yuv420p, the pixel format every player reads, needs even sides: an
        odd side gets one black column or row.
    rate : fractions.Fraction or int
        Frames per second.
    """

    def __init__(self, path, width, height, rate):
        import av
        encoder = h264_encoder()
        if encoder is None:
            raise RuntimeError("this PyAV build has no H.264 encoder")
        self._size = (height, width)
        self._padded = (height + height % 2, width + width % 2)
        self._container = av.open(path, "w", format="mp4")
        stream = self._container.add_stream(encoder, rate=Fraction(rate))
        stream.width, stream.height = self._padded[1], self._padded[0]
        stream.pix_fmt = "yuv420p"
        if encoder == "libx264":
            stream.options = {"crf": _CRF, "preset": "veryfast"}
        self._stream = stream
        self.frames = 0

    def add(self, gray, corners):
        """Encode the next frame: ``gray`` with ``corners`` (N×5 records) drawn over it."""
        import av
        rgb = np.asarray(overlay_image(gray, corners))
        if rgb.shape[:2] != self._padded:
            padded = np.zeros(self._padded + (3,), np.uint8)
            padded[:rgb.shape[0], :rgb.shape[1]] = rgb
            rgb = padded
        frame = av.VideoFrame.from_ndarray(rgb, format="rgb24")
        self._container.mux(self._stream.encode(frame))
        self.frames += 1

    def close(self):
        """Flush the encoder and finish the file."""
        if self._container is None:
            return
        try:
            self._container.mux(self._stream.encode(None))
        finally:
            self._container.close()
            self._container = None


def _csv_line(values):
    return (",".join(str(int(v)) for v in values) + "\n").encode()


class SequenceWriter:
    """The four :data:`SEQUENCE_FILES` of a run, written frame by frame into a staging folder.

    Parameters
    ----------
    out : harris_fpga.outputs.OutputDir
        Entered; the files appear in its directory when it is left.
    width, height : int
        The frames' size.
    rate : fractions.Fraction or int
        Frames per second of ``overlay.mp4``.

    Use as a context manager around the frames; leaving it closes the files, whether the run
    completed or not (the output directory then keeps or drops them).
    """

    def __init__(self, out, *, width, height, rate):
        self._out = out
        self._corners = open(out.file("corners.csv"), "wb")
        self._frames = open(out.file("frames.csv"), "wb")
        self._video = None
        try:
            self._corners.write((",".join(CORNERS_HEADER) + "\n").encode())
            self._frames.write((",".join(FRAMES_HEADER) + "\n").encode())
            self._video = OverlayVideo(out.file("overlay.mp4"), width, height, rate)
        except BaseException:
            self.close()
            raise

    def __enter__(self):
        return self

    def __exit__(self, kind, value, traceback):
        self.close()
        return False

    def add(self, index, gray, corners, *, threshold, cycles, input_stalls, bit_exact):
        """Write frame ``index``: its corner records (N×5), its line of ``frames.csv`` and
        its video frame.
        """
        self._corners.write(corner_rows(corners, frame=index))
        self._frames.write(_csv_line((index, threshold, len(corners), cycles, input_stalls,
                                      bool(bit_exact))))
        self._video.add(gray, corners)

    def write_report(self, report):
        """Write ``report.json`` (a JSON-ready dict)."""
        # Encoded into the file piece by piece: a long sequence's per-frame lines, encoded
        # whole, would take several times their size in memory at once.
        with open(self._out.file("report.json"), "w", encoding="utf-8") as f:
            json.dump(report, f, indent=2)
            f.write("\n")

    def close(self):
        """Close every file (the video's encoder flushed first)."""
        try:
            if self._video is not None:
                self._video.close()
        finally:
            self._corners.close()
            self._frames.close()
