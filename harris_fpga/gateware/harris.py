"""Harris extractor: the corner response from the three smoothed products."""

from amaranth.hdl import Module
from amaranth.lib import data

from .. import fixedpoint as fx
from ..config import HarrisConfig
from .arith import Minus, shifted_terms, sum_stages, tree_depth
from .fabric import Fabric, check_fabric
from .layouts import carry_taps, check_layout, taps_layout
from .stream import Latency, Stage, register, stage

__all__ = ["HarrisExtractor"]

#: Terms of the score added a clock: one carry chain, as two. Three terms are two chains in
#: series on the iCE40, which has no three-input adder, too long for 48 MHz.
_K_TERMS = 2


class HarrisExtractor(Stage):
    """``score = gxx·gyy − gxy² − ((k_num·(gxx + gyy)²) >> k_shift)``, in registered stages.

    The seed report's equation subtracted the squared *difference*; the Harris response uses
    the trace, the sum. k is dyadic, so k·trace² is a sum of shifted copies of trace² and one
    floor shift. Each multiplier is at most 16×16 bits (see :mod:`harris_fpga.fixedpoint`) and
    takes two clocks; no clock holds more than one carry chain:

    ====  ==========================================================================
    1     trace = gxx + gyy; gxx·gyy and gxy² start
    2     (the products' second clock)
    3     det = gxx·gyy − gxy²; trace² (started at 1) is ready
    4 …   with trace² = hi·2^k_shift + lo, the sums det − k_num·hi and k_num·lo, of
          det and the parts' shifted copies, two terms a clock
          (:func:`~.arith.tree_depth`: two clocks for the default 13/256)
    last  score = (det − k_num·hi) − ((k_num·lo) >> k_shift)
    ====  ==========================================================================

    Parameters
    ----------
    input_layout : Layout
        Gaussian.output_layout.
    config : HarrisConfig
    taps : bool
    fabric : Fabric
        Makes the multipliers (:attr:`~.fabric.Fabric.multiplier`), which must take two
        clocks.

    Attributes
    ----------
    i : In(stream.Signature(framed(Gaussian.output_layout)))
    o : Out(stream.Signature(framed({score: s32, taps: {gray … gxy}})))
    """

    def __init__(self, input_layout, *, config=HarrisConfig(), taps=False,
                 fabric=Fabric()):
        if not isinstance(config, HarrisConfig):
            raise TypeError(f"Configuration must be a HarrisConfig, not {config!r}")
        if not isinstance(taps, bool):
            raise TypeError(f"Taps must be a bool, not {taps!r}")
        check_layout(input_layout, {"gxx": fx.G_DIAG, "gyy": fx.G_DIAG, "gxy": fx.G_CROSS,
                                    "taps": taps_layout("gxx", taps)})
        check_fabric(fabric)
        self._config = config
        self._fabric = fabric
        carried = taps_layout("score", taps)
        self._taps_layout = carried
        self._tt_max = (2 * fx.G_DIAG_MAX) ** 2
        output_layout = data.StructLayout({"score": fx.SCORE, "taps": carried})
        super().__init__(input_layout, output_layout)

    @property
    def config(self):
        """The detector's parameters; only ``k`` matters here."""
        return self._config

    @property
    def fabric(self):
        """The fabric it is built for."""
        return self._fabric

    @staticmethod
    def score_latency(config):
        """The products' two clocks and the determinant's, the two sums, then the score."""
        return Latency(cycles=3 + tree_depth(1 + bin(config.k_num).count("1"), _K_TERMS) + 1)

    @property
    def latency(self):
        return self.score_latency(self._config)

    def elaborate(self, platform):
        m = Module()
        v = self.i.payload.value
        advance = self.o.ready
        cfg = self._config

        def product(name, a, b, shape):
            unit = self._fabric.multiplier(a.shape(), b.shape(), shape)
            m.submodules[name] = unit
            m.d.comb += [unit.a.eq(a), unit.b.eq(b), unit.en.eq(advance)]
            return unit.p

        ac = product("ac", v.gxx, v.gyy, range(fx.DET_MAX + 1))
        bb = product("bb", v.gxy, v.gxy, range(-fx.DET_MIN + 1))

        # Clocks 1 and 2: the trace, and the taps beside the products.
        f, first = stage(m, self.i, data.StructLayout({"trace": fx.TRACE,
                                                       "taps": self._taps_layout}),
                         name="first")
        m.d.comb += [f.trace.eq(v.gxx + v.gyy),
                     *carry_taps(f.taps, v.taps, gxx=v.gxx, gyy=v.gyy, gxy=v.gxy)]
        trace = first.payload.value.trace
        tt = product("tt", trace, trace, range(self._tt_max + 1))
        g, second = stage(m, first, data.StructLayout({"taps": self._taps_layout}),
                          name="second")
        m.d.comb += g.taps.eq(first.payload.value.taps)

        # Clock 3: the determinant; trace² arrives with it.
        det_layout = data.StructLayout({"det": fx.DET, "taps": self._taps_layout})
        d, dets = stage(m, second, det_layout, name="det")
        m.d.comb += [d.det.eq(ac - bb), d.taps.eq(second.payload.value.taps)]

        # score = det − k_num·hi − ((k_num·lo) >> s), with trace² = hi·2^s + lo: the k term in
        # two parts, each a shorter carry chain than the whole product's (36 bits for the
        # default k, too long for a clock on the iCE40). The determinant and hi's shifted
        # copies are one sum, lo's copies another, two terms a clock; the last clock subtracts
        # the second, shifted, from the first. So the determinant is a term, not a value
        # waiting beside the k term's sum in flip-flops of its own.
        sh = cfg.k_shift
        hi, lo = tt[sh:], tt[:sh]
        hi_max = self._tt_max >> sh
        dv = dets.payload.value
        parts = sum_stages(m, dets, {
            "big": ([dv.det, *map(Minus, shifted_terms(hi, cfg.k_num))],
                    range(fx.DET_MIN - cfg.k_num * hi_max, fx.DET_MAX + 1)),
            "lo": (shifted_terms(lo, cfg.k_num), range(cfg.k_num * ((1 << sh) - 1) + 1)),
        }, (dv.taps, self._taps_layout), name="k", per_clock=_K_TERMS)
        pv = parts.payload.value
        out = register(m, parts, self.o)
        m.d.comb += [out.score.eq(pv.big[0] - (pv.lo[0] >> sh)), out.taps.eq(pv.carried)]
        return m
