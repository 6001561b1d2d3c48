"""Starting a command line to be interrupted with a Ctrl-C while it starts up."""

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
