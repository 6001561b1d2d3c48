"""``python -m harris_fpga.sim [IMAGE]``: see :mod:`harris_fpga.sim.cli`.

The command line's modules take a second or two to import; a Ctrl-C meanwhile still ends in
the command's one line and exit status 130, not a traceback.
"""

import os
import signal
import sys


def _main():
    interrupted = []

    def on_interrupt(signum, frame):
        interrupted.append(signum)
        raise KeyboardInterrupt

    # Noted as well as raised: a library whose C extension is cut short in its import (numpy)
    # can report it as an ImportError instead. A SIGINT that was ignored stays ignored.
    watching = signal.getsignal(signal.SIGINT) is signal.default_int_handler
    if watching:
        signal.signal(signal.SIGINT, on_interrupt)
    try:
        from .cli import main
    except BaseException:
        if not interrupted:
            raise
        print("python -m harris_fpga.sim: interrupted; nothing written", file=sys.stderr,
              flush=True)
        # Exit at once: an import cut short can leave a library half set up, whose clean-up
        # at shutdown would end the process by the signal instead of this status.
        os._exit(130)
    if watching:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    return main()


if __name__ == "__main__":
    sys.exit(_main())
