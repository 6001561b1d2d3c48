"""The build plan's steps, with stand-in tools: the order, the timing and the seed sweeps."""

import json
import subprocess
import sys

import pytest
from amaranth.build.run import BuildPlan

from harris_fpga.bitstream.steps import run_plan

#: A stand-in for nextpnr: writes its seed into the files it is told to write, fails on
#: seed 99.
_PLACER = """
import sys
args = sys.argv[1:]
seed = args[args.index("--seed") + 1]
if seed == "99":
    sys.exit(3)
for flag in ("--asc", "--log"):
    with open(args[args.index(flag) + 1], "w") as f:
        f.write(seed)
"""

#: Stand-ins for the synthesiser and the packer: each appends its name to ``steps.txt``.
_STEP = """
import sys
with open("steps.txt", "a") as f:
    f.write(sys.argv[1] + "\\n")
"""


def _plan(tmp_path, monkeypatch):
    tools = tmp_path / "tools"
    tools.mkdir()
    for name, text in (("placer.py", _PLACER), ("step.py", _STEP)):
        (tools / name).write_text(f"#!{sys.executable}\n{text}")
        (tools / name).chmod(0o755)
    # The plan names each tool; its environment variable says which program runs it.
    monkeypatch.setenv("NEXTPNR_ICE40", str(tools / "placer.py"))
    plan = BuildPlan("build_top")
    plan.add_file("build_top.json", json.dumps({"commands": [
        ["yosys", "yosys"],
        ["nextpnr-ice40", "--log", "top.tim", "--asc", "top.asc"],
        ["icepack", "icepack"],
    ]}))
    monkeypatch.setenv("YOSYS", str(tools / "step.py"))
    monkeypatch.setenv("ICEPACK", str(tools / "step.py"))
    return plan


def _judge(fmax_by_seed, met_at):
    """An assessment of each placement from the seed its stand-in wrote into its log."""
    def assess(report, log):
        seed = int(open(log).read())
        return dict(met=fmax_by_seed[seed] >= met_at, fmax_mhz=fmax_by_seed[seed],
                    critical_path=None)
    return assess


def test_seeds_are_tried_until_timing_is_met(tmp_path, monkeypatch):
    build = tmp_path / "build"
    lines = []
    _, seconds, placements = run_plan(
        _plan(tmp_path, monkeypatch), str(build), log=lines.append, seeds=(5, 6, 7, 8),
        assess=_judge({5: 44.0, 6: 45.5, 7: 48.3, 8: 49.0}, 48.0))
    assert [(p["seed"], p["fmax_mhz"], p["met"]) for p in placements] == [
        (5, 44.0, False), (6, 45.5, False), (7, 48.3, True)]
    # The files left are the placement that met timing; the packer ran once, after it.
    assert (build / "top.asc").read_text() == (build / "top.tim").read_text() == "7"
    assert [(build / f"top.seed{s}.tim").read_text() for s in (5, 6, 7)] == ["5", "6", "7"]
    assert not (build / "top.seed8.tim").exists()
    assert (build / "steps.txt").read_text() == "yosys\nicepack\n"
    assert not list(build.glob("*.best"))
    assert list(seconds) == ["synthesis", "place and route", "pack"]
    assert seconds["place and route"] == pytest.approx(sum(p["seconds"] for p in placements),
                                                       abs=0.2)
    assert "      seed 5: 44.0 MHz, timing not met; next seed 6" in lines


def test_a_sweep_that_never_meets_timing_keeps_its_fastest_placement(tmp_path, monkeypatch):
    build = tmp_path / "build"
    lines = []
    _, _, placements = run_plan(
        _plan(tmp_path, monkeypatch), str(build), log=lines.append, seeds=(1, 2, 3),
        assess=_judge({1: 44.0, 2: 46.9, 3: 45.0}, 48.0))
    assert [p["met"] for p in placements] == [False, False, False]
    assert (build / "top.asc").read_text() == (build / "top.tim").read_text() == "2"
    assert not list(build.glob("*.best"))
    assert "      keeping seed 2, the fastest" in lines


def test_without_a_judge_the_first_seed_is_taken(tmp_path, monkeypatch):
    build = tmp_path / "build"
    _, _, placements = run_plan(_plan(tmp_path, monkeypatch), str(build), seeds=(4, 5),
                                log=lambda line: None)
    assert [p["seed"] for p in placements] == [4]
    assert (build / "top.asc").read_text() == "4"


