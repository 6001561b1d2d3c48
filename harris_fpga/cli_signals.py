"""A Ctrl-C or a SIGTERM anywhere in a command line's run: the command's one line, and exit
status 130 or 143.

The command lines (``python -m harris_fpga.sim``, ``python -m harris_fpga.link``) take a second
or two to import numpy, scikit-image and the rest, so their ``__main__`` modules import them
through :func:`run_main`, which is all they hold. It turns SIGINT into KeyboardInterrupt and
SIGTERM into :class:`Terminated`, both raised in the main thread so that every clean-up runs
(temporary files, the tools' process groups); their ``main`` ends either with
:func:`cut_short`, and :func:`run_main` sees that every signal reaches one of the two.
"""

import _thread
import os
import signal
import sys
import time
import warnings

__all__ = ["run_main", "Terminated", "CUT_SHORT", "cut_short", "quiet_cut_short"]


class Terminated(BaseException):
    """SIGTERM, raised in the main thread so that every clean-up runs as for Ctrl-C."""


#: What a command's ``main`` catches to end with :func:`cut_short`.
CUT_SHORT = (KeyboardInterrupt, Terminated)

#: Per signal handled: the exception raised, the word of the command's line, its exit status
#: (128 + the signal, as a shell reports a process the signal ended).
_SIGNALS = {
    signal.SIGINT: (KeyboardInterrupt, "interrupted", 130),
    signal.SIGTERM: (Terminated, "terminated", 143),
}
#: Each signal's handler when nobody has set one: only then is it taken over.
_UNSET = {signal.SIGINT: signal.default_int_handler, signal.SIGTERM: signal.SIG_DFL}


def _signal_of(error):
    """The signal an exception (or exception type) stands for, or None."""
    kind = error if isinstance(error, type) else type(error)
    return next((signum for signum, (raised, _, _) in _SIGNALS.items()
                 if issubclass(kind, raised)), None)


def cut_short(prog, stop, what="nothing written"):
    """End a command stopped by ``stop`` (a KeyboardInterrupt or :class:`Terminated`): its one
    line on stderr, ``prog: interrupted; what`` or ``prog: terminated; what``.

    Returns
    -------
    int
        The exit status: 130 for SIGINT, 143 for SIGTERM.
    """
    quiet_cut_short()
    _, word, status = _SIGNALS[_signal_of(stop)]
    print(f"{prog}: {word}; {what}", file=sys.stderr, flush=True)
    return status


def run_main(prog, load):
    """``load()``'s command line run, a SIGINT or SIGTERM anywhere in it being one line and
    status 130 or 143.

    Parameters
    ----------
    prog : str
        The command's name, as its messages start.
    load : callable
        Imports the command's module and returns its ``main``, called with no arguments; it
        ends a KeyboardInterrupt or :class:`Terminated` with :func:`cut_short`.

    Returns
    -------
    int
        ``main()``'s exit status.
    """
    stopped, pending = [], []

    def on_signal(signum, frame):
        pending.clear()
        stopped.append(signum)
        raise _SIGNALS[signum][0]

    # Raised where Python can only report it (in a callback of the import system's locks or of
    # os.fork, in a __del__), the exception would be lost and the run go on. It is not reported
    # but raised again, from a thread once this hook has returned (raised in the hook, it would
    # be lost as well); one still pending when the load or the run ends, ends it.
    report = sys.unraisablehook

    def on_unraisable(unraisable):
        signum = _signal_of(unraisable.exc_type)
        if signum is None:
            report(unraisable)
        else:
            pending.append(signum)
            _thread.start_new_thread(_raise_soon, (signum,))

    # A signal that was ignored, or that the caller handles, stays so.
    ours = [signum for signum, unset in _UNSET.items() if signal.getsignal(signum) is unset]
    if not ours:
        return load()()
    for signum in ours:
        signal.signal(signum, on_signal)
    sys.unraisablehook = on_unraisable
    try:
        main = load()
        if stopped or pending:
            raise _SIGNALS[(pending or stopped)[-1]][0]
    except BaseException:
        # Noted as well as raised: a library whose C extension is cut short in its import
        # (numpy) can report it as an ImportError instead.
        if not (stopped or pending):
            raise
        _exit(prog, (pending or stopped)[-1], "; nothing written")
    try:
        status = main()
    except CUT_SHORT as stop:
        # Raised again before main's own handling began.
        return cut_short(prog, stop)
    finally:
        for signum in ours:
            signal.signal(signum, _UNSET[signum])
        if sys.unraisablehook is on_unraisable:
            sys.unraisablehook = report
    if pending:
        _exit(prog, pending[-1], "")
    return status


def _exit(prog, signum, what):
    _, word, status = _SIGNALS[signum]
    print(f"{prog}: {word}{what}", file=sys.stderr, flush=True)
    sys.stdout.flush()
    # Exit at once: an import cut short can leave a library half set up, whose clean-up at
    # shutdown would end the process by the signal instead of this status, and a signal still
    # to be raised again would come in the middle of it.
    os._exit(status)


def _raise_soon(signum):
    time.sleep(0.01)
    _thread.interrupt_main(signum)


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
