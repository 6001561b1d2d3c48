"""Board builds: run each board's build and read the report it leaves.

Each build is the board's module, ``python -m harris_fpga.boards.<board> --out DIR`` (what
``python boards/<board>.py`` runs in a checkout), which writes ``DIR/report.json``. It runs in a
subprocess, so a failed build is reported in the table instead of ending the benchmark.

The variant matrix (:data:`VARIANTS`, ``python -m harris_fpga.bench.boards``) builds each
ULX3S variant at its defaults and a few other configurations: hours of synthesis and
placement, so it runs only when asked for.
"""

import importlib
import json
import subprocess
import sys
from pathlib import Path
from typing import NamedTuple

from ..cli_parser import OneLineParser
from ..config import HarrisConfig

__all__ = ["BOARDS", "REPORT_FIELDS", "RESOURCES", "VARIANTS", "Variant", "build_board",
           "build_variant", "load_reports", "log_cause", "measure_variants", "nested_report"]

#: Board name -> the module that builds it.
BOARDS = {"icebreaker": "harris_fpga.boards.icebreaker", "ulx3s": "harris_fpga.boards.ulx3s"}

#: Resources reported as used/available.
RESOURCES = ("luts", "ffs", "brams", "dsps")

#: Fields a board report must have to be tabulated.
REPORT_FIELDS = ("board", "device", "clock_mhz", "fmax_mhz", "timing_met", "config", *RESOURCES,
                 "build_s")

#: The detector's parameters as a board report had them beside its other fields, before they
#: went under ``config``: a build running while the benchmark changed writes them so.
_FLAT_CONFIG = ("max_width", "gaussian", "k", "cell", "per_cell", "subpixel", "budget_unit")


def build_board(name, out_dir, log, *, options=()):
    """Build one board's bitstream into ``out_dir``, with the command-line ``options``, and
    return its report.

    Returns
    -------
    dict
        The report (which has the build's wall time, ``build_s``), or ``{"board": name,
        "error": ...}`` when the build fails.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    # A report left by an earlier build must not pass for this one's.
    (out_dir / "report.json").unlink(missing_ok=True)
    command = [sys.executable, "-m", BOARDS[name], "--out", str(out_dir), *options]
    log(f"boards: building {name} (python -m {' '.join(command[2:])}); this takes minutes")
    with open(out_dir / "build.log", "w") as build_log:
        done = subprocess.run(command, stdout=build_log, stderr=subprocess.STDOUT)
    if done.returncode != 0:
        log_path = out_dir / "build.log"
        return dict(board=name, error=f"build failed (exit {done.returncode}): "
                                      f"{log_cause(log_path)}; see {log_path}")
    return _read_report(out_dir / "report.json")


def log_cause(log_path):
    """The last error line of a failed tool's log: what the table says went wrong."""
    lines = [line.strip() for line in Path(log_path).read_text(errors="replace").splitlines()]
    errors = [line for line in lines if line.startswith("ERROR")]
    return (errors or [line for line in lines if line] or ["no output"])[-1]


def nested_report(report):
    """``report`` with its configuration under ``config``, as builds write it, also when it
    was written with the parameters flat (those left out then at their defaults).
    """
    if "config" in report or "max_width" not in report:
        return report
    flat = {key: report[key] for key in _FLAT_CONFIG if key in report}
    rest = {key: value for key, value in report.items() if key not in flat}
    return rest | {"config": HarrisConfig(**flat).to_json()}


def _read_report(path):
    try:
        report = json.loads(Path(path).read_text())
        if isinstance(report, dict):
            report = nested_report(report)
            HarrisConfig.from_json(report.get("config", {}))
    except (OSError, TypeError, ValueError) as e:
        return dict(board=Path(path).parent.name, error=f"cannot read {path}: {e}")
    missing = [f for f in REPORT_FIELDS if f not in report] if isinstance(report, dict) else ["all"]
    if missing:
        return dict(board=Path(path).parent.name,
                    error=f"{path} lacks {', '.join(missing)}")
    report["report"] = str(path)
    return report


def load_reports(boards_dir):
    """The reports left by earlier builds in ``boards_dir/<board>/report.json``."""
    return [_read_report(p) for p in sorted(Path(boards_dir).glob("*/report.json"))]


