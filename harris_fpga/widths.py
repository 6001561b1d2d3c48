"""Every fixed-point width of the pipeline, derived from the worst case of an 8-bit input.

Plain integers, so that the golden model and the host import them without Amaranth; the
gateware takes its signal shapes from :mod:`harris_fpga.fixedpoint`, built from these, and the
tests drive these bounds, so a width can only change in one place. All arithmetic is exact
integer arithmetic except the deliberate floor shifts marked below, which the model reproduces.

=========  ==========================================  ========================  ==========
signal     definition                                  worst-case range          shape
=========  ==========================================  ========================  ==========
gray       input pixel                                 [0, 255]                  u8
ix, iy     Sobel [-1 0 1]x[1 2 1] correlation          [-1020, 1020]             s11
ixx, iyy   ix², iy²                                    [0, 1 040 400]            u20
ixy        ix·iy                                       [-1 040 400, 1 040 400]   s21
gsum       binomial sum, weights total 16 or 256       |ixx|·256 < 2**28         s30 (G5)
gxx, gyy   gsum >> (log2 weights + 5)   floor shift 1  [0, 32 512]               u15
gxy        same                                        [-32 513, 32 512]         s16
det        gxx·gyy − gxy²                              (-2**30, 2**30)           s31
trace      gxx + gyy                                   [0, 65 024]               u16
score      det − ((k_num·trace²) >> k_shift)  floor 2  see score_bounds, ⊂ s32  s32
=========  ==========================================  ========================  ==========

Sub-pixel centroid (of the weights w = max(score, 0) over the 7×7 window around each pixel,
tapered by a = TAPER per axis, ``a(dx)·a(dy)``; ``m`` is either axis's first moment):

=========  ==========================================  ========================  ==========
w          max(score, 0)                               [0, DET_MAX]              u30
v0, v1     Σ a(dy)·w, Σ a(dy)·dy·w down a column       [0, 12·W], [−9·W, 9·W]    u34, s35
t          Σ a(dx)·v0 across the window                [0, 144·W]                u38
mx, my     Σ a(dx)·dx·v0, Σ a(dx)·v1                   [−108·W, 108·W]           s38
shift      max(0, bit_length(t) − NORM)                [0, 38 − NORM]
t′, m′     t >> shift, |m| >> shift    floor shift 3   [0, 2**NORM), [0, 3·2**NORM)
q          ⌊m′·2**(F+1) / t′⌋ if m′ < t′, else 2**(F+1)  [0, 2**(F+1)]            u(F+2)
offset     sign(m)·min((q + 1) >> 1, 2**F − 1)         [−(2**F − 1), 2**F − 1]   s(F+1)
=========  ==========================================  ========================  ==========

W is :data:`DET_MAX`, the largest score; ``|m| ≤ 3·t`` since no weight lies more than 3 px
from the centre. F is :data:`SUBPIXEL_BITS`: the offset is in units of 1/2**F px, limited to
less than a pixel either way, and NORM is :data:`SUBPIXEL_NORM`. Floor shift 3 keeps the
divider NORM + F + 1 bits wide: ``t′ ≥ 2**(NORM − 1)`` whenever it shifts, so the truncation
moves the offset by less than ``2**(3 − NORM)`` px, and the rounding by at most half a unit.
The RTL and the model take the same integer steps.

Floor shift 1 divides by the kernel's total weight (making ``g`` a weighted mean) and by a
further 32, which bounds ``gxx`` and ``gyy`` below 2**15 so that every multiplier of the score
is at most 16×16 bits unsigned (one iCE40 SB_MAC16, one ECP5 MULT18X18D each). Floor shift 2
is k's denominator; ``k < 1/4`` keeps ``k·trace² < 2**30``.
"""

__all__ = [
    "STAGES", "GRAY_BITS", "GRAD_BITS", "SQUARE_BITS", "CROSS_BITS", "G_EXTRA_SHIFT", "G_DIAG_BITS",
    "G_CROSS_BITS", "DET_BITS", "TRACE_BITS", "SCORE_BITS", "SQUARE_MAX", "G_DIAG_MAX",
    "G_CROSS_MIN", "DET_MIN", "DET_MAX", "binomial", "g_shift", "score_bounds",
    "SUBPIXEL_BITS", "SUBPIXEL_NORM", "SUBPIXEL_RADIUS", "TAPER", "WEIGHT_BITS",
    "VSUM_BITS", "VMOMENT_BITS", "TOTAL_BITS", "MOMENT_BITS", "OFFSET_BITS",
    "HIST_MANTISSA", "HIST_BINS", "HIST_COUNT_BITS", "BUDGET_BITS", "BUDGET_STEP", "hist_bin",
    "hist_floor",
]

#: Stage names, in pipeline order: the model's arrays and the hardware's taps, by these names.
STAGES = ("gray", "ix", "iy", "ixx", "iyy", "ixy", "gxx", "gyy", "gxy", "score", "mask")

