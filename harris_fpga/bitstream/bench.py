"""Benchmark: build every board at its defaults and print the measured resource and fmax table.

    python -m harris_fpga.bitstream.bench [--out DIR] [--board icebreaker|ulx3s ...]

Run from the repository root (the board files live in ``boards/``). Every figure comes from
the ``report.json`` the builds write; nothing is estimated.
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile

BOARDS = ("icebreaker", "ulx3s")


def _row(report):
    def share(key):
        used, avail = report[key]["used"], report[key]["available"]
        return f"{used} / {avail}"
    return (f"| {report['board']} | {report['device']} | {report['max_width']} | "
            f"{report['gaussian']} | {report['clock_mhz']:g} | {report['fmax_mhz']:.1f} | "
            f"{'yes' if report['timing_met'] else 'no'} | {share('luts')} | {share('ffs')} | "
            f"{share('brams')} | {share('dsps')} | {report['build_s']:.0f} |")


def main(argv=None):
    parser = argparse.ArgumentParser(prog="python -m harris_fpga.bitstream.bench",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--out", help="keep the builds here (default: a temporary directory)")
    parser.add_argument("--board", action="append", choices=BOARDS,
                        help="build only this board (repeatable)")
    args = parser.parse_args(argv)
    out = args.out or tempfile.mkdtemp(prefix="harris-builds-")
    rows = []
    for board in args.board or BOARDS:
        target = os.path.join(out, board)
        result = subprocess.run([sys.executable, os.path.join("boards", f"{board}.py"),
                                 "--out", target])
        if result.returncode != 0:
            print(f"{board}: build failed (exit {result.returncode})", file=sys.stderr)
            continue
        with open(os.path.join(target, "report.json")) as f:
            rows.append(_row(json.load(f)))
    print("| board | device | max width | gaussian | clock MHz | fmax MHz | timing met | "
          "LUTs | FFs | BRAMs | DSPs | build s |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    print("\n".join(rows))
    return 0 if len(rows) == len(args.board or BOARDS) else 1


if __name__ == "__main__":
    sys.exit(main())
