"""Board builds: run each board's build and read the report it leaves.

Each build is the board's module, ``python -m harris_fpga.boards.<board> --out DIR`` (what
``python boards/<board>.py`` runs in a checkout), which writes ``DIR/report.json``. It runs in a
subprocess, so a failed build is reported in the table instead of ending the benchmark.
"""

import json
import subprocess
import sys
from pathlib import Path

__all__ = ["BOARDS", "REPORT_FIELDS", "RESOURCES", "build_board", "load_reports", "log_cause"]

#: Board name -> the module that builds it.
BOARDS = {"icebreaker": "harris_fpga.boards.icebreaker", "ulx3s": "harris_fpga.boards.ulx3s"}

#: Resources reported as used/available.
RESOURCES = ("luts", "ffs", "brams", "dsps")

#: Fields a board report must have to be tabulated.
REPORT_FIELDS = ("board", "device", "clock_mhz", "fmax_mhz", "timing_met", "max_width",
                 "gaussian", *RESOURCES, "build_s")


def build_board(name, out_dir, log):
    """Build one board's bitstream into ``out_dir`` and return its report.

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
    log(f"boards: building {name} (python -m {BOARDS[name]} --out {out_dir}); this takes "
        f"minutes")
    with open(out_dir / "build.log", "w") as build_log:
        done = subprocess.run([sys.executable, "-m", BOARDS[name], "--out", str(out_dir)],
                              stdout=build_log, stderr=subprocess.STDOUT)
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
