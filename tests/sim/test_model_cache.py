"""The Verilator model cache where the disk is hostile: full, read-only, not a folder, a build
killed mid-way, a model damaged after it was built.
"""

import contextlib
import errno
import logging
import os
import pathlib
import shutil
import signal
import subprocess
import sys
import time
from functools import partial

import numpy as np
import pytest
from PIL import Image

from harris_fpga import HarrisConfig
from harris_fpga.boards.fabrics import ECP5
from harris_fpga.gateware.fabric import Fabric
from harris_fpga.gateware.line_memory import LineMemory
from harris_fpga.sim import model_cache
from harris_fpga.sim.model_cache import CacheError
from harris_fpga.sim.verilator import compile_model, model_is_cached, run_verilator
from tests.images import assert_bit_exact, crop

#: A design no other test compiles, so that its builds here start from nothing.
SMALL = HarrisConfig(max_width=24)
#: The design of tests/sim/test_verilator.py, whose model the test run's cache holds.
SHARED = HarrisConfig(max_width=640, gaussian=3)


@pytest.fixture
def small_disk(tmp_path):
    """``small_disk(size, *options)`` mounts a tmpfs of ``size`` and returns its folder; all
    are unmounted at the end. Skips where mounting is not permitted.
    """
    mounted = []

    def mount(size, *options):
        where = tmp_path / f"disk{len(mounted)}"
        where.mkdir()
        if shutil.which("mount") is None:
            pytest.skip("no mount command")
        done = subprocess.run(["mount", "-t", "tmpfs", "-o", ",".join((f"size={size}",
                                                                         *options)),
                               "tmpfs", str(where)], capture_output=True, text=True)
        if done.returncode != 0:
            pytest.skip(f"cannot mount a tmpfs here: {done.stderr.strip()}")
        mounted.append(where)
        return where

    yield mount
    for where in reversed(mounted):
        subprocess.run(["umount", "-l", str(where)], capture_output=True)


def _entries(models):
    """What a later run could take for a model or a run-time library: all but lock files."""
    return sorted(p.name for p in models.iterdir() if not p.name.endswith(".lock"))


@pytest.mark.parametrize("size", ["256k", "1m", "2m"])
def test_a_full_disk_is_one_line_and_leaves_nothing_to_trust(size, small_disk, monkeypatch):
    # 256 KiB: a write of the build's own fails; 1 MiB: Yosys's Verilog is cut short, and
    # Verilator fails on it; 2 MiB: the build of Verilator's run-time library runs out of
    # space.
    disk = small_disk(size)
    monkeypatch.setenv("XDG_CACHE_HOME", str(disk))
    with pytest.raises(CacheError) as caught:
        compile_model(SMALL)
    message = str(caught.value)
    assert message.startswith(f"no space left on the cache disk at {disk / 'harris_fpga'}: ")
    assert message.endswith("; free space or set XDG_CACHE_HOME") and "\n" not in message
    assert _entries(disk / "harris_fpga" / "verilator") == []
    assert not model_is_cached(SMALL)


@pytest.mark.slow(minutes=1)
def test_a_run_with_space_again_builds_a_good_model(small_disk, monkeypatch):
    disk = small_disk("1m")
    monkeypatch.setenv("XDG_CACHE_HOME", str(disk))
    with pytest.raises(CacheError, match="no space left"):
        compile_model(SMALL)
    subprocess.run(["mount", "-o", "remount,size=64m", str(disk)], check=True)
    gray = crop("camera", 9, 24)
    assert_bit_exact(run_verilator(gray, SMALL), gray, SMALL)


def test_no_space_from_a_write_is_said_so(tmp_path, monkeypatch):
    stock = pathlib.Path.write_text

    def write_text(path, *args, **kwargs):
        if path.name == "bench.il":
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
        return stock(path, *args, **kwargs)

    monkeypatch.setattr(pathlib.Path, "write_text", write_text)
    with pytest.raises(CacheError) as caught:
        compile_model(SMALL, tmp_path)
    # A folder given by the caller, not XDG_CACHE_HOME: the line does not send the user there.
    assert str(caught.value) == (f"no space left on the cache disk at {tmp_path}: "
                                 f"{os.strerror(errno.ENOSPC)}; free space")
    assert _entries(tmp_path / "verilator") == []


@pytest.mark.parametrize("kind, says", [("file", "Not a directory"),
                                        ("read-only", "Read-only file system")])
