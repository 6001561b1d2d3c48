"""Cells by unit: the grouping of a hierarchical netlist, and the iCEBreaker's real one."""

import json

import pytest

from harris_fpga.bench.units import measure_units, table, unit_cells


def _module(*types):
    return {"cells": {f"c{i}": {"type": t} for i, t in enumerate(types)}}


def test_cells_group_into_units(tmp_path):
    modules = {
        "netlist": _module("SB_LUT4"),
        "netlist.parser": _module("SB_LUT4", "SB_DFFE", "SB_CARRY"),
        "netlist.parser.crc$76": _module("SB_LUT4", "SB_DFF"),      # counts in the parser
        "netlist.detector": _module("SB_DFFESR"),                   # the detector's glue
        "netlist.detector.square": _module("SB_RAM40_4K", "netlist.detector.square.ixx0"),
        "netlist.detector.square.ixx0": _module("SB_MAC16", "SB_LUT4"),
        "netlist.detector.threshold$88": _module("SB_LUT4", "SB_LUT4"),
        "SB_LUT4": _module("$specify2"),                            # a cell library's
    }
    path = tmp_path / "netlist.json"
    path.write_text(json.dumps({"modules": modules}))
    units = unit_cells(path, "ice40", expand=("detector",))
    zero = dict(luts=0, carry=0, ffs=0, brams=0, dsps=0)
    assert units == {
        "": zero | dict(luts=1),
        "detector": zero | dict(ffs=1),
        "detector.square": zero | dict(luts=1, brams=1, dsps=1),
        "detector.threshold": zero | dict(luts=2),
        "parser": zero | dict(luts=2, carry=1, ffs=2),
        "total": dict(luts=6, carry=1, ffs=3, brams=1, dsps=1),
    }
    assert list(units)[-1] == "total"


@pytest.mark.slow(minutes=1)
def test_icebreaker_units_hold_the_whole_board():
    # The board uses every block RAM and DSP the UP5K has; each belongs to some unit.
    (board,) = measure_units(lambda message: None, boards=("icebreaker",))
    units = board["units"]
    total = units.pop("total")
    assert (total["brams"], total["dsps"]) == (30, 8)
    assert {kind: sum(u[kind] for u in units.values()) for kind in total} == total
    squares = {unit: cells for unit, cells in units.items() if unit.startswith("detector.square.")}
    # Nine squares: four in logic with their tables in three block RAMs each, five in DSPs.
    assert sorted((c["brams"], c["dsps"]) for c in squares.values()) == [(0, 1)] * 5 + [(3, 0)] * 4
    assert sum(c["dsps"] for c in squares.values()) + units["detector.harris"]["dsps"] == 8
    assert {"parser", "serializer", "rx", "tx", "detector.gaussian", "detector.nms"} <= set(units)
    assert "| `detector.gaussian` |" in table([board])
