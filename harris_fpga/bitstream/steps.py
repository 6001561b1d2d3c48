"""Running an Amaranth build plan one tool at a time, saying what runs and for how long.

Amaranth's own ``execute_local`` runs the whole build script in one go, which leaves a user
looking at minutes of silence. The plan also carries its commands as JSON
(``build_<name>.json``, the same commands as the shell script); running them here lets each
step (synthesis, place and route, packing) be announced, timed, and reported while it runs.
"""

import json
import os
import shutil
import subprocess
import time

from amaranth.build.run import LocalBuildProducts

__all__ = ["STEP_NAMES", "PNR_OUTPUTS", "run_plan"]

#: Tool → what the step does, for the progress lines and the report.
STEP_NAMES = {
    "yosys": "synthesis",
    "nextpnr-ice40": "place and route",
    "nextpnr-ecp5": "place and route",
    "icepack": "pack",
    "ecppack": "pack",
}

#: nextpnr options naming the files a placement writes, kept from the best of a seed sweep.
PNR_OUTPUTS = ("--asc", "--textcfg", "--log", "--report")

#: Seconds between "still running" lines during a long step.
HEARTBEAT_S = 30


def _tool_command(tool):
    """The command Amaranth would run for ``tool``: its environment variable, else its name."""
    return os.environ.get(tool.upper().replace("-", "_").replace("+", "X"), tool)


def _run(root, command, step, log):
    """Run one tool in ``root``, with a progress line every :data:`HEARTBEAT_S`; its seconds."""
    start = time.perf_counter()
    with subprocess.Popen(command, cwd=root) as process:
        try:
            while True:
                try:
                    process.wait(timeout=HEARTBEAT_S)
                    break
                except subprocess.TimeoutExpired:
                    log(f"      {step}: {time.perf_counter() - start:.0f} s")
        except BaseException:
            process.kill()
            raise
    elapsed = time.perf_counter() - start
    if process.returncode != 0:
        raise subprocess.CalledProcessError(process.returncode, command)
    log(f"      {step} done in {elapsed:.0f} s")
    return elapsed


def _place(root, command, step, seeds, judge, log):
    """Place and route with each seed in turn until ``judge`` says timing is met.

    The files of the best placement (the highest fmax) are the ones left in ``root``, so a
    sweep that never meets timing still ends with its best bitstream and its own report; each
    placement's log is also kept under its seed.
    """
    files = {arg: os.path.join(root, command[n + 1]) for n, arg in enumerate(command)
             if arg in PNR_OUTPUTS}
    outputs = list(files.values())
    attempts = []
    best = None
    for n, seed in enumerate(seeds):
        elapsed = _run(root, [*command, "--seed", str(seed)], step, log)
        # Each placement's log stays, as ``top.seed3.tim``: what stopped each seed.
        if "--log" in files:
            stem, ext = os.path.splitext(files["--log"])
            shutil.copyfile(files["--log"], f"{stem}.seed{seed}{ext}")
        met, fmax = judge()
        attempts.append(dict(seed=seed, fmax_mhz=fmax, met=met, seconds=round(elapsed, 1)))
        if best is None or (fmax or 0) > (attempts[best]["fmax_mhz"] or 0):
            best = n
            if not met and n < len(seeds) - 1:
                for path in outputs:
                    shutil.copyfile(path, path + ".best")
        if met:
            break
        log(f"      seed {seed}: {fmax} MHz, timing not met"
            + (f"; next seed {seeds[n + 1]}" if n < len(seeds) - 1 else ""))
    if best != len(attempts) - 1:
        log(f"      keeping seed {attempts[best]['seed']}, the fastest")
        for path in outputs:
            os.replace(path + ".best", path)
    for path in outputs:
        if os.path.exists(path + ".best"):
            os.unlink(path + ".best")
    return attempts


def run_plan(plan, build_dir, *, log=print, seeds=(1,), judge=None):
    """Extract ``plan`` into ``build_dir`` and run its commands in order.

    Parameters
    ----------
    plan : amaranth.build.BuildPlan
    build_dir : str
    log : callable
        Receives one line of progress at a time.
    seeds : sequence of int
        nextpnr's placement seeds, tried in turn until ``judge`` says timing is met. Placement
        is deterministic for a netlist and a seed, and which seeds meet timing is not
        predictable, so a sweep is how a full device closes timing.
    judge : callable or None
        ``judge() -> (met, fmax_mhz)`` after each place and route, from the files it wrote;
        None takes the first seed.

    Returns
    -------
    (LocalBuildProducts, dict[str, float], list[dict])
        The build products; the seconds each step took, by step name; and each placement
        tried, in order: its ``seed``, ``fmax_mhz``, ``met`` and ``seconds``.

    Raises
    ------
    subprocess.CalledProcessError
        If a tool fails; ``cmd`` is the failing command.
    """
    if not seeds or not all(isinstance(s, int) and not isinstance(s, bool) for s in seeds):
        raise ValueError(f"Seeds must be a non-empty sequence of integers, not {seeds!r}")
    root = plan.extract(build_dir)
    with open(os.path.join(root, f"{plan.script}.json")) as f:
        commands = json.load(f)["commands"]
    seconds = {}
    placements = []
    for index, (tool, *args) in enumerate(commands, start=1):
        step = STEP_NAMES.get(tool, tool)
        command = [_tool_command(tool), *args]
        log(f"[{index}/{len(commands)}] {step}: {os.path.basename(command[0])}")
        if tool.startswith("nextpnr"):
            placements = _place(root, command, step, seeds[:1] if judge is None else seeds,
                                judge or (lambda: (True, None)), log)
            elapsed = sum(p["seconds"] for p in placements)
        else:
            elapsed = _run(root, command, step, log)
        seconds[step] = round(seconds.get(step, 0) + elapsed, 1)
    return LocalBuildProducts(str(root)), seconds, placements
