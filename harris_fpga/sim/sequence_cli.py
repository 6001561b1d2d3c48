"""``python -m harris_fpga.sim PATH...`` on a sequence: frames back to back at video timing.

A folder of images, a video, several images (or a glob pattern) or the built-in sequence go
through one instance of the cycle-accurate design, each frame offered at a video mode's pixel
times (or back to back with ``--timing none``), as from a camera. Each frame's corner stream
and threshold are checked bit for bit against the golden model of the same frames back to back
(:func:`harris_fpga.model.harris_sequence`, computed a frame at a time beside the simulation),
and the stages of the last frame (or, with ``--check-stages all``, of every frame). Corners
are tracked from frame to frame, as are scikit-image's and OpenCV's on the same frames; the
outputs (:mod:`harris_fpga.sequence_outputs`) are written as the frames come, and the
dashboard (:mod:`harris_fpga.sequence_dashboard`) shows them live.

One image keeps the command's single-image path (:mod:`.cli`); this module takes over when
the input is not one image. Exit status as there, and 1 also when the input stalled under a
video timing: the hardware did not keep up with the camera.
"""

import argparse
import contextlib
import itertools
import math
import os
import sys
import time
from fractions import Fraction

import numpy as np

from ..cli_parser import int_in
from ..config import HarrisConfig
from ..frames import VIDEO_SUFFIXES, FrameError, builtin_sequence, open_frames, parse_frame_range
from ..outputs import OutputDir
from ..reference import TOLERANCE
from ..sequence_outputs import SEQUENCE_FILES, SequenceWriter, h264_encoder
from ..tracking import EPS
from ..video_modes import MODES
from . import cli
from .choice import expected_cycles
from .golden import primed_threshold
from .sequence_run import SequenceRun

__all__ = ["add_options", "is_sequence", "run", "default_mode", "BUILTIN_FRAMES"]

#: Frames of ``--builtin-sequence`` without a count.
BUILTIN_FRAMES = 30

#: The overlay video's frame rate without a video timing.
_UNTIMED_FPS = 30

#: Frames whose stages the dashboard shows, spread evenly over the sequence (the last one
#: always): capturing a frame's taps costs the simulation most of its speed.
_SHOWN_FRAMES = 50

#: Frames named in the line that says which differ from the golden model.
_NAMED_FRAMES = 5

_SEQUENCE_OPTIONS = ("--frames", "--timing", "--check-stages")


