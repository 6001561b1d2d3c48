"""The detector's options on every command line, declared and read in one place.

``python -m harris_fpga.sim``, ``python -m harris_fpga.link`` and the board builds declare the
:class:`~harris_fpga.config.HarrisConfig` parameters they take with
:func:`add_config_arguments` and read them with :func:`from_args`, so that an option has one
name, one range and one meaning on all of them. "No grid" is ``--cell 0`` on every command
line and ``cell=None`` in the configuration: the option's type reads it and
:func:`option_text` writes it. Host-side only: the gateware imports :mod:`harris_fpga.config`
without argparse.
"""

import argparse
from dataclasses import replace

from .cli_parser import int_in
from .config import MAX_PER_CELL, HarrisConfig
from .wire import MAX_BUDGET, MAX_THRESHOLD

__all__ = ["CONFIG_OPTIONS", "HARDWARE_OPTIONS", "NO_GRID", "ConfigError", "add_config_arguments",
           "from_args", "given_options", "option_text"]

#: How ``--cell`` says that no grid selection is built.
NO_GRID = 0


class ConfigError(ValueError):
    """Options that make no configuration; the message is the one line the user sees."""


def _cell(text):
    """``--cell``: a side in 2..4096, or 0 for no grid (None)."""
    value = int_in(NO_GRID, 4096)(text)
    if value == 1:
        raise argparse.ArgumentTypeError(f"must be {NO_GRID} (no grid) or in 2..4096, not 1")
    return None if value == NO_GRID else value


#: Per parameter: its flag, its argparse keywords and its help, ``{default}`` standing for the
#: default the command shows.
CONFIG_OPTIONS = {
    "threshold": ("--threshold", dict(type=int_in(0, MAX_THRESHOLD), metavar="N"),
                  "corner threshold in score units, score > N (default: {default}); given "
                  "without --budget it is fixed and the budget is off, with --budget it is "
                  "where the budget's look at the image starts"),
    "budget": ("--budget", dict(type=int_in(0, MAX_BUDGET), metavar="N"),
               "corners wanted per frame: the threshold is the one the hardware's budget picks "
               "after one look at the image, computed by the golden model (default: "
               "{default}; 0 keeps --threshold fixed)"),
    "all_maxima": ("--all-maxima", dict(action="store_true"),
                   "every local maximum above the threshold, in raster order, instead of the "
                   "grid's selection (the grid is still built)"),
    "max_width": ("--max-width", dict(type=int_in(2, HarrisConfig.MAX_SIZE), metavar="N"),
                  "line buffers for N pixels, the longest line the design holds (default: "
                  "{default})"),
    "gaussian": ("--gaussian", dict(type=int, choices=(3, 5)),
                 "Gaussian window size (default: {default})"),
    "cell": ("--cell", dict(type=_cell, metavar="PX"),
             f"side of the grid's cells, 2..4096, {NO_GRID} for no grid (default: {{default}})"),
    "per_cell": ("--per-cell", dict(type=int_in(1, MAX_PER_CELL), metavar="K"),
                 "corners each cell keeps (default: {default})"),
    "subpixel": ("--subpixel", dict(action=argparse.BooleanOptionalAction),
                 "build the sub-pixel unit (default: {default})"),
    "budget_unit": ("--budget-unit", dict(action=argparse.BooleanOptionalAction),
                    "build the corner budget (default: {default})"),
}

#: The parameters that fix the hardware and have an option (k has none).
HARDWARE_OPTIONS = ("max_width", "gaussian", "cell", "per_cell", "subpixel", "budget_unit")


def option_text(name, value):
    """``name=value`` as the command lines say it: ``--max-width 1280``, ``--no-subpixel``,
    ``--cell 0`` for no grid.
    """
    flag = CONFIG_OPTIONS[name][0]
    if isinstance(value, bool):
        return flag if value else f"--no-{flag[2:]}"
    return f"{flag} {NO_GRID if value is None else value}"


def _shown(name, value):
    """A default as the help shows it: a switch by its flag, no grid as ``0``."""
    if isinstance(value, bool) and name != "all_maxima":
        return option_text(name, value)
    return NO_GRID if value is None and name == "cell" else value


def add_config_arguments(parser, defaults, names=tuple(CONFIG_OPTIONS), *, shown=None,
                         prefix="", suffix=""):
    """Declare the options of the parameters ``names`` on ``parser``.

    An option left out is not in the parsed namespace (:func:`given_options`), so that
    :func:`from_args` and a board's fit can tell it from one given.

    Parameters
    ----------
    parser : argparse.ArgumentParser or argument group
    defaults : HarrisConfig
        What the command builds and runs without options, as the help says.
    names : sequence of str
        The parameters the command takes, keys of :data:`CONFIG_OPTIONS`.
    shown : dict[str, str], optional
        Defaults the help says in words instead (``{"max_width": "the image's width"}``).
    prefix, suffix : str
        Words before each option's help (``"with --sim: "``) and after each default
        (``" where it fits the device"``).
    """
    shown = shown or {}
    for name in names:
        flag, keywords, text = CONFIG_OPTIONS[name]
        default = shown.get(name, _shown(name, getattr(defaults, name)))
        parser.add_argument(flag, dest=name, default=argparse.SUPPRESS, **keywords,
                            help=prefix + text.format(default=f"{default}{suffix}"))


def given_options(args):
    """The parameters whose options ``args`` holds: those given on the command line."""
    return {name for name in CONFIG_OPTIONS if name in vars(args)}


def from_args(args, defaults):
    """The configuration the options in ``args`` ask for: ``defaults`` with the options given.

    ``--threshold`` without ``--budget`` is a fixed threshold, the budget off.
    ``--all-maxima`` needs a grid to bypass. ``--per-cell`` with ``--cell 0`` is kept, unused,
    as a board's fit offers ``--cell 0`` beside the options given.

    Raises
    ------
    ConfigError
        With the one line that refuses the options.
    """
    values = {name: getattr(args, name) for name in given_options(args)}
    if "threshold" in values and "budget" not in values:
        values["budget"] = 0
    try:
        config = replace(defaults, **values)
    except (TypeError, ValueError) as e:
        raise ConfigError(str(e)) from None
    if config.cell is None and values.get("all_maxima"):
        raise ConfigError(f"--all-maxima needs a grid to bypass: without one (--cell "
                          f"{NO_GRID}) every local maximum is emitted already")
    return config
