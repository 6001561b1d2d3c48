"""Cells by unit: where the iCEBreaker's logic cells, flip-flops, block RAMs and DSPs go.

The board's UART top (:class:`~harris_fpga.serial.top.SerialDetector`, as the board file builds
it with its defaults) is synthesised with the board's ``synth_*`` options and ``-noflatten``,
which keeps every Amaranth submodule a module of its own; a unit's cells are those of its
module and of the modules below it. Kept apart, the units cannot be optimised across their
boundaries, so the totals run a little above a board build's, whose report has the real ones.
It is Yosys's count before placement: nextpnr packs a LUT, a carry and a flip-flop into one
logic cell. The UP5K is the board whose cells run short. The ULX3S is not measured: Yosys
0.71's ``synth_ecp5 -noflatten`` exits with status 1, and no message, in its ABC step on the
ULX3S's UART top, with ``-noabc9`` too, and on its detector alone.

``python -m harris_fpga.bench.units`` runs this section alone and prints its table.
"""

import json
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from ..bitstream import platform_family
from ..bitstream.gatelevel import synthesize_netlist
from ..boards import board_design
from ..cli_parser import OneLineParser
from .boards import log_cause

__all__ = ["CELL_KINDS", "unit_cells", "measure_units", "table"]

#: Family → column → the prefixes of the cell types counted in it; a carry is a carry chain's
#: link beside a LUT.
CELL_KINDS = {
    "ice40": {"luts": ("SB_LUT4",), "carry": ("SB_CARRY",), "ffs": ("SB_DFF",),
              "brams": ("SB_RAM40_4K",), "dsps": ("SB_MAC16",)},
}


_HEADINGS = {"luts": "LUTs", "carry": "Carry", "ffs": "FFs", "brams": "Block RAMs",
             "dsps": "DSPs"}


def _unit(module):
    """The unit path of a module name, less the top's name and Yosys's uniquifying suffixes:
    ``netlist.detector.threshold$88`` is ``detector.threshold``.
    """
    return ".".join(re.sub(r"\$\d+$", "", part) for part in module.split(".")[1:])


def unit_cells(netlist_json, family, *, expand=("detector", "detector.square")):
    """Cells by unit, from a netlist synthesised with ``-noflatten``.

    Parameters
    ----------
    netlist_json : path-like
        Yosys's JSON, whose top module is ``netlist``.
    family : str
        A key of :data:`CELL_KINDS`.
    expand : sequence of str
        The units are the top's submodules, less these, which are split into theirs (the
        expanded unit's own cells, its glue, keep its name); a unit's cells include those of
        every module below it. By default the detector's units, and each of its squares.

    Returns
    -------
    dict
        Unit path → column → cells (the columns of :data:`CELL_KINDS`), in order of path; the
        top's own cells are under ``""`` and the whole design's under ``"total"``, last.
    """
    kinds = CELL_KINDS[family]
    modules = json.loads(Path(netlist_json).read_text())["modules"]
    units = {}
    for name, module in modules.items():
        if name != "netlist" and not name.startswith("netlist."):
            continue                             # a cell library's module
        path = _unit(name).split(".")
        depth = 1
        while depth < len(path) and ".".join(path[:depth]) in expand:
            depth += 1
        unit = ".".join(path[:depth])
        counts = units.setdefault(unit, dict.fromkeys(kinds, 0))
        for cell in module["cells"].values():
            for kind, prefixes in kinds.items():
                if cell["type"].startswith(prefixes):
                    counts[kind] += 1
    units = dict(sorted(units.items()))
    units["total"] = {kind: sum(c[kind] for c in units.values()) for kind in kinds}
    return units


def measure_units(log, *, boards=("icebreaker",)):
    """Synthesise each board's UART top keeping its hierarchy, and count its cells by unit.

    Returns
    -------
    list of dict
        Per board: ``board``, ``family``, ``synth_opts``, ``synth_s`` and ``units`` (see
        :func:`unit_cells`), or ``board`` and ``error`` when Yosys fails on it.
    """
    out = []
    for board in boards:
        platform, link, synth_opts = board_design(board)
        family = platform_family(platform)
        opts = [*synth_opts, "-noflatten"]
        log(f"units: synthesising {board}'s UART top with {' '.join(opts)}")
        with tempfile.TemporaryDirectory(prefix="harris-bench-units-") as work:
            started = time.perf_counter()
            try:
                synthesize_netlist(link, platform=platform, synth_opts=opts, out_dir=work)
            except subprocess.CalledProcessError:
                out.append(dict(board=board,
                                error=f"Yosys failed: {log_cause(Path(work) / 'yosys.log')}"))
                continue
            out.append(dict(board=board, family=family, synth_opts=opts,
                            synth_s=time.perf_counter() - started,
                            units=unit_cells(Path(work) / "netlist.json", family)))
    return out


def table(figures):
    """The boards' units as Markdown, one table a board."""
    parts = []
    for board in figures:
        if "error" in board:
            parts.append(f"**{board['board']}**: {board['error']}")
            continue
        kinds = list(CELL_KINDS[board["family"]])
        rows = [f"**{board['board']}** (`synth_{board['family']} "
                f"{' '.join(board['synth_opts'])}`, {board['synth_s']:.0f} s)", "",
                "| Unit | " + " | ".join(_HEADINGS[k] for k in kinds) + " |",
                "|---|" + "---|" * len(kinds)]
        for unit, counts in board["units"].items():
            name = {"": "(top)", "total": "**total**"}.get(unit, f"`{unit}`")
            rows.append(f"| {name} | " + " | ".join(f"{counts[k]:,}" for k in kinds) + " |")
        parts.append("\n".join(rows))
    return "\n\n".join(parts)


def main(argv=None):
    parser = OneLineParser(prog="python -m harris_fpga.bench.units",
                           description=__doc__.splitlines()[0])
    parser.parse_args(argv)
    figures = measure_units(lambda message: print(message, file=sys.stderr, flush=True))
    print(table(figures))
    return 1 if any("error" in board for board in figures) else 0


if __name__ == "__main__":
    sys.exit(main())
