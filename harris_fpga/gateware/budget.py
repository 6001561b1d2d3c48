"""Corner budget: each frame's threshold from the scores the previous frame kept."""

from amaranth.hdl import Cat, Module, Mux, Signal, signed, unsigned
from amaranth.lib import data, stream, wiring
from amaranth.lib.wiring import In, Out

from .. import fixedpoint as fx
from .fabric import Fabric, check_fabric
from .layouts import Corner
from .stream import REGISTER, datapath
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


#: Bits of a value whose bit length the first clock of :func:`hist_bin` works out alone.
_GROUP = 8


def _length(m, value, name, en):
    """The bit length of ``value`` (0 for 0) and the shift that leaves its top ``_M + 1``
    bits (0 if it has no more), a clock later: each group of :data:`_GROUP` bits's, then the
    top non-zero group's, since a priority encoder over the whole value in one clock is a
    chain of multiplexers as long as the value is wide; the shift is a constant per bit, so
    no subtraction follows it.
    """
    length = Signal(range(len(value) + 1), name=name)
    shift = Signal(range(len(value)), name=f"{name}_shift")
    groups = []
    for low in range(0, len(value), _GROUP):
        bits = value[low:low + _GROUP]
        # The group's bit length in the value, its shift and whether it is non-zero: data,
        # reset-less as hist_bin's registers are.
        group = Signal(length.shape(), name=f"{name}_{low}", reset_less=True)
        group_shift = Signal(shift.shape(), name=f"{name}_{low}_shift", reset_less=True)
        nonzero = Signal(name=f"{name}_{low}_nonzero", reset_less=True)
        with m.If(en):
            m.d.sync += [group.eq(0), group_shift.eq(0), nonzero.eq(bits.any())]
            for bit in range(len(bits)):
                with m.If(bits[bit]):
                    m.d.sync += [group.eq(low + bit + 1),
                                 group_shift.eq(max(0, low + bit - _M))]
        groups.append((nonzero, group, group_shift))
    for nonzero, group, group_shift in groups:
        with m.If(nonzero):
            m.d.comb += [length.eq(group), shift.eq(group_shift)]
    return length, shift


def hist_bin(m, value, name, *, en=1):
    """:func:`harris_fpga.fixedpoint.hist_bin` of an unsigned value, in the register it
    returns, four clocks (enabled by ``en``) after ``value``: the bit length and the shift it
    gives (a priority encoder, in two clocks), then the shift (a barrel shifter) by multiples
    of 4 and by the rest, a clock each, as any two of them in one clock do not fit 150 MHz.
    """
    length, shift = _length(m, value, f"{name}_length", en)
    # Data, read where a valid flag says so: reset-less (timing.md, rule 3), so that the
    # reset does not reach them through the synchronous resets Yosys makes of their
    # multiplexers, from across the device.
    def data(shape, part):
        return Signal(shape, name=f"{name}_{part}", reset_less=True)
    early = data(value.shape(), "early")
    held = data(value.shape(), "value")
    held_length = data(length.shape(), "held_length")
    held_shift = data(shift.shape(), "held_shift")
    low = data(_M, "low")                     # the value, when narrow
    coarse = data(_M + 3, "coarse")           # shifted by multiples of 4
    fine = data(2, "fine")                    # and the rest of the shift
    wide = data(1, "wide")                    # more bits than the mantissa
    exponent = data(_CODE, "exponent")        # the code's top bits, when wide
    code = Signal(_CODE, name=name, reset_less=True)
    with m.If(en):
        m.d.sync += [early.eq(value), held.eq(early), held_length.eq(length),
                     held_shift.eq(shift),
                     low.eq(held), coarse.eq(held >> (held_shift[2:] << 2)),
                     fine.eq(held_shift), wide.eq(held_length > _M),
                     exponent.eq((held_length - _M) << _M),
                     code.eq(Mux(wide, exponent | (coarse >> fine)[:_M], low))]
    return code


