"""``python -m harris_fpga.sim [IMAGE]``: stream a photo through the cycle-accurate detector.

The design is elaborated for the image's width (or ``--max-width``), the frame goes through
the simulator, every stage it outputs is checked bit for bit against the golden model and its
corners are compared with scikit-image's. A rerun dashboard shows the stages filling in; the
results land in ``--out`` (see :mod:`harris_fpga.outputs`).

Exit status: 0 on success, 1 if the hardware disagrees with the golden model, 2 for bad input
or outputs that cannot be written (one line on stderr, the earlier outputs kept), 130 when
interrupted, 143 when terminated (nothing written in either case unless the outputs were in
place by then, which the line says, and no temporary file or tool left behind).
"""

import argparse
import contextlib
import errno
import math
import multiprocessing
import os
import shutil
import signal
import socket
import sys
import threading
import time
from dataclasses import replace

from ..cli_signals import CUT_SHORT, cut_short
from .. import widths as fx
from ..cli_parser import OneLineParser, int_in
from ..config import FRONT_END, HarrisConfig
from ..config_args import ConfigError, add_config_arguments, from_args
from ..dashboard import (VIEWERS, Dashboard, display_available, display_scales,
                         viewer_executable)
from ..image import ImageError, default_image_path, load_gray
from ..outputs import (OUTPUT_FILES, OutputDir, OutputError, make_report, temporary_sibling,
                       write_outputs, written_so_far)
from ..reference import (PEAKS, TOLERANCE, agreement, same_rule_reference, skimage_corners,
                         strongest)
from . import BACKENDS
from .choice import PYSIM_BUDGET_S, choose_backend, duration, pysim_seconds
from .golden import BandChecker, primed_threshold, sample_stages
from .model_cache import CacheError
from .stalls import MAX_SEED, MAX_STALL

PROG = "python -m harris_fpga.sim"


class _UsageError(Exception):
    """Bad input found after parsing; the message is the one line the user sees."""


def _number(accept, bound):
    """A float option that ``accept(value)`` (NaN never passes) must hold for."""
    def parse(text):
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
        if not accept(value):
            raise argparse.ArgumentTypeError(f"must be {bound}, not {text}")
        return value
    return parse


_stall = _number(lambda p: 0 <= p <= MAX_STALL,
                 f"in [0, {MAX_STALL}] (beyond, nearly every cycle stalls)")
_seconds = _number(lambda s: s >= 0, "at least 0")


def build_parser():
    """The command line, documented in ``--help``."""
    p = OneLineParser(
        prog=PROG,
        description="Stream an image through the cycle-accurate Harris detector, watch every "
                    "stage in a live rerun dashboard, check it bit for bit against the golden "
                    "model and compare its corners with scikit-image.")
    p.add_argument("image", nargs="*", metavar="PATH",
                   help="any image Pillow reads, converted to 8-bit gray "
                        "(default: the bundled 320×240 photo); or a sequence: a folder of "
                        "images, a video, several images or a glob pattern")
    p.add_argument("--backend", choices=("auto",) + BACKENDS, default="auto",
                   help="auto (default): Amaranth's simulator where it finishes in about a "
                        "minute, else Verilator; pysim: Amaranth's simulator; verilator: the "
                        "same design compiled by Verilator, much faster")
    p.add_argument("--viewer", choices=VIEWERS, default=None,
                   help="spawn: native rerun viewer (the rerun command, on PATH or beside "
                        "the Python interpreter); web: serve rerun's web viewer and print its "
                        "URL; none (default: spawn when a display and the viewer are "
                        "available, else none)")
    p.add_argument("--save-rrd", metavar="FILE", help="also save the recording (view: rerun FILE)")
    add_config_arguments(p, FRONT_END, ("budget", "threshold", "cell", "per_cell",
                                        "all_maxima", "gaussian", "max_width"),
                         shown={"max_width": "the image's width"})
    p.add_argument("--stall", type=_stall, default=0.0, metavar="P",
                   help=f"per-cycle probability (at most {MAX_STALL}) of an input bubble and "
                        f"of output back-pressure")
    p.add_argument("--seed", type=int_in(0, MAX_SEED), default=0, metavar="S",
                   help="seed of the --stall pattern, 0..2**64-1 (default: %(default)s)")
    p.add_argument("--vcd", metavar="FILE", help="write a VCD waveform (pysim only)")
    p.add_argument("--out", metavar="DIR", default="out",
                   help="output directory, replaced whole by the run (default: %(default)s)")
    p.add_argument("--web-port", type=int_in(1, 65535), default=9090, metavar="PORT",
                   help="web viewer HTTP port (default: %(default)s)")
    p.add_argument("--grpc-port", type=int_in(1, 65535), default=9876, metavar="PORT",
                   help="port of the rerun data server the viewer reads (default: %(default)s)")
    p.add_argument("--serve-seconds", type=_seconds, metavar="S",
                   help="with --viewer web, stop serving S seconds after the run "
                        "(default: serve until Ctrl-C)")
    from .sequence_cli import add_options
    add_options(p)
    return p


