"""The board top-levels: pins, PLL and LEDs around :class:`~harris_fpga.serial.top.SerialDetector`.

One module per board, each runnable (``python -m harris_fpga.boards.icebreaker --out DIR``,
or ``python boards/icebreaker.py`` in a checkout); :mod:`harris_fpga.bitstream` is the build
flow they share.
"""

import argparse
import importlib

__all__ = ["board_args", "board_design", "board_fabric"]


def board_args(name, **overrides):
    """The arguments of board ``name``'s command line with its defaults, as its ``make_top``
    takes them, with ``overrides``.
    """
    module = importlib.import_module(f"{__name__}.{name}")
    return argparse.Namespace(**module.DEFAULTS.options() | overrides)


def board_design(name):
    """The UART top as board ``name``'s build makes it with its defaults.

    Returns
    -------
    (amaranth.build.Platform, SerialDetector, tuple of str)
        The board's platform, which the design is elaborated for, the design inside the
        board's pins and PLL, and the board's extra ``synth_*`` options.
    """
    module = importlib.import_module(f"{__name__}.{name}")
    platform, top, _config, _ = module.make_top(board_args(name))
    return platform, top.link, tuple(module.SYNTH_OPTS)


def board_fabric(name):
    """How board ``name``'s FPGA builds the detector: its
    :class:`~harris_fpga.gateware.fabric.Fabric`, for a simulation of that board's design.
    """
    return importlib.import_module(f"{__name__}.{name}").FABRIC
