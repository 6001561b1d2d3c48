"""TMDS encoder: one lane of DVI 1.0's 8b/10b code, one symbol per pixel clock.

The code has two steps. Transition minimisation chains the byte's
bits by XOR, or by XNOR where the byte has more than four ones (or four and bit 0 clear),
which leaves at most three transitions among the eight data bits; bit 8 says which chain.
DC balance then sends those eight bits as they are or inverted, whichever brings the lane's
running disparity (ones sent minus zeros sent since the last blanking) towards zero; bit 9
says whether they were inverted. In blanking the lane sends one of four control tokens for
``(c1, c0)`` instead and the disparity restarts at zero.

The disparity's width follows from the rules. Every symbol has ten bits, so its disparity, and
the running disparity, is even: the counter holds half of it. With ``h`` that half and ``b``
half the disparity of the chained eight bits (−4 to 4): from ``h = 0``, or a balanced byte,
``h`` moves by ``±b``, to within ±4; from ``h > 0`` the encoder sends the word that is not
heavier in ones, which moves ``h`` by ``−b`` (``b > 0``, bit 8 adding 1 at most) or by ``b``
less the bit-8 pair's correction (``b < 0``), so ``h`` lands in ``[h − 5, h]``; ``h < 0`` is
the mirror image. So ``|h| ≤ 4``, a running disparity within ±8 at every symbol boundary of a
data period, and ``signed(4)`` holds it. Each bound is reached: from zero, byte 0x01 chains to
0xFF and takes the disparity to +8, byte 0x00 to −8.
"""

from amaranth.hdl import Cat, Module, Mux, Signal, signed
from amaranth.lib import wiring
from amaranth.lib.wiring import In, Out

from ..tmds_tokens import CONTROL_TOKENS, SYMBOL_BITS

__all__ = ["TMDSEncoder"]


class TMDSEncoder(wiring.Component):
    """DVI 1.0 TMDS encoder for one lane, registered, taking one pixel and giving one symbol
    every clock of the pixel clock (the ``sync`` domain), :attr:`latency` clocks later.

    Attributes
    ----------
    de : In(1)
        Data enable: ``data`` is a pixel's colour; clear in blanking, where ``c0`` and ``c1``
        are sent.
    data : In(8)
        The colour component of the pixel.
    c0, c1 : In(1)
        The control bits sent in blanking (hsync and vsync on lane 0, zero on lanes 1 and 2).
    symbol : Out(10)
        The 10-bit symbol, what a 10:1 serialiser takes each pixel clock: bit 0 is sent first
        (DVI sends each symbol least significant bit first). After reset the encoder sends the
        control token for ``(c1, c0) = (0, 0)`` until its first input arrives.
    """

    de: In(1)
    data: In(8)
    c0: In(1)
    c1: In(1)
    symbol: Out(SYMBOL_BITS, init=CONTROL_TOKENS[0])

    @property
    def latency(self):
        """Clocks from an input to its symbol: the chaining stage, then the balancing one."""
        return 2

    def elaborate(self, platform):
        # Two stages keep the disparity's loop short: the first chains the byte and counts the
        # ones of the result, so the second, whose counter feeds back on itself, only compares
        # that count with the counter and adds.
        m = Module()

        # Stage 1: transition minimisation. An XNOR chain is the XOR chain with every other
        # bit (1, 3, 5, 7) inverted, since bit i has gone through i XNORs.
        ones = sum(self.data[i] for i in range(8))
        xnor = Signal()
        m.d.comb += xnor.eq((ones > 4) | ((ones == 4) & ~self.data[0]))
        chain = [self.data[0]]
        for i in range(1, 8):
            chain.append(chain[-1] ^ self.data[i] ^ xnor)

        q_m = Signal(8, reset_less=True)            # the chained byte
        xor = Signal(reset_less=True)               # bit 8: set for the XOR chain
        balance = Signal(signed(4), reset_less=True)  # half of the chained byte's disparity
        de = Signal()
        control = Signal(2)
        m.d.sync += [
            q_m.eq(Cat(*chain)),
            xor.eq(~xnor),
            balance.eq(sum(chain) - 4),
            de.eq(self.de),
            control.eq(Cat(self.c0, self.c1)),
        ]

        # Stage 2: DC balance, against half the running disparity.
        half = Signal(signed(4))
        invert = Signal()
        with m.If(~de):
            m.d.sync += half.eq(0)
        with m.Elif((half == 0) | (balance == 0)):
            # No lean either way: the word goes out with bit 9 the complement of bit 8.
            m.d.comb += invert.eq(~xor)
            m.d.sync += half.eq(half + Mux(xor, balance, -balance))
        with m.Elif(half[-1] == balance[-1]):
            # The word leans the way the lane already does: invert it.
            m.d.comb += invert.eq(1)
            m.d.sync += half.eq(half - balance + xor)
        with m.Else():
            m.d.sync += half.eq(half + balance - ~xor)

        with m.If(de):
            m.d.sync += self.symbol.eq(Cat(q_m ^ invert.replicate(8), xor, invert))
        with m.Else():
            with m.Switch(control):
                for index, token in enumerate(CONTROL_TOKENS):
                    with m.Case(index):
                        m.d.sync += self.symbol.eq(token)
        return m
