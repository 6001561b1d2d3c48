"""Frame sequences through the detector, back to back or at a video mode's timing.

A board sees frames one after another with nothing between them but blanking: one elaboration,
one simulator (or one Verilator process) runs the whole sequence, so the budget carries each
frame's threshold to the next as in :func:`harris_fpga.model.harris_sequence`. Frames are
taken from the caller's iterable one at a time and each frame's result is handed back as soon
as its closing record is out, so a sequence of any length runs in the memory of a few frames.

With a video mode the source is a camera: it cannot wait. A cycle on which it offers a pixel
and the detector is not ready is an input stall, counted per frame; the pixel is held until
taken (the stream rules) and the next one offered at its own time or, if that has passed, on
the cycle after.
"""

import time

from ..config import HarrisConfig
from ..video_modes import VideoMode
from . import BACKENDS, check_image
from .stalls import check_stall_and_seed

__all__ = ["simulate_sequence"]


def simulate_sequence(frames, config=None, *, backend="pysim", mode=None,
                      taps=lambda index: True, stall=0.0, seed=0, progress=None,
                      building=None, cache_dir=None, fabric=None):
    """Stream a sequence of frames through one instance of the RTL.

    Parameters
    ----------
    frames : iterable of (numpy.ndarray, HarrisConfig)
        Each a 2-D uint8 image and the run-time parameters presented with it (``threshold``,
        ``budget``, ``all_maxima``), as :func:`harris_fpga.model.harris_sequence` takes them;
        with a budget the first frame's threshold is the caller's (the command lines prime it
        with :func:`harris_fpga.model.primed_threshold`). Consumed lazily, ahead of the frame
        being simulated by one frame at most with pysim and three with Verilator, and so
        ahead of the results: a source must not wait for them. Every frame has the first's
        size and ``config``'s hardware.
    config : HarrisConfig, optional
        The design (default: ``HarrisConfig()``).
    backend : str
        ``"pysim"`` or ``"verilator"``; both give the same cycles.
    mode : VideoMode, optional
        The camera timing: pixel (x, y) of frame n is offered from cycle ``n · frame_cycles
        + y · h_total + x`` on; every other cycle is blanking. Frames must fit its active
        area. The outputs are always ready. None: pixels back to back, as :func:`.simulate`.
    taps : callable(index) -> bool
        Whether frame ``index``'s per-pixel stages are captured (called as the frame is taken
        from ``frames``, by the Verilator backend from a thread of its own). The corner
        stream always is; leaving the taps out is most of the speed of a long sequence.
    stall : float
        Without a mode only: per-cycle probability of an input bubble and, independently, of
        each output's back-pressure, drawn as :func:`.simulate` draws them.
    seed : int
        Seed of the stall pattern.
    progress : callable(index, rows_done, partial SimResult), optional
        Called as each row of a captured frame's taps comes out; ``partial`` shares the
        engine's arrays.
    building : callable, optional
        Verilator only: entered around a first compile (see :func:`.verilator.compile_model`).
    cache_dir : path-like, optional
        Verilator only: where compiled models are kept (default:
        :func:`.verilator.default_cache_dir`).
    fabric : Fabric, optional
        How the detector is built (default: ``Fabric()``, the generic fabric); a board's
        (:mod:`harris_fpga.boards.fabrics`) runs the sequence as that board builds the design,
        cycle for cycle, on either engine.

    Returns
    -------
    iterator of FrameResult
        One per frame, in order, each yielded once its closing record is out.

    Raises
    ------
    ValueError
        At once for a bad argument; while iterating, for a frame the design cannot take (its
        size, type or hardware), after the frames before it.
    RuntimeError
        If the design breaks its stream framing, or the Verilator model cannot be built.
    """
    config = HarrisConfig() if config is None else config
    if not isinstance(config, HarrisConfig):
        raise TypeError(f"config must be a HarrisConfig, not {config!r}")
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {', '.join(BACKENDS)}, not {backend!r}")
    if mode is not None and not isinstance(mode, VideoMode):
        raise TypeError(f"mode must be a VideoMode or None, not {mode!r}")
    check_stall_and_seed(stall, seed)
    if mode is not None and stall:
        raise ValueError("a video mode's source cannot stall: stall must be 0 with a mode")
    if not callable(taps):
        raise TypeError(f"taps must be callable, not {taps!r}")
    if progress is not None and not callable(progress):
        raise TypeError(f"progress must be callable, not {progress!r}")
    if (building is not None or cache_dir is not None) and backend != "verilator":
        raise ValueError("building and cache_dir are only for the verilator backend")
    # The fabric's module brings in Amaranth, which a host program loads only to simulate.
    from ..gateware.fabric import Fabric, check_fabric
    fabric = Fabric() if fabric is None else fabric
    check_fabric(fabric)
    timing = None if mode is None else (mode.h_total, mode.frame_cycles)
    checked = _checked(frames, config, mode, taps)
    if backend == "pysim":
        from .pysim import pysim_sequence
        engine = pysim_sequence(checked, config, timing=timing, stall=stall, seed=seed,
                                progress=progress, fabric=fabric)
    else:
        from .verilator_sequence import verilator_sequence
        engine = verilator_sequence(checked, config, timing=timing, stall=stall, seed=seed,
                                    progress=progress, building=building,
                                    cache_dir=cache_dir, fabric=fabric)
    return _timed(engine)


def _checked(frames, config, mode, taps):
    """``(index, gray, given, tapped)`` for each frame, checked as it is taken."""
    size = None
    for index, (gray, given) in enumerate(frames):
        gray = check_image(gray, config)
        if not isinstance(given, HarrisConfig) or given.hardware != config.hardware:
            raise ValueError(f"frame {index}'s design {given!r} is not the simulated "
                             f"{config!r}")
        if size is None:
            size = gray.shape
            if mode is not None and (gray.shape[1] > mode.width or gray.shape[0] > mode.height):
                raise ValueError(f"a {gray.shape[1]}×{gray.shape[0]} frame is larger than "
                                 f"{mode.name}'s {mode.width}×{mode.height} active area")
        elif gray.shape != size:
            raise ValueError(f"frame {index} is {gray.shape[1]}×{gray.shape[0]}, the sequence "
                             f"{size[1]}×{size[0]}")
        yield index, gray, given, bool(taps(index))


def _timed(engine):
    """Each capture as its FrameResult, with the wall seconds since the frame before's came
    out: what a frame costs as the caller sees it. The Verilator harness runs ahead in its own
    process while the caller works, so the seconds spent waiting on it would leave its share
    uncounted.
    """
    last = time.perf_counter()
    for index, capture in engine:
        now = time.perf_counter()
        yield capture.frame_result(index, wall_s=now - last)
        last = now