def _frame_range(text):
    try:
        return parse_frame_range(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def add_options(parser):
    """Add the sequence options to the command's parser (:func:`.cli.build_parser`)."""
    parser.add_argument("--builtin-sequence", nargs="?", const=BUILTIN_FRAMES,
                        type=int_in(1), metavar="N",
                        help=f"instead of a PATH, the bundled photo under a known pan, "
                             f"rotation and zoom, N frames (default {BUILTIN_FRAMES})")
    parser.add_argument("--frames", type=_frame_range, metavar="A:B[:STEP]",
                        help="a sequence's frames A to B−1 (every STEP-th), numbered from 0; "
                             "A or B may be left out or negative, as in Python")
    parser.add_argument("--timing", choices=tuple(MODES) + ("none",),
                        help="the video mode a sequence's frames arrive at, as from a camera "
                             "(default: the smallest standard mode that holds the frame; "
                             "'test' is a made-up 32×20 mode); none: back to back")
    parser.add_argument("--check-stages", choices=("last", "all"), default="last",
                        help="the frames whose stages are checked against the golden model "
                             "(every frame's corners and threshold always are; default: "
                             "%(default)s)")


def is_sequence(args):
    """Whether the command's input is a sequence rather than one image.

    One image keeps the single-image path, including its errors (a missing file is one); a
    folder, a video (:data:`~harris_fpga.frames.VIDEO_SUFFIXES`), several paths, a pattern
    that names no file, or ``--builtin-sequence`` are sequences.

    Raises
    ------
    cli._UsageError
        For a sequence option with one image, or ``--builtin-sequence`` with a PATH.
    """
    paths = args.image
    if args.builtin_sequence is not None:
        if paths:
            raise cli._UsageError(f"--builtin-sequence takes no PATH, not {paths[0]}")
        return True
    if len(paths) > 1:
        return True
    path = paths[0] if paths else None
    if path is not None and (os.path.isdir(path) or path.lower().endswith(VIDEO_SUFFIXES)
                             or (not os.path.exists(path) and any(c in path for c in "*?["))):
        return True
    given = [option for option in _SEQUENCE_OPTIONS
             if getattr(args, option[2:].replace("-", "_")) not in (None, "last")]
    if given:
        raise cli._UsageError(f"{given[0]} is for a sequence (a folder, a video, several "
                              f"images or --builtin-sequence), not one image")
    return False


def default_mode(width, height):
    """The smallest standard video mode whose active area holds a width × height frame, or
    None when none does.
    """
    fitting = [mode for name, mode in MODES.items() if name != "test"
               and width <= mode.width and height <= mode.height]
    return min(fitting, key=lambda mode: mode.width * mode.height, default=None)


def _timing(args, width, height):
    """The video mode (None: back to back) and the phrase that says which and why."""
    if args.timing == "none":
        if args.stall:
            return None, f"none (back to back, input bubbles and back-pressure at {args.stall})"
        return None, "none (back to back)"
    if args.stall:
        raise cli._UsageError("--stall needs --timing none: a camera cannot wait")
    if args.timing is None:
        mode = default_mode(width, height)
        if mode is None:
            largest = max(MODES.values(), key=lambda m: m.width * m.height)
            raise cli._UsageError(f"the {width}×{height} frames are larger than every video "
                                  f"mode (up to {largest.width}×{largest.height}): use "
                                  f"--timing none")
        return mode, f"{mode.name} (the smallest standard mode that holds the frame)"
    mode = MODES[args.timing]
    if width > mode.width or height > mode.height:
        raise cli._UsageError(f"the {width}×{height} frames are larger than {mode.name}'s "
                              f"{mode.width}×{mode.height} active area")
    return mode, f"{mode.name}, as asked"


def _open(args):
    """The frames, opened and checked, and the phrase that names them."""
    if args.builtin_sequence is not None:
        source = builtin_sequence(args.builtin_sequence, select=args.frames)
        return source, f"the built-in sequence ({source.motion} camera motion)"
    source = open_frames(args.image, args.frames)
    if source.kind in ("video", "folder"):
        return source, args.image[0]
    paths = args.image
    return source, paths[0] if len(paths) == 1 else f"{paths[0]} and {len(paths) - 1} more"


def _shown(count):
    """The frames whose stages the dashboard shows."""
    step = max(1, math.ceil(count / _SHOWN_FRAMES))
    return set(range(0, count, step)) | {count - 1}


def output_dir(args):
    """``--out`` for a sequence, with the recording when it goes into it."""
    return OutputDir(args.out, names=SEQUENCE_FILES,
                     extra=(cli._inside(args.save_rrd, args.out) or "",))


def run(args, out):
    """The command on a sequence into ``out`` (:func:`output_dir`); returns the exit status
    (see :func:`.cli.main`).
    """
    try:
        return _run(args, out)
    except FrameError as e:
        raise cli._UsageError(str(e)) from None


def _checked(args, out):
    """Everything that can be refused before any work: the output paths, the frames, the
    timing, the design and the viewer.

    Returns
    -------
    tuple
        ``(source, what, mode, timing, design, viewer, hint)``: the frames and the phrase
        naming them, the video mode and the phrase saying which, the design, the viewer and the
        line saying how to view the run, if any.
    """
    cli._check_paths(args, out)
    if cli._inside(args.save_rrd, args.out) in SEQUENCE_FILES:
        raise cli._UsageError(f"--save-rrd {args.save_rrd}: the name of an output file")
    if args.vcd is not None:
        raise cli._UsageError("--vcd is for one image: a sequence's waveform would be "
                              "gigabytes")
    source, what = _open(args)
    height, width = source.size
    if max(width, height) > HarrisConfig.MAX_SIZE:
        raise cli._UsageError(f"{source.names[0]}: the frame is {width}×{height}; corner "
                              f"records hold coordinates up to {HarrisConfig.MAX_SIZE}")
    design = cli._design(args, width)
    if width > design.max_width:
        raise cli._UsageError(f"{source.names[0]}: the frame is {width} pixels wide, more "
                              f"than --max-width {design.max_width}")
    mode, timing = _timing(args, width, height)
    viewer, hint = cli._viewer(args.viewer)
    if viewer == "web":
        cli._check_ports(args)
    if h264_encoder() is None:
        raise cli._UsageError("overlay.mp4 needs an H.264 encoder, and this PyAV build has "
                              "none (pip install av)")
    return source, what, mode, timing, design, viewer, hint


def _run(args, out):
    source, what, mode, timing, design, viewer, hint = _checked(args, out)
    height, width = source.size
    rrd_inside = cli._inside(args.save_rrd, args.out)
    if hint:
        print(hint, file=sys.stderr)
    pixels = source.count * width * height
    cycles = source.count * (mode.frame_cycles if mode is not None else
                             round(expected_cycles(width * height, args.stall)))
    backend, choice = cli._backend(args, pixels, design, cycles)
    print(f"{what}: {source.count} frames of {width}×{height}, timing {timing}, gaussian "
          f"{design.gaussian}, max width {design.max_width}", flush=True)
    print(choice, flush=True)

    frames = iter(source)
    first = next(frames)
    priming = cli._Background(primed_threshold, first[2], design)
    try:
        compile_s = cli._compile(design, backend)
        config = design.at(threshold=priming.result())
    finally:
        priming.cancel()
    mode_phrase = cli._mode(config, primed=bool(design.budget))
    print(f"corners: {mode_phrase}", flush=True)

    dashboard = None
    with out, out.writing():
        try:
            if viewer != "none" or args.save_rrd is not None:
                dashboard = _dashboard(args, out, viewer, first[2], config)
            rate = Fraction(mode.pixel_hz, mode.frame_cycles) if mode else _UNTIMED_FPS
            with SequenceWriter(out, width=width, height=height, rate=rate) as writer:
                progress = cli._Progress(pixels)
                try:
                    runner = SequenceRun(
                        config, writer=writer, dashboard=dashboard, progress=progress,
                        truth=source.ground_truth if source.kind == "builtin" else None)
                    _stream(itertools.chain([first], frames), source.count, config, backend,
                            mode, args, runner, shown=set() if dashboard is None
                            else _shown(source.count))
                finally:
                    progress.close()
                report = _report(runner, config, backend, mode, width, height, compile_s,
                                 out.files)
                writer.write_report(report)
            if dashboard is not None:
                dashboard.close_recording(keep=True)
                if args.save_rrd is not None and rrd_inside is None:
                    cli._place(out.file(".recording.rrd"), args.save_rrd)
        except BaseException:
            # The recording goes before the staging folder it is written into.
            if dashboard is not None:
                dashboard.close(keep_recording=False)
            raise

    failed = _print_summary(report, mode_phrase, mode, args)
    if dashboard is not None:
        if viewer == "web":
            cli._serve(dashboard, args.serve_seconds)
        dashboard.close()
    return 1 if failed else 0


def _stream(frames, count, config, backend, mode, args, runner, *, shown):
    """Run the engine over the frames, each result handed to ``runner`` as it comes."""
    from .sequence import simulate_sequence
    last = count - 1
    everything = args.check_stages == "all"

    def fed():
        for position, (index, name, gray) in enumerate(frames):
            runner.hold(position, index, name, gray)
            yield gray, config

    # Taps for the frames checked or shown only: capturing them costs most of the speed.
    results = simulate_sequence(fed(), config, backend=backend, mode=mode,
                                taps=lambda i: everything or i == last or i in shown,
                                stall=args.stall, seed=args.seed,
                                building=cli._compiling if backend == "verilator" else None)
    # Closed when the run stops early too: the engine's process and thread end with it.
    with contextlib.closing(results):
        for result in results:
            runner.add(result, last=result.index == last)


def _spread(values):
    """Median, least and most of per-frame figures."""
    values = np.asarray(values, dtype=float)
    return dict(median=round(float(np.median(values)), 4), min=round(float(values.min()), 4),
                max=round(float(values.max()), 4))


def _report(runner, config, backend, mode, width, height, compile_s, files):
    """The contents of a sequence's ``report.json``."""
    frames = runner.frames
    pixels = len(frames) * width * height
    sim_s = sum(frame["wall_s"] for frame in frames)
    references = {
        kind: {key: _spread([f["reference"][kind][key] for f in frames])
               for key in ("precision", "recall", "f1")}
        | dict(tolerance_px=TOLERANCE, n=_spread([f["reference"][kind]["n"] for f in frames]),
               ours=_spread([f["reference"][kind]["ours"] for f in frames]))
        for kind in frames[0]["reference"]}
    return dict(
        width=int(width), height=int(height), backend=backend, config=config.to_json(),
        timing="none" if mode is None else mode.name,
        frame_cycles=None if mode is None else mode.frame_cycles,
        frames=len(frames), pixels=pixels,
        cycles=int(frames[-1]["end_cycle"] + 1),
        corners=int(sum(frame["corners"] for frame in frames)),
        bit_exact=all(frame["bit_exact"] for frame in frames),
        stages_checked=[frame["frame"] for frame in frames if frame["stages_checked"]],
        input_stalls=int(sum(frame["input_stalls"] for frame in frames)),
        wall_s=round(time.perf_counter() - runner.started + compile_s, 3),
        compile_s=round(compile_s, 3), sim_s=round(sim_s, 3),
        simulated_pixels_per_s=round(pixels / max(sim_s, 1e-9)),
        reference=references, tracking=runner.tracking(), files=list(files),
        per_frame=frames)


def _print_summary(report, mode_phrase, mode, args):
    """The closing lines; returns whether the run failed (exit status 1)."""
    frames = report["per_frame"]
    counts = [frame["corners"] for frame in frames]
    print(f"{report['corners']} corners in {report['frames']} frames ({min(counts)} to "
          f"{max(counts)} a frame), {mode_phrase}; {report['cycles']:,} cycles; "
          f"{report['wall_s']:.2f} s (" + (f"{report['compile_s']:.1f} s of it compiling the "
                                           f"model, " if report["compile_s"] >= 0.5 else "")
          + f"{report['simulated_pixels_per_s']:,} simulated pixels/s)")
    for kind, what in (("strongest", "its strongest"),
                       ("same_rule", "its corners under the same grid rule")):
        if kind in report["reference"]:
            figures = report["reference"][kind]
            print(f"scikit-image agreement per frame, against {what} ({TOLERANCE} px): F1 "
                  f"median {figures['f1']['median']:.3f} ({figures['f1']['min']:.3f} to "
                  f"{figures['f1']['max']:.3f}), precision {figures['precision']['median']:.3f}"
                  f", recall {figures['recall']['median']:.3f}")
    transitions = len(frames) - 1
    print(f"tracking over {transitions} transition{'' if transitions == 1 else 's'} "
          f"(pyramidal Lucas-Kanade; a track continues within {EPS} px of a detection)"
          + (":" if transitions else ""))
    for row in report["tracking"] if transitions else ():
        truth = (f"; against the true motion {row['truth_survival_mean']:.3f}"
                 if "truth_survival_mean" in row else "")
        print(f"  {row['detector']:<28} survival {row['survival_mean']:.3f} (median "
              f"{row['survival_median']:.3f}), {row['tracks']} tracks, median length "
              f"{row['median_track_length']:g} frame"
              f"{'' if row['median_track_length'] == 1 else 's'}{truth}")
    stalled = [frame for frame in frames if frame["input_stalls"]]
    if mode is not None:
        print(f"input stalls at {mode.name}: {report['input_stalls']}"
              + (" (the hardware kept up)" if not stalled else ""))
    else:
        print(f"input stalls: {report['input_stalls']} (back to back)")
    bad = [frame for frame in frames if not frame["bit_exact"]]
    checked = report["stages_checked"]
    if len(checked) == len(frames):
        stages = "every frame's stages"
    elif len(checked) <= _NAMED_FRAMES:
        stages = (f"the stages of frame{'s' if len(checked) > 1 else ''} "
                  f"{', '.join(map(str, checked))}")
    else:
        stages = f"the stages of {len(checked)} frames from {checked[0]} to {checked[-1]}"
    print(f"bit exact against the golden model: {'NO' if bad else 'yes'} (every frame's "
          f"corners and threshold, {stages})")
    print(f"wrote {os.path.join(args.out, '')}{{{','.join(SEQUENCE_FILES)}}}"
          + (f" and {args.save_rrd}" if args.save_rrd else ""))
    if bad:
        named = ", ".join(f"frame {f['frame']} ({', '.join(f['differs'])})"
                          for f in bad[:_NAMED_FRAMES])
        more = f" and {len(bad) - _NAMED_FRAMES} more frames" if len(bad) > _NAMED_FRAMES else ""
        print(f"error: the hardware differs from the golden model in {named}{more}",
              file=sys.stderr, flush=True)
    if mode is not None and stalled:
        first = stalled[0]
        print(f"error: the input stalled at frame {first['frame']}, cycle "
              f"{first['first_stall_cycle']:,}: the hardware did not keep up with "
              f"{mode.name} ({report['input_stalls']} stalled cycles in {len(stalled)} "
              f"frames)", file=sys.stderr, flush=True)
    return bool(bad) or (mode is not None and bool(stalled))


def _dashboard(args, out, viewer, gray, config):
    from ..dashboard import display_scales
    from ..sequence_dashboard import SequenceDashboard
    from .golden import sample_stages
    recording = out.file(cli._inside(args.save_rrd, args.out) or ".recording.rrd")
    dashboard = SequenceDashboard(
        gray=gray, scales=display_scales(sample_stages(gray, config)), viewer=viewer,
        save_rrd=None if args.save_rrd is None else recording, web_port=args.web_port,
        grpc_port=args.grpc_port, cell=config.cell if config.selects else None)
    dashboard.start()
    if dashboard.url:
        print(f"Dashboard: {dashboard.url}", flush=True)
    return dashboard
