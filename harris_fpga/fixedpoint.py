"""The Amaranth shapes of the pipeline's fixed-point values.

Each width is derived, documented and proven in :mod:`harris_fpga.widths`, plain Python that
the model and the host import; this module adds only the signedness Amaranth needs, and
re-exports the integers so that the gateware reads its fixed point from one namespace.
"""

from amaranth.hdl import signed, unsigned

from . import widths as _w
from .widths import *  # noqa: F403  (the integers, re-exported)

__all__ = ["GRAY", "GRAD", "SQUARE", "CROSS", "G_DIAG", "G_CROSS", "DET", "TRACE", "SCORE",
           "WEIGHT", "VSUM", "VMOMENT", "TOTAL", "MOMENT", "OFFSET", "HIST_COUNT",
           "BUDGET"]
__all__ += _w.__all__

# By stage, as in the table of harris_fpga.widths.
GRAY, GRAD = unsigned(_w.GRAY_BITS), signed(_w.GRAD_BITS)                   # pixel, Sobel
SQUARE, CROSS = unsigned(_w.SQUARE_BITS), signed(_w.CROSS_BITS)             # square
G_DIAG, G_CROSS = unsigned(_w.G_DIAG_BITS), signed(_w.G_CROSS_BITS)         # Gaussian
DET, TRACE, SCORE = signed(_w.DET_BITS), unsigned(_w.TRACE_BITS), signed(_w.SCORE_BITS)
WEIGHT, VSUM, VMOMENT = unsigned(_w.WEIGHT_BITS), unsigned(_w.VSUM_BITS), signed(_w.VMOMENT_BITS)
TOTAL, MOMENT = unsigned(_w.TOTAL_BITS), signed(_w.MOMENT_BITS)            # sub-pixel centroid
OFFSET = signed(_w.OFFSET_BITS)
HIST_COUNT, BUDGET = unsigned(_w.HIST_COUNT_BITS), unsigned(_w.BUDGET_BITS)  # budget unit
