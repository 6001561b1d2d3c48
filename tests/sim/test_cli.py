"""``python -m harris_fpga.sim``: end to end on real photos, and every kind of bad input.

pysim runs on small crops (a few seconds each); the Verilator run on the full bundled frame is
marked slow (its first run compiles the model).
"""

import errno
import json
from dataclasses import replace
import os
import signal
import socket
import subprocess
import sys
import sysconfig
import time

import numpy as np
import pytest
import rerun as rr
from PIL import Image

from harris_fpga import outputs
from harris_fpga.sim import choice, cli
from harris_fpga.config import HarrisConfig
from harris_fpga.image import default_image_path, load_gray
from harris_fpga.config import FRONT_END
from harris_fpga.model import STAGES, corner_records, harris_stages, primed_threshold
from harris_fpga.outputs import OUTPUT_FILES, read_corners_csv
from harris_fpga.reference import agreement, skimage_corners, strongest
from tests.images import png_declaring
from tests.interrupts import run_signalled_once_written, start_to_interrupt
from tests.mounts import tmpfs

EARLIER = {"corners.csv": b"x,y,pixel_x,pixel_y,score\n1.0,2.0,1,2,3\n",
           "report.json": b"{}\n"}


def run(argv, capsys):
    """Run the CLI in this process: (exit status, stdout, stderr)."""
    try:
        code = cli.main([str(a) for a in argv])
    except SystemExit as e:          # argparse's own exits (--help, usage errors)
        code = e.code
    out, err = capsys.readouterr()
    return code, out, err


def _no_display(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)


@pytest.fixture
def crop_png(tmp_path):
    """A 40×30 crop of the bundled photo (eye and hair), saved losslessly."""
    path = tmp_path / "crop.png"
    Image.fromarray(load_gray(default_image_path())[30:60, 120:160]).save(path)
    return path


@pytest.fixture
def tiny_png(tmp_path):
    """A 24×16 crop of the bundled photo: a run of a few seconds."""
    path = tmp_path / "tiny.png"
    Image.fromarray(load_gray(default_image_path())[36:52, 124:148]).save(path)
    return path


def _earlier(out):
    """An earlier run's files in ``out``, which is made if need be."""
    out.mkdir(exist_ok=True)
    for name, data in EARLIER.items():
        (out / name).write_bytes(data)


def _contents(out):
    return {p.name: p.read_bytes() for p in out.iterdir()}


def front_end(image, **options):
    """The configuration a run on ``image`` uses: the default front end, elaborated for the
    image's width, with ``options`` and the threshold primed by the whole-frame model.
    """
    gray = load_gray(image)
    design = replace(FRONT_END, max_width=gray.shape[1], **options)
    return design.at(threshold=primed_threshold(gray, design))


def check_outputs(out, image, config, backend):
    """Every output file against the golden model and scikit-image."""
    gray = load_gray(image)
    want = harris_stages(gray, config)
    want_corners = corner_records(want, config)
    with np.load(out / "stages.npz") as npz:
        assert sorted(npz.files) == sorted(STAGES)
        for name in STAGES:
            np.testing.assert_array_equal(npz[name], want[name], err_msg=name)
    records = read_corners_csv((out / "corners.csv").read_text())
    np.testing.assert_array_equal(records, want_corners)
    report = json.loads((out / "report.json").read_text())
    h, w = gray.shape
    assert HarrisConfig.from_json(report["config"]) == config
    assert (report["width"], report["height"], report["pixels"]) == (w, h, w * h)
    assert report["backend"] == backend and report["bit_exact"] is True
    assert report["corners"] == len(want_corners)
    assert report["cycles"] >= w * h
    assert report["cycles_per_pixel"] == pytest.approx(report["cycles"] / (w * h))
    assert report["wall_s"] > 0 and report["threshold"] == config.threshold
    expected = agreement(strongest(want_corners), skimage_corners(gray, config))
    assert report["reference"] == dict(
        {key: round(expected[key], 4) for key in ("precision", "recall", "f1")},
        n=expected["n"], ours=min(500, len(want_corners)), tolerance_px=2)
    assert Image.open(out / "overlay.png").size == (w, h)
    return report


