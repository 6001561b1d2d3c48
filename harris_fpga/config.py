"""Elaboration and run-time parameters shared by the gateware, the model and the tools."""

from dataclasses import asdict, dataclass, replace
from fractions import Fraction
from typing import ClassVar

__all__ = ["HarrisConfig", "RUN_TIME", "MAX_PER_CELL", "FRONT_END"]

#: The parameters the hardware takes per frame, at run time; the others fix the hardware.
RUN_TIME = ("threshold", "budget", "all_maxima")

#: Most corners a cell can keep: the cell's entries are one memory word.
MAX_PER_CELL = 16


@dataclass(frozen=True)
class HarrisConfig:
    """Parameters of one Harris detector.

    Parameters
    ----------
    max_width : int
        Longest line the line buffers hold (elaboration time), at most :attr:`MAX_SIZE`.
        Frames of any width up to it, and any height up to :attr:`MAX_SIZE`, can follow each
        other at run time.
    gaussian : int
        Size of the binomial window: 3 ([1 2 1]/4 per axis) or 5 ([1 4 6 4 1]/16 per axis).
        The default is 3 because that is what fits the iCE40 UP5K: a 5×5 window needs 18
        multipliers against the UP5K's 8 DSPs, and the other 10, built from tables in three
        block RAMs each, need all 30 of the UP5K's block RAMs before the line buffers take
        any. The ECP5 build uses 5, which agrees better with scikit-image.
    k : Fraction or float or str
        Harris sensitivity. It must be an exact dyadic fraction (``n / 2**b``) in (0, 1/4), so
        that ``k·trace²`` is a shift-and-add in the gateware; the denominator is at most 2**16
        (like the Q16.16 of commercial cores). Stored as a ``Fraction``.
    cell : int or None
        Side in pixels of the square cells of the grid-bucketed selection (elaboration time,
        2 to 4096); None builds no selection unit. Cells are counted from the top left; the
        last column and row of cells may be partial.
    per_cell : int
        How many corners each cell keeps (elaboration time, 1 to 16): its strongest, ties to the
        first in raster order.
    subpixel : bool
        Whether corners carry sub-pixel offsets (elaboration time): the tapered centroid of
        the positive scores in the 7×7 window around each corner
        (:func:`harris_fpga.model.subpixel_offsets`).
    budget_unit : bool
        Whether the corner budget is built (elaboration time); without it ``budget`` must be 0.
    threshold : int
        Run-time corner threshold in score units: a corner needs ``score > threshold``.
        0 keeps every positive local maximum. With a budget, the threshold of the first frame.
    budget : int
        Run-time target of corners per frame, 0 to 65 535; 0 keeps the fixed ``threshold``.
        Otherwise each frame's threshold follows from the corners the previous frame kept
        (:func:`harris_fpga.model.budget_threshold`).
    all_maxima : bool
        Run-time switch: emit every local maximum above the threshold, in raster order, instead
        of the grid selection.

    Raises
    ------
    TypeError
        If a parameter has the wrong type.
    ValueError
        If a parameter is out of range.
    """

    #: Largest frame width and height: corner records carry x and y in 16 bits.
    MAX_SIZE: ClassVar[int] = 2 ** 16 - 1

    max_width: int = 640
    gaussian: int = 3
    k: Fraction | float | str = Fraction(13, 256)
    cell: int | None = None
    per_cell: int = 4
    subpixel: bool = False
    budget_unit: bool = False
    threshold: int = 0
    budget: int = 0
    all_maxima: bool = False

    def __post_init__(self) -> None:
        for name in ("max_width", "gaussian", "threshold", "per_cell", "budget"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool):
                raise TypeError(f"{name} must be an integer, not {value!r}")
        if self.cell is not None and (not isinstance(self.cell, int)
                                      or isinstance(self.cell, bool)):
            raise TypeError(f"cell must be None or an integer, not {self.cell!r}")
        for name in ("subpixel", "budget_unit", "all_maxima"):
            if not isinstance(getattr(self, name), bool):
                raise TypeError(f"{name} must be True or False, not {getattr(self, name)!r}")
        if not isinstance(self.k, (Fraction, float, int, str)) or isinstance(self.k, bool):
            raise TypeError(f"k must be a Fraction, a float or a string, not {self.k!r}")
        if not 2 <= self.max_width <= self.MAX_SIZE:
            raise ValueError(f"max_width must be an integer in 2..{self.MAX_SIZE} (corner "
                             f"records carry x in 16 bits), not {self.max_width!r}")
        if self.gaussian not in (3, 5):
            raise ValueError(f"gaussian must be 3 or 5, not {self.gaussian!r}")
        try:
            k = Fraction(self.k)
        except (ValueError, ZeroDivisionError):
            raise ValueError(f"k must be a number, not {self.k!r}") from None
        if (not 0 < k < Fraction(1, 4) or k.denominator & (k.denominator - 1)
                or k.denominator > 2 ** 16):
            raise ValueError(f"k must be a dyadic fraction n/2**b with b <= 16 in (0, 1/4), "
                             f"such as 13/256, not {self.k!r}")
        object.__setattr__(self, "k", k)
        if not 0 <= self.threshold < 2 ** 31:
            raise ValueError(f"threshold must be an integer in [0, 2**31), not {self.threshold!r}")
        if self.cell is not None and not 2 <= self.cell <= 4096:
            raise ValueError(f"cell must be None or an integer in [2, 4096], not {self.cell!r}")
        if not 1 <= self.per_cell <= MAX_PER_CELL:
            raise ValueError(f"per_cell must be an integer in [1, {MAX_PER_CELL}], "
                             f"not {self.per_cell!r}")
        if not 0 <= self.budget < 2 ** 16:
            raise ValueError(f"budget must be an integer in [0, 65535], not {self.budget!r}")
        if self.budget and not self.budget_unit:
            raise ValueError("a budget needs budget_unit=True (the hardware that applies it)")

    def to_json(self) -> dict:
        """The configuration as a report records it, a dict of JSON values that
        :meth:`from_json` turns back into it; k is the exact fraction string (``"13/256"``).
        """
        return asdict(self) | {"k": str(self.k)}

    @classmethod
    def from_json(cls, fields: dict) -> "HarrisConfig":
        """The configuration :meth:`to_json` recorded as ``fields``.

        Raises
        ------
        TypeError
            If ``fields`` is not a dict of the parameters, or one has the wrong type.
        ValueError
            If a parameter is out of range.
        """
        if not isinstance(fields, dict):
            raise TypeError(f"a configuration is a dict of its parameters, not {fields!r}")
        return cls(**fields)

    def at(self, **run_time) -> "HarrisConfig":
        """The same hardware with other run-time parameters (``threshold``, ``budget``,
        ``all_maxima``): another frame's settings.
        """
        unknown = set(run_time) - set(RUN_TIME)
        if unknown:
            raise ValueError(f"not a run-time parameter: {', '.join(sorted(unknown))}")
        return replace(self, **run_time)

    @property
    def hardware(self) -> "HarrisConfig":
        """The elaboration parameters alone, the run-time ones at their defaults: equal for
        two configurations of the same hardware.
        """
        return self.at(**{name: getattr(HarrisConfig, name) for name in RUN_TIME})

    @property
    def selects(self) -> bool:
        """Whether this frame goes through the grid selection (built and not switched off)."""
        return self.cell is not None and not self.all_maxima

    @property
    def radius(self) -> int:
        """Radius of the Gaussian window (1 or 2)."""
        return self.gaussian // 2

    @property
    def k_num(self) -> int:
        """Numerator of k."""
        return self.k.numerator

    @property
    def k_shift(self) -> int:
        """log2 of the denominator of k."""
        return self.k.denominator.bit_length() - 1

    @property
    def sigma(self) -> float:
        """Standard deviation of the binomial window, the matching scikit-image sigma."""
        return (self.radius / 2) ** 0.5


#: What the command lines build and run by default, an ORB-SLAM front end's corners: 32-pixel
#: cells keeping 8 each, sub-pixel offsets, and a budget of 500 corners per frame.
FRONT_END = HarrisConfig(cell=32, per_cell=8, subpixel=True, budget_unit=True, budget=500)
