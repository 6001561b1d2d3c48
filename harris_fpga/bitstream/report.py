"""Reading nextpnr's results into the figures of a board's ``report.json``.

nextpnr writes a JSON report (``--report``) with the utilisation of every cell type, the
achieved and constrained frequency of every clock, and each clock's critical path, hop by hop.
The cell names differ per family, so each family has a table mapping them to LUTs, flip-flops,
block RAMs and DSPs. On the iCE40 a logic cell holds a LUT and a flip-flop, and the report only
counts cells; nextpnr's log splits them ("LCs used as LUT4 only" …), so LUTs and flip-flops
come from there.

The critical path is reported in the design's own names: a path starts at the register whose
output net is its first routed net (Amaranth's signal name, with the Python line that made
it), and ends at the cell whose input it reaches, named after the register or memory that
cell holds, with the kind of input (data, clock enable, reset, address …).
"""

import json
import os
import re

from ..wire import CORNER, HEADER

__all__ = ["FAMILY_CELLS", "DSP_TIMING", "UART_FRAMES", "parse_nextpnr", "critical_path",
           "uart_figures", "placement_text", "format_summary"]

#: Family → resource → nextpnr cell type.
FAMILY_CELLS = {
    "ice40": {"luts": "ICESTORM_LC", "ffs": "ICESTORM_LC", "brams": "ICESTORM_RAM",
              "dsps": "ICESTORM_DSP"},
    "ecp5": {"luts": "TRELLIS_COMB", "ffs": "TRELLIS_FF", "brams": "DP16KD",
             "dsps": "MULT18X18D"},
}

#: Family → how nextpnr times the DSP multipliers, for the report. Whether every multiplier is
#: registered inside its block is read from the netlist (:mod:`.netlist`).
DSP_TIMING = {
    "ice40": "nextpnr-ice40 has no delay data for the SB_MAC16: it times each DSP port as a "
             "register (100 ps setup and clock-to-out) whatever the block's configuration. "
             "With the operands and the product registered inside every block, the multiply "
             "runs between two registers of the block, where nextpnr does not look: it is "
             "bounded by the block's rated speed, not by this fmax.",
    "ecp5": "nextpnr-ecp5 times the MULT18X18D from Lattice's delay tables for its register "
            "mode. With the operands and the product registered inside every block, the paths "
            "into and out of the block are timed, and the multiply between its registers is "
            "bounded by the block's rated speed.",
}

#: Frame sizes whose UART transfer time the report gives.
UART_FRAMES = ((320, 240), (640, 480), (800, 600), (1920, 1080))

_ICE40_PACKING = re.compile(r"(\d+)\s+LCs used as (LUT4 only|LUT4 and DFF|DFF only)")


def _ice40_split(log_text):
    """(luts, ffs) from the iCE40 packer's log lines, or None if absent."""
    counts = {kind: int(n) for n, kind in _ICE40_PACKING.findall(log_text)}
    if not counts:
        return None
    both = counts.get("LUT4 and DFF", 0)
    return counts.get("LUT4 only", 0) + both, counts.get("DFF only", 0) + both


def parse_nextpnr(report_path, log_path, *, family):
    """Resources and timing of one place-and-route run.

    Parameters
    ----------
    report_path : str
        nextpnr's ``--report`` JSON.
    log_path : str
        nextpnr's log.
    family : str
        ``"ice40"`` or ``"ecp5"``.

    Returns
    -------
    dict
        ``luts``, ``ffs``, ``brams``, ``dsps`` as ``{used, available}``; ``fmax_mhz`` (the
        slowest clock's achieved frequency) and ``constraint_mhz``; ``clocks`` with each clock.
    """
    with open(report_path) as f:
        report = json.load(f)
    util = report["utilization"]
    resources = {}
    for key, cell in FAMILY_CELLS[family].items():
        entry = util.get(cell, {"used": 0, "available": 0})
        resources[key] = {"used": int(entry["used"]), "available": int(entry["available"])}
    if family == "ice40":
        with open(log_path) as f:
            split = _ice40_split(f.read())
        if split is not None:
            resources["luts"]["used"], resources["ffs"]["used"] = split
    clocks = {name: {"achieved_mhz": round(float(v["achieved"]), 2),
                     "constraint_mhz": round(float(v["constraint"]), 2)}
              for name, v in report.get("fmax", {}).items()}
    if clocks:
        name, slowest = min(clocks.items(),
                            key=lambda kv: kv[1]["achieved_mhz"] / kv[1]["constraint_mhz"])
        fmax, constraint = slowest["achieved_mhz"], slowest["constraint_mhz"]
        path = critical_path(report, name)
    else:
        fmax = constraint = path = None
    return dict(resources, fmax_mhz=fmax, constraint_mhz=constraint, clocks=clocks,
                critical_path=path)


