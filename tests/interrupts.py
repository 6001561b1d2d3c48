"""Starting a command line to be interrupted with a Ctrl-C while it starts up, or signalled
once its outputs are written.
"""

import signal
import subprocess
import sys


def start_to_interrupt(module, *args):
    """``python -m module args…`` with SIGINT at its default, as at a terminal, returned once
    the command's own code runs.

    A Ctrl-C before that (the interpreter itself starting, which can take a second on a loaded
    machine) is Python's to report, not the command's, so a test's delay counts from the
    moment :mod:`harris_fpga.cli_signals` has been imported, which ``-X importtime`` reports
    on stderr. The default SIGINT also holds where the tests run as a background job, which
    ignores it.
    """
    proc = subprocess.Popen([sys.executable, "-X", "importtime", "-m", module, *map(str, args)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    for line in proc.stderr:
        if line.rstrip().endswith("| harris_fpga.cli_signals"):
            return proc
    proc.wait()
    raise AssertionError(f"python -m {module} ended before its own code ran")


# The command, with a signal sent to it as soon as its outputs are in place: what a Ctrl-C
# or a SIGTERM just after the run would meet.
_SIGNAL_ONCE_WRITTEN = """
import os, signal, sys
from harris_fpga.cli_signals import run_main
from harris_fpga.outputs import OutputDir

put_in_place = OutputDir.__exit__

def then_signal(self, *exception):
    done = put_in_place(self, *exception)
    os.kill(os.getpid(), signal.{signal})
    return done

OutputDir.__exit__ = then_signal

def load():
    from {module}.cli import main
    return main

sys.exit(run_main("python -m {module}", load))
"""


def run_signalled_once_written(name, module, *args):
    """``python -m module args…``, run as its ``__main__`` runs it, sent ``signal.<name>`` as
    soon as its outputs are in place; returns the finished process.
    """
    script = _SIGNAL_ONCE_WRITTEN.format(signal=name, module=module)
    return subprocess.run([sys.executable, "-c", script, *map(str, args)], capture_output=True,
                          text=True, timeout=300,
                          preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
