"""Square: the gradient products Ix², Iy² and Ix·Iy of a column of gradients."""

from amaranth.hdl import Array, C, Cat, Module, Mux, Signal, unsigned
from amaranth.lib import data, wiring
from amaranth.lib.memory import Memory
from amaranth.lib.wiring import In, Out

from .. import fixedpoint as fx
from .fabric import Fabric, check_fabric
from .layouts import carry_taps, check_layout, taps_layout
from .stream import REGISTER, Stage, register, stage

__all__ = ["Square", "LogicSquare"]


class LogicSquare(wiring.Component):
    """``p = x²`` of a gradient without a multiplier, ready two enabled clocks after ``x``.

    ``x = 32·h + l`` with ``h`` the signed top six bits and ``l`` the low five, so that
    ``x² = 1024·h² + l² + 32·2hl`` and ``2hl = (h + l)² − h² − l²``: three squares of at most
    seven bits, each a table in a block RAM, and no product of two variables nor an absolute
    value. The first clock looks up ``h²`` and ``l²`` and adds ``h + l``; the second looks up
    ``(h + l)²`` and forms ``1024·h² + l² − 32·(h² + l²)``, a concatenation less two shifted
    terms; ``p`` adds the last term. Each clock holds one carry chain. The tables' read
    registers are the clocks' registers: in LUTs the three tables took about two thirds of the
    square's logic cells, and the UP5K's lines leave block RAMs over.

    Attributes
    ----------
    x : In(signed(11))
    en : In(1)
    p : Out(unsigned(20))
        Combinational from the second clock's registers.
    """

    #: Enabled clocks from ``x`` to ``p``, as for :class:`~.multiplier.PipelinedMultiplier`.
    latency = 2

    def __init__(self):
        super().__init__({"x": In(fx.GRAD), "en": In(1), "p": Out(fx.SQUARE)})

    def elaborate(self, platform):
        m = Module()

        def registered(value, name):
            reg = Signal(value.shape(), name=name, reset_less=True)
            with m.If(self.en):
                m.d.sync += reg.eq(value)
            return reg

        h, l = self.x[5:].as_signed(), self.x[:5]
        hh = _table(m, h, 11, self.en, "h_squares")              # ≤ 1024
        ll = _table(m, l, 10, self.en, "l_squares")              # < 1024
        s = registered(h + l, "s")                               # −32 … 62: signed(7)
        ss = _table(m, s, 12, self.en, "sum_squares")
        rest = registered(Cat(ll, hh) - (hh << 5) - (ll << 5), "rest")
        # 2hl is negative where h is: the sum is taken whole and its low 20 bits kept.
        m.d.comb += self.p.eq(rest + (ss << 5))
        return m