#: Suffixes Yosys and nextpnr add to a cell's name, after the design's own name.
_CELL_SUFFIX = re.compile(r"(_SB_|_TRELLIS_|_DFFLC|_LC$|_RAM$|_DSP$|_LUT4_|_CCU2C_|_PFUMX_|"
                          r"_L6MUX21_|_MULT18X18D|_DP16KD|_PDPW16KD|\$).*")

#: Cell input port → what it is, for the end of a path (iCE40 and ECP5 names).
_PORT_KINDS = {"CEN": "clock enable", "CE": "clock enable", "SR": "reset", "LSR": "reset",
               "WCLKE": "write enable", "WE": "write enable", "RCLKE": "read enable"}


def _design_name(cell):
    return _CELL_SUFFIX.sub("", cell) or cell


def _port_kind(port):
    if port in _PORT_KINDS:
        return _PORT_KINDS[port]
    for prefix, kind in (("RADDR", "read address"), ("WADDR", "write address"),
                         ("WDATA", "write data"), ("MASK", "write mask"), ("AD", "address"),
                         ("DI", "data"), ("A", "operand"), ("B", "operand")):
        if port.startswith(prefix) and port[len(prefix):].isdigit():
            return kind
    return "data"


#: The checkout: source lines inside it are the design's own.
_ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def _python_sources(segment):
    """The lines of the design's Python files (``path.py:line``, relative to the checkout)
    that a routed net came from.
    """
    found = []
    for source in segment.get("sources", []):
        path, _, line = source.rpartition(":")
        if (path.endswith(".py") and os.path.isabs(path)
                and os.path.commonpath([_ROOT, path]) == _ROOT):
            found.append(f"{os.path.relpath(path, _ROOT)}:{line}")
    return found


def critical_path(report, clock):
    """The critical path of ``clock`` from a nextpnr ``--report`` dict, in design names.

    Returns
    -------
    dict or None
        ``from`` (the start register's output net) and ``from_source``; ``to`` (the end cell,
        named after the register or memory it holds), ``to_input`` (the kind of input) and
        ``to_source`` (None when the last net is the toolchain's own); ``delay_ns``, of which
        ``logic_ns`` and ``routing_ns`` (register clock-to-out and setup count as logic);
        ``logic_levels`` (cells passed through, carry
        chains counted once); ``through`` (the nets on the way that the design named, in
        order). None if the report has no path within that clock.
    """
    for entry in report.get("critical_paths", []):
        if entry["from"] == entry["to"] == f"posedge {clock}":
            break
    else:
        return None
    path = entry["path"]
    routed = [s for s in path if s["type"] == "routing"]
    if not routed:
        return None
    end = path[-1]["to"]
    named = []
    for segment in routed[1:]:
        net = segment["net"]
        if _design_name(net) == net and "$" not in net and net not in named:
            named.append(net)
    logic = [s for s in path if s["type"] == "logic"]
    levels = sum(1 for s in logic if not s["from"]["port"].startswith("CIN")
                 and s["from"]["port"] != "FCI")
    delay = sum(s["delay"] for s in path)
    routing = sum(s["delay"] for s in routed)
    first, last = _python_sources(routed[0]), _python_sources(routed[-1])
    return {
        "from": routed[0]["net"],
        "from_source": first[0] if first else None,
        "to": _design_name(end["cell"]),
        "to_input": _port_kind(end["port"]),
        "to_source": last[0] if last and len(routed) > 1 else None,
        "delay_ns": round(delay, 2),
        "logic_ns": round(delay - routing, 2),
        "routing_ns": round(routing, 2),
        "logic_levels": levels,
        "through": named,
    }


