"""What an FPGA's fabric asks of the detector, in one value.

The stages are written once; where one fabric builds a part better another way (its own DSP
and block RAM primitives, fewer DSP blocks than the detector has multipliers, a register that
only a large or slow device needs), the choice is a field of :class:`Fabric`, and the value
goes, as one argument, to :class:`~.core.HarrisDetector` and from there to every stage with a
memory, a multiplier or a window. The latency of each part follows from the value before
elaboration, so a simulation given a board's fabric moves cycle for cycle as that board's
build. The boards' values are the board
layer's (:mod:`harris_fpga.boards.fabrics`); nothing here imports board code.
"""

from collections.abc import Callable
from dataclasses import dataclass

from amaranth.lib.fifo import SyncFIFOBuffered

from .line_memory import LineMemory
from .multiplier import PipelinedMultiplier

__all__ = ["Fabric", "check_fabric"]


@dataclass(frozen=True)
class Fabric:
    """How the detector is built for one FPGA fabric; ``Fabric()`` is the generic one, what
    plain simulation and a fabric without special needs take.

    Raises
    ------
    TypeError
        If a field has the wrong type.
    ValueError
        If ``dsp_multipliers`` is negative, or the multiplier's latency is not
        :class:`~.multiplier.PipelinedMultiplier`'s.
    """

    multiplier: Callable = PipelinedMultiplier
    """Makes each DSP multiplier, with :class:`~.multiplier.PipelinedMultiplier`'s ports and
    latency (checked here: the stages carry their other fields beside the product for that
    many clocks, as long as the logic squares take). That class is ``*`` between registers,
    which synthesis that folds registers into its DSP blocks (the iCE40's SB_MAC16) maps
    whole; a fabric whose synthesis does not (Yosys maps an ECP5 ``*`` to a MULT18X18D without
    its registers) instantiates its block with them.
    """

    line_memory: Callable = LineMemory
    """``line_memory(shape, depth)`` makes each memory of the detector (the line buffers, the
    suppression's answers, the grid selection's banks, the budget's histogram), with
    :class:`~.line_memory.LineMemory`'s ports and a ``latency`` the stages follow. That class
    is a plain memory every synthesis tool maps to block RAM; a fabric whose block RAM needs
    its own output register for the clock (an ECP5 DP16KD takes 5.8 ns from its clock to an
    unregistered output, which Yosys does not register) instantiates the block with it.
    """

    dsp_multipliers: int | None = None
    """How many of the detector's multipliers
    (:meth:`~.core.HarrisDetector.multipliers`) may be DSP multipliers; the rest are squares
    built from block-RAM tables and adders (:class:`~.square.LogicSquare`). A fabric with
    fewer DSP blocks than the detector has multipliers (the iCE40 UP5K has 8, the 3×3 window
    12) caps it; None puts no limit.
    """

    mask_after_window_registers: bool = False
    """Whether the windows (:class:`~.pmu.PixelManagementUnit`) zero their columns outside
    the line by logic after their registers rather than into them. Zeroed into them, the
    windows' consumers read flip-flops, where Yosys folds the zeroing into the flip-flops'
    synchronous reset (the iCE40); a fabric whose flip-flops take that reset only over their
    enable (the ECP5: Yosys then gates the zeroing with the step, and the pipeline's ready
    reaches every reset) zeroes after them. The windows are the same either way.
    """

    line_write_from_register: bool = False
    """Whether the line buffers (:class:`~.stream_buffer.StreamBuffer`: the pixels' and the
    suppression's) write each column back from their output register, a clock after its
    read, rather than from the read and its forwarding: where a buffer's block RAMs lie
    across the device, a read crossing it through logic into another block's write port is
    too slow for the clock. The sub-pixel unit's buffer, six lines of scores over many block
    RAMs, always does. The columns are the same either way.
    """

    bank_inputs_registered: bool = False
    """Whether the grid selection's banks take their writes and read addresses from
    flip-flops of their own (:class:`~.line_memory.RegisteredInputs`), a clock later: with
    8 corners a cell a bank's word spans 24 ECP5 block RAMs across the device, which the
    choice of the side that owns the bank reaches only from flip-flops within the clock. A
    fabric whose banks fit a few block RAMs near each other saves the clock and a flip-flop
    for each bit of every bank's address, data and enables.
    """

    receive_buffer: Callable = SyncFIFOBuffered
    """The UART board top's receive queue (:class:`~harris_fpga.serial.top.SerialDetector`):
    a class with :class:`~amaranth.lib.fifo.SyncFIFOBuffered`'s interface, taking ``width``
    and ``depth``. That class keeps the bytes in block RAM; a fabric whose block RAM's
    unregistered output is too slow for the clock keeps them elsewhere.
    """

    def __post_init__(self):
        for name in ("multiplier", "line_memory", "receive_buffer"):
            if not callable(getattr(self, name)):
                raise TypeError(f"{name} must be a class or a factory, "
                                f"not {getattr(self, name)!r}")
        latency = getattr(self.multiplier, "latency", None)
        if latency != PipelinedMultiplier.latency:
            raise ValueError(f"Multiplier latency must be {PipelinedMultiplier.latency}, not "
                             f"{latency!r}")
        dsps = self.dsp_multipliers
        if dsps is not None and (not isinstance(dsps, int) or isinstance(dsps, bool)):
            raise TypeError(f"dsp_multipliers must be an integer or None, not {dsps!r}")
        if dsps is not None and dsps < 0:
            raise ValueError(f"dsp_multipliers must be None or an integer of at least 0, "
                             f"not {dsps!r}")
        for name in ("mask_after_window_registers", "line_write_from_register",
                     "bank_inputs_registered"):
            if not isinstance(getattr(self, name), bool):
                raise TypeError(f"{name} must be True or False, not {getattr(self, name)!r}")


def check_fabric(fabric):
    """Raise :exc:`TypeError` unless ``fabric`` is a :class:`Fabric`: the check of every
    stage that takes one.
    """
    if not isinstance(fabric, Fabric):
        raise TypeError(f"Fabric must be a Fabric, not {fabric!r}")
