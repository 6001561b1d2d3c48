"""A stream fork that hands every item to all of its outputs."""

from amaranth.hdl import Module, Signal
from amaranth.lib import stream, wiring
from amaranth.lib.wiring import In, Out

__all__ = ["StreamFork"]


class StreamFork(wiring.Component):
    """Copies each item of ``i`` to every ``o[k]``; the item is taken once all have taken it.

    A per-output "taken" flag keeps each output from seeing an item twice while it waits for
    the others, without making valid depend on ready.

    Parameters
    ----------
    shape : ShapeLike
    count : int
        Number of outputs, at least 2.
    """

    def __init__(self, shape, *, count=2):
        if not isinstance(count, int) or count < 2:
            raise ValueError(f"Output count must be an integer of at least 2, not {count!r}")
        self._count = count
        super().__init__({
            "i": In(stream.Signature(shape)),
            "o": Out(stream.Signature(shape)).array(count),
        })

    def elaborate(self, platform):
        m = Module()
        taken = Signal(self._count)
        ready = 1
        for k, o in enumerate(self.o):
            m.d.comb += [
                o.payload.eq(self.i.payload),
                o.valid.eq(self.i.valid & ~taken[k]),
            ]
            ready = ready & (o.ready | taken[k])
        m.d.comb += self.i.ready.eq(ready)
        with m.If(self.i.valid & self.i.ready):
            m.d.sync += taken.eq(0)
        with m.Else():
            for k, o in enumerate(self.o):
                with m.If(o.valid & o.ready):
                    m.d.sync += taken[k].eq(1)
        return m
