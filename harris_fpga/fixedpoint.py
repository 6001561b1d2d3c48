"""Every fixed-point width of the pipeline, derived from the worst case of an 8-bit input.

The gateware takes its signal shapes from here and the tests drive these bounds, so a width
can only change in one place. All arithmetic is exact integer arithmetic except the two
deliberate floor shifts marked below, which the model reproduces.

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

Floor shift 1 divides by the kernel's total weight (making ``g`` a weighted mean) and by a
further 32, which bounds ``gxx`` and ``gyy`` below 2**15 so that every multiplier of the score
is at most 16×16 bits unsigned (one iCE40 SB_MAC16, one ECP5 MULT18X18D each). Floor shift 2
is k's denominator; ``k < 1/4`` keeps ``k·trace² < 2**30``.
"""

from amaranth.hdl import signed, unsigned

__all__ = [
    "GRAY", "GRAD", "SQUARE", "CROSS", "G_EXTRA_SHIFT", "G_DIAG", "G_CROSS",
    "DET", "TRACE", "SCORE", "binomial", "g_shift", "score_bounds",
]

GRAY = unsigned(8)
GRAD = signed(11)          # |Sobel| <= 4·255 = 1020
SQUARE = unsigned(20)      # 1020² = 1 040 400 < 2**20
CROSS = signed(21)
G_EXTRA_SHIFT = 5          # 1 040 400 >> 5 = 32 512 < 2**15
G_DIAG = unsigned(15)
G_CROSS = signed(16)       # floor(-1 040 400 / 32) = -32 513
DET = signed(31)           # 32 513² < 2**30
TRACE = unsigned(16)       # 2·32 512 = 65 024 < 2**16
SCORE = signed(32)         # det − k·trace² > -(2**30 + 2**28)

SQUARE_MAX = 1020 ** 2
G_DIAG_MAX = SQUARE_MAX >> G_EXTRA_SHIFT          # 32 512
G_CROSS_MIN = (-SQUARE_MAX) >> G_EXTRA_SHIFT      # -32 513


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
    lo = -(G_CROSS_MIN ** 2) - ((config.k_num * G_DIAG_MAX ** 2) >> config.k_shift)
    hi = G_DIAG_MAX ** 2 - ((config.k_num * (2 * G_DIAG_MAX) ** 2) >> config.k_shift)
    return lo, hi
