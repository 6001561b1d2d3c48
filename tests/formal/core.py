"""Formal harnesses of the whole detector: pixels in, corner records out."""

from amaranth.hdl import Array, Assert, Signal

from harris_fpga.gateware.core import HarrisDetector
from harris_fpga.gateware.corner_stream import CornerStream
from tests.streams import StreamRules

from .harness import FrameSource, Harness, _next

__all__ = ["CoreRules", "CoreLatency", "CoreDrain", "CoreOffers"]


class _Core(Harness):
    def __init__(self, *, config, sizes):
        super().__init__()
        self.config = config
        self.sizes = sizes
        self.dut = HarrisDetector(config)

    def source(self, m, *, live):
        dut = self.dut
        m.submodules.dut = dut
        m.d.comb += dut.threshold.eq(self.free(dut.threshold.shape(), "threshold"))
        return FrameSource(self, dut.i, sizes=self.sizes, always_valid=live).build(m)

    def live(self, m, *, ready):
        """Pixels offered on every cycle and the corner stream's ``ready`` held at ``ready``.

        Returns the source, the corner stream, the latency to its records, a cycle count, the
        cycle and frame index of the latest frame's last pixel in, and ``ended``, set once a
        frame's last pixel is in (a harness may clear it).
        """
        src = self.source(m, live=True)
        out = self.dut.corners
        m.d.comb += out.ready.eq(ready)
        cycle = Signal(10)
        m.d.sync += cycle.eq(cycle + 1)
        last_in = Signal.like(cycle)
        last_frame = Signal.like(src.frame)
        ended = Signal()
        with m.If(src.taken & self.dut.i.payload.eof):
            m.d.sync += [last_in.eq(cycle), last_frame.eq(src.frame), ended.eq(1)]
        latency = self.dut.latency + CornerStream.LATENCY
        return src, out, latency, cycle, last_in, last_frame, ended


class CoreRules(_Core):
    """Any stalls on both sides: the corner stream keeps the stream rules, and every frame that
    went in closes with exactly one record at its last pixel, after its corners, which lie
    inside it in raster order.
    """

    def build(self, m):
        src = self.source(m, live=False)
        out = self.dut.corners
        m.d.comb += out.ready.eq(self.free(1, "ready"))
        m.submodules.corner_rules = StreamRules(out, "corners")
        frame = Signal.like(src.frame)
        w, h = src.size(frame)
        started = Signal(range(4))            # frames begun at the input, not yet closed
        m.d.sync += started.eq(started + (src.taken & src.first)
                               - (out.valid & out.ready & out.payload.eof))
        last_x = Signal(range(src.max_width + 1))
        last_y = Signal(range(src.max_height + 1))
        any_yet = Signal()
        rec = out.payload
        at_last = (rec.x == w - 1) & (rec.y == h - 1)
        same = (rec.y == last_y) & (rec.x == last_x)
        with m.If(out.valid & out.ready):
            m.d.comb += [
                Assert(started != 0, "a record of no frame that went in"),
                Assert((rec.x < w) & (rec.y < h), "a record outside its frame"),
                # The closing record follows a corner at the last pixel at the same pixel.
                Assert(~any_yet | (rec.y > last_y) | ((rec.y == last_y) & (rec.x > last_x))
                       | (rec.eof & same), "records out of raster order"),
                Assert(~rec.eof | at_last, "the closing record is not at the frame's last pixel"),
                Assert(rec.eof | rec.corner, "a record that is neither corner nor closing"),
            ]
            m.d.sync += [last_x.eq(rec.x), last_y.eq(rec.y), any_yet.eq(~rec.eof)]
            with m.If(rec.eof):
                m.d.sync += frame.eq(_next(frame, src.sizes))


class CoreLatency(_Core):
    """Input always valid, corners always taken, one frame at a time: every frame's closing
    record leaves exactly the detector's stated latency, plus the corner stream's register and
    a cycle per pixel after the first, after the frame's first pixel went in (and a cycle later
    after a corner at the last pixel).
    """

    def build(self, m):
        # waiting: a frame's last pixel went in, its record is not out yet.
        src, out, latency, cycle, _, last_frame, waiting = self.live(m, ready=1)
        m.d.comb += src.hold_start.eq(waiting)
        # A corner at the frame's last pixel takes the closing record's cycle, which follows.
        corner_last = Signal()
        # The frame gate takes a frame's first pixel as soon as it reaches it: the frame's
        # pixels follow one a clock.
        first_in = Signal.like(cycle)
        with m.If(src.taken & src.first):
            m.d.sync += first_in.eq(cycle)
        due = Signal.like(cycle)
        with m.If(out.valid & out.ready & ~out.payload.eof):
            m.d.sync += corner_last.eq(waiting & (cycle == due))
        m.d.comb += due.eq(first_in + corner_last + Array(
            latency.at(w) + w * h - 1 for w, h in src.sizes)[last_frame])
        with m.If(out.valid & out.ready & out.payload.eof):
            m.d.comb += Assert(waiting & (cycle == due),
                               "the closing record is not out at the stated latency")
            m.d.sync += [waiting.eq(0), corner_last.eq(0)]
        with m.If(waiting):
            m.d.comb += Assert(cycle <= due, "the closing record is late")


class CoreDrain(_Core):
    """Input always valid, corners always taken, frames back to back: after a frame's last
    pixel the input waits while the frame drains, and never longer than the detector's stated
    latency and the corner stream's register.
    """

    def build(self, m):
        src = self.source(m, live=True)
        dut = self.dut
        m.d.comb += dut.corners.ready.eq(1)
        # A frame's last pixel in at cycle t, its closing record taken at t + latency + 1 (a
        # cycle later after a corner at the last pixel); the input's skid buffer takes the
        # next two pixels at t + 1 and t + 2, the frame gate opens the cycle after the
        # record and the skid buffer's ready rises a cycle later: refused from t + 3 to
        # t + latency + 2 (+ 1).
        bound = max((dut.latency + CornerStream.LATENCY).at(w) for w, _ in self.sizes)
        refused = Signal(range(bound + 2))
        with m.If(dut.i.valid & ~dut.i.ready):
            with m.If(refused != bound + 1):
                m.d.sync += refused.eq(refused + 1)
        with m.Else():
            m.d.sync += refused.eq(0)
        m.d.comb += Assert(refused <= bound, "the input waits longer than the drain")


class CoreOffers(_Core):
    """Input always valid, corners never taken: the corner stream's ``valid`` does not wait on
    its ``ready``. By the time the first frame's closing record is due, a record is on offer
    (that one, or a corner of the frame before it, still held).
    """

    def build(self, m):
        src, out, latency, cycle, last_in, last_frame, seen = self.live(m, ready=0)
        with m.If(seen & (last_frame == 0) & (cycle == last_in + latency.at(src.sizes[0][0]))):
            m.d.comb += Assert(out.valid, "no record offered while ready is low")
