"""Running an Amaranth build plan one tool at a time, saying what runs and for how long.

Amaranth's own ``execute_local`` runs the whole build script in one go, which leaves a user
looking at minutes of silence. The plan also carries its commands as JSON
(``build_<name>.json``, the same commands as the shell script); running them here lets each
step (synthesis, place and route, packing) be announced, timed, and reported while it runs.
Placement takes a list of seeds: tried in turn until one meets timing, or, as a sweep, all
placed at once from the one netlist, a process per seed on as many cores as it is given.
"""

import json
import os
import shutil
import subprocess
import time

from amaranth.build.run import LocalBuildProducts

from .report import placement_text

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

#: Seconds between looks at a sweep's nextpnr processes.
SWEEP_POLL_S = 0.2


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


def _seed_path(path, seed):
    """Where a placement with ``seed`` keeps its copy of ``path``: ``top.tim`` as
    ``top.seed3.tim``.
    """
    stem, ext = os.path.splitext(path)
    return f"{stem}.seed{seed}{ext}"


def _outputs(root, command):
    """nextpnr's option → the file it names, in ``root``, for the options of :data:`PNR_OUTPUTS`."""
    return {arg: os.path.join(root, command[n + 1]) for n, arg in enumerate(command)
            if arg in PNR_OUTPUTS}


def _attempt(seed, assess, files, seconds):
    """The record of one placement, from its files."""
    return dict(seed=seed, **assess(files.get("--report"), files.get("--log")),
                seconds=round(seconds, 1))


def _place(root, command, step, seeds, assess, log):
    """Place and route with each seed in turn until ``assess`` says timing is met.

    The files of the best placement (the highest fmax) are the ones left in ``root``, so a
    sweep that never meets timing still ends with its best bitstream and its own report; each
    placement's log is also kept under its seed.
    """
    files = _outputs(root, command)
    outputs = list(files.values())
    attempts = []
    best = None
    for n, seed in enumerate(seeds):
        elapsed = _run(root, [*command, "--seed", str(seed)], step, log)
        # Each placement's log stays, as ``top.seed3.tim``: what stopped each seed.
        if "--log" in files:
            shutil.copyfile(files["--log"], _seed_path(files["--log"], seed))
        attempts.append(_attempt(seed, assess, files, elapsed))
        met, fmax = attempts[-1]["met"], attempts[-1]["fmax_mhz"]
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


def _sweep(root, command, step, seeds, jobs, assess, log):
    """Place and route with every seed, ``jobs`` nextpnr processes at a time, each writing its
    files under its seed; the best placement's (the highest fmax) are then copied to the
    names the next steps read, and the others' bitstream files removed.
    """
    files = _outputs(root, command)
    per_seed = {seed: {arg: _seed_path(path, seed) for arg, path in files.items()}
                for seed in seeds}
    waiting, running, done = list(seeds), {}, {}
    started = beat = time.perf_counter()
    try:
        while waiting or running:
            while waiting and len(running) < jobs:
                seed = waiting.pop(0)
                argv = [*command, "--seed", str(seed)]
                for n, arg in enumerate(argv[:-1]):
                    if arg in files:
                        argv[n + 1] = os.path.relpath(per_seed[seed][arg], root)
                running[seed] = (subprocess.Popen(argv, cwd=root), time.perf_counter(), argv)
            time.sleep(SWEEP_POLL_S)
            for seed, (process, began, argv) in list(running.items()):
                if process.poll() is None:
                    continue
                del running[seed]
                if process.returncode != 0:
                    raise subprocess.CalledProcessError(process.returncode, argv)
                done[seed] = _attempt(seed, assess, per_seed[seed],
                                      time.perf_counter() - began)
                log("      " + placement_text(done[seed]))
            if time.perf_counter() - beat >= HEARTBEAT_S:
                beat = time.perf_counter()
                log(f"      {step}: {beat - started:.0f} s, {len(done)} of {len(seeds)} seeds "
                    f"placed" + (f", {', '.join(map(str, running))} running" if running else ""))
    finally:
        for process, _, _ in running.values():
            process.kill()
            process.wait()
    attempts = [done[seed] for seed in seeds]
    best = max(attempts, key=lambda a: a["fmax_mhz"] or 0)["seed"]
    log(f"      keeping seed {best}, the fastest")
    for arg, path in files.items():
        shutil.copyfile(per_seed[best][arg], path)
        if arg not in ("--log", "--report"):
            for seed in seeds:
                os.unlink(per_seed[seed][arg])
    return attempts


def run_plan(plan, build_dir, *, log=print, seeds=(1,), assess=None, jobs=None):
    """Extract ``plan`` into ``build_dir`` and run its commands in order.

    Parameters
    ----------
    plan : amaranth.build.BuildPlan
    build_dir : str
    log : callable
        Receives one line of progress at a time.
    seeds : sequence of int
        nextpnr's placement seeds, tried in turn until ``assess`` says timing is met. Placement
        is deterministic for a netlist and a seed, and which seeds meet timing is not
        predictable, so a sweep is how a full device closes timing.
    assess : callable or None
        ``assess(report_path, log_path) -> dict`` after each place and route, from the files
        it wrote: ``met``, ``fmax_mhz`` and ``critical_path``. None takes the first seed.
    jobs : int or None
        Place every seed, this many at a time, rather than in turn until one meets timing.

    Returns
    -------
    (LocalBuildProducts, dict[str, float], list[dict])
        The build products; the seconds each step took, by step name (a parallel sweep's
        wall time); and each placement, in the order of ``seeds``: its ``seed``, ``met``,
        ``fmax_mhz``, ``critical_path`` and ``seconds``.

    Raises
    ------
    subprocess.CalledProcessError
        If a tool fails; ``cmd`` is the failing command.
    """
    if not seeds or not all(isinstance(s, int) and not isinstance(s, bool) for s in seeds):
        raise ValueError(f"Seeds must be a non-empty sequence of integers, not {seeds!r}")
    if jobs is not None and (assess is None or not isinstance(jobs, int) or jobs < 1):
        raise ValueError(f"A sweep needs an assessment and a positive number of jobs, "
                         f"not {jobs!r}")
    root = plan.extract(build_dir)
    with open(os.path.join(root, f"{plan.script}.json")) as f:
        commands = json.load(f)["commands"]
    seconds = {}
    placements = []
    for index, (tool, *args) in enumerate(commands, start=1):
        step = STEP_NAMES.get(tool, tool)
        command = [_tool_command(tool), *args]
        log(f"[{index}/{len(commands)}] {step}: {os.path.basename(command[0])}")
        started = time.perf_counter()
        if tool.startswith("nextpnr") and jobs is not None:
            placements = _sweep(root, command, step, seeds, jobs, assess, log)
        elif tool.startswith("nextpnr"):
            placements = _place(root, command, step, seeds[:1] if assess is None else seeds,
                                assess or _first_seed, log)
        else:
            _run(root, command, step, log)
        seconds[step] = round(seconds.get(step, 0) + time.perf_counter() - started, 1)
    return LocalBuildProducts(str(root)), seconds, placements


def _first_seed(report_path, log_path):
    """No assessment: the first placement is taken as it is."""
    return dict(met=True, fmax_mhz=None, critical_path=None)
