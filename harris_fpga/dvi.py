"""A DVI receiver in software: from the serial bits of the four TMDS lanes back to pixels,
sync levels and frames, and a check of the timing against a :class:`VideoMode`.

Written from DVI 1.0, not from the encoder, so that it can judge one. Each lane carries one
10-bit symbol per pixel clock, least significant bit first: lane 0 blue, lane 1 green, lane 2
red, and the clock lane its word of five ones and five zeros. A capture starts anywhere in a
symbol; the symbol boundaries are where the clock lane's word lines up, or where the control
tokens of blanking do (the way a receiver without the clock's phase finds them).

A data symbol is decoded by undoing the two steps of the code in reverse: bit 9 set means
bits 0–7 were inverted, and bit 8 says whether they were chained by XOR (set) or XNOR. Of the
1024 10-bit words only some are ever sent: the four control tokens, and a data symbol only
where bit 8 names the chain the encoder picks for the byte it decodes to (XNOR for more than
four ones, or four with bit 0 clear), and, where its eight bits hold four ones, bit 9 is the
complement of bit 8 (a balanced word is never inverted to balance it). Any other word is
flagged invalid.
"""

from dataclasses import dataclass

import numpy as np

from .tmds_tokens import CLOCK_SYMBOL, CONTROL_TOKENS, SYMBOL_BITS
from .video_modes import VideoMode

__all__ = ["symbols", "clock_alignment", "token_alignment", "Symbols", "decode_symbols",
           "Decoded", "decode", "frames", "timing_errors"]


def _bits(bits):
    """A lane's capture as an array of 0 and 1."""
    bits = np.asarray(bits)
    if bits.ndim != 1 or not np.isin(bits, (0, 1)).all():
        raise ValueError("A lane's capture must be a one-dimensional array of 0 and 1")
    return bits.astype(np.int64)


def symbols(bits, offset):
    """The complete 10-bit symbols of a lane's bits from ``offset`` on, the first bit sent in
    bit 0 of each.
    """
    bits = _bits(bits)[offset:]
    count = len(bits) // SYMBOL_BITS
    words = bits[:count * SYMBOL_BITS].reshape(count, SYMBOL_BITS)
    return words @ (1 << np.arange(SYMBOL_BITS))


def clock_alignment(bits):
    """The offset, 0 to 9, at which every symbol of the clock lane is its word.

    Raises
    ------
    ValueError
        If no offset shows the clock word throughout.
    """
    for offset in range(SYMBOL_BITS):
        words = symbols(bits, offset)
        if len(words) and (words == CLOCK_SYMBOL).all():
            return offset
    raise ValueError(f"The clock lane shows its word 0b{CLOCK_SYMBOL:010b} at no alignment")


def token_alignment(bits):
    """The offset, 0 to 9, at which the lane's bits hold the most control tokens.

    A run of one token repeated matches at its own alignment only (a token's one pair of
    equal neighbours besides its ends falls where the run has none), so the blanking periods
    outvote the few words that data or a change of token forge at another offset.

    Raises
    ------
    ValueError
        If the lane holds no control token at any offset.
    """
    counts = [np.isin(symbols(bits, offset), CONTROL_TOKENS).sum()
              for offset in range(SYMBOL_BITS)]
    if max(counts) == 0:
        raise ValueError("holds no control token: the capture has no blanking")
    return int(np.argmax(counts))


@dataclass(frozen=True)
class Symbols:
    """A lane's symbols decoded, one entry per symbol.

    Attributes
    ----------
    control : ndarray of bool
        A control token.
    c0, c1 : ndarray of uint8
        The control bits a token carries (0 elsewhere).
    data : ndarray of uint8
        The byte a data symbol carries (0 elsewhere).
    valid : ndarray of bool
        A word a DVI transmitter sends: a control token or a data symbol (see the module).
    """

    control: np.ndarray
    c0: np.ndarray
    c1: np.ndarray
    data: np.ndarray
    valid: np.ndarray


def _ones(byte):
    """Ones in each byte of an array."""
    return np.unpackbits(byte.astype(np.uint8)[..., None], axis=-1).sum(axis=-1)