def test_pysim_on_a_crop_with_recording(tmp_path, crop_png, capsys, monkeypatch):
    _no_display(monkeypatch)
    # The recording goes into an --out that does not exist yet: both appear at the end.
    out = tmp_path / "out"
    rrd = out / "run.rrd"
    code, stdout, stderr = run([crop_png, "--out", out, "--save-rrd", rrd], capsys)
    assert code == 0, stderr
    check_outputs(out, crop_png, front_end(crop_png), "pysim")
    assert "bit exact against the golden model: yes" in stdout
    mode = ("the 8 strongest per 32-px cell, budget 500, threshold 0 primed by the golden "
            "model (the budget's pick after one look at the image), sub-pixel in 1/32 px")
    assert f"corners: {mode}" in stdout and f" corners, {mode}; " in stdout
    assert "no display" in stderr and "--viewer web" in stderr      # the headless hint
    assert "simulating: 100% " in stderr                 # progress as lines, not a bar, in a log
    assert stderr.count("simulating:") == 4
    assert "backend: pysim (chosen: Amaranth's simulator finishes" in stdout

    assert sorted(p.name for p in out.iterdir()) == sorted(list(OUTPUT_FILES) + ["run.rrd"])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["crop.png", "out"]
    entities = set(rr.chunk.RrdReader(rrd).store().schema().entity_paths())
    assert {f"/stages/{name}" for name in STAGES} <= entities
    assert {"/input/image", "/input/grid", "/input/corners", "/input/skimage",
            "/agreement"} <= entities


def test_pysim_options(tmp_path, capsys, monkeypatch):
    _no_display(monkeypatch)
    # Smaller still: stalls double the cycles and the waveform halves pysim's speed.
    small = tmp_path / "small.png"
    Image.fromarray(load_gray(default_image_path())[36:52, 124:148]).save(small)
    out, vcd = tmp_path / "out", tmp_path / "wave.vcd"
    rrd = tmp_path / "recordings" / "run.rrd"          # a folder made at the end, as --out is
    code, stdout, stderr = run([small, "--out", out, "--viewer", "none", "--gaussian", 3,
                                "--threshold", 20000, "--max-width", 64, "--stall", 0.3,
                                "--seed", 7, "--vcd", vcd, "--backend", "pysim",
                                "--save-rrd", rrd], capsys)
    assert code == 0, stderr
    # A threshold alone turns the budget off.
    config = replace(FRONT_END, max_width=64, threshold=20000, budget=0)
    # The estimate at the engine choice's measured rate, 384 pixels under stalls of 0.3.
    estimate = choice.duration(choice.pysim_seconds(384, config, 0.3))
    assert f"backend: pysim, as asked: about {estimate} for 384 pixels" in stdout
    assert rrd.is_file() and sorted(os.listdir(out)) == sorted(OUTPUT_FILES)
    assert "threshold 20000 fixed" in stdout
    report = check_outputs(out, small, config, "pysim")
    assert report["cycles_per_pixel"] > 1.3           # bubbles and back-pressure cost cycles
    assert vcd.stat().st_size > 0
    assert "no display" not in stderr                 # none was asked for


def test_entry_point(tmp_path, crop_png):
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    done = subprocess.run([sys.executable, "-m", "harris_fpga.sim", crop_png, "--out",
                           tmp_path / "out"], capture_output=True, text=True, env=env,
                          timeout=300)
    assert done.returncode == 0, done.stderr
    assert json.loads((tmp_path / "out" / "report.json").read_text())["bit_exact"] is True


@pytest.mark.slow
def test_verilator_full_frame(tmp_path, capsys, monkeypatch):
    _no_display(monkeypatch)
    code, _stdout, stderr = run(["--backend", "verilator", "--out", tmp_path / "out",
                                "--viewer", "none"], capsys)
    assert code == 0, stderr
    report = check_outputs(tmp_path / "out", default_image_path(),
                           front_end(default_image_path()), "verilator")
    assert 500 <= report["corners"] < 600 and report["threshold"] > 0
    assert report["reference"]["f1"] > 0.6          # cells spread them: 0.675 measured
    assert report["cycles_per_pixel"] < 1.1


SMALL = {"budget": ["--budget", "12"], "all_maxima": ["--all-maxima", "--budget", "0"],
         "no_grid": ["--cell", "0", "--threshold", "100"],
         "small_cells": ["--cell", "8", "--per-cell", "1", "--budget", "6"]}


