"""Every formal check of the project: what is proven, on which elaboration, in which mode and to
what depth. ``tests/formal/test_proofs.py`` runs each one; ``python -m tests.formal`` runs them
all and prints the table with the time each took.

A stage's proofs are one :func:`stage` line: the stage's own ``latency`` says how long its
items take, so a stage that gains a register needs no change here. Adding a stage after the
thresholding unit means adding its line.
"""

from dataclasses import dataclass

from amaranth.hdl import unsigned

from harris_fpga import HarrisConfig
from harris_fpga.boards.fabrics import ECP5
from harris_fpga.gateware.fabric import Fabric
from harris_fpga.gateware.gaussian import Gaussian
from harris_fpga.gateware.harris import HarrisExtractor
from harris_fpga.gateware.nms import NonMaxSuppression
from harris_fpga.gateware.pmu import PixelManagementUnit
from harris_fpga.gateware.square import Square
from harris_fpga.gateware.stream import SkidBuffer, framed
from harris_fpga.gateware.stream_buffer import StreamBuffer
from harris_fpga.gateware.subpixel import SubPixel
from harris_fpga.gateware.threshold import ThresholdingUnit
from harris_fpga.gateware.xy_gradient import XYGradient

from .core import CoreDrain, CoreLatency, CoreOffers, CoreRules
from .harness import StageHarness
from .parser import ParserReturns, ParserRules
from .sby import run_sby
from .selection import SelectionRules

__all__ = ["Proof", "stage", "PROOFS", "ABSTRACTION", "run"]

#: Yosys commands run on every stage harness. The multipliers' outputs become free values on
#: every cycle: a sound over-approximation (the abstract design can do everything the real one
#: can, and more), and no stage's control depends on a product, so nothing is lost for the
#: properties proven here; it spares the solver the bit-level multipliers.
ABSTRACTION = ("flatten", "cutpoint t:$mul")

#: Frame sequences. Small frames, so that the depth reaches several of them: every width and
#: height up to the elaboration's, a wide frame after a narrow one and the reverse, single
#: pixels, lines and columns.
SMALL = [(2, 2), (1, 1), (3, 1), (1, 2)]
LINES = [(3, 3), (1, 1), (2, 2)]

_GRADIENTS = XYGradient(rows=3).output_layout
_PRODUCTS = Square(_GRADIENTS, rows=3).output_layout
_SMOOTHED = Gaussian(_PRODUCTS, size=3).output_layout
_SCORES = HarrisExtractor(_SMOOTHED).output_layout
_MAXIMA = NonMaxSuppression(_SCORES, max_width=3).output_layout
_MASKED = ThresholdingUnit(_MAXIMA).output_layout
# The stream buffer and the window move values without looking at them, bit by bit through the
# same multiplexers, so a one-bit value stands for any width (data independence).
_BIT = unsigned(1)
_CORE = dict(config=HarrisConfig(max_width=3, gaussian=3), sizes=[(3, 2), (1, 1), (2, 3)])


@dataclass
class Proof:
    """One formal check: ``make()`` builds its harness, proven in ``mode`` to ``depth`` steps."""

    name: str
    check: str
    make: callable
    mode: str
    depth: int
    script: tuple = ()


def stage(name, make, sizes, *, depth, live_depth, forwarded=None):
    """The two proofs of a framed stage, both bounded model checks.

    The stage sits between a free source of frames and a scoreboard
    (:class:`~.harness.StageHarness`).

    ``rules``: with the stream rules assumed at the input and any ``ready`` at the output, the
    output keeps the rules and frames exactly the frames that went in, item for item.
    With ``forwarded``, for a stage that passes its input values on, ``rules`` also proves
    that no item is lost, duplicated or reordered (:class:`~.harness.OrderCheck`).
    ``latency``: with the input always valid and the output always ready, one frame at a time,
    every item comes out exactly the stage's own stated latency after it went in.
    """
    def harness(live):
        return lambda: StageHarness(make, sizes=sizes, latency=make().latency.at, live=live,
                                    forwarded=forwarded)
    return [Proof(name, "rules", harness(False), "bmc", depth, ABSTRACTION),
            Proof(name, "latency", harness(True), "bmc", live_depth, ABSTRACTION)]


