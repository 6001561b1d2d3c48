"""The Amaranth shapes of the pipeline's fixed-point values.

Each width is derived, documented and proven in :mod:`harris_fpga.widths`, plain Python that
the model and the host import; this module adds only the signedness Amaranth needs, and
re-exports the integers so that the gateware reads its fixed point from one namespace.
"""

from amaranth.hdl import signed, unsigned

from . import widths as _w
from .widths import *  # noqa: F403  (the integers, re-exported)

__all__ = ["GRAY", "GRAD", "SQUARE", "CROSS", "G_DIAG", "G_CROSS", "DET", "TRACE", "SCORE",
           "DIFF", "OFFSET", "HIST_COUNT", "BUDGET"]
__all__ += _w.__all__

GRAY = unsigned(_w.GRAY_BITS)
GRAD = signed(_w.GRAD_BITS)
SQUARE = unsigned(_w.SQUARE_BITS)
CROSS = signed(_w.CROSS_BITS)
G_DIAG = unsigned(_w.G_DIAG_BITS)
G_CROSS = signed(_w.G_CROSS_BITS)
DET = signed(_w.DET_BITS)
TRACE = unsigned(_w.TRACE_BITS)
SCORE = signed(_w.SCORE_BITS)
DIFF = unsigned(_w.DIFF_BITS)
OFFSET = signed(_w.OFFSET_BITS)
HIST_COUNT = unsigned(_w.HIST_COUNT_BITS)
BUDGET = unsigned(_w.BUDGET_BITS)