def _table(m, x, width, en, name):
    """``x²`` for every value of ``x``, read on the clocks ``en`` is high, from a block RAM.

    The block RAM holds bits 2 to 9 of each square, a table exactly 8 bits wide: Yosys 0.71
    maps a 10- or 12-bit-wide table to an iCE40 block RAM read 16 bits wide and leaves some of
    its bits' initial contents undefined, so that the bitstream would read wrong squares,
    while 4-, 8- and 16-bit-wide tables map right (docs/timing.md). The other bits need no
    table: bit 0 of ``x²`` is bit 0 of ``x`` and bit 1 is always 0 (an odd square is 1 modulo
    8, an even one 0 modulo 4); bits 10 and up, set only for ``|x| ≥ 32``, are a small
    function of ``x`` in LUTs, registered beside the read.
    """
    count = 1 << len(x)
    signed = x.shape().signed
    squares = [(v - count if signed and v >= count // 2 else v) ** 2 for v in range(count)]
    # Values whose square does not fit never occur (h + l is at least −32, not −64).
    squares = [sq if sq >> width == 0 else 0 for sq in squares]
    m.submodules[name] = table = Memory(shape=8, depth=count,
                                        init=[sq >> 2 & 0xFF for sq in squares],
                                        attrs={"rom_style": "block"})
    read = table.read_port(domain="sync")
    m.d.comb += [read.addr.eq(x.as_unsigned()), read.en.eq(en)]
    low = Signal(name=f"{name}_bit0", reset_less=True)
    parts = [low, C(0, 1), read.data]
    with m.If(en):
        m.d.sync += low.eq(x[0])
    if width > 10:
        high = Signal(width - 10, name=f"{name}_high", reset_less=True)
        top = Array(C(sq >> 10, width - 10) for sq in squares)
        with m.If(en):
            m.d.sync += high.eq(top[x.as_unsigned()])
        parts.append(high)
    return Cat(*parts)


class Square(Stage):
    """Products of ``rows`` gradient pairs, in three register stages.

    Rows outside the image give zero products, as the Gaussian's zero padding requires. Each
    product takes two clocks (operand and product registers inside a DSP block, or a
    :class:`LogicSquare`), the third zeroes the rows outside: the iCE40 UP5K has 8 DSP
    multipliers, fewer than the 3·rows + 3 the detector needs, so ``lut_squares`` of the
    squares (outer rows first) are made from tables and adders (:class:`LogicSquare`).

    Parameters
    ----------
    input_layout : Layout
        XYGradient.output_layout.
    rows : int
    lut_squares : int
        How many of the 2·rows squares to build from logic instead of a multiplier.
    taps : bool
    fabric : Fabric
        Makes the DSP multipliers (:attr:`~.fabric.Fabric.multiplier`), which must take
        as many clocks as a :class:`LogicSquare`.

    Attributes
    ----------
    i : In(stream.Signature(framed(XYGradient.output_layout)))
    o : Out(stream.Signature(framed(output_layout)))
        ``{ixx, iyy: rows × u20, ixy: rows × s21, taps: {gray, ix, iy}}``.
    """

    LATENCY = REGISTER + REGISTER + REGISTER

    def __init__(self, input_layout, *, rows, lut_squares=0, taps=False,
                 fabric=Fabric()):
        if not isinstance(rows, int):
            raise TypeError(f"Row count must be an integer, not {rows!r}")
        if rows < 1 or rows % 2 == 0:
            raise ValueError(f"Row count must be an odd positive integer, not {rows!r}")
        if not isinstance(lut_squares, int):
            raise TypeError(f"LUT square count must be an integer, not {lut_squares!r}")
        if not 0 <= lut_squares <= 2 * rows:
            raise ValueError(f"LUT square count must be an integer in [0, {2 * rows}], "
                             f"not {lut_squares!r}")
        if not isinstance(taps, bool):
            raise TypeError(f"Taps must be a bool, not {taps!r}")
        check_fabric(fabric)
        check_layout(input_layout, {
            "ix": data.ArrayLayout(fx.GRAD, rows), "iy": data.ArrayLayout(fx.GRAD, rows),
            "row_ok": unsigned(rows), "taps": taps_layout("ix", taps)})
        self._rows = rows
        self._fabric = fabric
        # Outer rows first, alternating Ix² and Iy².
        order = sorted(((k, name) for k in range(rows) for name in ("ixx", "iyy")),
                       key=lambda kn: (abs(kn[0] - rows // 2), kn[0] < rows // 2, kn[1]),
                       reverse=True)
        self._lut = set(order[:lut_squares])
        output_layout = data.StructLayout({
            "ixx": data.ArrayLayout(fx.SQUARE, rows),
            "iyy": data.ArrayLayout(fx.SQUARE, rows),
            "ixy": data.ArrayLayout(fx.CROSS, rows),
            "taps": taps_layout("ixx", taps),
        })
        self._carried_layout = data.StructLayout({
            "row_ok": unsigned(rows), "taps": output_layout["taps"].shape})
        super().__init__(input_layout, output_layout)

    @property
    def rows(self):
        """Gradient rows per column."""
        return self._rows

    @property
    def fabric(self):
        """The fabric it is built for."""
        return self._fabric

    @property
    def lut_squares(self):
        """How many squares are built from logic instead of a multiplier."""
        return len(self._lut)

    @property
    def latency(self):
        """The products' two registers, then the register that zeroes the rows outside."""
        return self.LATENCY

    def elaborate(self, platform):
        # Every product is ready two clocks after its operands, from the registers of a DSP
        # block or of a logic square, all held with the pipeline; the row flags and taps take
        # the same two clocks through two registered stages beside them.
        m = Module()
        v = self.i.payload.value
        advance = self.o.ready
        products = {}
        for k in range(self._rows):
            ix, iy = v.ix[k], v.iy[k]
            for name, a, b, shape in (("ixx", ix, ix, fx.SQUARE), ("iyy", iy, iy, fx.SQUARE),
                                      ("ixy", ix, iy, fx.CROSS)):
                if (k, name) in self._lut:
                    unit = LogicSquare()
                    m.d.comb += unit.x.eq(a)
                else:
                    unit = self._fabric.multiplier(fx.GRAD, fx.GRAD, shape)
                    m.d.comb += [unit.a.eq(a), unit.b.eq(b)]
                m.submodules[f"{name}{k}"] = unit
                m.d.comb += unit.en.eq(advance)
                products[name, k] = unit.p

        carried, first = stage(m, self.i, self._carried_layout, name="first")
        c = self._rows // 2
        m.d.comb += [carried.row_ok.eq(v.row_ok),
                     *carry_taps(carried.taps, v.taps, ix=v.ix[c], iy=v.iy[c])]
        again, second = stage(m, first, self._carried_layout, name="second")
        m.d.comb += again.eq(first.payload.value)

        q = second.payload.value
        out = register(m, second, self.o)
        for (name, k), product in products.items():
            m.d.comb += getattr(out, name)[k].eq(Mux(q.row_ok[k], product, 0))
        m.d.comb += out.taps.eq(q.taps)
        return m
