"""The Harris detector: every stage joined into one streaming pipeline."""

from amaranth.hdl import Module, Signal
from amaranth.lib import stream, wiring
from amaranth.lib.wiring import In, Out

from .. import fixedpoint as fx
from ..config import HarrisConfig
from .budget import CornerBudget
from .corner_stream import CornerStream
from .fabric import Fabric, check_fabric
from .gaussian import Gaussian
from .harris import HarrisExtractor
from .layouts import Corner, Pixel, carry_taps, tap_layout
from .nms import NonMaxSuppression
from .pmu import PixelManagementUnit
from .selection import GridSelection
from .square import Square
from .stream import SkidBuffer, StreamFork, framed
from .stream_buffer import StreamBuffer, column_layout
from .subpixel import SubPixel
from .threshold import THRESHOLD, ThresholdingUnit
from .xy_gradient import XYGradient

__all__ = ["HarrisDetector"]


class HarrisDetector(wiring.Component):
    """A Harris corner detector taking one pixel per clock.

    Parameters
    ----------
    config : HarrisConfig
        Its elaboration parameters (``max_width``, ``gaussian``, ``k``, ``cell``,
        ``per_cell``, ``subpixel``, ``budget_unit``) are fixed here; the run-time ones are only
        the model's defaults, the hardware takes the ports.
    fabric : Fabric
        How the FPGA's fabric builds it (:class:`~.fabric.Fabric`: its multipliers and
        memories, its DSP limit, the registers it needs), passed to every stage with a memory,
        a multiplier or a window; the corners
        are the same on every fabric, their cycles follow its latencies. ``Fabric()``, the
        default, is the generic one.
    taps : bool
        Also output every stage of every pixel on ``pixels`` (for simulation and tests; it
        widens the suppression line buffers to hold them).

    Attributes
    ----------
    i : In(stream.Signature(Pixel))
        Frames in raster order, lines of 1 to ``max_width`` pixels, any number of lines.
    threshold, budget, all_maxima : In(unsigned(31)), In(unsigned(16)), In(1)
        The run-time parameters (:class:`~harris_fpga.config.HarrisConfig`), sampled once
        per frame, as its first pixel is taken past the input's register, which is as soon
        as the frame before has left; hold them from the frame's first pixel until the next
        frame's (which for a frame of one or two pixels, all in the input's register while
        the frame before drains, is until that frame's first is taken). ``budget`` exists only with
        ``budget_unit``, ``all_maxima`` only with the grid selection (``cell``).
    corners : Out(stream.Signature(Corner))
        The frame's corners (in raster order, or as the grid selection emits them), then its
        closing record, whose ``score`` is the threshold the frame was given.
    pixels : Out(stream.Signature(tap_layout())), only with ``taps``
        Every stage of every pixel, in raster order.
    """

    def __init__(self, config=HarrisConfig(), *, fabric=Fabric(), taps=False):
        if not isinstance(config, HarrisConfig):
            raise TypeError(f"Configuration must be a HarrisConfig, not {config!r}")
        check_fabric(fabric)
        if not isinstance(taps, bool):
            raise TypeError(f"Taps must be a bool, not {taps!r}")
        total = self.multipliers(config)
        squares = 2 * (2 * config.radius + 1)
        dsps = fabric.dsp_multipliers
        if dsps is not None and dsps < total - squares:
            raise ValueError(f"The fabric's DSP multipliers must be at least {total - squares} "
                             f"for a {config.gaussian}×{config.gaussian} window, not {dsps!r}")
        self._config = config
        self._fabric = fabric
        self._taps = taps
        self._lut_squares = 0 if dsps is None else max(0, total - dsps)
        members = {
            "i": In(stream.Signature(Pixel)),
            "threshold": In(THRESHOLD),
            "corners": Out(stream.Signature(Corner)),
        }
        if config.budget_unit:
            members["budget"] = In(fx.BUDGET)
        if config.cell is not None:
            members["all_maxima"] = In(1)
        if self._taps:
            members["pixels"] = Out(stream.Signature(tap_layout()))
        super().__init__(members)

    @staticmethod
    def multipliers(config):
        """Multipliers of the detector: 3 products per gradient row, and 3 for the score."""
        return 3 * (2 * config.radius + 1) + 3

    @property
    def config(self):
        """The detector's parameters."""
        return self._config

    @property
    def fabric(self):
        """How the FPGA's fabric builds it."""
        return self._fabric

    @property
    def lut_squares(self):
        """How many squares are built from logic instead of a multiplier."""
        return self._lut_squares

    @property
    def taps(self):
        """Whether the ``pixels`` stream of every stage's values exists."""
        return self._taps

    @property
    def latency(self):
        """From a pixel's transfer in to its taps on ``pixels``, the sum of the stages'; a
        frame's closing corner record comes one cycle after its last pixel's taps (without the
        grid selection, which emits a band after its last line). With the budget unit, a
        frame whose first pixel reaches the thresholding unit before the budget has picked
        its threshold (:attr:`~.budget.CornerBudget.answer_latency` and a register either
        side after the pixel is taken past the input's) waits there for it.
        """
        total = SkidBuffer.LATENCY + SkidBuffer.LATENCY          # the input's and the gate's
        for unit in self._pipeline().values():
            total += unit.latency
        return total

    @property
    def corner_latency(self):
        """From the transfer in of the pixel that completes a corner's band (without the grid
        selection, of the corner's own pixel) to the corner's record offered on ``corners``, at
        most, with ``corners`` always ready: :attr:`latency` to the selection, its
        :attr:`~.selection.GridSelection.band_latency` and skid buffer (without the selection,
        the corner stream's register), then the budget's register. It bounds the records of
        ``all_maxima`` too, which pass the selection in fewer clocks than a band's emission.
        """
        total = self.latency
        if self._config.cell is None:
            total += CornerStream.LATENCY
        else:
            threshold = self._pipeline()["threshold"]
            total += self._selection(threshold.output_layout).band_latency + SkidBuffer.LATENCY
        if self._config.budget_unit:
            total += CornerBudget.LATENCY
        return total

    def _selection(self, layout):
        """The grid selection unit of this configuration, for pixels of ``layout``."""
        cfg = self._config
        return GridSelection(layout, max_width=cfg.max_width, cell=cfg.cell, per_cell=cfg.per_cell,
                             fabric=self._fabric)

    def _pipeline(self):
        """The stages from the stream buffer to the thresholding unit, in order, by submodule
        name.
        """
        cfg = self._config
        taps = self._taps
        fabric = self._fabric
        rows = 2 * cfg.radius + 1                # gradient rows per column
        units = {}
        # The frame gate (see elaborate) offers no pixel while a frame is in the pipeline, so the
        # line buffers' inputs need not wait for their flushes.
        units["stream_buffer"] = StreamBuffer(fx.GRAY, rows=rows + 2, max_width=cfg.max_width,
                                              gated=False, fabric=fabric)
        units["pmu"] = PixelManagementUnit(column_layout(fx.GRAY, rows + 2), cols=3,
                                           fabric=fabric)
        units["xy_gradient"] = grad = XYGradient(rows=rows, taps=taps)
        units["square"] = sq = Square(grad.output_layout, rows=rows,
                                      lut_squares=self._lut_squares, taps=taps, fabric=fabric)
        units["gaussian"] = gauss = Gaussian(sq.output_layout, size=cfg.gaussian, taps=taps,
                                             fabric=fabric)
        units["harris"] = harris = HarrisExtractor(gauss.output_layout, config=cfg, taps=taps,
                                                   fabric=fabric)
        last = harris
        if cfg.subpixel:
            # The sub-pixel unit's line buffers spread the pipeline over more of the device:
            # a skid buffer on either side of it gives it, and the stages up to the Harris
            # stage, a ready of their own, a flip-flop like the tail's, so that no enable
            # crosses the whole design: one before the unit keeps the tail's ready out of the
            # Gaussian's registers, one after it out of the unit's.
            units["harris_skid"] = SkidBuffer(framed(harris.output_layout))
            units["subpixel"] = last = SubPixel(harris.output_layout, max_width=cfg.max_width,
                                                gated=False, fabric=fabric)
            units["subpixel_skid"] = SkidBuffer(framed(last.output_layout))
        units["nms"] = last = NonMaxSuppression(last.output_layout, max_width=cfg.max_width,
                                                gated=False, fabric=fabric)
        # The pipeline's ready, which every stage's registers are enabled by, is one
        # flip-flop: the ready of a skid buffer before the thresholding unit. A ready worked
        # out from the outputs' would reach thousands of flip-flops through logic and then a
        # global buffer, the longest path of the design. The thresholding unit comes after it,
        # so that the frame gate may hold a frame's first pixel there (see elaborate) without
        # a gate on that ready.
        units["tail"] = SkidBuffer(framed(last.output_layout))
        units["threshold"] = ThresholdingUnit(last.output_layout)
        return units

    def elaborate(self, platform):
        # One frame is in flight at a time: a frame's first pixel waits until the frame
        # before has left the core, its closing record taken at the output. This lets every
        # stage learn the width of its own frame from the end-of-line markers, and lets one
        # register hold each run-time parameter; the gap it costs is the pipeline's drain, a
        # few lines, shorter than a camera's vertical blanking. The first pixel is taken the
        # clock after the frame before's closing record, and the parameters with it: a camera
        # that leaves that much blanking is never stalled.
        #
        # With the budget unit, the frame's threshold is the budget's answer to a request
        # sent with the first pixel, which the budget takes once it has counted the frame
        # before's last corners (a few clocks at most) and answers after a scan of its bins
        # (CornerBudget.answer_latency). The pixels go on meanwhile: the threshold is needed
        # only at the thresholding unit, where a frame's first pixel arrives after the
        # pipeline's latency, lines of the frame, and is held until the answer has come, so
        # that a frame too narrow to cover the scan is still bit-exact (it then stalls its
        # source for the difference).
        m = Module()
        cfg = self._config
        taps = self._taps
        units = self._pipeline()
        for name, unit in units.items():
            m.submodules[name] = unit
        chain = list(units.values())
        sb, tail, thr = units["stream_buffer"], units["tail"], units["threshold"]
        for before, after in zip(chain, chain[1:]):
            if after is not thr:
                wiring.connect(m, before.o, after.i)
        if cfg.cell is not None:
            m.submodules.selection = cs = self._selection(thr.output_layout)
        else:
            m.submodules.corner_stream = cs = CornerStream(thr.output_layout)
        out = cs.o
        if cfg.cell is not None:
            # The selection holds the pipeline back from its output's ready (rule 4): a skid
            # buffer makes that ready a flip-flop, rather than logic through the budget and
            # beyond.
            m.submodules.selection_skid = corner_skid = SkidBuffer(Corner)
            wiring.connect(m, out, corner_skid.i)
            out = corner_skid.o
        if cfg.budget_unit:
            m.submodules.budget = budget = CornerBudget(fabric=self._fabric)
            wiring.connect(m, out, budget.i)
            out = budget.o
        wiring.connect(m, wiring.flipped(self.corners), out)

        # The input is registered, ready included, so that the core's timing does not depend
        # on the logic that feeds it.
        m.submodules.input = skid = SkidBuffer(Pixel)
        wiring.connect(m, wiring.flipped(self.i), skid.i)
        pixel = skid.o

        # Frame gate and the run-time parameters of the frame in flight. `admitting` is a
        # flip-flop, so that the input's ready is one gate of flip-flops. The gate passes the
        # pixels into a skid buffer of its own, so that the pipeline's ready meets the stream
        # buffer's flip-flops alone, not the gate's logic spread about the input's.
        admitting = Signal(init=1)               # the frame before has left, this one is not in
        in_frame = Signal()                      # the frame's first pixel has been taken
        threshold = Signal(THRESHOLD)
        all_maxima = Signal()
        m.submodules.gate = gate = SkidBuffer(framed(fx.GRAY))
        wiring.connect(m, gate.o, sb.i)
        m.d.comb += [
            gate.i.payload.value.eq(pixel.payload.data),
            gate.i.payload.eol.eq(pixel.payload.eol),
            gate.i.payload.eof.eq(pixel.payload.eof),
            gate.i.valid.eq(pixel.valid & admitting),
            pixel.ready.eq(gate.i.ready & admitting),
            thr.threshold.eq(threshold),
            cs.threshold.eq(threshold),
        ]
        if cfg.cell is not None:
            m.d.comb += cs.all_maxima.eq(all_maxima)
        taken = pixel.valid & pixel.ready
        with m.If(taken):
            m.d.sync += in_frame.eq(~pixel.payload.eof)
            with m.If(pixel.payload.eof):
                m.d.sync += admitting.eq(0)
        with m.If(self.corners.valid & self.corners.ready & self.corners.payload.eof):
            m.d.sync += admitting.eq(1)
        first = taken & ~in_frame
        with m.If(first):
            if cfg.cell is not None:
                m.d.sync += all_maxima.eq(self.all_maxima)
            if not cfg.budget_unit:
                m.d.sync += threshold.eq(self.threshold)
        if cfg.budget_unit:
            # The request carries the ports, latched so that they hold until it is taken.
            # `pending` holds the thresholding unit's input from the request to the answer:
            # the frame before has left, so whatever reaches it then is of this frame.
            pending = Signal()
            m.d.comb += [
                budget.next.ready.eq(1),
                thr.i.payload.eq(tail.o.payload),
                thr.i.valid.eq(tail.o.valid & ~pending),
                tail.o.ready.eq(thr.i.ready & ~pending),
            ]
            with m.If(first):
                m.d.sync += [
                    budget.request.valid.eq(1),
                    budget.request.payload.target.eq(self.budget),
                    budget.request.payload.threshold.eq(self.threshold),
                    pending.eq(1),
                ]
            with m.If(budget.request.valid & budget.request.ready):
                m.d.sync += budget.request.valid.eq(0)
            with m.If(budget.next.valid):
                m.d.sync += [threshold.eq(budget.next.payload), pending.eq(0)]
        else:
            wiring.connect(m, tail.o, thr.i)

        if not taps:
            wiring.connect(m, thr.o, cs.i)
            return m

        m.submodules.fork = fork = StreamFork(framed(thr.output_layout), count=2)
        wiring.connect(m, thr.o, fork.i)
        wiring.connect(m, fork.o[0], cs.i)
        tapped = fork.o[1]
        v = tapped.payload.value
        m.d.comb += [
            self.pixels.valid.eq(tapped.valid),
            tapped.ready.eq(self.pixels.ready),
        ]
        m.d.comb += carry_taps(self.pixels.payload, v.taps, score=v.score, mask=v.mask,
                               eol=tapped.payload.eol, eof=tapped.payload.eof)
        return m