@pytest.mark.parametrize("name", SMALL)
def test_selection_and_budget_options(name, tmp_path, crop_png, capsys, monkeypatch):
    _no_display(monkeypatch)
    options = {"budget": dict(budget=12), "all_maxima": dict(all_maxima=True, budget=0),
               "no_grid": dict(cell=None, threshold=100, budget=0),
               "small_cells": dict(cell=8, per_cell=1, budget=6)}[name]
    config = front_end(crop_png, **options)
    code, stdout, stderr = run([crop_png, "--out", tmp_path / "out", "--viewer", "none",
                                *SMALL[name]], capsys)
    assert code == 0, stderr
    report = check_outputs(tmp_path / "out", crop_png, config, "pysim")
    gray = load_gray(crop_png)
    if config.budget:
        # The golden model's look at the image, band by band as the command computes it.
        assert config.threshold > 0 and f"threshold {config.threshold} primed" in stdout
        assert config.budget <= report["corners"]
    phrase = {"budget": "the 8 strongest per 32-px cell", "all_maxima": "--all-maxima",
              "no_grid": "every local maximum (no grid)",
              "small_cells": "the 1 strongest per 8-px cell"}[name]
    assert phrase in stdout.splitlines()[-5]
    assert report["corners"] <= harris_stages(gray, config)["mask"].sum()


def test_mismatch_is_reported(tmp_path, crop_png, capsys, monkeypatch):
    def corrupted(gray, config, args, backend, progress):
        from harris_fpga.sim import simulate

        def corrupt(rows, partial):
            if rows == 4:            # before the golden model looks at that row
                partial.stages["gxy"][3, 5] += 1
            progress(rows, partial)
        return simulate(gray, config, progress=corrupt)

    monkeypatch.setattr(cli, "_simulate", corrupted)
    out = tmp_path / "out"
    code, stdout, stderr = run([crop_png, "--out", out, "--viewer", "none"], capsys)
    assert code == 1
    assert "differs from the golden model in: gxy" in stderr.splitlines()[-1]
    assert "bit exact against the golden model: NO" in stdout
    assert json.loads((out / "report.json").read_text())["bit_exact"] is False


