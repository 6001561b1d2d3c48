"""The framed payload every internal stage passes on, and the registered-stage handshake."""

from amaranth.lib import data, stream

__all__ = ["framed", "framed_stream", "register"]


def framed(shape):
    """``shape`` with the frame markers: ``value``, ``eol`` (last of a line), ``eof`` (last of
    the frame)."""
    return data.StructLayout({"value": shape, "eol": 1, "eof": 1})


def framed_stream(shape):
    """The stream signature of :func:`framed` payloads."""
    return stream.Signature(framed(shape))


def register(m, i, o, value):
    """Make ``o`` a registered copy of ``i`` whose value is ``value`` (computed from ``i``).

    The stage moves when its output is ready, so a pipeline of such stages moves one item per
    clock, in step. Its ready is a wire from the output's: a stage that also took items while
    its output was empty would put a gate per stage on the pipeline's ready path, which at the
    end of a long pipeline is the longest path of the design.
    """
    m.d.comb += i.ready.eq(o.ready)
    with m.If(i.ready):
        m.d.sync += [
            o.valid.eq(i.valid),
            o.payload.value.eq(value),
            o.payload.eol.eq(i.payload.eol),
            o.payload.eof.eq(i.payload.eof),
        ]