def decode_symbols(words):
    """Decode 10-bit symbols (bit 0 sent first) as DVI 1.0 defines them."""
    words = np.asarray(words, dtype=np.int64)
    index = np.full(words.shape, -1)
    for k, token in enumerate(CONTROL_TOKENS):
        index[words == token] = k
    control = index >= 0

    inverted = (words >> 9) & 1
    xor = (words >> 8) & 1
    q = np.where(inverted == 1, ~words, words) & 0xFF       # the chained byte
    # Undo the chain: bit i of the byte is bit i of q against bit i − 1, XOR or XNOR.
    byte = q ^ ((q << 1) & 0xFF) ^ np.where(xor == 1, 0, 0xFE)
    ones = _ones(byte)
    picks_xor = (ones < 4) | ((ones == 4) & ((byte & 1) == 1))
    balanced = _ones(q) == 4
    data_ok = (xor == picks_xor) & (~balanced | (inverted != xor))
    return Symbols(
        control=control,
        c0=np.where(control, index & 1, 0).astype(np.uint8),
        c1=np.where(control, index >> 1, 0).astype(np.uint8),
        data=np.where(control | ~data_ok, 0, byte).astype(np.uint8),
        valid=control | data_ok,
    )


@dataclass(frozen=True)
class Decoded:
    """A capture decoded, one entry per pixel clock.

    Attributes
    ----------
    de : ndarray of bool
        Data period (lane 0 sends data, not a control token).
    hsync, vsync : ndarray of uint8
        Lane 0's ``c0`` and ``c1``: sent in blanking, and held through each data period at the
        blanking's last (the first blanking's before it).
    rgb : ndarray of uint8, shape (n, 3)
        Red, green and blue (lanes 2, 1, 0) in data periods, zero in blanking.
    invalid : ndarray of bool
        A lane sent a word no transmitter sends, or the lanes disagree on data or control.
    offset : int
        The bit at which the capture's first complete symbol starts.
    """

    de: np.ndarray
    hsync: np.ndarray
    vsync: np.ndarray
    rgb: np.ndarray
    invalid: np.ndarray
    offset: int


def decode(lanes, clock=None):
    """Decode a capture of the three data lanes (and the clock lane, if captured).

    Parameters
    ----------
    lanes : sequence of three array_like of 0 and 1
        Lanes 0, 1 and 2, bit by bit as sent, all starting at the same instant.
    clock : array_like of 0 and 1, or None
        The clock lane, likewise. Without it the symbols are aligned by the control tokens.

    Raises
    ------
    ValueError
        If there are not three lanes, if a lane is no bit array, if the clock shows no
        alignment, if a lane has no blanking, or if the lanes' control tokens align at
        different bits (lanes skewed by a fraction of a symbol).
    """
    if len(lanes) != 3:
        raise ValueError(f"DVI has three data lanes, not {len(lanes)}")
    lanes = [_bits(lane) for lane in lanes]
    offsets = []
    for k, lane in enumerate(lanes):
        try:
            offsets.append(token_alignment(lane))
        except ValueError as error:
            raise ValueError(f"Lane {k} {error}") from None
    offset = offsets[0] if clock is None else clock_alignment(clock)
    for k, found in enumerate(offsets):
        if found != offset:
            raise ValueError(f"Lane {k}'s control tokens align at bit {found}, "
                             f"the symbols at bit {offset}: the lanes are skewed")
    words = [symbols(lane, offset) for lane in lanes]
    n = min(len(w) for w in words)
    blue, green, red = (decode_symbols(w[:n]) for w in words)

    de = ~blue.control
    invalid = ~(blue.valid & green.valid & red.valid)
    invalid |= (green.control != blue.control) | (red.control != blue.control)
    # The sync levels of the latest control token, carried through the data periods.
    latest = np.maximum.accumulate(np.where(blue.control, np.arange(n), -1))
    latest = np.where(latest < 0, np.argmax(blue.control), latest)
    rgb = np.stack([red.data, green.data, blue.data], axis=-1)
    return Decoded(de=de, hsync=blue.c0[latest], vsync=blue.c1[latest],
                   rgb=np.where(de[:, None], rgb, 0).astype(np.uint8), invalid=invalid,
                   offset=offset)


def _runs(active):
    """Start and end (exclusive) of each run of true values."""
    edges = np.diff(np.concatenate([[0], np.asarray(active, dtype=np.int8), [0]]))
    return np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)


