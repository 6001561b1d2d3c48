"""What a board's design needs of its device, read from the elaborated design before synthesis.

Synthesis of the ULX3S's design takes minutes, and a design that needs more block RAM than its
device has only fails at placement. The design Amaranth elaborates already says what its block
RAMs and DSP blocks will be: every memory, at the shape and depth the gateware sized it for,
and every product, at its operands' widths. So they are counted there, by the rules Yosys
maps them with, in a second or so:

- A block-RAM instance (``DP16KD``, ``SB_RAM40_4K``) is one block RAM, a DSP instance
  (``MULT18X18D``, ``SB_MAC16``) one DSP block: the ECP5's line memories and multipliers are
  instantiated by the board itself (:mod:`.ecp5`).
- A memory whose ``ram_style`` asks for distributed RAM or logic takes no block RAM (on the
  ECP5 it takes LUT RAM: 16 words of 4 bits in two LUTs). Any other takes, like Yosys's
  ``memory_libmap``, the fewest blocks of any one of the device's geometries
  (:data:`BLOCK_RAM_SHAPES`), one block per geometry's width and depth. (Yosys puts a memory
  in logic where its cost model finds that cheaper, and makes ROMs of its own from wide
  ``Switch`` statements, which this does not see; neither changed a count in the builds
  checked, docs/timing.md.)
- A ``*`` of two operands of at least 2 bits is a DSP block per :data:`DSP_WIDTH` square of
  their widths (Yosys's ``mul2dsp``) where synthesis maps products to DSPs: always on the
  ECP5, with ``-dsp`` on the iCE40. Its fragment's registers are then the block's own (a
  :class:`~harris_fpga.gateware.multiplier.PipelinedMultiplier` is its operand and product
  registers), not flip-flops.

Flip-flops are the bits of every signal a clocked domain drives. LUTs cannot be read off the
design; they are estimated from the flip-flops (:data:`LUT_MODEL`, plus the LUT RAM), as
measured builds relate them, which tracks other builds only roughly (:data:`ROUGH`).
"""

import math
from typing import NamedTuple

from amaranth.hdl import Fragment, Instance, MemoryInstance, Shape
# Amaranth has no public walk of an elaborated design's statements: its own classes are read.
from amaranth.hdl import _ast

__all__ = ["Capacity", "Needs", "DEVICES", "BLOCK_RAM_SHAPES", "DSP_WIDTH", "LUT_MODEL",
           "ROUGH", "Shortfall", "block_rams", "listed", "needs", "platform_family", "shortfalls",
           "shortfall_text"]


class Capacity(NamedTuple):
    """A device's LUTs, flip-flops, block RAMs and DSP blocks."""

    luts: int
    ffs: int
    brams: int
    dsps: int


#: Device → what it holds: nextpnr's counts (its ``--report``'s ``available``), except the
#: LFE5U-12F's. nextpnr places a 12F as the 25F die it is made from (24 288 LUTs and
#: flip-flops, 56 block RAMs, 28 multipliers); its data sheet rates it at 12 k LUTs (two a
#: slice, beside two flip-flops) and 32 block RAMs, which is what a build for it keeps to.
DEVICES = {
    "iCE40UP5K": Capacity(luts=5280, ffs=5280, brams=30, dsps=8),
    "LFE5U-12F": Capacity(luts=12_000, ffs=12_000, brams=32, dsps=28),
    "LFE5U-25F": Capacity(luts=24_288, ffs=24_288, brams=56, dsps=28),
    "LFE5U-45F": Capacity(luts=43_848, ffs=43_848, brams=108, dsps=72),
    "LFE5U-85F": Capacity(luts=83_640, ffs=83_640, brams=208, dsps=156),
}

#: Family → a block RAM's (width, depth) geometries: the iCE40's 4-kbit EBR, the ECP5's
#: 18-kbit DP16KD (36 bits wide as the simple dual-port PDPW16KD).
BLOCK_RAM_SHAPES = {
    "ice40": ((16, 256), (8, 512), (4, 1024), (2, 2048)),
    "ecp5": ((36, 512), (18, 1024), (9, 2048), (4, 4096), (2, 8192), (1, 16384)),
}