def test_a_failing_placement_is_an_error(tmp_path, monkeypatch):
    with pytest.raises(subprocess.CalledProcessError) as caught:
        run_plan(_plan(tmp_path, monkeypatch), str(tmp_path / "build"), seeds=(99,),
                 log=lambda line: None, assess=_judge({99: 50.0}, 48.0))
    assert caught.value.returncode == 3 and "--seed" in caught.value.cmd


@pytest.mark.parametrize("seeds", [(), (1.5,), (True,), "12"])
def test_seeds_must_be_integers(tmp_path, seeds):
    with pytest.raises(ValueError, match="Seeds must be"):
        run_plan(BuildPlan("build_top"), str(tmp_path), seeds=seeds)


#: A stand-in for nextpnr in a sweep: marks itself running while it works, notes how many
#: placements ran beside it, and waits until ``BARRIER`` placements have started, which only
#: placements run at the same time reach (else it gives up and fails).
_SWEEP_PLACER = """
import os, sys, time
args = sys.argv[1:]
seed = args[args.index("--seed") + 1]
mark = f"running.{seed}"
open(mark, "w").close()
os.makedirs("started", exist_ok=True)
open(f"started/{seed}", "w").close()
with open(f"beside.{seed}", "w") as f:
    f.write(str(sum(name.startswith("running.") for name in os.listdir("."))))
barrier = int(os.environ["BARRIER"])
for _ in range(600):
    if len(os.listdir("started")) >= barrier:
        break
    time.sleep(0.05)
else:
    sys.exit(4)
if seed == "99":
    sys.exit(3)
for flag in ("--asc", "--log"):
    with open(args[args.index(flag) + 1], "w") as f:
        f.write(seed)
os.unlink(mark)
"""


def _sweep_plan(tmp_path, monkeypatch, barrier):
    plan = _plan(tmp_path, monkeypatch)
    placer = tmp_path / "tools" / "sweep_placer.py"
    placer.write_text(f"#!{sys.executable}\n{_SWEEP_PLACER}")
    placer.chmod(0o755)
    monkeypatch.setenv("NEXTPNR_ICE40", str(placer))
    monkeypatch.setenv("BARRIER", str(barrier))
    return plan


def test_a_sweep_places_every_seed_in_parallel_and_keeps_the_fastest(tmp_path, monkeypatch):
    build = tmp_path / "build"
    lines = []
    fmax = {1: 44.0, 2: 49.5, 3: 48.1, 4: 46.0, 5: 47.0}
    _, seconds, placements = run_plan(
        _sweep_plan(tmp_path, monkeypatch, barrier=2), str(build), log=lines.append,
        seeds=(1, 2, 3, 4, 5), assess=_judge(fmax, 48.0), jobs=2)
    # Every seed placed, even after one met timing, and reported in the order given.
    assert [(p["seed"], p["fmax_mhz"], p["met"]) for p in placements] == [
        (s, fmax[s], fmax[s] >= 48.0) for s in (1, 2, 3, 4, 5)]
    # Two at a time: the first two waited for each other, and none ran beside two others.
    assert max(int((build / f"beside.{s}").read_text()) for s in fmax) == 2
    # The fastest placement's files are the ones the packer and the report read; each seed's
    # log stays under its seed, the others' placed designs are removed.
    assert (build / "top.asc").read_text() == (build / "top.tim").read_text() == "2"
    assert [(build / f"top.seed{s}.tim").read_text() for s in fmax] == ["1", "2", "3", "4",
                                                                           "5"]
    assert not list(build.glob("top.seed*.asc"))
    assert (build / "steps.txt").read_text() == "yosys\nicepack\n"
    assert "      seed 2: 49.5 MHz (met), no critical path reported" in lines
    assert "      keeping seed 2, the fastest" in lines
    assert list(seconds) == ["synthesis", "place and route", "pack"]


def test_a_failing_seed_stops_the_sweep(tmp_path, monkeypatch):
    build = tmp_path / "build"
    with pytest.raises(subprocess.CalledProcessError) as caught:
        run_plan(_sweep_plan(tmp_path, monkeypatch, barrier=2), str(build), seeds=(99, 1, 2),
                 log=lambda line: None, assess=_judge({1: 50.0, 2: 50.0}, 48.0), jobs=2)
    assert caught.value.returncode == 3 and "99" in caught.value.cmd
    assert not (build / "steps.txt").read_text().count("icepack")


@pytest.mark.parametrize("jobs", [0, -1, 1.5])
def test_a_sweep_needs_a_positive_number_of_jobs(tmp_path, jobs):
    with pytest.raises(ValueError, match="A sweep needs"):
        run_plan(BuildPlan("build_top"), str(tmp_path), seeds=(1,), jobs=jobs,
                 assess=_judge({1: 50.0}, 48.0))