def test_web_viewer_serves_and_exits(tmp_path, crop_png):
    with socket.socket() as a, socket.socket() as b:
        a.bind(("127.0.0.1", 0))
        b.bind(("127.0.0.1", 0))
        web, grpc = a.getsockname()[1], b.getsockname()[1]
    done = subprocess.run([sys.executable, "-m", "harris_fpga.sim", crop_png, "--viewer", "web",
                           "--web-port", str(web), "--grpc-port", str(grpc), "--serve-seconds",
                           "0", "--out", tmp_path / "out"], capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stderr
    url = f"http://127.0.0.1:{web}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{grpc}%2Fproxy"
    assert f"Dashboard: {url}" in done.stdout and f"Serving the dashboard at {url}" in done.stdout


def test_interrupted_run_writes_nothing(tmp_path, crop_png, capsys, monkeypatch):
    out, rrd = tmp_path / "out", tmp_path / "run.rrd"
    out.mkdir()
    for name, data in EARLIER.items():
        (out / name).write_bytes(data)

    def interrupted(gray, config, args, backend, progress):
        from harris_fpga.sim import simulate

        def stop_halfway(rows, partial):
            progress(rows, partial)
            if rows == gray.shape[0] // 2:
                raise KeyboardInterrupt
        return simulate(gray, config, progress=stop_halfway)

    monkeypatch.setattr(cli, "_simulate", interrupted)
    code, _, stderr = run([crop_png, "--out", out, "--save-rrd", rrd, "--viewer", "none"],
                          capsys)
    assert code == 130 and "interrupted" in stderr
    assert {p.name: p.read_bytes() for p in out.iterdir()} == EARLIER
    assert sorted(p.name for p in tmp_path.iterdir()) == ["crop.png", "out"]


def _bad_images(tmp_path):
    good = default_image_path().read_bytes()
    (tmp_path / "empty.jpg").write_bytes(b"")
    (tmp_path / "text.jpg").write_text("hello\n")
    (tmp_path / "truncated.jpg").write_bytes(good[: len(good) * 2 // 3])
    (tmp_path / "zero.png").write_bytes(png_declaring(0, 0))
    Image.new("L", (1, 1)).save(tmp_path / "one.png")
    Image.new("L", (33, 8)).save(tmp_path / "wide.png")
    (tmp_path / "huge.png").write_bytes(_png_of(70000, 3))
    (tmp_path / "bomb.png").write_bytes(png_declaring(10000, 10000))     # Pillow warns
    (tmp_path / "bigger-bomb.png").write_bytes(png_declaring(20000, 20000))  # Pillow refuses
    (tmp_path / "clash" / "stages.npz").mkdir(parents=True)
    return tmp_path


def _png_of(width, height):
    """A real 8-bit gray PNG of the given size (Pillow writes it in a moment)."""
    import io
    data = io.BytesIO()
    Image.new("L", (width, height)).save(data, format="PNG")
    return data.getvalue()


BAD = [
    (["missing.png"], "no such file"),
    (["empty.jpg"], "empty"),
    (["text.jpg"], "not an image"),
    (["truncated.jpg"], "truncated"),
    (["zero.png"], "not an image"),
    (["one.png"], "1×1"),
    (["wide.png", "--max-width", "32"], "33 pixels wide"),
    (["--threshold", "-1"], "--threshold"),
    (["--threshold", "many"], "--threshold"),
    (["--budget", "lots"], "--budget"),
    (["--cell", "1"], "must be 0 (no grid) or in 2..4096, not 1"),
    (["--per-cell", "17"], "--per-cell"),
    (["--cell", "0", "--all-maxima"], "--all-maxima needs a grid"),
    (["--gaussian", "4"], "--gaussian"),
    (["--stall", "1"], "--stall"),
    (["--stall", "nan"], "--stall"),
    (["--stall", "0.99999999999"], "[0, 0.99]"),
    (["--seed", "-3"], "--seed"),
    (["--seed", str(2 ** 64)], "--seed"),
    (["--max-width", "1"], "--max-width"),
    (["--backend", "spice"], "--backend"),
    (["--viewer", "vr"], "--viewer"),
    (["--web-port", "0"], "--web-port"),
    (["--serve-seconds", "-1", "--viewer", "web"], "--serve-seconds"),
    (["--serve-seconds", "5"], "--serve-seconds needs --viewer web"),
    (["--vcd", "w.vcd", "--backend", "verilator"], "--vcd needs --backend pysim"),
    (["--frobnicate"], "unrecognized"),
    (["one.png", "two.png"], "two.png: no such file"),     # a sequence of two
    (["--out", "one.png"], "not a directory"),
    (["--out", ""], "--out: an empty path"),
    (["--out", "."], "which this command does not write"),
    (["--out", "clash"], "stages.npz is a directory"),
    (["--save-rrd", "out/corners.csv"], "the name of an output file"),
    (["one.png", "--vcd", "out/report.json"], "--vcd out/report.json: the name of an output"),
    (["one.png", "--vcd", "run.rrd", "--save-rrd", "run.rrd"], "the file --save-rrd writes"),
    (["huge.png"], "corner records hold coordinates up to 65535"),
    (["bomb.png"], "cannot decode"),
    (["bigger-bomb.png"], "decompression bomb"),
    (["--out", "nowhere/out"], "does not exist"),
    (["--save-rrd", "nowhere/deeper/run.rrd"], "does not exist"),
    (["--save-rrd", "out"], "is a directory"),
]


@pytest.mark.parametrize("argv, words", BAD, ids=[" ".join(a) for a, _ in BAD])
def test_bad_input(tmp_path, capsys, monkeypatch, argv, words):
    monkeypatch.chdir(_bad_images(tmp_path))
    out = tmp_path / "out"
    out.mkdir()
    for name, data in EARLIER.items():
        (out / name).write_bytes(data)
    before = sorted(os.listdir(tmp_path))

    code, stdout, stderr = run(argv, capsys)
    assert code == 2
    assert stderr.count("\n") == 1 and words in stderr, stderr
    assert "Traceback" not in stderr and stdout == ""
    assert {p.name: p.read_bytes() for p in out.iterdir()} == EARLIER
    assert sorted(os.listdir(tmp_path)) == before


@pytest.mark.parametrize("argv", [["missing.png"], ["--gaussian", "7"]])
def test_bad_input_from_the_shell(tmp_path, argv):
    done = subprocess.run([sys.executable, "-m", "harris_fpga.sim", *argv, "--out",
                           tmp_path / "out"], capture_output=True, text=True, cwd=tmp_path,
                          timeout=120)
    assert done.returncode == 2
    assert done.stderr.count("\n") == 1 and "error" in done.stderr, done.stderr
    assert done.stdout == "" and not (tmp_path / "out").exists()


@pytest.mark.parametrize("option", ["--grpc-port", "--web-port"])
def test_port_in_use(tmp_path, crop_png, capsys, option):
    with socket.socket() as taken:
        taken.bind(("0.0.0.0", 0))
        taken.listen()
        port = taken.getsockname()[1]
        code, stdout, stderr = run([crop_png, "--viewer", "web", option, port, "--out",
                                    tmp_path / "out"], capsys)
    assert code == 2 and stderr.count("\n") == 1
    assert f"{option} {port}" in stderr and "in use" in stderr
    assert stdout == "" and not (tmp_path / "out").exists()


def test_spawn_without_display_says_how_to_view(tmp_path, crop_png, capsys, monkeypatch):
    _no_display(monkeypatch)
    code, _, stderr = run([crop_png, "--viewer", "spawn", "--out", tmp_path / "out"], capsys)
    assert code == 0
    assert "--viewer web" in stderr and "--save-rrd" in stderr and "rerun FILE" in stderr


def _spawns(monkeypatch):
    """rerun's spawn, recorded instead of run: no window opens. The keyword arguments of each
    call land in the list returned.
    """
    calls = []
    monkeypatch.setattr(rr, "spawn", lambda **kwargs: calls.append(kwargs))
    return calls


def test_spawn_finds_the_viewer_beside_the_interpreter(tmp_path, crop_png, capsys,
                                                        monkeypatch):
    # A display, and a PATH without the environment's commands (its python run directly,
    # the environment not activated): the viewer is the one installed beside the interpreter.
    monkeypatch.setenv("DISPLAY", ":99")
    monkeypatch.setenv("PATH", "/usr/bin:/bin")
    calls = _spawns(monkeypatch)
    code, _, stderr = run([crop_png, "--out", tmp_path / "out"], capsys)
    assert code == 0, stderr
    [call] = calls
    path = call["executable_path"]
    assert os.path.basename(path) == "rerun" and os.access(path, os.X_OK)
    assert os.path.dirname(path) in (sysconfig.get_path("scripts"),
                                     os.path.dirname(sys.executable))
    assert "no display" not in stderr and "no rerun viewer" not in stderr


def test_spawn_without_a_viewer_falls_back_to_none_in_one_line(tmp_path, crop_png, capsys,
                                                              monkeypatch):
    monkeypatch.setenv("DISPLAY", ":99")
    monkeypatch.setattr(cli, "viewer_executable", lambda: None)
    calls = _spawns(monkeypatch)
    code, _, stderr = run([crop_png, "--out", tmp_path / "out"], capsys)
    assert code == 0, stderr
    assert calls == []
    [hint] = [line for line in stderr.splitlines() if "rerun viewer" in line]
    assert hint.startswith(f"no rerun viewer on PATH or beside {sys.executable}: use --viewer "
                           f"web") and f"`{sys.executable} -m rerun_cli FILE`" in hint


def test_help(capsys):
    code, stdout, _ = run(["--help"], capsys)
    assert code == 0
    for option in ("--backend", "--viewer", "--save-rrd", "--threshold", "--budget", "--cell",
                   "--per-cell", "--all-maxima", "--gaussian",
                   "--max-width", "--stall", "--seed", "--vcd", "--out", "--serve-seconds"):
        assert option in stdout


@pytest.mark.parametrize("delay", [0.5, 1.5, 3.0])
def test_ctrl_c_during_start_up_is_one_line(tmp_path, crop_png, delay):
    proc = start_to_interrupt("harris_fpga.sim", crop_png, "--out", tmp_path / "out")
    time.sleep(delay)
    proc.send_signal(signal.SIGINT)
    _out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert err.splitlines()[-1] == "python -m harris_fpga.sim: interrupted; nothing written"
    assert "Traceback" not in err and err.count("interrupted") == 1
    assert not (tmp_path / "out").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["crop.png"]


def test_sigterm_mid_run_leaves_nothing(tmp_path, monkeypatch):
    from harris_fpga.sim.verilator import compile_model
    compile_model(replace(FRONT_END, max_width=640))  # the run, not a compile, is stopped
    # A frame long enough to be stopped in the middle: heavy stalls stretch its cycles.
    image = tmp_path / "frame.png"
    Image.fromarray(np.random.default_rng(3).integers(0, 256, (480, 640), np.uint8)).save(image)
    temp = tmp_path / "tmp"
    temp.mkdir()
    out = tmp_path / "out"
    out.mkdir()
    for name, data in EARLIER.items():
        (out / name).write_bytes(data)
    env = dict(os.environ, TMPDIR=str(temp))
    proc = subprocess.Popen([sys.executable, "-m", "harris_fpga.sim", image, "--out", out,
                             "--backend", "verilator", "--max-width", "640", "--stall", "0.9",
                             "--viewer", "none"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env)
    for line in proc.stderr:            # the first quarter's progress: the run is under way
        if line.startswith("simulating:"):
            break
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 143, err
    assert err.splitlines()[-1] == "python -m harris_fpga.sim: terminated; nothing written"
    assert {p.name: p.read_bytes() for p in out.iterdir()} == EARLIER
    assert sorted(p.name for p in tmp_path.iterdir()) == ["frame.png", "out", "tmp"]
    assert list(temp.iterdir()) == []


@pytest.mark.parametrize("seconds", ["inf", "1e300"])
def test_serve_seconds_any_length(seconds, monkeypatch, capsys):
    args = cli.build_parser().parse_args(["--serve-seconds", seconds, "--viewer", "web"])
    naps = []

    def sleep(s):
        naps.append(s)
        raise KeyboardInterrupt           # the user stops it

    monkeypatch.setattr(cli.time, "sleep", sleep)
    cli._serve(type("Dashboard", (), {"url": "http://x"})(), args.serve_seconds)
    assert naps == [3600]


def test_compiling_says_so_with_the_seconds(capsys):
    with cli._compiling():
        pass
    lines = capsys.readouterr().err.splitlines()
    assert lines == ["compiling the Verilator model for this design, first run only…",
                     "compiling the Verilator model for this design, first run only: 0 s"]


def test_out_on_a_mount_point(tmp_path, tiny_png, capsys, monkeypatch):
    _no_display(monkeypatch)
    with tmpfs(tmp_path / "mnt") as mnt:
        _earlier(mnt)
        # The recording, staged in the mount, is copied out of it.
        rrd = tmp_path / "run.rrd"
        code, _, stderr = run([tiny_png, "--out", mnt, "--save-rrd", rrd], capsys)
        assert code == 0, stderr
        check_outputs(mnt, tiny_png, front_end(tiny_png), "pysim")
        assert sorted(os.listdir(mnt)) == sorted(OUTPUT_FILES)     # no staging inside
        assert os.path.ismount(mnt)
        assert sorted(os.listdir(tmp_path)) == ["mnt", "run.rrd", "tiny.png"]  # nor beside
        assert "/stages/gray" in rr.chunk.RrdReader(rrd).store().schema().entity_paths()


def test_out_through_a_symbolic_link(tmp_path, tiny_png, capsys, monkeypatch):
    _no_display(monkeypatch)
    _earlier(tmp_path / "real")
    (tmp_path / "link").symlink_to("real")
    code, stdout, stderr = run([tiny_png, "--out", tmp_path / "link"], capsys)
    assert code == 0, stderr
    assert os.readlink(tmp_path / "link") == "real"
    check_outputs(tmp_path / "real", tiny_png, front_end(tiny_png), "pysim")
    assert sorted(os.listdir(tmp_path / "real")) == sorted(OUTPUT_FILES)
    assert sorted(os.listdir(tmp_path)) == ["link", "real", "tiny.png"]
    assert f"wrote {tmp_path / 'link'}/" in stdout


def test_waveform_and_recording_in_out_land_with_the_run(tmp_path, capsys, monkeypatch):
    _no_display(monkeypatch)
    # Smaller still: the waveform of every signal takes 18 MB for these 96 pixels.
    image = tmp_path / "mini.png"
    Image.fromarray(load_gray(default_image_path())[40:48, 130:142]).save(image)
    out = tmp_path / "out"
    _earlier(out)
    code, _, stderr = run([image, "--backend", "pysim", "--out", out, "--vcd", out / "wave.vcd",
                           "--save-rrd", out / "run.rrd"], capsys)
    assert code == 0, stderr
    ours = sorted(OUTPUT_FILES + ("run.rrd", "wave.vcd"))
    assert sorted(os.listdir(out)) == ours
    report = check_outputs(out, image, front_end(image), "pysim")
    assert sorted(report["files"]) == ours
    with open(out / "wave.vcd") as vcd:
        lines = vcd.read().splitlines()
    # Every cycle of the run, in femtoseconds of pysim's 10 ns clock.
    assert "$timescale 1 fs $end" in lines and "$enddefinitions $end" in lines
    assert int([line for line in lines if line.startswith("#")][-1][1:]) == (
        report["cycles"] * 10_000_000)
    assert "/stages/gray" in rr.chunk.RrdReader(out / "run.rrd").store().schema().entity_paths()

    # A later run knows them for this command's own, and replaces the directory whole.
    code, _, stderr = run([image, "--out", out], capsys)
    assert code == 0, stderr
    assert sorted(os.listdir(out)) == sorted(OUTPUT_FILES)
    assert sorted(os.listdir(tmp_path)) == ["mini.png", "out"]


def _write_fails(image, out, capsys, reason):
    """A run into ``out``, which holds :data:`EARLIER`, whose outputs cannot be written for
    ``reason``: one line, exit status 2, the earlier files kept.
    """
    _earlier(out)
    code, stdout, stderr = run([image, "--out", out, "--viewer", "none"], capsys)
    assert code == 2
    assert stderr.splitlines()[-1] == (
        f"python -m harris_fpga.sim: error: --out {out}: cannot write the outputs: {reason}; "
        f"the earlier outputs are kept")
    assert "Traceback" not in stderr and "wrote" not in stdout
    assert _contents(out) == EARLIER


def test_a_full_disk_keeps_the_earlier_outputs(tmp_path, tiny_png, capsys):
    # Four pages of 4 KiB: the earlier run's two files, and half of the next run's.
    with tmpfs(tmp_path / "disk", "16k") as disk:
        _write_fails(tiny_png, disk / "out", capsys, "No space left on device")
        assert os.listdir(disk) == ["out"]


@pytest.mark.parametrize("code", [errno.EROFS, errno.EACCES, errno.EDQUOT],
                         ids=errno.errorcode.get)
def test_an_error_writing_the_outputs_is_one_line(tmp_path, tiny_png, capsys, monkeypatch,
                                                  code):
    def failing(path, gray, corners):
        raise OSError(code, os.strerror(code))

    monkeypatch.setattr(outputs, "_overlay_png", failing)
    _write_fails(tiny_png, tmp_path / "out", capsys, os.strerror(code))
    assert sorted(os.listdir(tmp_path)) == ["out", "tiny.png"]


@pytest.mark.parametrize("name, status, how", [("SIGINT", 130, "interrupted"),
                                               ("SIGTERM", 143, "terminated")])
def test_a_signal_once_the_outputs_are_written_says_so(tmp_path, tiny_png, name, status, how):
    out = tmp_path / "out"
    _earlier(out)
    done = run_signalled_once_written(name, "harris_fpga.sim", tiny_png, "--out", out,
                                      "--viewer", "none")
    assert done.returncode == status, done.stderr
    assert done.stderr.splitlines()[-1] == (
        f"python -m harris_fpga.sim: {how}; the outputs were already written to {out}")
    assert "Traceback" not in done.stderr
    check_outputs(out, tiny_png, front_end(tiny_png), "pysim")
    assert sorted(os.listdir(tmp_path)) == ["out", "tiny.png"]


def test_image_piped_into_stdin(tmp_path, tiny_png):
    out = tmp_path / "out"
    done = subprocess.run([sys.executable, "-m", "harris_fpga.sim", "/dev/stdin", "--out", out,
                           "--viewer", "none"], input=tiny_png.read_bytes(),
                          capture_output=True, timeout=300)
    assert done.returncode == 0, done.stderr.decode()
    assert "/dev/stdin: 24×16" in done.stdout.decode()
    check_outputs(out, tiny_png, front_end(tiny_png), "pysim")
