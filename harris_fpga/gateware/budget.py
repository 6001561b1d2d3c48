"""Corner budget: each frame's threshold from the scores the previous frame kept."""

from amaranth.hdl import Module, Mux, Signal, signed, unsigned
from amaranth.lib import data, stream, wiring
from amaranth.lib.memory import Memory
from amaranth.lib.wiring import In, Out

from .. import fixedpoint as fx
from .layouts import Corner
from .stream import datapath
from .threshold import THRESHOLD

__all__ = ["CornerBudget", "Request", "hist_bin"]

_M = fx.HIST_MANTISSA
_CODE = unsigned((fx.HIST_BINS - 1).bit_length() + 1)     # codes of values up to 2**32


class Request(data.Struct):
    """What a frame asks of the budget before its first pixel: its target (0: no budget)
    and the threshold to use without one.
    """

    target: fx.BUDGET
    threshold: THRESHOLD


def _length(m, value, name):
    """The bit length of ``value`` (0 for 0), as a priority encoder."""
    length = Signal(range(len(value) + 1), name=name)
    for bit in range(len(value)):
        with m.If(value[bit]):
            m.d.comb += length.eq(bit + 1)
    return length


def hist_bin(m, value, name, *, en=1):
    """:func:`harris_fpga.fixedpoint.hist_bin` of an unsigned value, in the register it
    returns, two clocks (enabled by ``en``) after ``value``: the bit length in the first, as a
    priority encoder and a barrel shifter in one clock do not fit 150 MHz.
    """
    length = _length(m, value, f"{name}_length")
    held = Signal(value.shape(), name=f"{name}_value")
    held_length = Signal(length.shape(), name=f"{name}_held_length")
    code = Signal(_CODE, name=name)
    mantissa = (held >> (held_length - 1 - _M).as_unsigned())[:_M]
    with m.If(en):
        m.d.sync += [held.eq(value), held_length.eq(length),
                     code.eq(Mux(held_length > _M, ((held_length - _M) << _M) | mantissa,
                                 held))]
    return code


def _hist_floor(code):
    """:func:`harris_fpga.fixedpoint.hist_floor`: the least value of a bin."""
    big = ((1 << _M) | code[:_M]) << ((code >> _M) - 1).as_unsigned()
    return Mux(code < (1 << _M), code, big)