#: Family → the cell types that are a block RAM, and those that are a DSP block.
_BRAM_CELLS = {"ice40": {"SB_RAM40_4K"}, "ecp5": {"DP16KD", "PDPW16KD"}}
_DSP_CELLS = {"ice40": {"SB_MAC16"}, "ecp5": {"MULT18X18D"}}

#: Family → the widest operand one DSP block multiplies.
DSP_WIDTH = {"ice40": 16, "ecp5": 18}

#: Memory styles that keep a memory out of block RAM.
_NOT_BLOCK = {"distributed", "logic", "registers"}

#: Family → (LUTs, LUTs per flip-flop) of the LUT estimate, ``LUTs + per flip-flop × ffs``.
#: The iCE40's is fitted to Yosys's LUT count (the build's, nextpnr's, is the same) of five
#: syntheses of the iCEBreaker's UART top: at 1024 and 640-pixel lines with no front-end
#: unit, at 640 with the grid selection (2 corners a cell), the sub-pixel unit or the budget.
#: The ECP5's is the 85F's default build's LUTs (less the receive buffer's LUT RAM) over its
#: flip-flops counted here, and the 25F's defaults, synthesised, check it. Each fit's errors
#: are in docs/timing.md (*Fitting the device*).
LUT_MODEL = {"ice40": (1110, 0.661), "ecp5": (0, 0.833)}

#: Family → how far the LUT and flip-flop estimates may be from the build's counts, as a
#: fraction: the largest error measured (docs/timing.md), rounded up, for the LUTs and the
#: flip-flops alike.
ROUGH = {"ice40": 0.10, "ecp5": 0.15}


class Needs(NamedTuple):
    """What a design needs: LUTs and flip-flops (estimated, within ``rough`` of the build's
    counts, as a fraction), block RAMs and DSP blocks (exact).
    """

    luts: int
    ffs: int
    brams: int
    dsps: int
    rough: float


def platform_family(platform):
    """A platform's FPGA family as Yosys's synthesis and the report readers name it:
    ``"ice40"`` or ``"ecp5"``.
    """
    family = str(getattr(platform, "family", "")).lower()
    if family not in ("ice40", "ecp5"):
        raise ValueError(f"No iCE40 or ECP5 flow for the platform {platform!r}")
    return family


def block_rams(width, depth, family):
    """Block RAMs a memory of ``depth`` words of ``width`` bits takes: the fewest of any one
    geometry of :data:`BLOCK_RAM_SHAPES`.
    """
    return min(math.ceil(width / w) * math.ceil(depth / d)
               for w, d in BLOCK_RAM_SHAPES[family])


def _products(value):
    """The ``*`` operators in ``value``, as their operands' widths."""
    stack, found = [value], []
    while stack:
        v = stack.pop()
        if isinstance(v, _ast.Operator):
            if v.operator == "*":
                found.append(tuple(len(o) for o in v.operands))
            stack.extend(v.operands)
        elif isinstance(v, _ast.Slice):
            stack.append(v.value)
        elif isinstance(v, _ast.Part):
            stack += [v.value, v.offset]
        elif isinstance(v, _ast.Concat):
            stack.extend(v.parts)
        elif isinstance(v, _ast.SwitchValue):
            stack.append(v.test)
            stack.extend(case for _, case in v.cases if case is not None)
        elif isinstance(v, _ast.ArrayProxy):
            stack += [*v.elems, v.index]
    return found


def _statements(statements, driven, products):
    """Walk ``statements``: the signals they assign into ``driven``, their products into
    ``products``.
    """
    for s in statements:
        if isinstance(s, _ast.Assign):
            driven.update(s.lhs._lhs_signals())
            products += _products(s.rhs) + _products(s.lhs)
        elif isinstance(s, _ast.Switch):
            products += _products(s.test)
            for _, body, *_ in s.cases:
                _statements(body, driven, products)