def _hist_floor(code):
    """:func:`harris_fpga.fixedpoint.hist_floor`: the least value of a bin. The mantissa goes
    up by the exponent, then down by one, rather than up by the exponent less one: no
    subtraction before the shifter.
    """
    big = (((1 << _M) | code[:_M]) << (code >> _M)) >> 1
    return Mux(code < (1 << _M), code, big)


class CornerBudget(wiring.Component):
    """Passes the corner stream on and picks each frame's threshold by
    :func:`harris_fpga.model.budget_threshold` from the scores of the frame before.

    The kept scores are counted in a block RAM of :data:`~harris_fpga.fixedpoint.HIST_BINS`
    saturating 16-bit bins as they pass. When the next frame asks (``request``), the bins are
    read from the top down, and cleared, until their sum reaches the target; the answer comes
    on ``next``. A frame's first request after reset has no frame before it and gets its own
    threshold, as does a request with target 0.

    Parameters
    ----------
    fabric : Fabric
        Makes the bins' memory (:attr:`~.fabric.Fabric.line_memory`), whose ``latency`` the
        counting and the scan follow.

    Attributes
    ----------
    i : In(stream.Signature(Corner))
    o : Out(stream.Signature(Corner))
    request : In(stream.Signature(Request))
        One per frame, before the frame's corners; taken once the frame before has closed.
    next : Out(stream.Signature(unsigned(31)))
        The frame's threshold, one per request.
    """

    #: Of a corner record passing through: one register.
    LATENCY = REGISTER

    def __init__(self, *, fabric=Fabric()):
        check_fabric(fabric)
        self._fabric = fabric
        self._hist = fabric.line_memory(fx.HIST_COUNT, fx.HIST_BINS)
        super().__init__({
            "i": In(stream.Signature(Corner)),
            "o": Out(stream.Signature(Corner)),
            "request": In(stream.Signature(Request)),
            "next": Out(stream.Signature(THRESHOLD)),
        })
        datapath(self.o)

    @property
    def fabric(self):
        """The fabric it is built for."""
        return self._fabric

    @property
    def answer_latency(self):
        """Clock cycles from a request's transfer to its answer's, with ``next`` ready, once
        the frame before has closed: the scan of every bin (the memory's latency and two
        registers behind its reads) and the rule's six clocks, then the answer's. The first
        request after reset is answered the clock after it is taken.
        """
        return fx.HIST_BINS + self._hist.latency + 9

    def elaborate(self, platform):
        # Counting runs at a corner per clock: a pipeline finds each score's bin and reads the
        # bin; the count comes out of the memory `lat` clocks later, is registered with the
        # increments the read missed forwarded, and is written back + 1 the clock after.
        m = Module()
        m.submodules.hist = hist = self._hist
        lat = hist.latency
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
        # A: its groups' bit lengths; L, S: the score's bit length and shift; B: its bin,
        # read; then `lat` clocks to the count on the port, a clock that registers it
        # (forwarded) and works out + 1, and the write stage.
        a_valid = Signal()
        l_valid = Signal()
        sh_valid = Signal()
        b_valid = Signal()
        b_code = hist_bin(m, self.i.payload.score[:fx.SCORE.width - 1], "score_bin")
        m.d.sync += [a_valid.eq(counted), l_valid.eq(a_valid), sh_valid.eq(l_valid),
                     b_valid.eq(sh_valid)]
        # c_valid[k], c_code[k]: the bin read k clocks ago; the last is the write stage's.
        c_valid = [b_valid] + [Signal(name=f"c_valid{k}") for k in range(1, lat + 3)]
        c_code = [b_code] + [Signal(_CODE, name=f"c_code{k}", reset_less=True)
                         for k in range(1, lat + 3)]
        for k in range(1, lat + 3):
            m.d.sync += [c_valid[k].eq(c_valid[k - 1]), c_code[k].eq(c_code[k - 1])]
        w_valid, w_code = c_valid[-1], c_code[-1]
        b_count = Signal(fx.HIST_COUNT)           # the bin's count, a clock before the write
        bumped = Mux(b_count == top, top, b_count + 1)
        w_count = Signal(fx.HIST_COUNT)           # and + 1, written
        m.d.sync += w_count.eq(bumped)
        # The read misses the writes of its clock and the `lat` + 1 after: when the count
        # comes out, the corner just ahead is bumping its count, the one before it writing,
        # the others in the history; whether each is of the same bin is worked out a clock
        # before.
        h_valid = [Signal(name=f"h_valid{k}") for k in range(1, lat)]
        h_code = [Signal(_CODE, name=f"h_code{k}") for k in range(1, lat)]
        h_count = [Signal(fx.HIST_COUNT, name=f"h_count{k}") for k in range(1, lat + 1)]
        m.d.sync += [a.eq(b) for a, b in zip(h_valid, [w_valid, *h_valid])]
        m.d.sync += [a.eq(b) for a, b in zip(h_code, [w_code, *h_code])]
        m.d.sync += [a.eq(b) for a, b in zip(h_count, [w_count, *h_count])]
        ahead = list(zip([*c_valid[lat:], *h_valid], [*c_code[lat:], *h_code]))
        same = Signal(len(ahead))
        m.d.sync += [same[d].eq(v & (code == c_code[lat - 1])) for d, (v, code) in
                     enumerate(ahead)]
        forwarded = hist.r_data
        for d, value in reversed(list(enumerate([bumped, w_count, *h_count]))):
            forwarded = Mux(same[d], value, forwarded)
        m.d.sync += b_count.eq(forwarded)
        with m.If(counted):
            m.d.sync += count.eq(Mux(count == top, top, count + 1))
        collecting_next = Signal()
        m.d.comb += collecting_next.eq(collecting)
        m.d.sync += collecting.eq(collecting_next)
        with m.If(take & self.i.payload.eof):
            m.d.comb += collecting_next.eq(0)
            m.d.sync += primed.eq(1)
        # The request's ready is `collecting` and `quiet`, flip-flops both, so that the
        # request's handshake does not run across the device through the counting pipeline:
        # `quiet` says no corner is being counted, kept from the counting pipeline's valid
        # flags a clock ahead, and from them alone, so that the output's ready stays off it
        # too (a corner taken keeps `collecting` set, the frame's closing record being no
        # corner).
        valids = [a_valid, l_valid, sh_valid, *c_valid]
        quiet = Signal(init=1)
        m.d.sync += quiet.eq(~Cat(*valids[:-1]).any())

        # Scan state.
        target = Signal(fx.BUDGET)
        fallback = Signal(THRESHOLD)
        j = Signal(_CODE)                         # bin being read
        # s_valid[k], s_bin[k]: the bin read k + 1 clocks ago; its count is on the port at
        # the last, registered in q_count.
        s_valid = [Signal(name=f"s_valid{k}") for k in range(lat)]
        s_bin = [Signal(_CODE, name=f"s_bin{k}") for k in range(lat)]
        q_valid, q_bin, q_count = Signal(), Signal(_CODE), Signal(fx.HIST_COUNT)
        total = Signal(fx.HIST_COUNT.width + 1)
        t_valid, t_bin = Signal(), Signal(_CODE)  # bin whose sum from the top is in total
        found = Signal()
        found_bin = Signal(_CODE)
        floor = Signal(THRESHOLD.width + 1)
        result = Signal(THRESHOLD)
        special = Signal()                        # the answer is not a bin's floor
        no_target = Signal()                      # target == 0, for it
        no_count = Signal()                       # count == 0
        alternative = Signal(THRESHOLD)           # and is this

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

        # The SCAN state, a flip-flop of its own: it picks the memory's address, which then
        # starts from a flip-flop rather than from the state decoded.
        scanning = Signal()
        m.d.comb += [
            hist.r_addr.eq(Mux(scanning, j, b_code)),
            hist.en.eq(1),
            hist.w_addr.eq(Mux(scanning, s_bin[-1], w_code)),
        ]
        with m.If(scanning):
            m.d.comb += [hist.we.eq(s_valid[-1]), hist.w_data.eq(0)]
        with m.Else():
            m.d.comb += [hist.we.eq(w_valid), hist.w_data.eq(w_count)]

        m.d.comb += self.next.payload.eq(result)
        with m.FSM():
            with m.State("READY"):
                m.d.comb += self.request.ready.eq(quiet & ~collecting)
                with m.If(self.request.valid & self.request.ready):
                    m.d.sync += [target.eq(self.request.payload.target),
                                 fallback.eq(self.request.payload.threshold)]
                    with m.If(primed):
                        m.d.sync += [j.eq(fx.HIST_BINS - 1), found.eq(0), total.eq(0),
                                     q_valid.eq(0), t_valid.eq(0), scanning.eq(1)]
                        m.d.sync += [v.eq(0) for v in s_valid]
                        m.next = "SCAN"
                    with m.Else():
                        m.d.sync += result.eq(self.request.payload.threshold)
                        m.next = "ANSWER"
            with m.State("SCAN"):
                # Bin j is read; the count of s_bin[-1] is on the port (and is cleared), that
                # of q_bin in q_count; total holds the sum from the top down to t_bin.
                m.d.sync += [
                    s_valid[0].eq(j != 0), s_bin[0].eq(j), j.eq(Mux(j == 0, 0, j - 1)),
                    q_valid.eq(s_valid[-1]), q_bin.eq(s_bin[-1]), q_count.eq(hist.r_data),
                    t_valid.eq(q_valid), t_bin.eq(q_bin),
                    code_target.eq(hist_bin(m, target, "target_bin")),
                    code_count.eq(hist_bin(m, count, "count_bin")),
                    code_start.eq(hist_bin(m, start, "start_bin")),
                    start.eq(last_threshold + 1),
                ]
                m.d.sync += [a.eq(b) for a, b in zip(s_valid[1:], s_valid)]
                m.d.sync += [a.eq(b) for a, b in zip(s_bin[1:], s_bin)]
                with m.If(q_valid):
                    # Both terms are at most `top`: the sum's top bit says it is over.
                    add = total + q_count
                    m.d.sync += total.eq(Mux(add[fx.HIST_COUNT.width], top, add))
                with m.If(t_valid & ~found & (total >= target)):
                    m.d.sync += [found.eq(1), found_bin.eq(t_bin)]
                idle = ~q_valid & ~t_valid & (j == 0)
                for v in s_valid:
                    idle = idle & ~v
                with m.If(idle):
                    m.d.sync += scanning.eq(0)
                    m.next = "LOWER"
            # One carry chain a clock: the deficit, at least one bin, the bins lowered.
            with m.State("LOWER"):
                m.d.sync += [deficit.eq((code_target - code_count) << fx.BUDGET_STEP),
                             no_target.eq(target == 0), no_count.eq(count == 0)]
                m.next = "CLAMP"
            with m.State("CLAMP"):
                m.d.sync += deficit.eq(Mux(deficit < 1, 1, deficit))
                m.next = "STEP"
            with m.State("STEP"):
                m.d.sync += lowered.eq(code_start - deficit)
                m.next = "CHOOSE"
            with m.State("CHOOSE"):
                m.d.sync += chosen.eq(Mux(found, found_bin, Mux(lowered < 1, 1, lowered)))
                m.next = "FLOOR"
            # The bin's floor, then less one, a shift and a subtraction in two clocks; whether
            # the answer is the floor is registered with it, so that the subtraction has a
            # multiplexer of flip-flops after it rather than the comparison `count == 0`. The
            # comparisons with 0 are flip-flops, set in LOWER, so that `special` is a gate of
            # flip-flops.
            with m.State("FLOOR"):
                m.d.sync += [floor.eq(_hist_floor(chosen)),
                             special.eq(no_target | (~found & no_count)),
                             alternative.eq(Mux(no_target, fallback, 0))]
                m.next = "RESULT"
            with m.State("RESULT"):
                with m.If(special):
                    m.d.sync += result.eq(alternative)
                with m.Else():
                    m.d.sync += result.eq(floor - 1)
                m.next = "ANSWER"
            with m.State("ANSWER"):
                m.d.comb += self.next.valid.eq(1)
                with m.If(self.next.ready):
                    m.d.sync += [last_threshold.eq(result), count.eq(0)]
                    m.d.comb += collecting_next.eq(1)
                    m.next = "READY"
        return m
