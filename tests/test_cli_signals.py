"""A command line's start-up and run under a Ctrl-C or a SIGTERM that Python itself can only
report.
"""

import signal
import subprocess
import sys

import pytest

# A Dropped object is collected at once: the signal lands in its __del__, where Python reports
# an exception instead of raising it, and the code goes on.
_PRELUDE = """
import os, signal, sys, time
from harris_fpga.cli_signals import CUT_SHORT, cut_short, run_main

SIGNUM = getattr(signal, sys.argv[1])

class Dropped:
    def __del__(self):
        os.kill(os.getpid(), SIGNUM)
        time.sleep(0.5)
"""

# During the load, which goes on to return the command's main.
_SCRIPT = _PRELUDE + """
def load():
    Dropped()
    return lambda: print("ran")

sys.exit(run_main("prog", load))
"""


# Once the command runs: its main ends a KeyboardInterrupt or a Terminated as the CLIs do.
_SCRIPT_IN_MAIN = _PRELUDE + """
def main():
    try:
        Dropped()
        for _ in range(10):
            time.sleep(0.1)
        print("ran")
        return 0
    except CUT_SHORT as stop:
        return cut_short("prog", stop)

sys.exit(run_main("prog", lambda: main))
"""


# And at the run's very end, before the signal is raised again: main's output is written.
_SCRIPT_AT_END = _SCRIPT_IN_MAIN.replace("for _ in range(10):\n            time.sleep(0.1)", "")

_WORDS = {"SIGINT": ("interrupted", 130), "SIGTERM": ("terminated", 143)}


@pytest.mark.parametrize("name", list(_WORDS))
@pytest.mark.parametrize("script, stdout, what", [
    (_SCRIPT, "", "; nothing written"),
    (_SCRIPT_IN_MAIN, "", "; nothing written"),
    (_SCRIPT_AT_END, "ran\n", ""),
], ids=["load", "main", "end"])
def test_a_signal_python_only_reports_still_ends_the_command(script, stdout, what, name):
    word, status = _WORDS[name]
    done = subprocess.run([sys.executable, "-c", script, name], capture_output=True, text=True,
                          timeout=60,
                          preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    assert (done.returncode, done.stdout, done.stderr) == (status, stdout,
                                                            f"prog: {word}{what}\n")


def test_sigterm_is_handled_where_sigint_is_ignored():
    # A background job ignores SIGINT, which stays ignored; SIGTERM is still the command's.
    done = subprocess.run([sys.executable, "-c", _SCRIPT_IN_MAIN, "SIGTERM"],
                          capture_output=True, text=True, timeout=60,
                          preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
    assert (done.returncode, done.stderr) == (143, "prog: terminated; nothing written\n")
