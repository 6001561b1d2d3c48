"""Board builds: run each board's build script and read the report it leaves.

The scripts are the documented ``python boards/<board>.py --out DIR`` commands, run from the
repository root; each writes ``DIR/report.json``. They run in a subprocess, so a failed build is
reported in the table instead of ending the benchmark.
"""

import json
import subprocess
import sys
from pathlib import Path

__all__ = ["BOARDS", "REPORT_FIELDS", "RESOURCES", "repository_root", "build_board",
           "load_reports"]

#: Board name -> build script, relative to the repository root.
BOARDS = {"icebreaker": "boards/icebreaker.py", "ulx3s": "boards/ulx3s.py"}

#: Resources reported as used/available.
RESOURCES = ("luts", "ffs", "brams", "dsps")

#: Fields a board report must have to be tabulated.
REPORT_FIELDS = ("board", "device", "clock_mhz", "fmax_mhz", "timing_met", "max_width",
                 "gaussian", *RESOURCES, "build_s")


def repository_root():
    """The checkout the package runs from (the board scripts live beside the package)."""
    return Path(__file__).resolve().parents[2]


def build_board(name, out_dir, log):
    """Build one board's bitstream into ``out_dir`` and return its report.

    Returns
    -------
    dict
        The report (which has the build's wall time, ``build_s``), or ``{"board": name,
        "error": ...}`` when the script is missing or fails.
    """
    script = repository_root() / BOARDS[name]
    if not script.is_file():
        return dict(board=name, error=f"{BOARDS[name]} not found in {repository_root()}")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    # A report left by an earlier build must not pass for this one's.
    (out_dir / "report.json").unlink(missing_ok=True)
    log(f"boards: building {name} ({BOARDS[name]} --out {out_dir}); this takes minutes")
    with open(out_dir / "build.log", "w") as build_log:
        done = subprocess.run([sys.executable, str(script), "--out", str(out_dir)],
                              cwd=repository_root(), stdout=build_log,
                              stderr=subprocess.STDOUT)
    if done.returncode != 0:
        return dict(board=name, error=f"build failed (exit {done.returncode}): "
                                      f"{_cause(out_dir / 'build.log')}; see {out_dir / 'build.log'}")
    return _read_report(out_dir / "report.json")


def _cause(log_path):
    """The last error line of a failed build's log: what the table says went wrong."""
    lines = [line.strip() for line in Path(log_path).read_text(errors="replace").splitlines()]
    errors = [line for line in lines if line.startswith("ERROR")]
    return (errors or [line for line in lines if line] or ["no output"])[-1]


def _read_report(path):
    try:
        report = json.loads(Path(path).read_text())
    except (OSError, ValueError) as e:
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
