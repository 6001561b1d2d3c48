"""Multiplier-free arithmetic helpers."""

__all__ = ["const_mul", "halves"]


def const_mul(x, c):
    """``x · c`` for a non-negative integer constant, as a sum of shifts.

    Synthesis would otherwise map a constant product onto a DSP multiplier, which the iCE40
    has too few of to spend on binomial weights.
    """
    if not isinstance(c, int) or c < 0:
        raise ValueError(f"Constant must be a non-negative integer, not {c!r}")
    terms = [x << b for b in range(c.bit_length()) if c >> b & 1]
    return _total(terms) if terms else 0 * x


def halves(terms):
    """The sums of the first and second half of ``terms`` (the first half has the odd one)."""
    split = (len(terms) + 1) // 2
    return _total(terms[:split]), _total(terms[split:])


def _total(terms):
    result = terms[0]
    for t in terms[1:]:
        result = result + t
    return result
