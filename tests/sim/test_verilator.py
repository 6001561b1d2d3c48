"""The Verilator engine: bit-exact with the golden model and with Amaranth's simulator, on full
frames and under back-pressure, and compiled once per design.
"""

import os
import subprocess
import sys

import numpy as np
import pytest
from amaranth.hdl import Module
from amaranth.lib import wiring
from amaranth.lib.memory import Memory
from amaranth.lib.wiring import In, Out

from harris_fpga import HarrisConfig
from harris_fpga.boards.fabrics import ECP5
from harris_fpga.sim import simulate
from harris_fpga.sim.verilator import _VERILATOR_FLAGS, compile_model, run_verilator
from tests.images import assert_bit_exact, crop, photo

#: One design for every test but one: frames of any width up to 640 share its model.
CONFIG = HarrisConfig(max_width=640, gaussian=3)
#: The other window size, on a design elaborated for the camera's width.
OTHER = HarrisConfig(max_width=512, gaussian=5)

FRAMES = {
    "camera_512x512": lambda: photo("camera"),
    "hubble_640x480": lambda: crop("hubble_deep_field", 480, 640, y=100, x=200),
}


@pytest.fixture(scope="session")
def cache_dir(model_cache):
    """The test run's own model cache (tests/conftest.py), shared by the xdist workers."""
    return model_cache / "harris_fpga"


@pytest.mark.slow
@pytest.mark.parametrize("stall", [0.0, 0.3])
@pytest.mark.parametrize("frame", list(FRAMES))
def test_full_frames_are_bit_exact(frame, stall, cache_dir):
    gray = FRAMES[frame]()
    result = run_verilator(gray, CONFIG, stall=stall, seed=3, cache_dir=cache_dir)
    assert_bit_exact(result, gray, CONFIG)
    assert len(result.corners) > 100
    assert result.backend == "verilator"
    # Taps leave in raster order, and the frame is timed from its first pixel in.
    assert np.all(np.diff(result.pixel_cycles.ravel()) > 0)
    assert result.cycles > result.pixel_cycles.max() >= gray.size - 1
    if stall:
        assert result.cycles > gray.size * (1 + stall / 2)     # the stalls really happened
    else:
        assert result.cycles_per_pixel < 1.05                  # one pixel per clock


@pytest.mark.parametrize("shape", [(1, 1), (1, 9), (7, 1), (2, 2), (3, 640)])
def test_narrow_short_and_widest_frames_are_bit_exact(shape, cache_dir):
    gray = np.random.default_rng(sum(shape)).integers(0, 256, shape, dtype=np.uint8)
    assert_bit_exact(run_verilator(gray, CONFIG, stall=0.3, cache_dir=cache_dir), gray, CONFIG)


@pytest.mark.parametrize("stall", [0.0, 0.3, 0.7])
def test_matches_amaranth_simulator_cycle_for_cycle(stall, cache_dir):
    # Both engines draw one stall pattern (sim/stalls.py), so they agree on every transfer.
    gray = crop("astronaut", 12, 19)
    fast = run_verilator(gray, CONFIG, stall=stall, seed=7, cache_dir=cache_dir)
    slow = simulate(gray, CONFIG, backend="pysim", stall=stall, seed=7)
    for name, stage in slow.stages.items():
        np.testing.assert_array_equal(fast.stages[name], stage, err_msg=name)
    np.testing.assert_array_equal(fast.corners, slow.corners)
    np.testing.assert_array_equal(fast.pixel_cycles, slow.pixel_cycles)
    np.testing.assert_array_equal(fast.corner_cycles, slow.corner_cycles)
    assert fast.cycles == slow.cycles


def test_same_seed_same_stalls(cache_dir):
    gray = crop("coffee", 9, 30)
    runs = [run_verilator(gray, CONFIG, stall=0.5, seed=seed, cache_dir=cache_dir)
            for seed in (1, 1, 2)]
    assert runs[0].cycles == runs[1].cycles
    np.testing.assert_array_equal(runs[0].pixel_cycles, runs[1].pixel_cycles)
    assert runs[2].cycles != runs[0].cycles
    for run in runs:
        assert_bit_exact(run, gray, CONFIG)


def test_threshold_is_applied_at_run_time(cache_dir):
    gray = crop("camera", 16, 24)
    some = HarrisConfig(max_width=640, gaussian=3, threshold=20_000)
    result = run_verilator(gray, some, cache_dir=cache_dir)
    assert_bit_exact(result, gray, some)
    assert compile_model(some, cache_dir) == compile_model(CONFIG, cache_dir)