def test_an_unwritable_cache_names_the_variable_and_the_path(kind, says, tmp_path, small_disk,
                                                             monkeypatch):
    if kind == "file":
        base = tmp_path / "cache"
        base.write_text("not a folder\n")
    else:
        base = small_disk("1m", "ro")
    monkeypatch.setenv("XDG_CACHE_HOME", str(base))
    with pytest.raises(CacheError) as caught:
        compile_model(SMALL)
    assert str(caught.value) == (f"cannot write the Verilator model cache at "
                                 f"{base / 'harris_fpga'}: {says} (XDG_CACHE_HOME={base}); set "
                                 f"XDG_CACHE_HOME to a writable folder")


@pytest.mark.parametrize("kind", ["not a folder", pytest.param("full", marks=pytest.mark.slow)])
def test_the_command_line_says_so_in_one_line_and_keeps_its_outputs(kind, tmp_path, small_disk):
    gray = crop("camera", 9, 24)
    Image.fromarray(gray).save(tmp_path / "crop.png")
    out = tmp_path / "out"
    out.mkdir()
    (out / "report.json").write_text("{}\n")
    if kind == "full":
        base = small_disk("1m")
    else:
        base = tmp_path / "cache"
        base.write_text("a file\n")
    done = subprocess.run([sys.executable, "-m", "harris_fpga.sim", "crop.png", "--backend",
                           "verilator", "--viewer", "none", "--out", "out"],
                          capture_output=True, text=True, cwd=tmp_path, timeout=600,
                          env=dict(os.environ, XDG_CACHE_HOME=str(base)))
    lines = done.stderr.splitlines()
    assert done.returncode == 2, done.stderr
    # The line that announced the compile, where one began, then the error.
    assert lines[:-1] == (["compiling the Verilator model for this design, first run only…"]
                          if kind == "full" else [])
    problem = "no space left on the cache disk" if kind == "full" else "cannot write the Verilator"
    assert lines[-1].startswith(f"python -m harris_fpga.sim: error: {problem}")
    assert "XDG_CACHE_HOME" in lines[-1]
    assert [p.name for p in out.iterdir()] == ["report.json"]
    assert (out / "report.json").read_text() == "{}\n"


# A build folder's owner: it makes one and waits.
_HOLDER = """
import sys, time
from pathlib import Path
from harris_fpga.sim import model_cache
with model_cache.work_dir(Path(sys.argv[1]), "") as work:
    print(work, flush=True)
    time.sleep(600)
"""


def test_a_killed_builds_folder_goes_and_a_running_ones_stays(tmp_path):
    models = tmp_path / "verilator"
    models.mkdir()
    holders = [subprocess.Popen([sys.executable, "-c", _HOLDER, str(models)],
                                stdout=subprocess.PIPE, text=True) for _ in range(2)]
    try:
        killed, running = (pathlib.Path(h.stdout.readline().strip()) for h in holders)
        holders[0].kill()                     # SIGKILL: it removes nothing itself
        holders[0].wait()
        assert killed.is_dir() and running.is_dir()
        assert model_cache.clean_stale(models) == [killed.name]
        assert not killed.exists() and running.is_dir()
    finally:
        for holder in holders:
            holder.kill()
            holder.wait()
            holder.stdout.close()


def test_a_compile_killed_mid_way_is_cleaned_up_by_the_next_run(tmp_path, monkeypatch):
    script = ("import sys\nfrom harris_fpga import HarrisConfig\n"
              "from harris_fpga.sim.verilator import compile_model\n"
              "compile_model(HarrisConfig(max_width=24), sys.argv[1])\n")
    models = tmp_path / "verilator"
    proc = subprocess.Popen([sys.executable, "-c", script, str(tmp_path)])
    try:
        # Killed once its build folders are there (the export and the run-time library).
        for _ in range(600):
            if len(list(models.glob(".build-*"))) == 2 or proc.poll() is not None:
                break
            time.sleep(0.1)
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        left = list(models.glob(".build-*"))
        assert len(left) == 2
        monkeypatch.setattr("harris_fpga.sim.verilator._build", sealed_build)
        compile_model(SMALL, tmp_path)
        assert list(models.glob(".build-*")) == []
    finally:
        proc.kill()
        proc.wait()
        _kill_processes_under(tmp_path)


def _kill_processes_under(folder):
    """End the build's tools that outlived it (make and g++ run in sessions of their own)."""
    for pid in filter(str.isdigit, os.listdir("/proc")):
        with contextlib.suppress(OSError):
            if os.readlink(f"/proc/{pid}/cwd").startswith(str(folder)):
                os.kill(int(pid), signal.SIGKILL)


builds = []


def sealed_build(config, fabric, exe, env, flags, models, final):
    """Stands in for the compile: a sealed entry whose harness is a few bytes."""
    builds.append(config)
    with model_cache.work_dir(models, "") as work:
        (work / "harness").write_bytes(b"a model of " + repr((config, fabric)).encode())
        model_cache.seal(work, ["harness"])
        model_cache.place(work, final, ["harness"])


