"""The boards' FPGA fabrics: how each builds the detector, as a
:class:`~harris_fpga.gateware.fabric.Fabric`.

A board top passes its value to :class:`~harris_fpga.serial.top.SerialDetector`; a
simulation given the same value (``simulate(..., fabric=ECP5)``) moves cycle for cycle as
that board's build.
"""

from ..bitstream.ecp5 import ECP5DistributedFIFO, ECP5LineMemory, ECP5Multiplier
from ..gateware.fabric import Fabric

__all__ = ["ICE40_UP5K", "ECP5"]

#: The iCE40 UP5K (iCEBreaker): its 8 SB_MAC16 blocks, the rest of the squares from logic.
#: Yosys folds the core's multiplier registers into the blocks and its memories' into block
#: RAM; the windows' zeroing folds into the flip-flops' reset.
ICE40_UP5K = Fabric(dsp_multipliers=8)

#: The ECP5 (ULX3S) at 150 MHz. Yosys maps neither a multiplier's registers nor a block RAM's
#: output register into the ECP5's blocks, so the multipliers and line memories are
#: instantiated with them; the windows' zeroing is logic after their registers, since an ECP5
#: flip-flop's synchronous reset overrides its enable; the line buffers write their columns
#: back from registers and the grid selection's banks take their inputs from flip-flops of
#: their own, since their block RAMs lie across the device; and the receive buffer is in
#: distributed RAM, since a block RAM's unregistered output is too slow for the clock.
ECP5 = Fabric(multiplier=ECP5Multiplier, line_memory=ECP5LineMemory,
              mask_after_window_registers=True, line_write_from_register=True,
              bank_inputs_registered=True, receive_buffer=ECP5DistributedFIFO)
