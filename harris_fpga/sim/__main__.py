"""``python -m harris_fpga.sim [IMAGE]``: see :mod:`harris_fpga.sim.cli`.

The command line's modules take a second or two to import; a Ctrl-C meanwhile still ends in
the command's one line and exit status 130, not a traceback (:mod:`harris_fpga.cli_signals`).
"""

import sys

from ..cli_signals import run_main


def _load():
    from .cli import main
    return main


if __name__ == "__main__":
    sys.exit(run_main("python -m harris_fpga.sim", _load))
