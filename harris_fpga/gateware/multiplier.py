"""The detector's multipliers: operands and product registered, and a board's own in their place.

A DSP block's multiplier is only as fast as nextpnr says when it runs between registers of the
block itself (see :mod:`harris_fpga.bitstream.netlist`). :class:`PipelinedMultiplier` writes
that shape in plain Amaranth: operand registers, ``*``, a product register, all without reset
and held by one enable, which is what iCE40 synthesis folds into an ``SB_MAC16`` (``A_REG``,
``B_REG`` and its output register; the hold becomes ``AHOLD``, ``BHOLD`` and ``OHOLD``).
Synthesis that cannot fold registers into its multipliers (Yosys maps an ECP5 ``*`` to a
combinational ``MULT18X18D``) gets a class of its own with the same ports and latency
(:attr:`~harris_fpga.gateware.fabric.Fabric.multiplier`); the core never imports board code.
"""

from amaranth.hdl import Module, Shape, Signal
from amaranth.lib import wiring
from amaranth.lib.wiring import In, Out

__all__ = ["PipelinedMultiplier"]


class PipelinedMultiplier(wiring.Component):
    """``p = a · b``, :attr:`latency` enabled clocks after ``a`` and ``b`` are presented.

    Parameters
    ----------
    a_shape, b_shape : ShapeLike
        The operands, at most 18 bits (one ECP5 MULT18X18D; 16 for one iCE40 SB_MAC16).
    p_shape : ShapeLike
        The product's shape; it must hold every product of the operands that occurs.

    Attributes
    ----------
    a : In(a_shape)
    b : In(b_shape)
    en : In(1)
        The pipeline moves on clocks where it is high; the registers hold otherwise.
    p : Out(p_shape)
    """

    #: Enabled clocks from operands to product: the operand registers, then the product's.
    latency = 2

    def __init__(self, a_shape, b_shape, p_shape):
        for name, shape in (("a", a_shape), ("b", b_shape)):
            if Shape.cast(shape).width > 18:
                raise ValueError(f"Operand {name} must be at most 18 bits wide, not {shape!r}")
        super().__init__({"a": In(a_shape), "b": In(b_shape), "en": In(1), "p": Out(p_shape)})

    def elaborate(self, platform):
        m = Module()
        a = Signal.like(self.a, reset_less=True)
        b = Signal.like(self.b, reset_less=True)
        p = Signal.like(self.p, reset_less=True)
        with m.If(self.en):
            m.d.sync += [a.eq(self.a), b.eq(self.b), p.eq(a * b)]
        m.d.comb += self.p.eq(p)
        return m
