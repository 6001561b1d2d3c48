"""A Ctrl-C while a command line's modules import: the command's one line and exit status 130.

The command lines (``python -m harris_fpga.sim``, ``python -m harris_fpga.link``) take a second
or two to import numpy, scikit-image and the rest, so their ``__main__`` modules import them
through :func:`run_main`, which is all they hold.
"""

import os
import signal
import sys
import warnings

__all__ = ["run_main", "quiet_cut_short"]


def run_main(prog, load):
    """``load()``'s command line run, a Ctrl-C during ``load`` being one line and status 130.

    Parameters
    ----------
    prog : str
        The command's name, as its messages start.
    load : callable
        Imports the command's module and returns its ``main``, called with no arguments.

    Returns
    -------
    int
        ``main()``'s exit status.
    """
    interrupted = []

    def on_interrupt(signum, frame):
        interrupted.append(signum)
        raise KeyboardInterrupt

    # Raised where Python can only report it (in a callback of the import system's locks,
    # say), the interrupt does not stop the imports: it is not reported, and still ends the
    # command once they are done.
    report = sys.unraisablehook

    def on_unraisable(unraisable):
        if not (interrupted and issubclass(unraisable.exc_type, KeyboardInterrupt)):
            report(unraisable)

    # Noted as well as raised: a library whose C extension is cut short in its import (numpy)
    # can report it as an ImportError instead. A SIGINT that was ignored stays ignored.
    watching = signal.getsignal(signal.SIGINT) is signal.default_int_handler
    if watching:
        signal.signal(signal.SIGINT, on_interrupt)
        sys.unraisablehook = on_unraisable
    try:
        main = load()
        if watching:
            signal.signal(signal.SIGINT, signal.default_int_handler)
            sys.unraisablehook = report
        if interrupted:
            raise KeyboardInterrupt
    except BaseException:
        if not interrupted:
            raise
        print(f"{prog}: interrupted; nothing written", file=sys.stderr, flush=True)
        # Exit at once: an import cut short can leave a library half set up, whose clean-up
        # at shutdown would end the process by the signal instead of this status.
        os._exit(130)
    return main()


def quiet_cut_short():
    """Keep a run cut short to the command's one line.

    The design was never elaborated, and Amaranth warns of it at exit; the simulator's
    testbenches were stopped inside their coroutines, and closing them when they are collected
    fails ("aclose(): asynchronous generator is already running"), which Python reports through
    ``sys.unraisablehook``. Neither says anything about the run, and both would follow the line.
    """
    hdl = sys.modules.get("amaranth.hdl")
    if hdl is not None:
        warnings.simplefilter("ignore", hdl.UnusedElaboratable)
    sys.unraisablehook = lambda unraisable: None
