"""The command line a board file shares with every other: its defaults, its options and how
they are read.

The detector's options are :func:`~harris_fpga.config_args.add_config_arguments`'s, as on the
other command lines. Left out, they are not in the parsed namespace, so that the build can tell
the options given, which it keeps, from those left out, which it fits to the device.
"""

import argparse
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from ..cli_parser import OneLineParser
from ..config import HarrisConfig
from ..config_args import HARDWARE_OPTIONS, add_config_arguments

__all__ = ["BoardDefaults", "board_parser", "seed_list", "seed_range", "cores"]


@dataclass(frozen=True)
class BoardDefaults:
    """What a board builds without options.

    Parameters
    ----------
    config : HarrisConfig
        The detector: its hardware parameters (:data:`~harris_fpga.config_args.HARDWARE_OPTIONS`)
        where they fit the device.
    clock_mhz : float
        The core clock asked of the PLL.
    baud : int
        The UART rate.
    seeds : tuple of int
        nextpnr's placement seeds, tried in turn.
    variant : str or None
        The FPGA variant built without ``--variant``, on a board that has variants.
    """

    config: HarrisConfig
    clock_mhz: float
    baud: int
    seeds: tuple[int, ...]
    variant: str | None = None

    def options(self) -> dict:
        """The defaults as the board's parsed command line holds them, which its ``make_top``
        takes.
        """
        return ({name: getattr(self.config, name) for name in HARDWARE_OPTIONS}
                | dict(clock_mhz=self.clock_mhz, baud=self.baud, seeds=self.seeds,
                       variant=self.variant))


def seed_list(text):
    """``--seeds``: comma-separated integers, at least one."""
    try:
        return tuple(int(part) for part in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"seeds must be comma-separated integers, "
                                         f"not {text!r}") from None


def seed_range(text):
    """``--sweep``: seeds as ranges and single seeds, comma-separated (``1-8``, ``1-4,9``),
    each once, in the order given.
    """
    seeds = []
    for part in text.split(","):
        first, dash, last = part.strip().partition("-")
        try:
            low, high = int(first), int(last if dash else first)
        except ValueError:
            raise argparse.ArgumentTypeError(f"seeds must be ranges like 1-8 or integers, "
                                             f"comma-separated, not {text!r}") from None
        if high < low:
            raise argparse.ArgumentTypeError(f"seed range {part.strip()} is empty")
        seeds += [s for s in range(low, high + 1) if s not in seeds]
    return tuple(seeds)


def _positive(text):
    """``--jobs``: a positive integer."""
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"jobs must be a positive integer, not {text!r}")
    return value


def cores():
    """The cores this process may run on: a sweep's default number of jobs."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:                      # not on every platform
        return os.cpu_count() or 1


def board_parser(*, board: str, defaults: BoardDefaults, synth_opts: Sequence[str] = (),
                 pnr_opts: Sequence[str] = (),
                 variants: Iterable[str] | None = None) -> OneLineParser:
    """The parser of board ``board``'s command line (see :func:`~harris_fpga.bitstream.board_main`
    for the parameters).
    """
    parser = OneLineParser(prog=f"boards/{board}.py",
                           description=f"Build the Harris detector bitstream for {board}.")
    parser.add_argument("--out", help="output directory (required unless --estimate)")
    if variants:
        parser.add_argument("--variant", choices=list(variants), default=defaults.variant,
                            help="FPGA variant (default %(default)s)")
    add_config_arguments(parser, defaults.config, HARDWARE_OPTIONS,
                         suffix=" where it fits the device, else the largest that does")
    parser.add_argument("--clock-mhz", type=float, default=defaults.clock_mhz,
                        help="core clock made by the PLL (default %(default)s)")
    parser.add_argument("--baud", type=int, default=defaults.baud,
                        help="UART rate (default %(default)s)")
    parser.add_argument("--synth-opts", default=" ".join(synth_opts),
                        help="extra Yosys synth options (default %(default)r)")
    parser.add_argument("--pnr-opts", default=" ".join(pnr_opts),
                        help="extra nextpnr options (default %(default)r)")
    placement = parser.add_mutually_exclusive_group()
    placement.add_argument("--seeds", type=seed_list, default=defaults.seeds,
                           help="nextpnr placement seeds, comma-separated, tried in turn until "
                                "one meets timing (default "
                                f"{','.join(map(str, defaults.seeds))})")
    placement.add_argument("--sweep", type=seed_range, metavar="SEEDS",
                           help="place the one netlist with every seed of SEEDS (1-8, 1-4,9), "
                                "in parallel, print each one's fmax and critical path and keep "
                                "the fastest")
    parser.add_argument("--jobs", type=_positive, default=cores(),
                        help="nextpnr processes a sweep runs at once (default: the "
                             "%(default)s cores)")
    parser.add_argument("--estimate", action="store_true",
                        help="print what the configuration needs of the device and stop")
    parser.add_argument("--program", action="store_true", help="program the board after building")
    return parser