class CornerBudget(wiring.Component):
    """Passes the corner stream on and picks each frame's threshold by
    :func:`harris_fpga.model.budget_threshold` from the scores of the frame before.

    The kept scores are counted in a block RAM of :data:`~harris_fpga.fixedpoint.HIST_BINS`
    saturating 16-bit bins as they pass. When the next frame asks (``request``), the bins are
    read from the top down, and cleared, until their sum reaches the target; the answer comes
    on ``next``. A frame's first request after reset has no frame before it and gets its own
    threshold, as does a request with target 0.

    Attributes
    ----------
    i : In(stream.Signature(Corner))
    o : Out(stream.Signature(Corner))
    request : In(stream.Signature(Request))
        One per frame, before the frame's corners; taken once the frame before has closed.
    next : Out(stream.Signature(unsigned(31)))
        The frame's threshold, one per request.
    """

    def __init__(self):
        super().__init__({
            "i": In(stream.Signature(Corner)),
            "o": Out(stream.Signature(Corner)),
            "request": In(stream.Signature(Request)),
            "next": Out(stream.Signature(THRESHOLD)),
        })
        datapath(self.o)

    def elaborate(self, platform):
        # Counting runs at a corner per clock: a pipeline finds each score's bin, reads the
        # bin and writes it back incremented the next cycle; the read port is transparent, so
        # a corner of the same bin right behind reads the incremented count.
        m = Module()
        m.submodules.hist = hist = Memory(shape=fx.HIST_COUNT, depth=fx.HIST_BINS, init=[])
        wr = hist.write_port()
        rd = hist.read_port(transparent_for=(wr,))
        top = (1 << fx.HIST_COUNT.width) - 1

        collecting = Signal()
        primed = Signal()
        count = Signal(fx.HIST_COUNT)             # corners of the frame, saturating
        last_threshold = Signal(THRESHOLD)

        # Pass-through and counting.
        m.d.comb += self.i.ready.eq((~self.o.valid | self.o.ready) & collecting)
        with m.If(~self.o.valid | self.o.ready):
            m.d.sync += [self.o.valid.eq(self.i.valid & self.i.ready),
                         self.o.payload.eq(self.i.payload)]
        take = self.i.valid & self.i.ready
        counted = take & self.i.payload.corner
        # A: the score; L: its bit length; B: its bin, read; C: the bin's count on the port,
        # written back + 1.
        a_valid, a_score = Signal(), Signal(fx.SCORE.width - 1)
        l_valid = Signal()
        b_valid = Signal()
        c_valid, c_code = Signal(), Signal(_CODE)
        b_code = hist_bin(m, a_score, "score_bin")
        m.d.sync += [a_valid.eq(counted), a_score.eq(self.i.payload.score),
                     l_valid.eq(a_valid), b_valid.eq(l_valid),
                     c_valid.eq(b_valid), c_code.eq(b_code)]
        with m.If(counted):
            m.d.sync += count.eq(Mux(count == top, top, count + 1))
        with m.If(take & self.i.payload.eof):
            m.d.sync += [collecting.eq(0), primed.eq(1)]
        counting = a_valid | l_valid | b_valid | c_valid

        # Scan state.
        target = Signal(fx.BUDGET)
        fallback = Signal(THRESHOLD)
        j = Signal(_CODE)                         # bin being read
        s_valid, s_bin = Signal(), Signal(_CODE)  # bin whose count is on rd.data
        total = Signal(fx.HIST_COUNT.width + 1)
        t_valid, t_bin = Signal(), Signal(_CODE)  # bin whose sum from the top is in total
        found = Signal()
        found_bin = Signal(_CODE)
        result = Signal(THRESHOLD)

        # Codes for the rule below the histogram, computed while the bins are read.
        code_target = Signal(_CODE)
        code_count = Signal(_CODE)
        code_start = Signal(_CODE)
        # The codes' inputs do not change while the bins are read, which takes longer than
        # the codes' registers: they are ready for LOWER.
        start = Signal(THRESHOLD.width + 1)
        deficit = Signal(signed(_CODE.width + 1 + fx.BUDGET_STEP))
        lowered = Signal(signed(_CODE.width + 2 + fx.BUDGET_STEP))
        chosen = Signal(_CODE)

        scanning = Signal()
        m.d.comb += [
            rd.addr.eq(Mux(scanning, j, b_code)),
            rd.en.eq(1),
            wr.addr.eq(Mux(scanning, s_bin, c_code)),
        ]
        with m.If(scanning):
            m.d.comb += [wr.en.eq(s_valid), wr.data.eq(0)]
        with m.Else():
            m.d.comb += [wr.en.eq(c_valid), wr.data.eq(Mux(rd.data == top, top, rd.data + 1))]

        m.d.comb += self.next.payload.eq(result)
        with m.FSM():
            with m.State("READY"):
                m.d.comb += self.request.ready.eq(~collecting & ~counting)
                with m.If(self.request.valid & self.request.ready):
                    m.d.sync += [target.eq(self.request.payload.target),
                                 fallback.eq(self.request.payload.threshold)]
                    with m.If(primed):
                        m.d.sync += [j.eq(fx.HIST_BINS - 1), found.eq(0), total.eq(0),
                                     s_valid.eq(0), t_valid.eq(0)]
                        m.next = "SCAN"
                    with m.Else():
                        m.d.sync += result.eq(self.request.payload.threshold)
                        m.next = "ANSWER"
            with m.State("SCAN"):
                # Bin j is read; the count of s_bin is on the port (and is cleared); total
                # holds the sum from the top down to t_bin.
                m.d.comb += scanning.eq(1)
                m.d.sync += [
                    s_valid.eq(j != 0), s_bin.eq(j), j.eq(Mux(j == 0, 0, j - 1)),
                    t_valid.eq(s_valid), t_bin.eq(s_bin),
                    code_target.eq(hist_bin(m, target, "target_bin")),
                    code_count.eq(hist_bin(m, count, "count_bin")),
                    code_start.eq(hist_bin(m, start, "start_bin")),
                    start.eq(last_threshold + 1),
                ]
                with m.If(s_valid):
                    add = total + rd.data
                    m.d.sync += total.eq(Mux(add > top, top, add))
                with m.If(t_valid & ~found & (total >= target)):
                    m.d.sync += [found.eq(1), found_bin.eq(t_bin)]
                with m.If(~s_valid & ~t_valid & (j == 0)):
                    m.next = "LOWER"
            with m.State("LOWER"):
                m.d.sync += deficit.eq((code_target - code_count) << fx.BUDGET_STEP)
                m.next = "STEP"
            with m.State("STEP"):
                m.d.sync += lowered.eq(code_start - Mux(deficit < 1, 1, deficit))
                m.next = "CHOOSE"
            with m.State("CHOOSE"):
                m.d.sync += chosen.eq(Mux(found, found_bin, Mux(lowered < 1, 1, lowered)))
                m.next = "FLOOR"
            with m.State("FLOOR"):
                with m.If((target == 0) | (~found & (count == 0))):
                    m.d.sync += result.eq(Mux(target == 0, fallback, 0))
                with m.Else():
                    m.d.sync += result.eq(_hist_floor(chosen) - 1)
                m.next = "ANSWER"
            with m.State("ANSWER"):
                m.d.comb += self.next.valid.eq(1)
                with m.If(self.next.ready):
                    m.d.sync += [last_threshold.eq(result), count.eq(0), collecting.eq(1)]
                    m.next = "READY"
        return m