# Bit widths; the signedness of each is in the table above and in the shapes of fixedpoint.
GRAY_BITS = 8
GRAD_BITS = 11             # |Sobel| <= 4·255 = 1020
SQUARE_BITS = 20           # 1020² = 1 040 400 < 2**20
CROSS_BITS = 21
G_EXTRA_SHIFT = 5          # 1 040 400 >> 5 = 32 512 < 2**15
G_DIAG_BITS = 15
G_CROSS_BITS = 16          # floor(-1 040 400 / 32) = -32 513
DET_BITS = 31              # 32 513² < 2**30
TRACE_BITS = 16            # 2·32 512 = 65 024 < 2**16
SCORE_BITS = 32            # det − k·trace² > -(2**30 + 2**28)

SUBPIXEL_BITS = 5          # offsets in 1/32 px
SUBPIXEL_NORM = 8          # significant bits of t′ at the divider
SUBPIXEL_RADIUS = 3        # the centroid's 7×7 window
TAPER = (1, 2, 2, 2, 2, 2, 1)  # its weights per axis: the outer ring counts half, a corner ¼
WEIGHT_BITS = 30           # max(score, 0) ≤ DET_MAX = 1 057 030 144 < 2**30
VSUM_BITS = 34             # 12·DET_MAX < 1.27e10 < 2**34
VMOMENT_BITS = 35          # 9·DET_MAX < 9.52e9 < 2**34, signed
TOTAL_BITS = 38            # 144·DET_MAX < 1.53e11 < 2**38
MOMENT_BITS = 38           # 108·DET_MAX < 1.15e11 < 2**37, signed
OFFSET_BITS = SUBPIXEL_BITS + 1

# The corner budget's histogram of kept scores: each bin is one value of a small unsigned float
# with HIST_MANTISSA mantissa bits (1/8 octave), so the bins are log-spaced and their edges are
# cheap to decode. Bin 0 holds score 0, which no kept corner has (a corner needs score > t ≥ 0).
HIST_MANTISSA = 3
HIST_COUNT_BITS = 16       # per-bin count, saturating
BUDGET_BITS = 16           # target corners per frame; 0 turns the budget off
BUDGET_STEP = 2            # a short frame lowers its threshold by 2**2 × its count's log gap

SQUARE_MAX = 1020 ** 2
G_DIAG_MAX = SQUARE_MAX >> G_EXTRA_SHIFT          # 32 512
G_CROSS_MIN = (-SQUARE_MAX) >> G_EXTRA_SHIFT      # -32 513
DET_MIN = -(G_CROSS_MIN ** 2)                      # gxx·gyy = 0, gxy = G_CROSS_MIN
DET_MAX = G_DIAG_MAX ** 2                          # gxx = gyy = G_DIAG_MAX, gxy = 0


def binomial(size):
    """The 1-D binomial kernel of ``size`` taps: [1 2 1] or [1 4 6 4 1]."""
    row = [1]
    for _ in range(size - 1):
        row = [a + b for a, b in zip([0] + row, row + [0])]
    return row


def g_shift(size):
    """Floor shift 1: divides the 2-D binomial sum by its total weight and by 2**5."""
    return 2 * (sum(binomial(size)).bit_length() - 1) + G_EXTRA_SHIFT


def score_bounds(config):
    """Exact (min, max) of the score over the g ranges above.

    For k < 1/4, ``ac − k(a + c)²`` grows with both a and c, so the maximum is at
    a = c = max, b = 0; the minimum is at c = 0, a = max, b = min.
    """
    lo = DET_MIN - ((config.k_num * G_DIAG_MAX ** 2) >> config.k_shift)
    hi = DET_MAX - ((config.k_num * (2 * G_DIAG_MAX) ** 2) >> config.k_shift)
    return lo, hi


def hist_bin(value):
    """The histogram bin of an unsigned value: a float code with :data:`HIST_MANTISSA` bits.

    Values below ``2**HIST_MANTISSA`` have a bin each; above, a bin spans 1/2**HIST_MANTISSA of
    an octave. The code is monotonic in the value, so bins sort like the values they hold.
    Works elementwise on int64 numpy arrays as well as on ints.
    """
    import numpy as np
    m = HIST_MANTISSA
    v = np.asarray(value, dtype=np.int64)
    e = np.zeros_like(v)
    for k in range(33):                            # bit_length − 1 of a u33, elementwise
        e = np.where(v >> k != 0, k, e)
    top = np.where(e >= m, (v >> np.maximum(e - m, 0)), v)
    code = np.where(e >= m, (e - m + 1) * (1 << m) + top - (1 << m), v)
    return int(code) if np.ndim(code) == 0 else code


def hist_floor(code):
    """The least value of bin ``code``: the inverse of :func:`hist_bin` on bin edges."""
    m = HIST_MANTISSA
    if code < 1 << m:
        return code
    e = (code >> m) + m - 1
    return ((1 << m) + (code & ((1 << m) - 1))) << (e - m)


#: Bins of a histogram of u31 scores: codes 0 .. hist_bin(2**31 − 1).
HIST_BINS = hist_bin(2 ** 31 - 1) + 1
