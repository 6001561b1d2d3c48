"""Square: the gradient products Ix², Iy² and Ix·Iy of a column of gradients."""

from amaranth.hdl import Cat, Module, Signal, Mux
from amaranth.lib import data, wiring
from amaranth.lib.wiring import In, Out

from .. import fixedpoint as fx
from .framing import framed_stream, register
from .layouts import taps_layout

__all__ = ["Square"]


class Square(wiring.Component):
    """Products of ``rows`` gradient pairs; rows outside the image give zero products, as the
    Gaussian's zero padding requires.

    Attributes
    ----------
    i : In(framed(XYGradient.output_layout))
    o : Out(framed({ixx, iyy: rows × u20, ixy: rows × s21, taps: {gray, ix, iy}}))
    """

    def __init__(self, input_layout, *, rows, taps=False):
        self._rows = rows
        self._taps = taps
        self.output_layout = data.StructLayout({
            "ixx": data.ArrayLayout(fx.SQUARE, rows),
            "iyy": data.ArrayLayout(fx.SQUARE, rows),
            "ixy": data.ArrayLayout(fx.CROSS, rows),
            "taps": taps_layout(["gray", "ix", "iy"], taps),
        })
        super().__init__({
            "i": In(framed_stream(input_layout)),
            "o": Out(framed_stream(self.output_layout)),
        })

    def elaborate(self, platform):
        m = Module()
        v = self.i.payload.value
        out = Signal(self.output_layout)
        for k in range(self._rows):
            ix, iy, ok = v.ix[k], v.iy[k], v.row_ok[k]
            m.d.comb += [
                out.ixx[k].eq(Mux(ok, ix * ix, 0)),
                out.iyy[k].eq(Mux(ok, iy * iy, 0)),
                out.ixy[k].eq(Mux(ok, ix * iy, 0)),
            ]
        if self._taps:
            c = self._rows // 2
            m.d.comb += out.taps.eq(Cat(v.taps, v.ix[c], v.iy[c]))
        register(m, self.i, self.o, out)
        return m