def uart_figures(baud, max_width):
    """How long the UART link takes to carry a frame, beside the core's own frame rate.

    The link is 8N1 (10 bit times per byte) and full duplex: a frame's header and pixels go
    to the board while the previous frame's records come back, so frames follow each other at
    the rate of the longer direction. The host-to-board direction (the pixels) is the longer
    one unless a frame has more corners than a ninth of its pixels.

    Returns
    -------
    dict
        ``baud``; ``frames``: for each of :data:`UART_FRAMES` that fits ``max_width``, its
        ``width``, ``height``, ``seconds`` (header and pixels) and ``fps``;
        ``corner_record_us`` (one ``C`` record back to the host).
    """
    byte_s = 10 / baud
    frames = [dict(width=w, height=h, seconds=round((HEADER.size + w * h) * byte_s, 4),
                   fps=round(1 / ((HEADER.size + w * h) * byte_s), 3))
              for w, h in UART_FRAMES if w <= max_width]
    return dict(baud=baud, frames=frames,
                corner_record_us=round(CORNER.size * byte_s * 1e6, 2))


def _path_line(path):
    if path is None:
        return "  critical path: none reported"
    return (f"  critical path {path['delay_ns']:.1f} ns ({path['logic_levels']} logic levels, "
            f"{path['routing_ns']:.1f} ns of routing): {path['from']} -> {path['to']} "
            f"({path['to_input']})")


def placement_text(placement):
    """One placement in one line: its seed, fmax and critical path."""
    path = placement.get("critical_path")
    where = (f"{path['delay_ns']:.2f} ns, {path['logic_levels']} logic levels: {path['from']} -> "
             f"{path['to']} ({path['to_input']})" if path else "no critical path reported")
    return (f"seed {placement['seed']}: {placement['fmax_mhz']} MHz"
            f"{' (met)' if placement['met'] else ''}, {where}")


def _placement_line(placements):
    tried = ", ".join(f"seed {p['seed']} {p['fmax_mhz']:.2f} MHz"
                      + (" (met)" if p["met"] else "") for p in placements)
    return f"  placement {len(placements)} tried: {tried}" if placements else "  placement: none"


def format_summary(report):
    """One screen of text from a board's report dict."""
    config = report["config"]
    lines = [
        f"{report['board']} ({report['device']}): max_width {config['max_width']}, "
        f"gaussian {config['gaussian']}, UART {report['baud']} baud",
        f"  front end: " + (", ".join(
            ([f"{config['cell']} px cells of {config['per_cell']}"] if config["cell"] else [])
            + (["sub-pixel"] if config["subpixel"] else [])
            + (["budget"] if config["budget_unit"] else [])) or "every local maximum"),
        f"  clock   {report['clock_mhz']:.2f} MHz target, {report['fmax_mhz']:.2f} MHz reached "
        f"-> timing {'met' if report['timing_met'] else 'FAILED'}",
        _path_line(report.get("critical_path")),
        _placement_line(report.get("placements", [])),
    ]
    if report.get("sweep"):
        lines += [f"    {placement_text(p)}" for p in report["placements"]]
    for key, label in (("luts", "LUTs"), ("ffs", "FFs"), ("brams", "BRAMs"), ("dsps", "DSPs")):
        used, avail = report[key]["used"], report[key]["available"]
        share = f"{100 * used / avail:5.1f} %" if avail else "   -"
        lines.append(f"  {label:<7} {used:>6} / {avail:<6} {share}")
    unregistered = report.get("unregistered_dsps", {})
    total = report["dsps"]["used"]
    if unregistered:
        lines.append(f"  DSPs NOT registered inside the block: {len(unregistered)} of {total} "
                     f"(their multiply is missing from the fmax): {', '.join(unregistered)}")
    elif total:
        lines.append(f"  DSPs: all {total} registered inside the block (netlist checked)")
    uart = report.get("uart")
    if uart and uart["frames"]:
        shown = "; ".join(f"{f['width']}×{f['height']} {f['seconds']:.3g} s ({f['fps']:.3g} fps)"
                          for f in uart["frames"])
        lines.append(f"  UART at {uart['baud']} baud carries a frame in: {shown}")
    steps = ", ".join(f"{name} {s:.0f} s" for name, s in report.get("steps_s", {}).items())
    lines.append(f"  bitstream {report['bitstream']}  ({report['build_s']:.0f} s: {steps})")
    return "\n".join(lines)
