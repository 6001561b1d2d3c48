"""Multiplier-free arithmetic: constant products as shifted terms, summed a few per clock.

A sum of many terms is a tree of carry chains. Yosys adds three terms with one carry chain
behind a row of full adders (one LUT deep), a LUT's delay more than two terms take; a second
carry chain in the same clock would not fit 150 MHz.
So :func:`sum_stages` adds up to three terms per registered stage: n terms take ⌈log3 n⌉
clocks. Every partial sum of a group lies within the bound of the group's total when that
bound is the sum of the terms' magnitudes, as here, so one shape serves every level.
"""

from typing import NamedTuple

from amaranth.hdl import Value
from amaranth.lib import data

from .stream import register, stage

__all__ = ["TERMS_PER_CLOCK", "Minus", "shifted_terms", "tree_depth", "sum_stages"]


class Minus(NamedTuple):
    """A term of :func:`sum_stages` that is subtracted.

    Terms of one sign are added, and a clock's sum subtracts the others from them: two negated
    terms added as such would be three (``−a − b = ~a + ~b + 2``), two carry chains on the
    iCE40. A partial sum of negated terms only is kept as the magnitude, and subtracted later.
    """

    value: Value


def shifted_terms(x, c):
    """The shifted copies of ``x`` that add up to ``x · c``, for a non-negative constant.

    Synthesis would otherwise map a constant product onto a DSP multiplier, which the iCE40
    has too few of to spend on constant weights.
    """
    if not isinstance(c, int) or c < 0:
        raise ValueError(f"Constant must be a non-negative integer, not {c!r}")
    return [x << b for b in range(c.bit_length()) if c >> b & 1]


#: Terms added in one clock.
TERMS_PER_CLOCK = 3


def tree_depth(count, per_clock=TERMS_PER_CLOCK):
    """Clocks that :func:`sum_stages` takes for ``count`` terms, ``per_clock`` added a clock
    (at least one: the terms are registered even when there is nothing to add).
    """
    depth = 1
    while count > per_clock ** depth:
        depth += 1
    return depth


def sum_stages(m, i, groups, carried=None, *, name, into=None, per_clock=TERMS_PER_CLOCK):
    """Add up each group of terms in registered stages after ``i``, ``per_clock`` terms a
    stage (three by default).

    Parameters
    ----------
    m : Module
    i : stream
        The framed stream whose payload the terms and ``carried`` are computed from.
    groups : dict[str, (list of Value or Minus, ShapeLike)]
        Group name → its terms, at least one of them added, and the shape that holds its
        total (and so every partial sum, and every sum of its subtracted terms).
    carried : (Value, ShapeLike) or None
        A value passed along unchanged beside the sums (taps, a result waiting for them).
    name : str
        Prefix of the stages' names.
    into : (stream, callable) or None
        The stream to make the last stage, and ``finish(value, sums, carried)`` giving the
        statements that drive its payload's value from the totals (group name → sum) and
        ``carried``, so that the last adders and what follows them share one clock.
    per_clock : int
        Terms added in one clock: 2 where one carry chain a clock is all that fits.

    Returns
    -------
    stream
        The last stage, :func:`tree_depth` clocks (of the largest group) after ``i``: the
        stream of ``into``, or one whose payload ``value`` holds each group's sum as a
        one-element array under the group's name, and ``carried``.
    """
    terms = {g: list(ts) for g, (ts, _) in groups.items()}
    for g, ts in terms.items():
        if all(isinstance(t, Minus) for t in ts):
            raise ValueError(f"Group {g!r} must have a term that is added")
    if not isinstance(per_clock, int) or per_clock < 2:
        raise ValueError(f"Terms per clock must be an integer of at least 2, not {per_clock!r}")
    depth = max(tree_depth(len(ts), per_clock) for ts in terms.values())
    source = i
    carry = None if carried is None else carried[0]
    for level in range(depth):
        added = {g: [_total(ts[k:k + per_clock])
                     for k in range(0, len(ts), per_clock)] for g, ts in terms.items()}
        if level == depth - 1 and into is not None:
            out, finish = into
            m.d.comb += finish(register(m, source, out),
                               {g: sums[0] for g, sums in added.items()}, carry)
            return out
        fields = {g: data.ArrayLayout(groups[g][1], len(added[g])) for g in groups}
        if carried is not None:
            fields["carried"] = carried[1]
        value, level_out = stage(m, source, data.StructLayout(fields), name=f"{name}{level}")
        for g, sums in added.items():
            m.d.comb += [getattr(value, g)[k].eq(t.value if isinstance(t, Minus) else t)
                         for k, t in enumerate(sums)]
        if carried is not None:
            m.d.comb += value.carried.eq(carry)
        terms = {g: [Minus(kept) if isinstance(t, Minus) else kept
                     for t, kept in zip(added[g], getattr(level_out.payload.value, g))]
                 for g in groups}
        if carried is not None:
            carry = level_out.payload.value.carried
        source = level_out
    return source


def _total(terms):
    added = [t for t in terms if not isinstance(t, Minus)]
    subtracted = [t.value for t in terms if isinstance(t, Minus)]
    if not added:
        return Minus(_total(subtracted))
    result = added[0]
    for term in added[1:]:
        result = result + term
    for term in subtracted:
        result = result - term
    return result