def _design(args, width):
    """The hardware the run elaborates, with the options' run-time parameters: the front end
    of :data:`~harris_fpga.config.FRONT_END`, its lines the image's ``width``, unless the
    options change it.
    """
    try:
        return from_args(args, replace(FRONT_END, max_width=width))
    except ConfigError as e:
        raise _UsageError(str(e)) from None


def _mode(config, *, primed):
    """Which corners the run emits, and where its threshold came from, in a phrase."""
    if config.cell is None:
        which = "every local maximum (no grid)"
    elif config.all_maxima:
        which = f"every local maximum (--all-maxima, {config.cell}-px grid built)"
    else:
        which = f"the {config.per_cell} strongest per {config.cell}-px cell"
    if primed:
        source = (f"budget {config.budget}, threshold {config.threshold} primed by the golden "
                  f"model (the budget's pick after one look at the image)")
    else:
        source = f"threshold {config.threshold} fixed"
    return f"{which}, {source}, sub-pixel in 1/{1 << fx.SUBPIXEL_BITS} px"


def _check_file_target(path, option, *, may_create_parent=False):
    if os.path.isdir(path):
        raise _UsageError(f"{option} {path}: is a directory")
    parent = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(parent) and may_create_parent:
        parent = os.path.dirname(parent)
    if not os.path.isdir(parent):
        raise _UsageError(f"{option} {path}: {parent} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise _UsageError(f"{option} {path}: cannot write to {parent}")


def _inside(target, directory):
    """The name of the file ``target`` when it goes straight into ``directory`` (through
    symbolic links too), else None: it is then written with the run's outputs.
    """
    if target is None or not directory:
        return None
    target = os.path.abspath(target)
    if os.path.realpath(os.path.dirname(target)) != os.path.realpath(directory):
        return None
    return os.path.basename(target)


def _output_dir(args):
    """``--out``, with the recording and the waveform when they go into it."""
    return OutputDir(args.out, extra=(_inside(args.save_rrd, args.out) or "",
                                      _inside(args.vcd, args.out) or ""))


def _check_paths(args, out):
    """Refuse unusable output paths before spending minutes on a simulation."""
    try:
        out.check()
    except OutputError as e:
        raise _UsageError(f"--out {e}" if args.out else "--out: an empty path") from None
    for option, target in (("--save-rrd", args.save_rrd), ("--vcd", args.vcd)):
        if target is None:
            continue
        name = _inside(target, args.out)
        if name in OUTPUT_FILES:
            raise _UsageError(f"{option} {target}: the name of an output file")
        if name is None:
            # The recording's folder is made at the end, as --out is, so it may not exist yet.
            _check_file_target(target, option, may_create_parent=option == "--save-rrd")
    if (args.save_rrd is not None and args.vcd is not None
            and os.path.realpath(args.save_rrd) == os.path.realpath(args.vcd)):
        raise _UsageError(f"--vcd {args.vcd}: the file --save-rrd writes")
    if args.vcd is not None and args.backend == "verilator":
        raise _UsageError("--vcd needs --backend pysim")
    if args.serve_seconds is not None and args.viewer != "web":
        raise _UsageError("--serve-seconds needs --viewer web")


def _check_ports(args):
    """Refuse ports that are taken: rerun's servers would only fail later, in the background."""
    for option, port in (("--grpc-port", args.grpc_port), ("--web-port", args.web_port)):
        with socket.socket() as s:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            try:
                s.bind(("0.0.0.0", port))
            except OSError as e:
                raise _UsageError(f"{option} {port}: {e.strerror}") from None


def _viewer(requested):
    """The viewer to use, and a hint line when the request cannot be met here."""
    if requested in ("web", "none"):
        return requested, None
    if not display_available():
        return "none", ("no display for the native viewer: use --viewer web (and open the "
                        "printed URL), or --save-rrd FILE and then `rerun FILE` where a "
                        "display is")
    if viewer_executable() is None:
        return "none", (f"no rerun viewer on PATH or beside {sys.executable}: use --viewer web "
                        f"(and open the printed URL), or --save-rrd FILE and then "
                        f"`{sys.executable} -m rerun_cli FILE`")
    return "spawn", None


def _backend(args, pixels, config, cycles=None):
    """The engine, and the one line that says which and why (``cycles``: see
    :func:`.choice.choose_backend`).
    """
    if args.backend == "auto":
        backend, reason = choose_backend(pixels, config, stall=args.stall,
                                         vcd=args.vcd is not None, cycles=cycles)
        return backend, f"backend: {backend} (chosen: {reason})"
    if args.backend == "pysim":
        estimate = pysim_seconds(pixels, config, args.stall, cycles)
        return "pysim", (f"backend: pysim, as asked: about {duration(estimate)} for "
                         f"{pixels:,} pixels" + ("; --backend verilator takes seconds"
                                                 if estimate > PYSIM_BUDGET_S else ""))
    return "verilator", "backend: verilator, as asked"


class _Background:
    """A function run in a forked process (scikit-image's corners, the golden model's look at
    the image), at a lower priority than the command's own work: beside a first compile, which
    the run waits for, they would otherwise take half its cores.

    The child ignores Ctrl-C, which the parent handles, and is killed if the run stops.
    """

    def __init__(self, function, *args):
        context = multiprocessing.get_context("fork")
        self._receive, send = context.Pipe(duplex=False)
        self._process = context.Process(target=_child, args=(send, function, args),
                                        daemon=True)
        self._process.start()
        send.close()
        self._done = None

    def ready(self):
        """Whether :meth:`result` would return at once."""
        return self._done is not None or self._receive.poll()

    def result(self):
        if self._done is None:
            self._done = self._receive.recv()
            self._process.join()
        value, error = self._done
        if error is not None:
            raise RuntimeError(error)
        return value

    def cancel(self):
        if self._process.is_alive():
            self._process.kill()
        self._process.join()
        self._receive.close()


#: Niceness added to the background processes.
_BACKGROUND_NICE = 10


def _child(send, function, args):
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    os.nice(_BACKGROUND_NICE)
    try:
        send.send((function(*args), None))
    except Exception as e:              # handed to the parent, which reports it
        send.send((None, f"{type(e).__name__}: {e}"))


class _Progress:
    """Rows done, as a bar on a terminal and as a line per quarter in a log."""

    def __init__(self, total):
        self._total = total
        self._stream = stream = sys.stderr
        self._bar = None
        self._next = 0.25
        self._started = time.perf_counter()
        if stream.isatty():
            from tqdm import tqdm
            self._bar = tqdm(total=total, unit="px", unit_scale=True, desc="simulating",
                             file=stream, mininterval=0.5)

    def update(self, done):
        if self._bar is not None:
            self._bar.update(done - self._bar.n)
            return
        while done >= self._next * self._total:
            elapsed = time.perf_counter() - self._started
            print(f"simulating: {self._next:.0%} ({done:,} of {self._total:,} pixels) after "
                  f"{elapsed:.0f} s, {done / max(elapsed, 1e-9):,.0f} px/s",
                  file=self._stream, flush=True)
            self._next += 0.25

    def close(self):
        if self._bar is not None:
            self._bar.close()


@contextlib.contextmanager
def _compiling():
    """Say that the Verilator model is being compiled, with the time it has taken so far."""
    stream = sys.stderr
    what = "compiling the Verilator model for this design, first run only"
    started = time.perf_counter()
    done = threading.Event()
    ticker = None
    if stream.isatty():
        def tick():
            while not done.wait(1.0):
                print(f"\r{what}: {time.perf_counter() - started:.0f} s", end="",
                      file=stream, flush=True)
        print(f"{what}…", end="", file=stream, flush=True)
        ticker = threading.Thread(target=tick, daemon=True)
        ticker.start()
    else:
        print(f"{what}…", file=stream, flush=True)
    finished = False
    try:
        yield
        finished = True
    finally:
        done.set()
        if ticker is not None:
            ticker.join()
            # Back to the line's start for the closing time; a compile that failed keeps its
            # line as it was, and the error follows below it.
            print(end="\r" if finished else "\n", file=stream)
        if finished:
            print(f"{what}: {time.perf_counter() - started:.0f} s", file=stream, flush=True)


def _serve(dashboard, seconds):
    print(f"Serving the dashboard at {dashboard.url}"
          + ("; press Ctrl-C to stop" if seconds is None else f" for {seconds:g} s"), flush=True)
    deadline = math.inf if seconds is None else time.monotonic() + seconds
    try:
        while (left := deadline - time.monotonic()) > 0:
            time.sleep(min(left, 3600))
    except CUT_SHORT:
        pass


def _staged(args, out):
    """The options with the waveform written into the staging folder when it goes into
    ``--out``, to land there with the run.
    """
    name = _inside(args.vcd, args.out)
    return args if name is None else argparse.Namespace(**dict(vars(args), vcd=out.file(name)))


def _run(args, out):
    _check_paths(args, out)
    path = args.image[0] if args.image else default_image_path()
    gray = load_gray(path)
    height, width = gray.shape
    if max(width, height) > HarrisConfig.MAX_SIZE:
        raise _UsageError(f"{path}: the image is {width}×{height}; corner records hold "
                          f"coordinates up to {HarrisConfig.MAX_SIZE}")
    design = _design(args, width)
    if width > design.max_width:
        raise _UsageError(f"{path}: the image is {width} pixels wide, more than --max-width "
                          f"{design.max_width}")
    viewer, hint = _viewer(args.viewer)
    if viewer == "web":
        _check_ports(args)
    if hint:
        print(hint, file=sys.stderr)
    backend, choice = _backend(args, width * height, design)
    print(f"{path}: {width}×{height}, gaussian {design.gaussian}, max width {design.max_width}",
          flush=True)
    print(choice, flush=True)

    # A first Verilator compile needs only the hardware; the golden model's look at the image
    # (the threshold) and scikit-image's corners (which depend on neither) run beside it.
    priming = _Background(primed_threshold, gray, design)
    reference_job = _Background(skimage_corners, gray, design, PEAKS)
    checker = None
    dashboard = None
    try:
        compile_s = _compile(design, backend)
        config = design.at(threshold=priming.result())
        print(f"corners: {_mode(config, primed=bool(design.budget))}", flush=True)
        checker = BandChecker(gray, config)
        with out:
            try:
                rrd_inside = _inside(args.save_rrd, args.out)
                if viewer != "none" or args.save_rrd is not None:
                    recording = out.file(rrd_inside or ".recording.rrd")
                    dashboard = Dashboard(
                        gray=gray, scales=display_scales(sample_stages(gray, config)),
                        viewer=viewer, save_rrd=None if args.save_rrd is None else recording,
                        web_port=args.web_port, grpc_port=args.grpc_port,
                        cell=config.cell if config.selects else None)
                    dashboard.start()
                    if dashboard.url:
                        print(f"Dashboard: {dashboard.url}", flush=True)
                timings = {"dashboard_s": 0.0}
                result, wall_s = _simulate_with_progress(gray, config, _staged(args, out),
                                                         backend, dashboard, reference_job,
                                                         checker, timings)
                timings.update(result.timings)
                timings["compile_s"] = timings.get("compile_s", 0.0) + compile_s
                wall_s += compile_s
                bad = _timed(timings, "check_wait_s", checker.finish, result.corners)
                reference_corners = _timed(timings, "reference_wait_s", reference_job.result)
                reference = agreement(strongest(result.corners, PEAKS), reference_corners)
                same_rule = _timed(timings, "reference_wait_s", _same_rule_agreement, gray,
                                   config, result.corners)
                report = make_report(result=result, config=config, bit_exact=not bad,
                                     reference=reference, wall_s=wall_s, timings=timings,
                                     files=out.files, same_rule=same_rule)
                write_outputs(out, gray=gray, result=result, report=report)
                if dashboard is not None:
                    if not dashboard.has_reference:
                        dashboard.show_reference(reference_corners)
                    _timed(timings, "dashboard_s", dashboard.finish, result, reference,
                           not bad)
                    dashboard.close_recording(keep=True)
                    if args.save_rrd is not None and rrd_inside is None:
                        _place(recording, args.save_rrd)
            except BaseException:
                # The recording goes before the staging folder it is written into.
                if dashboard is not None:
                    dashboard.close(keep_recording=False)
                raise
    finally:
        if checker is not None:
            checker.stop()
        reference_job.cancel()
        priming.cancel()

    # The pixel rate is the simulation's own; a first compile is said apart.
    compile_s = timings["compile_s"]
    rate = f"{width * height / max(wall_s - compile_s, 1e-9):,.0f} pixels/s"
    print(f"{len(result.corners)} corners, {_mode(config, primed=bool(design.budget))}; "
          f"{result.cycles} cycles, {result.cycles_per_pixel:.3f} cycles/pixel; {wall_s:.2f} s "
          + (f"({compile_s:.1f} s of it compiling the model, then {rate})"
             if compile_s >= 0.5 else f"({rate})"))
    print(f"scikit-image agreement ({reference['ours']} strongest against "
          f"{reference['n']}, {TOLERANCE} px): precision {reference['precision']:.3f}, "
          f"recall {reference['recall']:.3f}, F1 {reference['f1']:.3f}")
    print(f"scikit-image agreement under the same grid rule ({same_rule['ours']} against its "
          f"{same_rule['n']} kept by the hardware's cells and count, {TOLERANCE} px): "
          f"precision {same_rule['precision']:.3f}, recall {same_rule['recall']:.3f}, "
          f"F1 {same_rule['f1']:.3f}")
    print(f"bit exact against the golden model: {'yes' if not bad else 'NO'}")
    print(f"wrote {os.path.join(args.out, '')}{{{','.join(OUTPUT_FILES)}}}"
          + (f" and {args.save_rrd}" if args.save_rrd else ""))
    if bad:
        print(f"error: the hardware differs from the golden model in: {', '.join(bad)}",
              file=sys.stderr, flush=True)
    if dashboard is not None:
        if viewer == "web":
            _serve(dashboard, args.serve_seconds)
        dashboard.close()
    return 1 if bad else 0


def _same_rule_agreement(gray, config, corners):
    """Every corner against scikit-image's chosen by the hardware's own rule, as many."""
    return agreement(corners[:, :2], same_rule_reference(gray, config, len(corners)))


def _place(recording, target):
    """Move the finished recording from the staging folder to ``--save-rrd``; from another
    file system, through a temporary file beside it, so that a failed copy leaves nothing.
    """
    try:
        os.makedirs(os.path.dirname(os.path.abspath(target)), exist_ok=True)
        try:
            os.replace(recording, target)
        except OSError as e:
            if e.errno != errno.EXDEV:
                raise
            fd, temp = temporary_sibling(target)
            try:
                with open(recording, "rb") as source, os.fdopen(fd, "wb") as copy:
                    shutil.copyfileobj(source, copy)
                os.replace(temp, target)
            except BaseException:
                os.unlink(temp)
                raise
            os.unlink(recording)
    except OSError as e:
        raise _UsageError(f"--save-rrd {target}: cannot write it: {e.strerror or e}; "
                          f"--out is as it was") from None


def _timed(timings, key, function, *args):
    started = time.perf_counter()
    try:
        return function(*args)
    finally:
        timings[key] = timings.get(key, 0.0) + time.perf_counter() - started


def _simulate_with_progress(gray, config, args, backend, dashboard, reference_job, checker,
                            timings):
    """Run the engine, showing its progress, checking its rows against the golden model as
    they come, and scikit-image's corners once they are ready.
    """
    height, width = gray.shape
    progress = _Progress(width * height)
    try:
        def report(rows_done, partial):
            checker.advance(rows_done, partial.stages)
            progress.update(rows_done * width)
            if dashboard is not None:
                if not dashboard.has_reference and reference_job.ready():
                    dashboard.show_reference(reference_job.result())
                _timed(timings, "dashboard_s", dashboard.progress, rows_done, partial)

        start = time.perf_counter()
        result = _simulate(gray, config, args, backend, report)
        wall_s = time.perf_counter() - start
    finally:
        progress.close()
    return result, wall_s


def _compile(design, backend):
    """Build the Verilator model of ``design`` unless cached; returns the seconds taken."""
    if backend != "verilator":
        return 0.0
    from .verilator import compile_model
    started = time.perf_counter()
    compile_model(design, building=_compiling)
    return time.perf_counter() - started


def _simulate(gray, config, args, backend, progress):
    """The one call into the simulation engines."""
    from . import simulate
    return simulate(gray, config, backend=backend, stall=args.stall, seed=args.seed,
                    progress=progress, vcd=args.vcd, building=_compiling)


def main(argv=None):
    """Run the command line; returns the exit status."""
    out = None
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        from . import sequence_cli
        if sequence_cli.is_sequence(args):
            out = sequence_cli.output_dir(args)
            return sequence_cli.run(args, out)
        out = _output_dir(args)
        return _run(args, out)
    except (_UsageError, ImageError, CacheError) as e:
        print(f"{PROG}: error: {e}", file=sys.stderr)
        return 2
    except OutputError as e:
        print(f"{PROG}: error: --out {e}", file=sys.stderr)
        return 2
    except CUT_SHORT as stop:
        return cut_short(PROG, stop, written_so_far(out))
