"""Every ``python -m harris_fpga…`` entry point starts without a warning.

A package that imports one of its runnable modules makes ``python -m`` run that module a second
time, and runpy warns about it on stderr before the command's own output.
"""

import subprocess
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "harris_fpga"


def _entry_points():
    """Module names ``python -m`` runs: packages with a ``__main__.py`` and modules that run."""
    names = []
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
        if parts[-1] == "__main__":
            names.append(".".join(parts[:-1]))
        elif 'if __name__ == "__main__":' in path.read_text(encoding="utf-8"):
            names.append(".".join(parts))
    return names


def test_the_benchmark_and_its_phone_run_are_entry_points():
    assert {"harris_fpga.bench", "harris_fpga.bench.phone", "harris_fpga.sim"} <= set(
        _entry_points())


@pytest.mark.parametrize("module", _entry_points())
def test_entry_point_starts_without_warnings(module, tmp_path):
    done = subprocess.run([sys.executable, "-m", module, "--help"], cwd=tmp_path,
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stderr == ""
    assert "usage:" in done.stdout