class Variant(NamedTuple):
    """One build of the variant matrix: its name, the board and the options it adds."""

    name: str
    board: str
    options: tuple


#: The variant matrix: every ULX3S variant at its defaults, the 85F with another window and
#: shorter and longer lines, and the iCEBreaker with shorter lines.
VARIANTS = (
    Variant("ulx3s 12F", "ulx3s", ("--variant", "12F")),
    Variant("ulx3s 25F", "ulx3s", ("--variant", "25F")),
    Variant("ulx3s 45F", "ulx3s", ("--variant", "45F")),
    Variant("ulx3s 85F", "ulx3s", ("--variant", "85F")),
    Variant("ulx3s 85F --gaussian 3", "ulx3s", ("--variant", "85F", "--gaussian", "3")),
    Variant("ulx3s 85F --max-width 1280", "ulx3s", ("--variant", "85F", "--max-width", "1280")),
    Variant("ulx3s 85F --max-width 3840", "ulx3s", ("--variant", "85F", "--max-width", "3840")),
    Variant("icebreaker --max-width 640", "icebreaker", ("--max-width", "640")),
)


def _sweep_seeds(board):
    """The seeds a matrix build sweeps: the board's own, all of them."""
    module = importlib.import_module(BOARDS[board])
    return ",".join(map(str, module.DEFAULTS.seeds))


def build_variant(variant, out_dir, log, *, build=True):
    """Check one build of the matrix up front and, unless refused, build it.

    The check is the board's own ``--estimate``; the build sweeps the board's seeds
    (``--sweep``), so that the row says how many of them meet timing.

    Returns
    -------
    dict
        ``name``, ``command``, ``up_front`` (what the check printed) and either ``refused``
        (its line), or, built, ``report`` (:func:`build_board`'s report or error); with
        ``build`` false, no ``report``.
    """
    out_dir = Path(out_dir)
    command = [sys.executable, "-m", BOARDS[variant.board], *variant.options]
    log(f"variants: {variant.name}: the check up front")
    check = subprocess.run([*command, "--estimate"], capture_output=True, text=True)
    row = dict(name=variant.name, command=" ".join([f"boards/{variant.board}.py",
                                                   *variant.options]),
               up_front=check.stdout.strip().splitlines())
    if check.returncode == 2:
        return row | dict(refused=check.stderr.strip().splitlines()[-1].split("error: ", 1)[-1])
    if check.returncode != 0 or not build:
        return row | ({} if check.returncode == 0 else
                      dict(error=f"the check failed (exit {check.returncode})"))
    log(f"variants: building {variant.name}; this takes minutes")
    report = build_board(variant.board, out_dir,
                         log, options=(*variant.options, "--sweep", _sweep_seeds(variant.board)))
    return row | dict(report=report)


def measure_variants(out_dir, log, *, build=True):
    """Every build of :data:`VARIANTS`, each in ``out_dir/<n>``: a list of
    :func:`build_variant` rows.
    """
    return [build_variant(v, Path(out_dir) / str(n), log, build=build)
            for n, v in enumerate(VARIANTS)]


def main(argv=None):
    """``python -m harris_fpga.bench.boards``: the variant matrix, its table on stdout."""
    from .markdown import variants_table
    parser = OneLineParser(prog="python -m harris_fpga.bench.boards",
                           description="Build the board variant matrix (hours) and print its "
                                       "table.")
    parser.add_argument("--out", required=True, metavar="DIR",
                        help="builds go to DIR/<n>/, the rows to DIR/variants.json")
    parser.add_argument("--check-only", action="store_true",
                        help="only each build's check up front (seconds each)")
    args = parser.parse_args(argv)
    try:
        Path(args.out).mkdir(parents=True, exist_ok=True)
    except OSError as e:
        parser.error(f"--out {args.out}: {e.strerror}")
    rows = measure_variants(args.out, lambda m: print(m, file=sys.stderr, flush=True),
                            build=not args.check_only)
    Path(args.out, "variants.json").write_text(json.dumps(rows, indent=2) + "\n")
    print(variants_table(rows))
    return 1 if any("error" in r or "error" in r.get("report", {}) for r in rows) else 0


if __name__ == "__main__":
    sys.exit(main())
