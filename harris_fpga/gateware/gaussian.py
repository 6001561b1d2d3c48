"""Gaussian: the binomial window over the three gradient products, as two separable passes."""

from amaranth.hdl import Cat, Module, Signal
from amaranth.lib import data, stream, wiring
from amaranth.lib.wiring import In, Out

from .. import fixedpoint as fx
from .arith import const_mul
from .framing import framed, framed_stream, register
from .layouts import taps_layout
from .pmu import PixelManagementUnit

__all__ = ["Gaussian"]

_PRODUCTS = ("ixx", "iyy", "ixy")


class Gaussian(wiring.Component):
    """Binomial ``size``×``size`` weighted mean of Ix², Iy² and Ix·Iy, divided by 32.

    The vertical pass weighs the column of products that :class:`~.square.Square` delivers;
    the horizontal pass weighs ``size`` consecutive vertical sums held by a
    :class:`~.pmu.PixelManagementUnit`, whose zeroed out-of-line columns are the zero padding.
    Both sums are exact; the single floor shift is :func:`fixedpoint.g_shift`.

    Attributes
    ----------
    i : In(framed(Square.output_layout))
    o : Out(framed({gxx, gyy: u15, gxy: s16, taps: {gray, ix, iy, ixx, iyy, ixy}}))
    """

    def __init__(self, input_layout, *, size, taps=False):
        if size not in (3, 5):
            raise ValueError(f"Gaussian size must be 3 or 5, not {size!r}")
        self._size = size
        self._taps = taps
        weights = fx.binomial(size)
        # Exact vertical sums: a product times the total weight.
        vmax = fx.SQUARE_MAX * sum(weights)
        self._column_layout = data.StructLayout({
            "vxx": range(vmax + 1), "vyy": range(vmax + 1), "vxy": range(-vmax, vmax + 1),
            "taps": taps_layout(["gray", "ix", "iy", "ixx", "iyy", "ixy"], taps),
        })
        self.output_layout = data.StructLayout({
            "gxx": fx.G_DIAG, "gyy": fx.G_DIAG, "gxy": fx.G_CROSS,
            "taps": taps_layout(["gray", "ix", "iy", "ixx", "iyy", "ixy"], taps),
        })
        super().__init__({
            "i": In(framed_stream(input_layout)),
            "o": Out(framed_stream(self.output_layout)),
        })

    def elaborate(self, platform):
        m = Module()
        weights = fx.binomial(self._size)
        centre = self._size // 2

        # Vertical pass.
        column = stream.Signature(framed(self._column_layout)).create()
        v = self.i.payload.value
        vsum = Signal(self._column_layout)
        for name in _PRODUCTS:
            terms = [const_mul(getattr(v, name)[k], w) for k, w in enumerate(weights)]
            m.d.comb += getattr(vsum, "v" + name[1:]).eq(sum(terms[1:], terms[0]))
        if self._taps:
            m.d.comb += vsum.taps.eq(Cat(v.taps, v.ixx[centre], v.iyy[centre], v.ixy[centre]))
        register(m, self.i, column, vsum)

        # Horizontal pass.
        m.submodules.pmu = pmu = PixelManagementUnit(self._column_layout, cols=self._size)
        wiring.connect(m, column, pmu.i)
        win = pmu.o.payload.value.win
        shift = fx.g_shift(self._size)
        out = Signal(self.output_layout)
        for name in _PRODUCTS:
            vname = "v" + name[1:]
            terms = [const_mul(getattr(win[j], vname), w) for j, w in enumerate(weights)]
            m.d.comb += getattr(out, "g" + name[1:]).eq(sum(terms[1:], terms[0]) >> shift)
        m.d.comb += out.taps.eq(win[centre].taps)
        register(m, pmu.o, self.o, out)
        return m