def test_progress_reports_each_row_as_it_comes_out(cache_dir):
    gray = crop("camera", 7, 11)
    seen = []

    def progress(rows, partial):
        seen.append((rows, partial.stages["gray"].copy(), len(partial.corners)))

    result = run_verilator(gray, CONFIG, stall=0.3, seed=5, progress=progress,
                           cache_dir=cache_dir)
    assert [rows for rows, _, _ in seen] == list(range(1, gray.shape[0] + 1))
    for rows, filled, _ in seen:
        np.testing.assert_array_equal(filled[:rows], gray[:rows])
        assert not filled[rows:].any()
    corners = [n for _, _, n in seen]
    assert corners == sorted(corners) and corners[-1] <= len(result.corners)


def test_model_is_reused(cache_dir):
    model = compile_model(CONFIG, cache_dir)
    # Written by the build alone: this run's fresh cache compiled the model itself.
    assert (model.parent / "build_seconds.txt").is_file()
    before = model.stat()
    run_verilator(crop("camera", 5, 6), CONFIG, cache_dir=cache_dir)
    # A new process hashes the design again, and must find the same model.
    found = subprocess.run(
        [sys.executable, "-c", "import sys; from harris_fpga import HarrisConfig; "
         "from harris_fpga.sim.verilator import compile_model; "
         "print(compile_model(HarrisConfig(max_width=640, gaussian=3), sys.argv[1]))",
         str(cache_dir)],
        capture_output=True, text=True, check=True).stdout.strip()
    assert found == str(model)
    after = model.stat()
    assert (after.st_ino, after.st_mtime_ns) == (before.st_ino, before.st_mtime_ns)


def test_a_model_built_for_another_machine_is_not_reused(cache_dir, monkeypatch):
    # The model is compiled with -march=native: in a cache shared with a machine whose
    # compiler resolves native to other instruction sets, it is not that machine's model.
    from harris_fpga.sim import verilator
    from harris_fpga.sim.verilator import model_is_cached

    compile_model(CONFIG, cache_dir)
    assert "-march=native" in " ".join(verilator._MAKE_FLAGS)
    assert model_is_cached(CONFIG, cache_dir)
    here = verilator._native_target()
    assert "-march=" in here
    monkeypatch.setattr(verilator, "_native_target", lambda: here.replace("-march=", "-mother="))
    assert not model_is_cached(CONFIG, cache_dir)


_RACER = """
import logging, sys
from harris_fpga import HarrisConfig
from harris_fpga.sim.verilator import compile_model
logging.basicConfig(level=logging.INFO, format="%(message)s")
print(compile_model(HarrisConfig(max_width=512, gaussian=5), sys.argv[1]))
"""


@pytest.mark.slow
def test_racing_builds_compile_once_and_other_window_is_bit_exact(tmp_path):
    # One test for both, so that the second design is compiled only once per run.
    cache = tmp_path / "cache"
    racers = [subprocess.Popen([sys.executable, "-c", _RACER, str(cache)], text=True,
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE)
              for _ in range(2)]
    outputs = [racer.communicate() for racer in racers]
    assert [racer.returncode for racer in racers] == [0, 0], outputs
    paths = {out.strip() for out, _ in outputs}
    assert len(paths) == 1
    assert sum(err.count("compiling the Verilator model") for _, err in outputs) == 1
    assert not list((cache / "verilator").glob(".build-*"))

    gray = photo("camera")
    result = run_verilator(gray, OTHER, stall=0.3, seed=11, cache_dir=cache)
    assert_bit_exact(result, gray, OTHER)
    assert str(compile_model(OTHER, cache)) in paths


@pytest.mark.parametrize("change, message", [
    (dict(stall=1.0), "stall"),
    (dict(stall=0.99999999999), "stall"),
    (dict(seed=2 ** 64), "seed"),
    (dict(stall=-0.1), "stall"),
    (dict(seed=-1), "seed"),
    (dict(gray=np.zeros((4, 641), np.uint8)), "max_width"),
    (dict(gray=np.zeros((4, 4), np.float32)), "uint8"),
    (dict(gray=np.zeros((4, 4, 3), np.uint8)), "2-D"),
    (dict(gray=np.zeros((0, 4), np.uint8)), "non-empty"),
])
def test_rejects_bad_arguments(change, message, tmp_path):
    args = dict(gray=np.zeros((4, 4), np.uint8), stall=0.0, seed=0) | change
    with pytest.raises(ValueError, match=message):
        run_verilator(args.pop("gray"), CONFIG, cache_dir=tmp_path, **args)
    assert not any(tmp_path.iterdir())        # rejected before anything was built


@pytest.mark.parametrize("backend", ["pysim", "verilator"])
@pytest.mark.parametrize("change, message", [
    (dict(stall=False), "stall must be a probability"),
    (dict(stall=True), "stall must be a probability"),
    (dict(seed=True), "seed must be an integer"),
    (dict(seed=False), "seed must be an integer"),
])
def test_simulate_refuses_a_bool_for_either_engine(backend, change, message, tmp_path,
                                                   monkeypatch):
    # A bool is a number to Python, and 0 or 1 to arithmetic, but never a stall probability
    # or a seed: an argument in the wrong place. Both engines refuse it alike, up front.
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    with pytest.raises(ValueError, match=message):
        simulate(np.zeros((4, 4), np.uint8), CONFIG, backend=backend, **change)
    assert not any(tmp_path.iterdir())


