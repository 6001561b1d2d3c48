"""A command line's start-up under a Ctrl-C that Python itself can only report."""

import signal
import subprocess
import sys

import pytest

# A Dropped object is collected at once: the interrupt lands in its __del__, where Python
# reports an exception instead of raising it, and the code goes on.
_PRELUDE = """
import os, signal, sys, time
from harris_fpga.cli_signals import run_main

class Dropped:
    def __del__(self):
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(0.5)
"""

# During the load, which goes on to return the command's main.
_SCRIPT = _PRELUDE + """
def load():
    Dropped()
    return lambda: print("ran")

sys.exit(run_main("prog", load))
"""


# Once the command runs: its main handles a KeyboardInterrupt as the CLIs do.
_SCRIPT_IN_MAIN = _PRELUDE + """
def main():
    try:
        Dropped()
        for _ in range(10):
            time.sleep(0.1)
        print("ran")
        return 0
    except KeyboardInterrupt:
        print("prog: interrupted; nothing written", file=sys.stderr)
        return 130

sys.exit(run_main("prog", lambda: main))
"""


# And at the run's very end, before the interrupt is raised again: main's output is written.
_SCRIPT_AT_END = _SCRIPT_IN_MAIN.replace("for _ in range(10):\n            time.sleep(0.1)", "")


@pytest.mark.parametrize("script, stdout, line", [
    (_SCRIPT, "", "prog: interrupted; nothing written"),
    (_SCRIPT_IN_MAIN, "", "prog: interrupted; nothing written"),
    (_SCRIPT_AT_END, "ran\n", "prog: interrupted"),
], ids=["load", "main", "end"])
def test_an_interrupt_python_only_reports_still_ends_the_command(script, stdout, line):
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=60,
                          preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    assert (done.returncode, done.stdout, done.stderr) == (130, stdout, line + "\n")