PROOFS = [
    *stage("skid buffer", lambda: SkidBuffer(framed(_BIT)), SMALL, depth=14, live_depth=14,
           forwarded=lambda p: p.value),
    *stage("stream buffer (3 rows)", lambda: StreamBuffer(_BIT, rows=3, max_width=3),
           LINES, depth=20, live_depth=24),
    *stage("stream buffer (5 rows)", lambda: StreamBuffer(_BIT, rows=5, max_width=3),
           LINES, depth=20, live_depth=30),
    *stage("stream buffer (write from the register)",
           lambda: StreamBuffer(_BIT, rows=3, max_width=3,
                                fabric=Fabric(line_write_from_register=True)),
           LINES, depth=20, live_depth=24),
    *stage("PMU (3 columns)", lambda: PixelManagementUnit(_BIT, cols=3), SMALL,
           depth=16, live_depth=16, forwarded=lambda p: p.value.win[1]),
    *stage("PMU (5 columns)", lambda: PixelManagementUnit(_BIT, cols=5), SMALL,
           depth=16, live_depth=16, forwarded=lambda p: p.value.win[2]),
    *stage("PMU (7 columns, flush from a flip-flop)",
           lambda: PixelManagementUnit(_BIT, cols=7, flush_from_flip_flop=True), SMALL,
           depth=16, live_depth=16, forwarded=lambda p: p.value.win[3]),
    *stage("XY gradient", lambda: XYGradient(rows=3), SMALL, depth=14, live_depth=14),
    *stage("square", lambda: Square(_GRADIENTS, rows=3, lut_squares=2), SMALL,
           depth=14, live_depth=14),
    *stage("Gaussian (3×3)", lambda: Gaussian(_PRODUCTS, size=3), SMALL,
           depth=14, live_depth=16),
    *stage("Harris extractor", lambda: HarrisExtractor(_SMOOTHED), SMALL,
           depth=14, live_depth=16),
    *stage("NMS", lambda: NonMaxSuppression(_SCORES, max_width=3), LINES,
           depth=18, live_depth=24),
    *stage("sub-pixel unit", lambda: SubPixel(_SCORES, max_width=3), LINES, depth=20,
           live_depth=24 + SubPixel(_SCORES, max_width=3).latency.at(3)),
    *stage("thresholding unit", lambda: ThresholdingUnit(_MAXIMA), SMALL,
           depth=14, live_depth=14),
    Proof("detector (3×3, 3-pixel lines)", "rules", lambda: CoreRules(**_CORE), "bmc", 40,
          ABSTRACTION),
    Proof("detector (3×3, 3-pixel lines)", "latency", lambda: CoreLatency(**_CORE), "bmc", 72,
          ABSTRACTION),
    Proof("detector (3×3, 3-pixel lines)", "drain", lambda: CoreDrain(**_CORE), "bmc", 72,
          ABSTRACTION),
    Proof("detector (3×3, 3-pixel lines)", "offers", lambda: CoreOffers(**_CORE), "bmc", 42,
          ABSTRACTION),
    Proof("grid selection (2×2 cells)", "rules",
          lambda: SelectionRules(input_layout=_MASKED, max_width=3, cell=2, per_cell=1,
                                 sizes=[(2, 2), (1, 1), (3, 1)]), "bmc", 16),
    # As the ULX3S builds it: memories of latency 2 (a block RAM's output register), the
    # banks' inputs in registers.
    Proof("grid selection (2×2 cells, the ECP5's banks)", "rules",
          lambda: SelectionRules(input_layout=_MASKED, max_width=3, cell=2, per_cell=1,
                                 sizes=[(2, 2), (1, 1), (3, 1)], fabric=ECP5), "bmc", 16),
    Proof("frame parser", "rules", ParserRules, "bmc", 30),
    Proof("frame parser", "returns", ParserReturns, "bmc", 40),
]


def run(proof, *, timeout=600):
    """Run one proof; returns its :class:`~.sby.Outcome`."""
    harness = proof.make()
    return run_sby(harness, ports=harness.ports, name=f"{proof.name}: {proof.check}",
                   mode=proof.mode, depth=proof.depth, script=proof.script, timeout=timeout)
