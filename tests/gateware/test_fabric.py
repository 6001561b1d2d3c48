"""The fabric value: its generic default, the boards' values and its checks."""

from functools import partial

import pytest
from amaranth.lib.fifo import SyncFIFOBuffered

from harris_fpga.bitstream.ecp5 import ECP5DistributedFIFO, ECP5LineMemory, ECP5Multiplier
from harris_fpga.boards.fabrics import ECP5, ICE40_UP5K
from harris_fpga.gateware.fabric import Fabric
from harris_fpga.gateware.line_memory import LineMemory
from harris_fpga.gateware.multiplier import PipelinedMultiplier
from harris_fpga.gateware.square import LogicSquare


def test_generic_fabric_needs_nothing_special():
    assert Fabric() == Fabric(multiplier=PipelinedMultiplier, line_memory=LineMemory,
                              dsp_multipliers=None, mask_after_window_registers=False,
                              line_write_from_register=False, bank_inputs_registered=False,
                              receive_buffer=SyncFIFOBuffered)


def test_board_fabrics():
    # The UP5K differs from the generic fabric in its DSP blocks alone; the ECP5 in its blocks
    # and every register its 150 MHz needs.
    assert ICE40_UP5K == Fabric(dsp_multipliers=8)
    assert ECP5 == Fabric(multiplier=ECP5Multiplier, line_memory=ECP5LineMemory,
                          mask_after_window_registers=True, line_write_from_register=True,
                          bank_inputs_registered=True, receive_buffer=ECP5DistributedFIFO)
    assert ECP5.line_memory(8, 16).latency == LineMemory(8, 16).latency + 1
    assert ECP5.multiplier.latency == PipelinedMultiplier.latency


def test_frozen_and_hashable():
    fabric = Fabric(line_memory=partial(LineMemory, latency=2))
    with pytest.raises(AttributeError):
        fabric.dsp_multipliers = 4
    assert {fabric: 1}[Fabric(line_memory=fabric.line_memory)] == 1


@pytest.mark.parametrize("name", ["multiplier", "line_memory", "receive_buffer"])
def test_init_wrong_factory(name):
    with pytest.raises(TypeError, match=f"{name} must be a class or a factory, not 2"):
        Fabric(**{name: 2})


@pytest.mark.parametrize("name", ["mask_after_window_registers", "line_write_from_register",
                                  "bank_inputs_registered"])
def test_init_wrong_choice(name):
    with pytest.raises(TypeError, match=f"{name} must be True or False, not 1"):
        Fabric(**{name: 1})


@pytest.mark.parametrize("dsps, error, message", [
    (8.0, TypeError, "dsp_multipliers must be an integer or None, not 8.0"),
    (True, TypeError, "dsp_multipliers must be an integer or None, not True"),
    (-1, ValueError, "dsp_multipliers must be None or an integer of at least 0, not -1"),
])
def test_init_wrong_dsp_multipliers(dsps, error, message):
    with pytest.raises(error, match=message):
        Fabric(dsp_multipliers=dsps)


class _FastMultiplier(PipelinedMultiplier):
    latency = 1


def test_init_wrong_multiplier_latency():
    # Every stage carries its other fields beside a product for the multiplier's clocks, as
    # long as a logic square takes.
    with pytest.raises(ValueError, match="Multiplier latency must be 2, not 1"):
        Fabric(multiplier=_FastMultiplier)
    assert LogicSquare.latency == PipelinedMultiplier.latency
