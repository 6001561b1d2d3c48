"""Gaussian: the binomial window over the three gradient products, as two separable passes."""

from amaranth.hdl import Module, Signal
from amaranth.lib import data, wiring

from .. import fixedpoint as fx
from .arith import shifted_terms, sum_stages, tree_depth
from .fabric import Fabric, check_fabric
from .layouts import carry_taps, check_layout, taps_layout
from .pmu import PixelManagementUnit
from .stream import REGISTER, Latency, Stage, datapath, framed_stream, stage

__all__ = ["Gaussian"]

_PRODUCTS = ("xx", "yy", "xy")


def _range(name, bound):
    """Exact sums of a product within ``±bound`` (``xx`` and ``yy`` are not negative)."""
    return range(-bound if name == "xy" else 0, bound + 1)


class Gaussian(Stage):
    """Binomial ``size``×``size`` weighted mean of Ix², Iy² and Ix·Iy, divided by 32.

    The vertical pass weighs the column of products that :class:`~.square.Square` delivers;
    the horizontal pass weighs ``size`` consecutive vertical sums held by a
    :class:`~.pmu.PixelManagementUnit`, whose zeroed out-of-line columns are the zero padding.
    Each pass adds the shifted copies of its weighted terms three a clock
    (:func:`~.arith.sum_stages`: one clock for [1 2 1], two for [1 4 6 4 1]'s six terms),
    the horizontal pass after a clock that registers the sums of the window's neighbouring
    pairs (then weighted by the kernel a size smaller: [1 1], or [1 3 3 1]'s six terms), its
    totals floor-shifted as they are registered. Both sums are exact; the
    single floor shift is :func:`fixedpoint.g_shift`.

    Parameters
    ----------
    input_layout : Layout
        Square.output_layout.
    size : int
        3 or 5.
    taps : bool
    fabric : Fabric
        Where the window zeroes its columns outside the line (see
        :class:`~.pmu.PixelManagementUnit`); the sums are the same.

    Attributes
    ----------
    i : In(stream.Signature(framed(Square.output_layout)))
    o : Out(stream.Signature(framed(output_layout)))
        ``{gxx, gyy: u15, gxy: s16, taps: {gray, ix, iy, ixx, iyy, ixy}}``.
    """

    def __init__(self, input_layout, *, size, taps=False, fabric=Fabric()):
        if not isinstance(size, int):
            raise TypeError(f"Gaussian size must be an integer, not {size!r}")
        if size not in (3, 5):
            raise ValueError(f"Gaussian size must be 3 or 5, not {size!r}")
        if not isinstance(taps, bool):
            raise TypeError(f"Taps must be a bool, not {taps!r}")
        check_layout(input_layout, {
            "ixx": data.ArrayLayout(fx.SQUARE, size), "iyy": data.ArrayLayout(fx.SQUARE, size),
            "ixy": data.ArrayLayout(fx.CROSS, size), "taps": taps_layout("ixx", taps)})
        check_fabric(fabric)
        self._size = size
        self._fabric = fabric
        weight = sum(fx.binomial(size))
        tap_fields = taps_layout("gxx", taps)
        self._taps_layout = tap_fields
        self._vbound = fx.SQUARE_MAX * weight
        self._hbound = fx.SQUARE_MAX * weight ** 2
        self._vsum_layout = data.StructLayout(
            {name: _range(name, self._vbound) for name in _PRODUCTS} | {"taps": tap_fields})
        output_layout = data.StructLayout({
            "gxx": fx.G_DIAG, "gyy": fx.G_DIAG, "gxy": fx.G_CROSS, "taps": tap_fields,
        })
        super().__init__(input_layout, output_layout)

    @property
    def size(self):
        """Window size, 3 or 5."""
        return self._size

    @property
    def fabric(self):
        """The fabric it is built for."""
        return self._fabric

    @staticmethod
    def window_latency(size):
        """Each pass's adder tree, and the horizontal pass's window and its register."""
        def depth(weights):
            return tree_depth(sum(bin(w).count("1") for w in weights))
        return (Latency(cycles=depth(fx.binomial(size)) + depth(fx.binomial(size - 1)))
                + PixelManagementUnit.window_latency(size) + REGISTER)

    @property
    def latency(self):
        return self.window_latency(self._size)

    def elaborate(self, platform):
        m = Module()
        weights = fx.binomial(self._size)
        centre = self._size // 2

        def weighted(values):
            return [t for value, w in zip(values, weights) for t in shifted_terms(value, w)]

        # Vertical pass over the column.
        v = self.i.payload.value
        column_taps = Signal(self._taps_layout)
        m.d.comb += carry_taps(column_taps, v.taps,
                               ixx=v.ixx[centre], iyy=v.iyy[centre], ixy=v.ixy[centre])

        def vertical(out, sums, taps):
            return [getattr(out, name).eq(sums[name]) for name in _PRODUCTS] + [
                out.taps.eq(taps)]

        vsum = datapath(framed_stream(self._vsum_layout).create(path=("vsum",)))
        sum_stages(
            m, self.i, {name: (weighted(getattr(v, "i" + name)), _range(name, self._vbound))
                        for name in _PRODUCTS},
            (column_taps, self._taps_layout), name="vertical", into=(vsum, vertical))

        # Horizontal pass over a window of vertical sums.
        m.submodules.pmu = pmu = PixelManagementUnit(self._vsum_layout, cols=self._size,
                                                     fabric=self._fabric)
        wiring.connect(m, vsum, pmu.i)
        # The window, zeroed outside the line (in the unit's registers, or where the fabric
        # asks by logic after them), is registered before it is summed as
        # the sums of its neighbouring pairs: a binomial kernel is the one a size smaller
        # applied to those, [1 2 1] to (a, b, c) being [1 1] to (a + b, b + c). Each pair is
        # one carry chain, and [1 2 1] is then two terms, not three.
        pair_layout = data.StructLayout(
            {name: _range(name, 2 * self._vbound) for name in _PRODUCTS})
        w, window = stage(m, pmu.o, data.StructLayout({
            "pairs": data.ArrayLayout(pair_layout, self._size - 1),
            "taps": self._taps_layout}), name="window")
        win = pmu.o.payload.value.win
        m.d.comb += w.taps.eq(win[centre].taps)
        for j in range(self._size - 1):
            m.d.comb += [getattr(w.pairs[j], name).eq(getattr(win[j], name)
                                                       + getattr(win[j + 1], name))
                         for name in _PRODUCTS]
        pairs = window.payload.value.pairs
        shift = fx.g_shift(self._size)

        def horizontal(out, sums, taps):
            return [getattr(out, "g" + name).eq(sums[name] >> shift) for name in _PRODUCTS] + [
                out.taps.eq(taps)]

        pair_weights = fx.binomial(self._size - 1)
        sum_stages(
            m, window, {name: ([t for j, wt in enumerate(pair_weights)
                                for t in shifted_terms(getattr(pairs[j], name), wt)],
                               _range(name, self._hbound)) for name in _PRODUCTS},
            (window.payload.value.taps, self._taps_layout), name="horizontal",
            into=(self.o, horizontal))
        return m
