"""Record serializer: the detector's corner stream as the link's ``S``, ``C`` and ``E``
records, byte by byte.
"""

import operator
from functools import reduce

from amaranth.hdl import Cat, Const, Module, Signal, Value
from amaranth.lib import stream, wiring
from amaranth.lib.wiring import In, Out

from .. import fixedpoint as fx
from ..config import HarrisConfig
from ..gateware.layouts import Corner
from ..gateware.stream import datapath
from ..wire import CORNER, END, START, TAG_CORNER, TAG_END, TAG_START
from .parser import CRC16, FrameStart, FrameSummary

__all__ = ["RecordSerializer", "board_fields"]


def board_fields(config):
    """The parameters of the board that every ``S`` record carries, by field name."""
    return dict(max_width=config.max_width, gaussian=config.gaussian, k_num=config.k_num,
                k_shift=config.k_shift, cell=config.cell or 0, per_cell=config.per_cell,
                subpixel_bits=fx.SUBPIXEL_BITS if config.subpixel else 0,
                budget_unit=int(config.budget_unit))


def _record(layout, values):
    """The first fields of a record of ``layout``, given by name in ``values``, as one value
    whose low byte goes first.
    """
    fields = []
    for name in layout.names[:len(values)]:
        bits = 8 * layout.field_size(name)
        value = values[name]
        value = Const(value, bits) if isinstance(value, int) else Value.cast(value)
        assert len(value) <= bits, name
        # Narrower fields are extended as their shape says: with zeros, or the sign bit.
        pad = value[-1] if value.shape().signed else Const(0, 1)
        fields += [value, pad.replicate(bits - len(value))]
    return Cat(*fields)