class _Rom(wiring.Component):
    """A memory with initial contents, read at a registered address."""

    addr: In(4)
    data: Out(12)

    def __init__(self, init):
        self._init = init
        super().__init__()

    def elaborate(self, platform):
        m = Module()
        m.submodules.mem = mem = Memory(shape=12, depth=16, init=self._init)
        port = mem.read_port()
        m.d.comb += [port.addr.eq(self.addr), self.data.eq(port.data)]
        return m


@pytest.mark.parametrize("init", [[0] * 16, [5, 0, 4095, 17] + [0] * 11 + [1]])
def test_memory_contents_are_exported_as_amaranth_would(init):
    # The same $meminit_v2 cell as Amaranth's own back end, as one constant; none at all for
    # contents that are all zero, which Verilator starts at zero (--x-initial 0).
    from amaranth.back import rtlil

    from harris_fpga.sim.verilator import _memory_init
    with _memory_init():
        fast = rtlil.convert(_Rom(init))
    stock = rtlil.convert(_Rom(init))
    if any(init):
        assert fast == stock
    else:
        assert "$meminit" in stock and "$meminit" not in fast
    assert "--x-initial" in _VERILATOR_FLAGS
    assert _VERILATOR_FLAGS[_VERILATOR_FLAGS.index("--x-initial") + 1] == "0"


@pytest.mark.slow(minutes=1)
def test_a_board_fabric_matches_amaranth_simulator_cycle_for_cycle(tmp_path):
    # The ULX3S's fabric in both engines: Verilator compiles the Amaranth models its blocks
    # elaborate to without a platform, as Amaranth's simulator runs them.
    config = HarrisConfig(max_width=24, gaussian=3)
    gray = crop("astronaut", 10, 24)
    fast = run_verilator(gray, config, stall=0.3, seed=2, cache_dir=tmp_path, fabric=ECP5)
    slow = simulate(gray, config, stall=0.3, seed=2, fabric=ECP5)
    assert_bit_exact(fast, gray, config)
    for name, stage in slow.stages.items():
        np.testing.assert_array_equal(fast.stages[name], stage, err_msg=name)
    np.testing.assert_array_equal(fast.pixel_cycles, slow.pixel_cycles)
    np.testing.assert_array_equal(fast.corner_cycles, slow.corner_cycles)
    assert fast.cycles == slow.cycles


def test_stopped_build_leaves_nothing_and_kills_its_tools(tmp_path):
    # SIGTERM in the middle of a compile, timed from the compile's start (in Verilator, then in
    # the C++ compiler): the command lines' handler turns it into an exception, the build's
    # process group is killed and its folders go.
    script = (
        "import contextlib, signal, sys, threading, os\n"
        "from harris_fpga import HarrisConfig\n"
        "from harris_fpga.cli_signals import run_main\n"
        "from harris_fpga.sim.verilator import compile_model\n"
        "@contextlib.contextmanager\n"
        "def building():\n"
        "    timer = threading.Timer(float(sys.argv[2]), os.kill, (os.getpid(), signal.SIGTERM))\n"
        "    timer.daemon = True\n"
        "    timer.start()\n"
        "    yield\n"
        "def main():\n"
        "    try:\n"
        "        compile_model(HarrisConfig(max_width=28), sys.argv[1], building=building)\n"
        "    except BaseException as e:\n"
        "        print(type(e).__name__)\n"
        "run_main('prog', lambda: main)\n")
    temp = tmp_path / "tmp"
    temp.mkdir()
    for delay in (0.5, 4.0):
        cache = tmp_path / f"cache{delay:g}"
        done = subprocess.run([sys.executable, "-c", script, str(cache), str(delay)],
                              capture_output=True, text=True, timeout=600,
                              env=dict(os.environ, TMPDIR=str(temp)))
        assert done.stdout.strip() == "Terminated", done.stderr
        assert list(temp.iterdir()) == []                   # no compiler temporaries
        assert [p.name for p in (cache / "verilator").iterdir()
                if p.name.startswith(".build")] == []
        assert not _processes_under(cache)


def _processes_under(folder):
    """Processes whose working directory is inside ``folder`` (make, g++, Verilator)."""
    found = []
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            if os.readlink(f"/proc/{pid}/cwd").startswith(str(folder)):
                found.append(pid)
        except OSError:
            pass
    return found


def test_missing_build_tools_are_named(tmp_path, monkeypatch):
    monkeypatch.setattr("harris_fpga.sim.verilator.shutil.which", lambda tool, path=None: None)
    with pytest.raises(RuntimeError, match=r"needs perl, make, c\+\+"):
        compile_model(HarrisConfig(max_width=24), tmp_path)
    assert not [p for p in (tmp_path / "verilator").iterdir() if p.is_dir()]
