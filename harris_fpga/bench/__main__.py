"""The benchmark's command line.

``python -m harris_fpga.bench --out DIR [--quick] [--tiny] [--variants] [--frames WxH,...]``
measures everything (see :mod:`harris_fpga.bench`), prints progress on stderr and the Markdown
tables on stdout, and writes ``DIR/bench.json`` and ``DIR/bench.md``. Board builds go to
``DIR/boards/<board>/``, where ``--quick`` finds them again; with ``--variants``, the variant
matrix's go to ``DIR/variants/<n>/``. ``--sequence-only`` measures the camera sequence alone,
into ``DIR/sequence.json``, and prints its table. ``python -m harris_fpga.bench.markdown
DIR/bench.json`` prints a finished run's page again without measuring.

Exit status: 0 on success; 1 if a board build failed or a simulator disagreed with the golden
model (the files are still written, with the failure in them), or if a simulator could not run
at all (nothing written); 2 for bad input, a model cache that cannot be written included (one
line on stderr, nothing written); 130 when interrupted.
"""

import argparse
import json
from dataclasses import asdict
import os
import sys
import tempfile
import time

from ..cli_parser import OneLineParser
from ..sim.model_cache import CacheError
from .markdown import render
from .run import machine, plan, run_bench, sequence_section
from .sequence import table as sequence_table
from .throughput import DESIGN_WIDTHS

_PROG = "python -m harris_fpga.bench"


def _frames(text):
    sizes = []
    for item in text.split(","):
        try:
            width, height = (int(v) for v in item.strip().lower().split("x"))
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"expected sizes like 640x480,1920x1080, not {text!r}") from None
        if not (2 <= width <= DESIGN_WIDTHS[-1] and 2 <= height <= 4096):
            raise argparse.ArgumentTypeError(
                f"{width}x{height}: width must be in 2..{DESIGN_WIDTHS[-1]} and height in "
                f"2..4096")
        sizes.append((width, height))
    return sizes


def build_parser():
    """The command line, documented in ``--help``."""
    p = OneLineParser(prog=_PROG, description=(
        "Measure the detector's performance figures in one run: throughput, board builds, "
        "comparisons, simulation speed and agreement. Writes DIR/bench.json and DIR/bench.md "
        "and prints the Markdown."))
    p.add_argument("--out", metavar="DIR", required=True,
                   help="output directory (created if missing); board builds go to "
                        "DIR/boards/<board>/")
    p.add_argument("--quick", action="store_true",
                   help="skip the board builds and reuse the reports in DIR/boards/, time "
                        "fewer repeats, and skip timing a Verilator compile from scratch")
    p.add_argument("--tiny", action="store_true",
                   help="shrink every frame to a few dozen pixels and build no board (reuse "
                        "the reports in DIR/boards/, as --quick does): checks that the "
                        "benchmark runs, in a few minutes; the figures mean nothing")
    p.add_argument("--variants", action="store_true",
                   help="also build the board variant matrix into DIR/variants/<n>/ (hours)")
    p.add_argument("--sequence-only", action="store_true",
                   help="measure only the camera sequence (Verilator at a video mode's "
                        "timing): writes DIR/sequence.json and prints its table")
    p.add_argument("--frames", type=_frames, metavar="WxH,...",
                   help="throughput frame sizes (default: 320x240,640x480,800x600,1920x1080; "
                        "with --tiny 32x24,64x48)")
    return p


def _check_out(out):
    """Refuse an unusable output directory before minutes of measuring."""
    if os.path.exists(out) and not os.path.isdir(out):
        return f"--out {out}: exists and is not a directory"
    parent = os.path.dirname(os.path.abspath(out))
    target = out if os.path.isdir(out) else parent
    if not os.path.isdir(target):
        return f"--out {out}: {parent} does not exist"
    if not os.access(target, os.W_OK | os.X_OK):
        return f"--out {out}: cannot write to {target}"
    return None


def _write_atomically(path, text):
    directory = os.path.dirname(os.path.abspath(path))
    fd, temp = tempfile.mkstemp(dir=directory, prefix=f".{os.path.basename(path)}.",
                                suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
        os.replace(temp, path)
    except BaseException:
        os.unlink(temp)
        raise


def _failures(bench):
    failed = [f"{b['board']}: {b['error']}" for b in bench["boards"] if "error" in b
              and bench["plan"]["build_boards"]]
    failed += [f"{r['name']}: {r['report']['error']}" for r in bench.get("variants") or []
               if "error" in r.get("report", {})]
    sequence = bench["sequence"]
    if not (sequence["bit_exact"] and sequence["tapped_bit_exact"]):
        failed.append("the camera sequence differs from the golden model")
    speed = bench["speed"]
    failed += [f"{key} differs from the golden model" for key in
               ("verilator", "pysim", "pysim_viewer", "pysim_vcd") if not speed[key]["bit_exact"]]
    rate = bench["pysim_rate"]
    failed += [f"pysim on the {key.replace('_', '-')} design differs from the golden model"
               for key in ("front_end", "plain") if not rate[key]["bit_exact"]]
    return failed


def _sequence_only(out, the_plan, log):
    """The camera sequence alone: DIR/sequence.json, its table on stdout."""
    figures = dict(machine=machine(), plan=asdict(the_plan),
                   sequence=sequence_section(the_plan, log))
    _write_atomically(os.path.join(out, "sequence.json"), json.dumps(figures, indent=2) + "\n")
    print(sequence_table(figures["sequence"]), end="")
    log(f"wrote {os.path.join(out, 'sequence.json')}")
    sequence = figures["sequence"]
    if sequence["bit_exact"] and sequence["tapped_bit_exact"]:
        return 0
    print(f"{_PROG}: the camera sequence differs from the golden model", file=sys.stderr)
    return 1


def main(argv=None):
    """Run the command line; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    problem = _check_out(args.out)
    if problem:
        print(f"{_PROG}: error: {problem}", file=sys.stderr)
        return 2
    started = time.perf_counter()

    def log(message):
        print(f"[bench {time.perf_counter() - started:6.1f} s] {message}", file=sys.stderr,
              flush=True)

    try:
        os.makedirs(args.out, exist_ok=True)
        the_plan = plan(quick=args.quick, tiny=args.tiny, frames=args.frames,
                        variants=args.variants)
        if args.sequence_only:
            return _sequence_only(args.out, the_plan, log)
        boards_dir = os.path.join(args.out, "boards")
        bench = run_bench(args.out, the_plan, log)
        markdown = render(bench, boards_dir=boards_dir)
        # Both files are complete on disk before either replaces an earlier run's.
        _write_atomically(os.path.join(args.out, "bench.json"),
                          json.dumps(bench, indent=2) + "\n")
        _write_atomically(os.path.join(args.out, "bench.md"), markdown)
    except KeyboardInterrupt:
        print(f"{_PROG}: interrupted; bench.json and bench.md not written", file=sys.stderr)
        return 130
    except CacheError as e:
        print(f"{_PROG}: error: {e}; bench.json and bench.md not written", file=sys.stderr)
        return 2
    except RuntimeError as e:
        # A simulator that cannot be built or breaks its stream rules: nothing to measure.
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        print(f"{_PROG}: error: {first}; bench.json and bench.md not written", file=sys.stderr)
        return 1
    print(markdown, end="")
    log(f"wrote {os.path.join(args.out, 'bench.json')} and bench.md")
    failures = _failures(bench)
    for failure in failures:
        print(f"{_PROG}: {failure}", file=sys.stderr)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