class RecordSerializer(wiring.Component):
    """Turns the detector's corner stream into ``S``, ``C`` and ``E`` records, byte by byte.

    Parameters
    ----------
    config : HarrisConfig
        Its ``max_width``, ``gaussian`` and ``k`` go into every ``S`` record.

    Attributes
    ----------
    start : In(stream.Signature(FrameStart))
    corners : In(stream.Signature(Corner))
        The detector's output.
    summary : In(stream.Signature(FrameSummary))
        Taken, with the frame's closing corner record, as the E record's last byte goes.
    o : Out(stream.Signature(8))
        Bytes for the transmitter.
    """

    def __init__(self, *, config):
        if not isinstance(config, HarrisConfig):
            raise TypeError(f"Configuration must be a HarrisConfig, not {config!r}")
        for name, value in board_fields(config).items():
            if value >> 8 * START.field_size(name):
                raise ValueError(f"Configuration {config!r} does not fit the start record")
        self._config = config
        super().__init__({
            "start": In(stream.Signature(FrameStart)),
            "corners": In(stream.Signature(Corner)),
            "summary": In(stream.Signature(FrameSummary)),
            "o": Out(stream.Signature(8)),
        })
        datapath(self.o)

    @property
    def config(self):
        """The board's parameters, sent in every ``S`` record."""
        return self._config

    def elaborate(self, platform):
        # Each record is sent straight from the stream payload it comes from, byte by byte, and
        # that item is only taken with the record's last byte, so nothing is copied. A frame's
        # closing corner record yields a C record if its pixel is a corner, then the E record;
        # the two bytes after the E record are the CRC of everything sent for the frame, and are
        # the only bytes not fed back into it.
        m = Module()
        cfg = self._config
        m.submodules.crc = crc16 = CRC16.create()

        start, corner, summary = self.start.payload, self.corners.payload, self.summary.payload
        # Non-maximum suppression leaves at most one corner per 2×2 block of pixels.
        # The reset reaches only the flags that say what is on offer or under way (`valid`,
        # `at`, `fetch`, …): the record's kind, its byte, `last` and the count are each set as
        # a record begins, before anything reads them. A register given both a reset and a
        # constant to load has the two ORed into its reset input by a LUT, which the reset
        # net's long first hop across the device would then run through.
        count = Signal(((cfg.max_width + 1) // 2 * 0x8000).bit_length(), reset_less=True)
        records = {
            "S": _record(START, {"tag": TAG_START, "width": start.width, "height": start.height}
                         | board_fields(cfg)),
            "C": _record(CORNER, {"tag": TAG_CORNER, "x": corner.x, "y": corner.y,
                                  "score": corner.score, "dx": corner.dx, "dy": corner.dy}),
            # Every field but the record CRC, which follows as a record of its own. The
            # closing corner record carries the frame's threshold.
            "E": _record(END, {"tag": TAG_END, "count": count,
                               "threshold": corner.score.as_unsigned(),
                               "status": summary.status, "pixel_crc": summary.pixel_crc}),
            "CRC": crc16.crc,
        }
        kinds = list(records)

        kind = Signal(range(len(kinds)), reset_less=True)
        # The byte's place in its record, one-hot: each record's byte is picked by an AND-OR of
        # its flip-flops, not by a decoder of a binary index shared by every record.
        at = Signal(max(len(value) for value in records.values()) // 8, init=1)
        last = Signal(reset_less=True)           # the byte on offer is its record's last
        fetch = Signal()                         # the next byte is being fetched: step 1
        refill = Signal()                        # and step 2
        corner_sent = Signal()
        crc_next = Signal()
        fetched = [Signal(8, name=f"fetched_{name}", reset_less=True) for name in kinds]

        # The byte on offer is a register, and so is every flag the handshakes are decided
        # from: the transmitter and the CRC take the byte straight from a flip-flop, and the
        # streams' readies are a gate or two from flip-flops. After each byte the next one is
        # fetched in two clocks of their own, from each record's byte multiplexer into a
        # register (`fetch`), then from the one of the record being sent into the byte on
        # offer (`refill`): the transmitter takes a byte every ten bit times, so the clocks
        # cost nothing, and the multiplexers' depth stays off every other path.
        # A byte handed over is acted on a clock later, from the flip-flop `took`: the
        # transmitter's ready reaches only `valid` here, and the rest of the handshake (the
        # byte's place, the streams' readies, the CRC) starts from a register of its own.
        sent = self.o.valid & self.o.ready
        took = Signal()
        m.d.sync += took.eq(sent)
        is_last = Signal()
        with m.Switch(kind):
            for n, name in enumerate(kinds):
                with m.Case(n):
                    m.d.comb += is_last.eq(at[len(records[name]) // 8 - 1])
        m.d.comb += [
            crc16.data.eq(self.o.payload),
            crc16.valid.eq(took & (kind != kinds.index("CRC"))),
            crc16.start.eq(took & (kind == kinds.index("S")) & at[0]),
        ]

        # Every record's byte at `at` is taken each clock, with no enable: `refill` reads the
        # bytes taken in the clock of `fetch`, when `at` had its new value.
        for name, byte in zip(kinds, fetched):
            value = records[name]
            m.d.sync += byte.eq(reduce(operator.or_, (value[8 * i:8 * i + 8] & at[i].replicate(8)
                                                      for i in range(len(value) // 8))))
        with m.If(fetch):
            m.d.sync += [fetch.eq(0), refill.eq(1)]
        with m.If(refill):
            with m.Switch(kind):
                for n, byte in enumerate(fetched):
                    with m.Case(n):
                        m.d.sync += self.o.payload.eq(byte)
            m.d.sync += [last.eq(is_last), self.o.valid.eq(1), refill.eq(0)]
        with m.If(sent):
            m.d.sync += self.o.valid.eq(0)
        with m.If(took):
            with m.If(~last):
                m.d.sync += [at.eq(at << 1), fetch.eq(1)]
            with m.Else():
                m.d.sync += at.eq(1)
                with m.Switch(kind):
                    with m.Case(kinds.index("S")):
                        m.d.comb += self.start.ready.eq(1)
                    with m.Case(kinds.index("C")):
                        m.d.sync += count.eq(count + 1)
                        with m.If(corner.eof):
                            m.d.sync += corner_sent.eq(1)
                        with m.Else():
                            m.d.comb += self.corners.ready.eq(1)
                    with m.Case(kinds.index("E")):
                        m.d.comb += [self.corners.ready.eq(1), self.summary.ready.eq(1)]
                        m.d.sync += [corner_sent.eq(0), crc_next.eq(1)]

        assert all(len(value) >= 16 for value in records.values())   # a first byte is not last

        # The next record is chosen a clock before it begins, into a one-hot register: while
        # the serializer is idle nothing it holds changes and no item it has on offer goes, so
        # the choice still holds a clock later, and the inputs' decoding stays off the paths
        # into `kind` and the byte on offer. It needs no reset: it clears itself the clock
        # after a choice, and while the reset holds the serializer's flags and its inputs'
        # `valid` low it chooses nothing.
        choices = ("CRC", "S", "C", "E", "skip")
        chosen = Signal(len(choices), reset_less=True)
        choice = Signal(len(choices))
        with m.If(crc_next):
            m.d.comb += choice.eq(1 << choices.index("CRC"))
        with m.Elif(self.start.valid):
            m.d.comb += choice.eq(1 << choices.index("S"))
        with m.Elif(self.corners.valid):
            with m.If(corner.corner & ~corner_sent):
                m.d.comb += choice.eq(1 << choices.index("C"))
            with m.Elif(corner.eof):
                with m.If(self.summary.valid):
                    m.d.comb += choice.eq(1 << choices.index("E"))
            with m.Else():
                m.d.comb += choice.eq(1 << choices.index("skip"))

        with m.If(chosen.any()):
            m.d.sync += chosen.eq(0)
        with m.Elif(~self.o.valid & ~took & ~fetch & ~refill):
            m.d.sync += chosen.eq(choice)

        def begin(name):
            return [kind.eq(kinds.index(name)), self.o.valid.eq(1), last.eq(0),
                    self.o.payload.eq(records[name][:8])]

        with m.If(chosen[choices.index("CRC")]):
            m.d.sync += begin("CRC") + [crc_next.eq(0)]
        with m.If(chosen[choices.index("S")]):
            m.d.sync += begin("S") + [count.eq(0)]
        with m.If(chosen[choices.index("C")]):
            m.d.sync += begin("C")
        with m.If(chosen[choices.index("E")]):
            m.d.sync += begin("E")
        with m.If(chosen[choices.index("skip")]):
            m.d.comb += self.corners.ready.eq(1)  # neither a corner nor an end: no record

        return m
