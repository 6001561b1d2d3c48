"""``python -m harris_fpga.sim [IMAGE]``: stream a photo through the cycle-accurate detector.

The design is elaborated for the image's width (or ``--max-width``), the frame goes through
the simulator, every stage it outputs is checked bit for bit against the golden model and its
corners are compared with scikit-image's. A rerun dashboard shows the stages filling in; the
results land in ``--out`` (see :mod:`harris_fpga.outputs`).

Exit status: 0 on success, 1 if the hardware disagrees with the golden model, 2 for bad input
(one line on stderr, nothing written), 130 when interrupted.
"""

import argparse
import os
import socket
import sys
import time

import numpy as np

from ..config import HarrisConfig
from ..dashboard import VIEWERS, Dashboard, display_available, display_scales
from ..image import ImageError, default_image_path, load_gray
from ..model import STAGES, corners_from_stages, harris_stages
from ..outputs import make_report, write_outputs
from ..reference import PEAKS, agreement, skimage_corners, strongest
from . import BACKENDS


class _UsageError(Exception):
    """Bad input found after parsing; the message is the one line the user sees."""


class _Parser(argparse.ArgumentParser):
    """An argparse parser whose errors are a single line, not the usage block."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message}\n")


def _int_in(lo, hi=None):
    def parse(text):
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
        if value < lo or (hi is not None and value > hi):
            bound = f"at least {lo}" if hi is None else f"in {lo}..{hi}"
            raise argparse.ArgumentTypeError(f"must be {bound}, not {value}")
        return value
    return parse


def _probability(text):
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not 0 <= value < 1:
        raise argparse.ArgumentTypeError(f"must be in [0, 1), not {text}")
    return value


def _seconds(text):
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not value >= 0:
        raise argparse.ArgumentTypeError(f"must be at least 0, not {text}")
    return value


def build_parser():
    """The command line, documented in ``--help``."""
    p = _Parser(
        prog="python -m harris_fpga.sim",
        description="Stream an image through the cycle-accurate Harris detector, watch every "
                    "stage in a live rerun dashboard, check it bit for bit against the golden "
                    "model and compare its corners with scikit-image.")
    p.add_argument("image", nargs="?", metavar="IMAGE",
                   help="any image Pillow reads, converted to 8-bit gray "
                        "(default: the bundled 320×240 photo)")
    p.add_argument("--backend", choices=BACKENDS, default="pysim",
                   help="pysim: Amaranth's simulator (default); verilator: the same design "
                        "compiled by Verilator, much faster")
    p.add_argument("--viewer", choices=VIEWERS, default=None,
                   help="spawn: native rerun viewer; web: serve rerun's web viewer and print "
                        "its URL; none (default: spawn when a display is available, else none)")
    p.add_argument("--save-rrd", metavar="FILE", help="also save the recording (view: rerun FILE)")
    p.add_argument("--threshold", type=_int_in(0, 2 ** 31 - 1), default=HarrisConfig.threshold,
                   metavar="N", help="corner threshold in score units (default: %(default)s)")
    p.add_argument("--gaussian", type=int, choices=(3, 5), default=HarrisConfig.gaussian,
                   help="Gaussian window size (default: %(default)s)")
    p.add_argument("--max-width", type=_int_in(2, 65535), metavar="N",
                   help="elaborate line buffers for N pixels (default: the image's width)")
    p.add_argument("--stall", type=_probability, default=0.0, metavar="P",
                   help="per-cycle probability of an input bubble and of output back-pressure")
    p.add_argument("--seed", type=_int_in(0), default=0, metavar="S",
                   help="seed of the --stall pattern (default: %(default)s)")
    p.add_argument("--vcd", metavar="FILE", help="write a VCD waveform (pysim only)")
    p.add_argument("--out", metavar="DIR", default="out",
                   help="output directory (default: %(default)s)")
    p.add_argument("--web-port", type=_int_in(1, 65535), default=9090, metavar="PORT",
                   help="web viewer HTTP port (default: %(default)s)")
    p.add_argument("--grpc-port", type=_int_in(1, 65535), default=9876, metavar="PORT",
                   help="port of the rerun data server the viewer reads (default: %(default)s)")
    p.add_argument("--serve-seconds", type=_seconds, metavar="S",
                   help="with --viewer web, stop serving S seconds after the run "
                        "(default: serve until Ctrl-C)")
    return p


def _check_writable_dir(path, what):
    if not os.path.isdir(path):
        raise _UsageError(f"{what}: {path} is not a directory")
    if not os.access(path, os.W_OK | os.X_OK):
        raise _UsageError(f"{what}: cannot write to {path}")


def _check_file_target(path, option):
    if os.path.isdir(path):
        raise _UsageError(f"{option} {path}: is a directory")
    _check_writable_dir(os.path.dirname(os.path.abspath(path)) or ".", f"{option} {path}")


def _check_paths(args):
    """Refuse unusable output paths before spending minutes on a simulation."""
    if os.path.exists(args.out) and not os.path.isdir(args.out):
        raise _UsageError(f"--out {args.out}: exists and is not a directory")
    parent = os.path.dirname(os.path.abspath(args.out))
    if not os.path.isdir(args.out):
        if not os.path.isdir(parent):
            raise _UsageError(f"--out {args.out}: {parent} does not exist")
        _check_writable_dir(parent, f"--out {args.out}")
    else:
        _check_writable_dir(args.out, f"--out {args.out}")
    for option, path in (("--save-rrd", args.save_rrd), ("--vcd", args.vcd)):
        if path is not None:
            _check_file_target(path, option)
    if args.vcd is not None and args.backend != "pysim":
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
    if display_available():
        return "spawn", None
    hint = ("no display for the native viewer: use --viewer web (and open the printed URL), "
            "or --save-rrd FILE and then `rerun FILE` where a display is")
    return "none", hint


def _simulate(gray, config, args, progress):
    """The one call into the simulation engines."""
    from . import simulate
    return simulate(gray, config, backend=args.backend, stall=args.stall, seed=args.seed,
                    progress=progress, vcd=args.vcd)


def _mismatches(result, model):
    """Names of the stages (and ``corners``) where the hardware differs from the model."""
    bad = [name for name in STAGES if not np.array_equal(result.stages[name], model[name])]
    if not np.array_equal(np.asarray(result.corners).reshape(-1, 3), corners_from_stages(model)):
        bad.append("corners")
    return bad


def _serve(dashboard, seconds):
    print(f"Serving the dashboard at {dashboard.url}"
          + ("; press Ctrl-C to stop" if seconds is None else f" for {seconds:g} s"), flush=True)
    try:
        if seconds is None:
            while True:
                time.sleep(3600)
        time.sleep(seconds)
    except KeyboardInterrupt:
        pass


def _run(args):
    from tqdm import tqdm

    _check_paths(args)
    path = args.image if args.image is not None else default_image_path()
    gray = load_gray(path)
    height, width = gray.shape
    max_width = width if args.max_width is None else args.max_width
    if width > max_width:
        raise _UsageError(f"{path}: the image is {width} pixels wide, more than --max-width "
                          f"{max_width}")
    config = HarrisConfig(max_width=max_width, gaussian=args.gaussian, threshold=args.threshold)
    viewer, hint = _viewer(args.viewer)
    if viewer == "web":
        _check_ports(args)
    if hint:
        print(hint, file=sys.stderr)

    model = harris_stages(gray, config)
    reference_corners = skimage_corners(gray, config, num_peaks=PEAKS)
    dashboard = None
    if viewer != "none" or args.save_rrd is not None:
        dashboard = Dashboard(gray=gray, scales=display_scales(model), viewer=viewer,
                              save_rrd=args.save_rrd, web_port=args.web_port,
                              grpc_port=args.grpc_port)
        dashboard.start(reference_corners)
        if dashboard.url:
            print(f"Dashboard: {dashboard.url}", flush=True)

    print(f"{path}: {width}×{height}, {args.backend}, gaussian {config.gaussian}, "
          f"threshold {config.threshold}, max width {config.max_width}", flush=True)
    finished = False
    try:
        with tqdm(total=width * height, unit="px", unit_scale=True, desc="simulating",
                  file=sys.stderr, mininterval=0.5) as bar:
            def progress(rows_done, partial):
                bar.update(rows_done * width - bar.n)
                if dashboard is not None:
                    dashboard.progress(rows_done, partial)

            start = time.perf_counter()
            result = _simulate(gray, config, args, progress)
            wall_s = time.perf_counter() - start
            bar.update(width * height - bar.n)

        mismatches = _mismatches(result, model)
        reference = agreement(strongest(result.corners, PEAKS), reference_corners)
        report = make_report(result=result, config=config, bit_exact=not mismatches,
                             reference=reference, wall_s=wall_s)
        write_outputs(args.out, gray=gray, result=result, report=report)
        if dashboard is not None:
            dashboard.finish(result, reference, bit_exact=not mismatches)
            dashboard.close_recording(keep=True)
        finished = True
    finally:
        if dashboard is not None and not finished:
            dashboard.close(keep_recording=False)

    print(f"{len(result.corners)} corners; {result.cycles} cycles, "
          f"{result.cycles_per_pixel:.3f} cycles/pixel; {wall_s:.2f} s "
          f"({width * height / wall_s:,.0f} pixels/s)")
    print(f"scikit-image agreement (500 strongest, 2 px): precision {reference['precision']:.3f}, "
          f"recall {reference['recall']:.3f}, F1 {reference['f1']:.3f}")
    print(f"bit exact against the golden model: {'yes' if not mismatches else 'NO'}")
    print(f"wrote {os.path.join(args.out, '')}{{corners.csv,stages.npz,overlay.png,report.json}}"
          + (f" and {args.save_rrd}" if args.save_rrd else ""))
    if mismatches:
        print(f"error: the hardware differs from the golden model in: {', '.join(mismatches)}",
              file=sys.stderr, flush=True)
    if dashboard is not None:
        if viewer == "web":
            _serve(dashboard, args.serve_seconds)
        dashboard.close()
    return 1 if mismatches else 0


def main(argv=None):
    """Run the command line; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return _run(args)
    except (_UsageError, ImageError) as e:
        print(f"{parser.prog}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{parser.prog}: interrupted; nothing written", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
