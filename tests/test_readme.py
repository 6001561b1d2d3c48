"""The README's Quickstart: two commands, and the test command works exactly as written."""

import os
import runpy
import subprocess
import sys
import sysconfig
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
quickstart_commands = runpy.run_path(str(ROOT / ".ci" / "readme_command.py"))["quickstart_commands"]


def test_quickstart_has_the_install_and_run_command_and_the_test_command():
    commands = quickstart_commands((ROOT / "README.md").read_text(encoding="utf-8"))
    assert commands == ["pip install -e . && python -m harris_fpga.sim",
                        'pip install -e ".[dev]" && pytest -n auto']


def test_ci_runs_the_readme_test_command():
    ci = (ROOT / ".ci" / "run").read_text()
    readme_test = quickstart_commands((ROOT / "README.md").read_text(encoding="utf-8"))[1]
    # Each part of the command on its own line, in order (set -e stands for the `&&`).
    lines = ci.splitlines()
    parts = readme_test.split(" && ")
    at = [lines.index(part) for part in parts]
    assert at == sorted(at) and "set -euo pipefail" in lines
    assert f"ci_test='{readme_test}'" in ci and "readme_command.py test" in ci
    assert "\nruff check .\n" in ci


def test_plain_pytest_collects_every_test():
    # `pytest`, not `python -m pytest`: only the latter puts the checkout on sys.path, which
    # once hid test modules that could not import their helpers.
    pytest = Path(sysconfig.get_path("scripts")) / "pytest"
    if not pytest.exists():
        pytest = Path(sys.executable).with_name("pytest")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    done = subprocess.run([str(pytest), "--collect-only", "-q", "-p", "no:cacheprovider"],
                          cwd=ROOT, env=env, capture_output=True, text=True)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-2000:]
    assert "error" not in done.stdout.splitlines()[-1].lower()