def _leading_edges(active):
    """Where each run of true values starts, but for one the capture starts in."""
    starts = _runs(active)[0]
    return starts[starts > 0]


def frames(decoded):
    """The complete frames of a capture, as ``(height, width, 3)`` RGB arrays.

    A frame is the active lines between two vsync leading edges, vsync's active level being
    the one it holds the shorter time. Lines before the capture's first leading edge and after
    its last may be cut, and are left out.

    Raises
    ------
    ValueError
        If the lines of a complete frame differ in length.
    """
    vsync = decoded.vsync.astype(bool)
    active = vsync if 2 * vsync.sum() < len(vsync) else ~vsync
    edges = _leading_edges(active)
    starts, ends = _runs(decoded.de)
    out = []
    for before, after in zip(edges[:-1], edges[1:]):
        rows = np.flatnonzero((starts > before) & (ends <= after))
        widths = set((ends[rows] - starts[rows]).tolist())
        if len(widths) > 1:
            raise ValueError(f"A frame's lines differ in length: {sorted(widths)} pixels")
        if len(rows):
            out.append(np.stack([decoded.rgb[starts[r]:ends[r]] for r in rows]))
    return out


def _mode_levels(mode):
    """Whether each pixel of a frame of ``mode``, from its first active pixel, is active, in
    the hsync pulse and in the vsync pulse (whose edges fall on hsync's leading edge).
    """
    index = np.arange(mode.frame_cycles)
    line, x = np.divmod(index, mode.h_total)
    hs_start = mode.width + mode.h_front
    vs_start = (mode.height + mode.v_front) * mode.h_total + hs_start
    return {
        "de": (x < mode.width) & (line < mode.height),
        "hsync": (x >= hs_start) & (x < hs_start + mode.h_sync),
        "vsync": (index - vs_start) % mode.frame_cycles < mode.v_sync * mode.h_total,
    }


def timing_errors(decoded, mode):
    """How the capture's de, hsync and vsync differ from ``mode``'s timing; empty if they
    match it pixel for pixel, from the first frame start (the first active pixel after a
    vsync leading edge) backwards and forwards over the whole capture.

    Raises
    ------
    TypeError
        If ``mode`` is not a :class:`VideoMode`.
    """
    if not isinstance(mode, VideoMode):
        raise TypeError(f"Mode must be a VideoMode, not {mode!r}")
    levels = {
        "de": decoded.de,
        "hsync": decoded.hsync == int(mode.h_positive),
        "vsync": decoded.vsync == int(mode.v_positive),
    }
    errors = []
    for name, positive in (("hsync", mode.h_positive), ("vsync", mode.v_positive)):
        # A sync pulse is the shorter of its two levels.
        if 2 * levels[name].sum() > len(levels[name]):
            errors.append(f"{name} is active {'low' if positive else 'high'}; "
                          f"{mode.name}'s is active {'high' if positive else 'low'}")
    h_edges = _leading_edges(levels["hsync"])
    if set(np.diff(h_edges).tolist()) - {mode.h_total}:
        errors.append(f"hsync pulses {sorted(set(np.diff(h_edges).tolist()))} pixels apart; "
                      f"{mode.name}'s lines are {mode.h_total}")
    starts, ends = _runs(levels["de"])
    widths = set((ends - starts)[1:-1].tolist())    # the first and last may be cut
    if widths - {mode.width}:
        errors.append(f"active runs of {sorted(widths)} pixels; "
                      f"{mode.name}'s lines have {mode.width}")

    v_edges = _leading_edges(levels["vsync"])
    later = starts[starts > v_edges[0]] if len(v_edges) else starts[:0]
    if not len(later):
        return errors + ["no frame start: no active pixel follows a vsync leading edge"]
    want = _mode_levels(mode)
    phase = (np.arange(len(decoded.de)) - later[0]) % mode.frame_cycles
    for name, got in levels.items():
        wrong = np.flatnonzero(got != want[name][phase])
        if len(wrong):
            line, x = divmod(int(phase[wrong[0]]), mode.h_total)
            errors.append(f"{name} differs from {mode.name} at {len(wrong)} of {len(got)} "
                          f"pixels, the first at line {line}, pixel {x} of its frame")
    return errors
