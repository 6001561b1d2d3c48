"""A phone photo through the main command, timed as a user runs it.

``python -m harris_fpga.sim PHOTO`` on a 12-megapixel (4000×3000) JPEG, three times, each as its
own process: with default options into an empty model cache (the first Verilator compile
included), with default options again (the model cached), and with ``--save-rrd`` (the
dashboard's logging). Each run's wall time and the peak memory of its process tree (summed
over the command, its forked reference and its tools, sampled every 50 ms) are measured from
outside; the split of the seconds comes from its ``report.json``.

The photo is made here, no network needed: scikit-image's astronaut upscaled with a Lanczos
filter, with sensor-like noise (a luma component and a weaker per-channel one) that gives it the
fine texture and the half a million local maxima of a real phone photo, saved as JPEG quality 90.

``python -m harris_fpga.bench.phone --out DIR`` runs it alone and prints the figures.
"""

import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from PIL import Image

from ..cli_parser import OneLineParser

__all__ = ["PHONE_SIZE", "phone_photo", "measure_phone"]

#: The photo's size: a 12-megapixel phone camera.
PHONE_SIZE = (4000, 3000)


def phone_photo(path, size=PHONE_SIZE, seed=1):
    """Write the test photo (a JPEG of ``size``) to ``path``."""
    import skimage.data
    rgb = Image.fromarray(skimage.data.astronaut()).resize(size, Image.Resampling.LANCZOS)
    pixels = np.asarray(rgb, dtype=np.float32)
    rng = np.random.default_rng(seed)
    pixels += rng.normal(0, 4, pixels.shape[:2])[..., None].astype(np.float32)
    pixels += rng.normal(0, 2, pixels.shape).astype(np.float32)
    Image.fromarray(np.clip(pixels, 0, 255).astype(np.uint8)).save(path, quality=90)


def _tree_rss(root):
    """Resident bytes of ``root`` and all its descendants."""
    children = {}
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            with open(f"/proc/{pid}/stat") as f:
                parent = int(f.read().rsplit(")", 1)[1].split()[1])
            children.setdefault(parent, []).append(int(pid))
        except (OSError, IndexError, ValueError):
            pass
    total, todo = 0, [root]
    while todo:
        pid = todo.pop()
        todo += children.get(pid, [])
        try:
            with open(f"/proc/{pid}/statm") as f:
                total += int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
        except OSError:
            pass
    return total


def _run_cli(args, env, log):
    """One run of the command: its wall time, peak tree memory, CPU seconds and output."""
    command = [sys.executable, "-m", "harris_fpga.sim", *map(str, args)]
    log("phone: " + " ".join(command[1:]))
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    started = time.perf_counter()
    proc = subprocess.Popen(command, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    peak = 0
    while proc.poll() is None:
        peak = max(peak, _tree_rss(proc.pid))
        time.sleep(0.05)
    wall = time.perf_counter() - started
    out, err = proc.communicate()
    if proc.returncode != 0:
        raise RuntimeError(f"the command failed ({proc.returncode}): {err.strip()[-500:]}")
    # The command waits for everything it starts, so its children's time is all of it.
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = sum(getattr(after, f) - getattr(before, f) for f in ("ru_utime", "ru_stime"))
    return wall, peak, cpu, out


def measure_phone(work, log, *, size=PHONE_SIZE):
    """Time the three runs on the photo, in the folder ``work``.

    Returns
    -------
    dict
        ``size``, ``load_average`` (1-minute, at the start), and for each of ``first``,
        ``cached`` and ``logged``: ``wall_s``, ``peak_rss_bytes``, ``cpu_s`` (user and system
        seconds of the command and all it started), ``load_average`` (at the run's start),
        ``backend``, ``bit_exact``,
        ``timings`` (from ``report.json``) and, for the first, ``build_phases`` (the
        compile's export, Verilator, run-time library wait and make, in seconds).
    """
    work = Path(work)
    image = work / "phone.jpg"
    phone_photo(image, size)
    cache = work / "cache"
    env = dict(os.environ, XDG_CACHE_HOME=str(cache))
    env.pop("DISPLAY", None)
    env.pop("WAYLAND_DISPLAY", None)
    out = dict(size=list(size), load_average=os.getloadavg()[0])
    runs = {"first": [], "cached": [], "logged": ["--save-rrd", work / "logged" / "run.rrd"]}
    for name, extra in runs.items():
        folder = work / name
        load = os.getloadavg()[0]
        wall, peak, cpu, stdout = _run_cli([image, "--out", folder, *extra], env, log)
        report = json.loads((folder / "report.json").read_text())
        out[name] = dict(wall_s=wall, peak_rss_bytes=peak, cpu_s=cpu, load_average=load,
                         backend=report["backend"],
                         bit_exact=report["bit_exact"], timings=report["timings"],
                         choice=next(line for line in stdout.splitlines()
                                     if line.startswith("backend:")))
        if name == "logged":
            out[name]["rrd_bytes"] = (folder / "run.rrd").stat().st_size
    phases = list((cache / "harris_fpga" / "verilator").glob("*/build_phases.json"))
    out["first"]["build_phases"] = json.loads(phases[0].read_text()) if phases else {}
    return out


def table(figures):
    """The figures as a Markdown table."""
    w, h = figures["size"]
    rows = ["| Run | Load average | Wall (s) | CPU (s) | Peak memory (GiB) | Compile (s) | "
            "Simulation (s) | of which decoding (s) | Dashboard logging (s) | After the run (s) |",
            "|---|---|---|---|---|---|---|---|---|---|"]
    for name, what in (("first", "default options, first run (compile included)"),
                       ("cached", "default options, model cached"),
                       ("logged", "--save-rrd (dashboard logged)")):
        run = figures[name]
        t = run["timings"]
        after = t.get("check_wait_s", 0) + t.get("reference_wait_s", 0)
        rows.append(f"| {what} | {run['load_average']:.1f} | {run['wall_s']:.1f} | "
                    f"{run['cpu_s']:.1f} | {run['peak_rss_bytes'] / 2 ** 30:.2f} | "
                    f"{t.get('compile_s', 0):.1f} | {t.get('run_s', 0):.1f} | "
                    f"{t.get('decode_s', 0):.1f} | {t.get('dashboard_s', 0):.1f} | "
                    f"{after:.1f} |")
    phases = ", ".join(f"{k} {v:.1f} s" for k, v in figures["first"]["build_phases"].items())
    return (f"{w}×{h} JPEG, `python -m harris_fpga.sim PHOTO`, load average "
            f"{figures['load_average']:.1f} at the start; {figures['first']['choice']}.\n\n"
            + "\n".join(rows) + (f"\n\nFirst compile: {phases}.\n" if phases else "\n"))


def main(argv=None):
    parser = OneLineParser(prog="python -m harris_fpga.bench.phone",
                           description=__doc__.splitlines()[0])
    parser.add_argument("--out", metavar="DIR", help="keep the runs here (default: a "
                        "temporary folder, deleted)")
    args = parser.parse_args(argv)
    started = time.perf_counter()

    def log(message):
        print(f"[phone {time.perf_counter() - started:6.1f} s] {message}", file=sys.stderr,
              flush=True)

    with tempfile.TemporaryDirectory(prefix="harris-phone-") as temp:
        work = Path(args.out or temp)
        work.mkdir(parents=True, exist_ok=True)
        figures = measure_phone(work, log)
        (work / "phone.json").write_text(json.dumps(figures, indent=2) + "\n")
    print(table(figures), end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
