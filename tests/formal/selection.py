"""Formal harness of the grid selection: masked pixels in, corner records out."""

from amaranth.hdl import Array, Assert, Assume, Mux, Signal

from harris_fpga.gateware.fabric import Fabric
from harris_fpga.gateware.selection import GridSelection
from tests.streams import StreamRules

from .harness import FrameSource, Harness, _next

__all__ = ["SelectionRules"]


class SelectionRules(Harness):
    """Any stalls on both sides, any masks, scores below 16, either mode: the records keep the
    stream rules; every frame that went in closes with exactly one record, after its corners,
    which lie inside it; a frame gives no more corners than it had, nor than its cells hold,
    and with ``all_maxima`` exactly as many as it had.
    """

    def __init__(self, *, input_layout, max_width, cell, per_cell, sizes, fabric=Fabric()):
        super().__init__()
        self.cell = cell
        self.per_cell = per_cell
        self.sizes = sizes
        self.dut = GridSelection(input_layout, max_width=max_width, cell=cell,
                                 per_cell=per_cell, fabric=fabric)

    def build(self, m):
        dut = self.dut
        m.submodules.dut = dut
        all_maxima = self.free_constant(m, 1, "all_maxima")
        m.d.comb += [dut.all_maxima.eq(all_maxima),
                     dut.threshold.eq(self.free_constant(m, dut.threshold.shape(), "threshold")),
                     dut.o.ready.eq(self.free(1, "ready"))]
        src = FrameSource(self, dut.i, sizes=self.sizes).build(m)
        # Scores below 16: a frame's few corners still take every order among them, ties
        # included, and the solver is spared 31-bit comparisons.
        m.d.comb += Assume(dut.i.payload.value.score < 16)
        out = dut.o
        m.submodules.output_rules = StreamRules(out, "o", framing=False)

        # One frame at a time, as the detector's frame gate feeds it: the next frame's first
        # pixel waits for the closing record.
        most = max(w * h for w, h in self.sizes)
        inside = Signal()
        corners_in = Signal(range(most + 1))
        closing = out.valid & out.ready & out.payload.eof
        m.d.comb += src.hold_start.eq(inside)
        with m.If(src.taken):
            m.d.sync += corners_in.eq(Mux(src.first, 0, corners_in) + dut.i.payload.value.mask)
            with m.If(dut.i.payload.eof):
                m.d.sync += inside.eq(1)
        with m.If(closing):
            m.d.sync += inside.eq(0)

        frame = Signal.like(src.frame)
        w, h = src.size(frame)
        cells = Array(-(-fw // self.cell) * -(-fh // self.cell) * self.per_cell
                      for fw, fh in self.sizes)[frame]
        corners_out = Signal(range(most + 1))
        rec = out.payload
        with m.If(out.valid & out.ready):
            m.d.comb += Assert(inside | ~src.first, "a record of no frame that went in")
            with m.If(~rec.eof):
                m.d.comb += [Assert(rec.corner, "a record that is neither corner nor closing"),
                             Assert((rec.x < w) & (rec.y < h), "a corner outside its frame")]
                m.d.sync += corners_out.eq(corners_out + 1)
            with m.Else():
                m.d.comb += [
                    Assert(inside, "a frame closed before its last pixel went in"),
                    Assert(corners_out <= corners_in, "more corners out than in"),
                    Assert(all_maxima | (corners_out <= cells), "more corners than the cells hold"),
                    Assert(~all_maxima | (corners_out == corners_in),
                           "all maxima: corners lost or made up"),
                ]
                m.d.sync += [corners_out.eq(0), frame.eq(_next(frame, src.sizes))]