class _Count:
    """The running counts of one design."""

    def __init__(self, family, dsp_products):
        self.family = family
        self.dsp_products = dsp_products
        self.ffs = self.brams = self.dsps = self.lut_ram = 0

    def fragment(self, fragment):
        if isinstance(fragment, Instance):
            self.brams += fragment.type in _BRAM_CELLS[self.family]
            self.dsps += fragment.type in _DSP_CELLS[self.family]
        elif isinstance(fragment, MemoryInstance):
            data, attrs = fragment._data, fragment._attrs
            self.memory(Shape.cast(data.shape).width, data.depth,
                        attrs.get("ram_style", attrs.get("rom_style")))
        ffs, dsps = 0, 0
        for domain, statements in fragment.statements.items():
            driven, products = _ast.SignalSet(), []
            _statements(statements, driven, products)
            if domain != "comb":
                ffs += sum(len(s) for s in driven)
            if self.dsp_products:
                dsps += sum(math.ceil(a / DSP_WIDTH[self.family])
                            * math.ceil(b / DSP_WIDTH[self.family])
                            for a, b in products if min(a, b) >= 2)
        self.dsps += dsps
        self.ffs += 0 if dsps else ffs
        for sub, *_ in fragment.subfragments:
            self.fragment(sub)

    def memory(self, width, depth, style):
        if style not in _NOT_BLOCK:
            self.brams += block_rams(width, depth, self.family)
        elif self.family == "ecp5" and style == "distributed":
            self.lut_ram += 2 * math.ceil(width / 4) * math.ceil(depth / 16)


def needs(design, platform, *, synth_opts=()):
    """What ``design`` needs of a device of ``platform``'s family, synthesised with
    ``synth_opts``.

    Parameters
    ----------
    design : Elaboratable
        Elaborated here, for ``platform``: a board's whole top-level, built afresh for this.
    platform : amaranth.build.Platform
        An iCE40 or ECP5 one (:func:`platform_family`).
    synth_opts : sequence of str
        The ``synth_*`` options: without ``-dsp`` the iCE40 maps no product to a DSP block.

    Returns
    -------
    Needs
    """
    family = platform_family(platform)
    count = _Count(family, dsp_products=family == "ecp5" or "-dsp" in synth_opts)
    count.fragment(Fragment.get(design, platform))
    base, per_ff = LUT_MODEL[family]
    luts = round(base + per_ff * count.ffs) + count.lut_ram
    return Needs(luts=luts, ffs=count.ffs, brams=count.brams, dsps=count.dsps,
                 rough=ROUGH[family])


class Shortfall(NamedTuple):
    """A resource a device has too little of: its name, how many it has, how many are needed
    (``about``: estimated).
    """

    label: str
    have: int
    need: int
    about: bool


#: Resource → its name in words; the estimated ones last.
_LABELS = {"brams": "block RAMs", "dsps": "DSP blocks", "luts": "LUTs", "ffs": "flip-flops"}


def shortfalls(need, capacity, *, surely=True):
    """What ``capacity`` lacks for ``need``, as a list of :class:`Shortfall`.

    Block RAMs and DSP blocks are counted exactly; LUTs and flip-flops are short where their
    estimate, less its error, is over (``surely``), or else where it is with its error.
    """
    margin = 1 - need.rough if surely else 1 + need.rough
    return [Shortfall(label, getattr(capacity, key), getattr(need, key), key in ("luts", "ffs"))
            for key, label in _LABELS.items()
            if getattr(need, key) * (margin if key in ("luts", "ffs") else 1)
            > getattr(capacity, key)]


def listed(items, last="and"):
    """``a``, ``a and b``, ``a, b and c`` (or ``last`` for ``and``)."""
    return f" {last} ".join([", ".join(items[:-1]), items[-1]] if len(items) > 1 else items)


def shortfall_text(device, need, short):
    """``short``, for ``need``, in words: ``the LFE5U-25F has 56 block RAMs, this configuration
    needs 83``.
    """
    needed = listed([f"about {s.need}" if s.about else str(s.need) for s in short])
    rough = f" (estimated to ±{need.rough:.0%})" if any(s.about for s in short) else ""
    return (f"the {device} has {listed([f'{s.have} {s.label}' for s in short])}, this "
            f"configuration needs {needed}{rough}")
