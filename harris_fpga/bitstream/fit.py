"""Fitting a board's detector to its device before synthesis: the defaults, or a refusal.

A configuration's needs (:mod:`.estimate`) are known in a second, so a board's build checks
them before it synthesises anything. Options left out default to the board's own defaults
where they fit the device, and otherwise to the largest configuration that does: the units
and the window are kept longest, then the line length, and corners per cell are given up
first, since a line shorter than the camera's refuses its frames while fewer corners per cell
only thin them. Options given are kept; where they cannot fit, the build is refused with the
options that would.
"""

import argparse
from collections.abc import Callable

from ..config_args import HARDWARE_OPTIONS, option_text
from .estimate import DEVICES, Needs, listed, needs, shortfall_text, shortfalls

__all__ = ["FIT_OPTIONS", "WIDTHS", "Fitter"]

#: The detector options a fit may change, by their ``argparse`` names.
FIT_OPTIONS = HARDWARE_OPTIONS

#: Line lengths tried below the one asked for: the common video widths.
WIDTHS = (3840, 2560, 1920, 1280, 1024, 800, 640, 320)

#: What is given up after corners per cell and line length, in turn: the 5×5 window, the
#: sub-pixel unit, the budget unit, the grid selection.
_UNITS = (("gaussian", 3), ("subpixel", False), ("budget_unit", False), ("cell", None))


def _changes(options, base):
    """The options of ``options`` that differ from ``base``, as command-line text."""
    return " ".join(option_text(k, options[k]) for k in FIT_OPTIONS if options[k] != base[k])


class Fitter:
    """What each configuration of one board needs, and the configurations that fit.

    Parameters
    ----------
    make_top : callable
        The board's ``make_top(args)``; each configuration is built afresh and elaborated.
    args : argparse.Namespace
        The command line, every option filled in; :data:`FIT_OPTIONS` are varied.
    synth_opts : sequence of str
        The build's ``synth_*`` options.

    Raises
    ------
    ValueError
        If ``args`` is not a configuration the board builds.
    """

    def __init__(self, make_top: Callable, args: argparse.Namespace, *, synth_opts=()):
        self._make_top = make_top
        self._args = args
        self._synth_opts = tuple(synth_opts)
        self._needs = {}
        self.options = {k: getattr(args, k) for k in FIT_OPTIONS}
        self.device = None
        self.needs({})
        self.capacity = DEVICES[self.device]

    def needs(self, options: dict) -> Needs:
        """What the configuration ``options`` (over :attr:`options`) needs."""
        options = self.options | options
        key = tuple(options[k] for k in FIT_OPTIONS)
        if key not in self._needs:
            platform, top, _, _ = self._make_top(argparse.Namespace(**vars(self._args)
                                                                    | options))
            self.device = platform.device
            self._needs[key] = needs(top, platform, synth_opts=self._synth_opts)
        return self._needs[key]

    def short(self, options: dict, *, surely: bool = True) -> list:
        """What the device lacks for ``options`` (:func:`~.estimate.shortfalls`): LUTs only
        where their estimate is over by more than its error (``surely``), or else where it
        could be.
        """
        return shortfalls(self.needs(options), self.capacity, surely=surely)

    def fits(self, options: dict) -> bool:
        """Whether ``options`` fit, their LUTs with room for the estimate's error."""
        return not self.short(options, surely=False)

    def _largest_per_cell(self, options):
        """``options`` with the most corners per cell that fit (fewer only), or None."""
        top = (self.options | options)["per_cell"]
        if self.fits(options):
            return options
        if not (self.options | options)["cell"] or not self.fits(options | {"per_cell": 1}):
            return None
        low, high = 1, top - 1                  # low fits; the answer is in low..high
        while low < high:
            middle = (low + high + 1) // 2
            low, high = (middle, high) if self.fits(options | {"per_cell": middle}) else \
                        (low, middle - 1)
        return options | {"per_cell": low}

    def _widths(self, width):
        return [width, *(w for w in WIDTHS if w < width)]

    def _unit_sets(self, fixed):
        """The sets of units to give up, least first: every subset of :data:`_UNITS` that
        ``fixed`` allows, in the order of a binary count, so that a unit is kept until every
        set without it has been tried.
        """
        free = [(k, v) for k, v in _UNITS if k not in fixed and self.options[k] != v]
        return [dict(item for bit, item in enumerate(free) if n >> bit & 1)
                for n in range(1 << len(free))]

    def largest(self, fixed=frozenset()) -> dict | None:
        """The largest configuration that fits, changing only options not in ``fixed``:
        corners per cell given up first, then line length (down :data:`WIDTHS`), then units
        (:meth:`_unit_sets`). None if nothing fits.
        """
        for units in self._unit_sets(fixed):
            widths = ([self.options["max_width"]] if "max_width" in fixed
                      else self._widths(self.options["max_width"]))
            fewest = {} if "per_cell" in fixed else {"per_cell": 1}
            # Fewer corners and shorter lines need no more: where the least does not fit,
            # nothing with these units does.
            if not self.fits(units | {"max_width": widths[-1]} | fewest):
                continue
            for width in widths:
                candidate = units | {"max_width": width}
                if not self.fits(candidate | fewest):
                    continue
                found = candidate if "per_cell" in fixed else self._largest_per_cell(candidate)
                return self.options | found
        return None

    def suggestions(self) -> list:
        """Single options that make :attr:`options` fit, as command-line text: the most
        corners per cell, the longest line, and each unit left out; if none does alone, the
        largest configuration that fits, all its changes together.
        """
        found = []
        per_cell = self._largest_per_cell({})
        if per_cell is not None and self.options["cell"]:
            found.append(option_text("per_cell", per_cell["per_cell"]))
        widths = self._widths(self.options["max_width"])[1:]
        # Shorter lines need no more: where the shortest does not fit, none does.
        if widths and self.fits({"max_width": widths[-1]}):
            width = next(w for w in widths if self.fits({"max_width": w}))
            found.append(option_text("max_width", width))
        found += [option_text(k, v) for k, v in _UNITS
                  if self.options[k] != v and self.fits({k: v})]
        if not found:
            largest = self.largest()
            if largest is not None:
                found.append(_changes(largest, self.options))
        return found

    def refusal(self) -> str | None:
        """The one line that refuses :attr:`options`, naming what is short and what fits;
        None where nothing is surely short.
        """
        short = self.short({})
        if not short:
            return None
        line = shortfall_text(self.device, self.needs({}), short)
        options = self.suggestions()
        if not options:
            return f"{line}, and no configuration of the detector fits"
        return f"{line}: {listed([f'`{o}`' for o in options], 'or')} fits"

    def note(self, chosen: dict, base: str, given=frozenset()) -> str:
        """The line that says which defaults were chosen, as ``chosen``, because ``base``'s,
        with the options ``given``, (:attr:`options`) do not fit.
        """
        short = shortfall_text(self.device, self.needs({}), self.short({}, surely=False))
        kept = " ".join(option_text(k, self.options[k]) for k in FIT_OPTIONS if k in given)
        return (f"{self.device}: defaults {_changes(chosen, self.options)} (the {base}'s"
                + (f", with {kept}," if kept else "") + f" do not fit: {short})")