@pytest.fixture
def fake_builds(monkeypatch):
    builds.clear()
    monkeypatch.setattr("harris_fpga.sim.verilator._build", sealed_build)
    return builds


def test_building_is_announced_only_for_a_compile(tmp_path, fake_builds):
    entered = []

    @contextlib.contextmanager
    def building():
        entered.append(True)
        yield

    assert not model_is_cached(SMALL, tmp_path)
    compile_model(SMALL, tmp_path, building=building)
    assert model_is_cached(SMALL, tmp_path)
    compile_model(SMALL, tmp_path, building=building)
    assert entered == [True] and len(fake_builds) == 1


def test_each_fabric_has_a_model_of_its_own(tmp_path, fake_builds):
    # The same configuration on another fabric is another design.
    generic = compile_model(SMALL, tmp_path)
    assert not model_is_cached(SMALL, tmp_path, fabric=ECP5)
    ecp5 = compile_model(SMALL, tmp_path, fabric=ECP5)
    assert ecp5 != generic and model_is_cached(SMALL, tmp_path, fabric=ECP5)
    assert compile_model(SMALL, tmp_path, fabric=Fabric()) == generic
    slower = Fabric(line_memory=partial(LineMemory, latency=2))
    assert compile_model(SMALL, tmp_path, fabric=slower) not in (generic, ecp5)
    assert len(fake_builds) == 3


@pytest.mark.parametrize("damage", ["truncated", "overwritten", "deleted", "seal lost"])
def test_a_damaged_model_is_rebuilt_once_and_said_so(damage, tmp_path, fake_builds, caplog):
    model = compile_model(SMALL, tmp_path)
    good = model.read_bytes()
    if damage == "truncated":
        model.write_bytes(good[:3])
    elif damage == "overwritten":
        model.write_bytes(bytes(len(good)))
    elif damage == "deleted":
        model.unlink()
    else:
        (model.parent / model_cache.SEAL).unlink()
    assert not model_is_cached(SMALL, tmp_path)
    with caplog.at_level(logging.WARNING, logger="harris_fpga.sim.verilator"):
        assert compile_model(SMALL, tmp_path) == model
        assert compile_model(SMALL, tmp_path) == model
    assert model.read_bytes() == good and len(fake_builds) == 2
    assert caplog.messages == [f"the cached Verilator model at {model.parent} was damaged; "
                               f"rebuilt"]


@pytest.mark.slow
def test_a_damaged_model_runs_again_after_its_rebuild(model_cache_dir, tmp_path, caplog):
    # The test run's model of the shared design, copied with its run-time library, then cut
    # short as a full disk or a crash would leave it: the run rebuilds it and is bit exact.
    model = compile_model(SHARED, model_cache_dir)
    shutil.copytree(model_cache_dir / "verilator", tmp_path / "verilator",
                    ignore=shutil.ignore_patterns(".build-*", "*.lock"))
    copy = tmp_path / "verilator" / model.parent.name / "harness"
    copy.write_bytes(copy.read_bytes()[:4096])
    gray = crop("astronaut", 7, 13)
    with caplog.at_level(logging.WARNING, logger="harris_fpga.sim.verilator"):
        result = run_verilator(gray, SHARED, cache_dir=tmp_path)
    assert_bit_exact(result, gray, SHARED)
    assert caplog.messages == [f"the cached Verilator model at {copy.parent} was damaged; "
                               f"rebuilt"]
    assert model_is_cached(SHARED, tmp_path)


@pytest.fixture(scope="session")
def model_cache_dir(model_cache):
    """The test run's own model cache (tests/conftest.py), shared by the xdist workers."""
    return model_cache / "harris_fpga"


def test_seal_and_intact(tmp_path):
    (tmp_path / "a").write_bytes(b"one")
    (tmp_path / "b").write_bytes(np.arange(1000, dtype=np.uint32).tobytes())
    model_cache.seal(tmp_path, ["a", "b"])
    assert model_cache.intact(tmp_path, ["a", "b"]) and model_cache.intact(tmp_path, ["a"])
    assert not model_cache.intact(tmp_path, ["a", "c"])
    # The seal is sha256sum's format: the shell's tool checks it too.
    done = subprocess.run(["sha256sum", "-c", model_cache.SEAL], cwd=tmp_path,
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stdout
    (tmp_path / "b").write_bytes(b"two")
    assert not model_cache.intact(tmp_path, ["a", "b"])
    assert not model_cache.intact(tmp_path / "missing", ["a"])
