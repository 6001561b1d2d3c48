"""A command line's start-up under a Ctrl-C that Python itself can only report."""

import signal
import subprocess
import sys

# The object is collected at once: the interrupt lands in its __del__, where Python reports an
# exception instead of raising it, and the load goes on to return the command's main.
_SCRIPT = """
import os, signal, sys, time
from harris_fpga.cli_signals import run_main

class Dropped:
    def __del__(self):
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(0.5)

def load():
    Dropped()
    return lambda: print("ran")

sys.exit(run_main("prog", load))
"""


def test_an_interrupt_python_only_reports_still_ends_the_command():
    done = subprocess.run([sys.executable, "-c", _SCRIPT], capture_output=True, text=True,
                          timeout=60,
                          preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    assert (done.returncode, done.stdout, done.stderr) == (
        130, "", "prog: interrupted; nothing written\n")
