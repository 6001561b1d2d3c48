"""Amaranth's simulator on the main command's own design: the rate its engine choice assumes.

``python -m harris_fpga.sim`` estimates a pysim run from a rate in cycles per second
(:data:`harris_fpga.sim.choice.PYSIM_CYCLES_PER_S`) and the speed-up of the plain design
without the front-end units (grid selection, sub-pixel and budget). Both are measured here on
a full-width band across the centre of the bundled photo, for the design the command builds
for that photo with no options and for the plain design, taking turns, the median of a few
runs each. A run's seconds cover the whole call, elaboration included, as the command's do;
its CPU seconds, taken beside its wall seconds, give the rate of an idle machine even on a
busy one, the simulator using one core.

``python -m harris_fpga.bench.pysim_rate`` runs this section alone and prints its table.
"""

import os
import statistics
import sys
import time
from dataclasses import replace

import numpy as np

from ..cli_parser import OneLineParser
from ..config import FRONT_END, HarrisConfig
from ..image import default_image_path, load_gray
from ..model import harris_sequence, primed_threshold
from ..photos import centre_crop

__all__ = ["BAND_ROWS", "band_designs", "measure_pysim_rate", "table"]

#: Rows of the band: 320×12, 3,840 pixels, so that three runs of both designs take a couple
#: of minutes of CPU time, not more (the page gives each run's seconds).
BAND_ROWS = 12


def band_designs(gray):
    """The main command's default design for the photo, and the plain one, at one threshold.

    The threshold is the one the command primes the budget with on the whole photo, so that
    the band emits the corners it would in that run, and the plain design as many.
    """
    front = replace(FRONT_END, max_width=gray.shape[1])
    front = front.at(threshold=primed_threshold(gray, front))
    plain = HarrisConfig(max_width=front.max_width, gaussian=front.gaussian,
                         threshold=front.threshold)
    return {"front_end": front, "plain": plain}


def measure_pysim_rate(log, *, rows=BAND_ROWS, width=None, repeats=3):
    """Time pysim on the photo's central band with both designs.

    Each run's CPU seconds are taken beside its wall seconds: pysim runs on one core, so on
    an idle machine the two agree, and on a busy one the CPU seconds still give the rate the
    machine would have idle, which is what the engine choice assumes.

    Parameters
    ----------
    log : callable(str)
    rows : int
        Height of the band.
    width : int or None
        Width of the band (None: the photo's).
    repeats : int
        Rounds of one run of each design, in turn.

    Returns
    -------
    dict
        ``photo``, ``photo_size`` and ``band`` (width, height), ``repeats``,
        ``load_average`` (1-minute, at the start); for ``front_end`` and ``plain``:
        ``wall_s`` and ``cpu_s`` (every run's), ``median_wall_s``, ``median_cpu_s``,
        ``pixels``, ``cycles``, ``cycles_per_s`` and ``cycles_per_cpu_s`` (over the medians),
        ``bit_exact`` (its corners are the golden model's) and ``config``;
        ``front_end_slowdown`` (the plain design's cycles per CPU second over the front end's)
        and ``photo_minutes`` (the whole photo at the front end's cycles per CPU second, one
        cycle a pixel).
    """
    from ..sim.pysim import run_pysim

    path = default_image_path()
    gray = load_gray(path)
    crop = centre_crop(gray, width or gray.shape[1], rows)
    designs = band_designs(gray)
    expected = {name: harris_sequence([(crop, config)])[0]["corners"]
                for name, config in designs.items()}
    out = dict(photo=path.name, photo_size=[gray.shape[1], gray.shape[0]],
               band=[crop.shape[1], crop.shape[0]], repeats=repeats,
               load_average=os.getloadavg()[0])
    log(f"pysim rate: the main command's design and the plain one on a {crop.shape[1]}×"
        f"{crop.shape[0]} band of {path.name}, {repeats} rounds")
    runs = {name: dict(wall_s=[], cpu_s=[]) for name in designs}
    results = {}
    for _ in range(repeats):
        # In turn, so that a change in the machine's load weighs on both designs alike.
        for name, config in designs.items():
            wall, cpu = time.perf_counter(), time.process_time()
            results[name] = run_pysim(crop, config)
            runs[name]["cpu_s"].append(time.process_time() - cpu)
            runs[name]["wall_s"].append(time.perf_counter() - wall)
    for name, result in results.items():
        wall, cpu = (statistics.median(runs[name][k]) for k in ("wall_s", "cpu_s"))
        out[name] = dict(**runs[name], median_wall_s=wall, median_cpu_s=cpu,
                         pixels=crop.size, cycles=int(result.cycles),
                         cycles_per_s=result.cycles / wall,
                         cycles_per_cpu_s=result.cycles / cpu,
                         bit_exact=bool(np.array_equal(result.corners, expected[name])),
                         config=designs[name].to_json())
    rate = out["front_end"]["cycles_per_cpu_s"]
    out["front_end_slowdown"] = out["plain"]["cycles_per_cpu_s"] / rate
    out["photo_minutes"] = gray.size / rate / 60
    return out


def table(figures):
    """The figures as Markdown: the two designs side by side, then the ratio."""
    w, h = figures["band"]
    cfg = figures["front_end"]["config"]
    rows = ["| Design | CPU (s) | Wall (s) | Cycles | Cycles per CPU second | Cycles/s | "
            "Bit-exact |", "|---|---|---|---|---|---|---|"]
    for key, name in (("front_end", "the main command's default: grid selection, sub-pixel, "
                                    "budget"),
                      ("plain", "plain: none of them")):
        r = figures[key]
        rows.append(f"| {name} | {', '.join(f'{s:.1f}' for s in r['cpu_s'])} | "
                    f"{', '.join(f'{s:.1f}' for s in r['wall_s'])} | {r['cycles']:,} | "
                    f"**{r['cycles_per_cpu_s']:,.0f}** | {r['cycles_per_s']:,.0f} | "
                    f"{'yes' if r['bit_exact'] else '**no**'} |")
    pw, ph = figures["photo_size"]
    return (f"A {w}×{h} band across the centre of `{figures['photo']}`, "
            f"{cfg['max_width']}-pixel line buffers, {cfg['gaussian']}×{cfg['gaussian']} "
            f"window, threshold {cfg['threshold']:,}; {figures['repeats']} runs of each in "
            f"turn, rates over the medians; load average {figures['load_average']:.1f} at the "
            f"start.\n\n" + "\n".join(rows)
            + f"\n\nThe plain design simulates {figures['front_end_slowdown']:.2f}× the cycles "
              f"per CPU second of the main command's; at the latter's rate the whole {pw}×{ph} "
              f"photo takes about {figures['photo_minutes']:.1f} min.\n")


def main(argv=None):
    parser = OneLineParser(prog="python -m harris_fpga.bench.pysim_rate",
                           description=__doc__.splitlines()[0])
    parser.parse_args(argv)
    started = time.perf_counter()

    def log(message):
        print(f"[pysim rate {time.perf_counter() - started:6.1f} s] {message}",
              file=sys.stderr, flush=True)

    figures = measure_pysim_rate(log)
    print(table(figures), end="")
    return 0 if figures["front_end"]["bit_exact"] and figures["plain"]["bit_exact"] else 1


if __name__ == "__main__":
    sys.exit(main())
