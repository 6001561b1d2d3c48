"""``python -m harris_fpga.sim PATH...`` on sequences: every input kind, the outputs against
the golden model of the frames back to back, both engines, and every bad input.

The frames are 32×20 crops of the built-in sequence (a few seconds a frame in Amaranth's
simulator, and within the made-up ``test`` video mode); the built-in sequence itself, 256×192,
runs on Verilator. Every Verilator run elaborates for 256-pixel lines, so the session compiles
one model.
"""

import json
import os
from dataclasses import replace

import numpy as np
import pytest
import rerun as rr
from PIL import Image

from harris_fpga.config import FRONT_END
from harris_fpga.frames import builtin_sequence, open_frames
from harris_fpga.model import STAGES, harris_sequence, primed_threshold
from harris_fpga.outputs import OUTPUT_FILES, read_corners_csv
from harris_fpga.sequence_outputs import CORNERS_HEADER, FRAMES_HEADER, SEQUENCE_FILES
from harris_fpga.sim import sequence_cli
from harris_fpga.sim.sequence_run import SequenceRun
from tests.sim.test_cli import EARLIER, run

#: The line buffers of every Verilator run here: the built-in sequence's width.
WIDE = 256


@pytest.fixture(autouse=True)
def _no_display(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)


def tiny_frames(n):
    """``n`` 32×20 frames of real content in motion: crops of the built-in sequence."""
    return [gray[60:80, 100:132].copy() for _, _, gray in builtin_sequence(n)]


def euroc_folder(root, frames):
    """The frames as a EuRoC camera folder, ``mav0/cam0/data/<nanoseconds>.png``."""
    folder = root / "mav0" / "cam0" / "data"
    folder.mkdir(parents=True)
    for i, gray in enumerate(frames):
        Image.fromarray(gray).save(folder / f"{1403636579763555584 + 50_000_000 * i}.png")
    return folder


def mp4(path, frames, rate=10):
    """The frames as an H.264 MP4 (lossy: what the command reads is what PyAV decodes)."""
    import av
    with av.open(str(path), "w") as container:
        stream = container.add_stream("libx264", rate=rate)
        stream.height, stream.width = frames[0].shape
        stream.pix_fmt = "yuv420p"
        for gray in frames:
            rgb = np.repeat(gray[..., None], 3, axis=2)
            container.mux(stream.encode(av.VideoFrame.from_ndarray(rgb, format="rgb24")))
        container.mux(stream.encode(None))
    return path


def design(frames, **options):
    """The configuration every frame of a run is presented with: the default front end, the
    first frame's threshold primed by the whole-frame model.
    """
    config = replace(FRONT_END, **{"max_width": frames[0].shape[1], **options})
    return config.at(threshold=primed_threshold(frames[0], config))


def corners_by_frame(text):
    """A sequence's ``corners.csv`` as ``{frame: N×5 records}``."""
    lines = text.splitlines()
    assert tuple(lines[0].split(",")) == CORNERS_HEADER
    rows = {}
    for line in lines[1:]:
        frame, rest = line.split(",", 1)
        rows.setdefault(int(frame), []).append(rest)
    header = ",".join(CORNERS_HEADER[1:])
    return {frame: read_corners_csv("\n".join([header, *body]))
            for frame, body in rows.items()}


def decoded(path):
    """The frames of a video, as PyAV decodes them (RGB)."""
    import av
    with av.open(str(path)) as container:
        return [frame.to_ndarray(format="rgb24") for frame in container.decode(video=0)]


def check_outputs(out, frames, config, numbers=None, *, stages=None, bit_exact=True):
    """Every output against :func:`harris_sequence` of the frames; returns the report.

    ``stages``: the frames whose stages were checked (default: the last).
    """
    numbers = list(range(len(frames))) if numbers is None else numbers
    want = harris_sequence([(gray, config) for gray in frames])
    assert sorted(os.listdir(out)) == sorted(SEQUENCE_FILES)
    lines = (out / "frames.csv").read_text().splitlines()
    assert tuple(lines[0].split(",")) == FRAMES_HEADER
    rows = [dict(zip(FRAMES_HEADER, map(int, line.split(",")))) for line in lines[1:]]
    assert [row["frame"] for row in rows] == numbers
    for row, model in zip(rows, want):
        assert row["threshold"] == model["threshold"]
        assert row["corners"] == len(model["corners"])
        assert row["bit_exact"] == int(bit_exact)
    got = corners_by_frame((out / "corners.csv").read_text())
    for number, model in zip(numbers, want):
        np.testing.assert_array_equal(got.get(number, np.zeros((0, 5))), model["corners"])
    report = json.loads((out / "report.json").read_text())
    h, w = frames[0].shape
    assert (report["frames"], report["pixels"]) == (len(frames), len(frames) * w * h)
    assert report["corners"] == sum(len(m["corners"]) for m in want)
    assert report["bit_exact"] is bit_exact
    assert [f["frame"] for f in report["per_frame"]] == numbers
    assert [f["cycles"] for f in report["per_frame"]] == [row["cycles"] for row in rows]
    assert all(row["cycles"] >= w * h for row in rows)
    assert report["stages_checked"] == (numbers[-1:] if stages is None else stages)
    assert [row["detector"] for row in report["tracking"]] == [
        "ours (hardware)", "scikit-image Harris", "OpenCV goodFeaturesToTrack"]
    assert set(report["reference"]) == {"strongest", "same_rule"}
    video = decoded(out / "overlay.mp4")
    assert len(video) == len(frames)
    assert video[0].shape == (h + h % 2, w + w % 2, 3)
    return report


def test_euroc_folder_with_recording(tmp_path, capsys):
    frames = tiny_frames(2)
    folder = euroc_folder(tmp_path, frames)
    out, rrd = tmp_path / "out", tmp_path / "run.rrd"
    code, stdout, stderr = run([folder, "--timing", "none", "--out", out, "--save-rrd", rrd],
                               capsys)
    assert code == 0, stderr
    lines = stdout.splitlines()
    assert lines[0] == (f"{folder}: 2 frames of 32×20, timing none (back to back), "
                        f"gaussian 3, max width 32")
    assert "bit exact against the golden model: yes" in stdout
    assert "tracking over 1 transition (" in stdout
    # The dashboard shows every frame's stages, so they are captured, and checked.
    check_outputs(out, frames, design(frames), stages=[0, 1])
    store = rr.chunk.RrdReader(rrd).store()
    entities = set(store.schema().entity_paths())
    assert {"/input/image", "/input/corners", "/input/tracks", "/input/grid", "/agreement",
            "/stats/corners", "/stats/threshold", "/stats/track_survival",
            "/stats/sim_pixels_per_second"} <= entities
    assert {f"/stages/{name}" for name in STAGES} <= entities
    assert {"frame", "row", "cycle"} <= {c.name for c in store.schema().index_columns()}


def test_video_with_a_frame_range(tmp_path, capsys):
    video = mp4(tmp_path / "clip.mp4", tiny_frames(4))
    frames = [gray for _, _, gray in open_frames([str(video)])]
    code, stdout, stderr = run([video, "--frames", "1:4:2", "--timing", "none", "--out",
                                tmp_path / "out", "--viewer", "none"], capsys)
    assert code == 0, stderr
    assert stdout.startswith(f"{video}: 2 frames of 32×20")
    check_outputs(tmp_path / "out", frames[1::2], design(frames[1::2]), numbers=[1, 3])


def test_several_files_and_a_glob(tmp_path, capsys):
    frames = tiny_frames(2)
    paths = []
    for i, gray in enumerate(frames):
        paths.append(tmp_path / f"f{i}.png")
        Image.fromarray(gray).save(paths[-1])
    runs = {}
    for name, given in (("files", paths), ("glob", [tmp_path / "f*.png"])):
        out = tmp_path / name
        code, _, stderr = run([*given, "--timing", "none", "--out", out, "--viewer", "none"],
                              capsys)
        assert code == 0, stderr
        check_outputs(out, frames, design(frames))
        runs[name] = [(out / f).read_bytes() for f in ("corners.csv", "frames.csv")]
    assert runs["files"] == runs["glob"]


def test_builtin_sequence_on_verilator(tmp_path, capsys):
    source = builtin_sequence(3)
    frames = [gray for _, _, gray in source]
    code, stdout, stderr = run(["--builtin-sequence", "3", "--timing", "none", "--out",
                                tmp_path / "out", "--viewer", "none"], capsys)
    assert code == 0, stderr
    assert stdout.startswith("the built-in sequence (mixed camera motion): 3 frames of "
                             "256×192, timing none")
    assert "backend: verilator (chosen: " in stdout
    report = check_outputs(tmp_path / "out", frames, design(frames))
    assert all(row["truth_survival_mean"] > 0.5 for row in report["tracking"])
    assert "against the true motion" in stdout


def test_both_engines_at_a_video_timing(tmp_path, capsys):
    """The design holds each frame's first pixel while it takes the frame's threshold, so a
    camera's input stalls at any timing: the run says where and exits 1, and both engines
    agree cycle for cycle (the made-up ``test`` mode keeps Amaranth's simulator quick).
    """
    frames = tiny_frames(2)
    folder = euroc_folder(tmp_path, frames)
    outputs = {}
    for backend in ("pysim", "verilator"):
        out = tmp_path / backend
        code, stdout, stderr = run([folder, "--timing", "test", "--backend", backend,
                                    "--max-width", WIDE, "--check-stages", "all",
                                    "--out", out, "--viewer", "none"], capsys)
        assert code == 1, stderr
        report = check_outputs(out, frames, design(frames, max_width=WIDE), stages=[0, 1])
        assert report["timing"] == "test" and report["input_stalls"] > 0
        first = next(f for f in report["per_frame"] if f["input_stalls"])
        assert (f"error: the input stalled at frame {first['frame']}, cycle "
                f"{first['first_stall_cycle']:,}: the hardware did not keep up with test"
                in stderr.splitlines()[-1])
        assert "bit exact against the golden model: yes (every frame's corners and threshold, "\
               "every frame's stages)" in stdout
        outputs[backend] = [(out / f).read_bytes() for f in ("corners.csv", "frames.csv")]
    assert outputs["pysim"] == outputs["verilator"]


def _bad_inputs(root):
    frames = tiny_frames(2)
    euroc_folder(root / "good", frames)
    (root / "empty").mkdir()
    for name, grays in (("mixed", [frames[0], frames[1][:, :30]]),
                        ("big", [np.zeros((30, 40), np.uint8)] * 2),
                        ("huge", [np.zeros((2, 1921), np.uint8)] * 2)):
        (root / name).mkdir()
        for i, gray in enumerate(grays):
            Image.fromarray(gray).save(root / name / f"{i}.png")
    (root / "stray").mkdir()
    Image.fromarray(frames[0]).save(root / "stray" / "0.png")
    (root / "stray" / "notes.txt").write_text("not a frame\n")
    clip = mp4(root / "clip.mp4", frames).read_bytes()
    (root / "cut.mp4").write_bytes(clip[:-200])
    Image.fromarray(frames[0]).save(root / "a.png")
    return root


GOOD = "good/mav0/cam0/data"

BAD = [
    (["empty"], "empty: the folder holds no frames"),
    (["mixed"], "1.png: the frame is 30×20, but the first frame (0.png) is 32×20"),
    (["stray"], "notes.txt: not an image Pillow can read"),
    (["cut.mp4"], "cut.mp4: cannot read the video"),
    (["nothing*.png"], "nothing*.png: no file matches the pattern"),
    (["a.png", "cut.mp4"], "a video is given alone"),
    ([GOOD, "--frames", "5:9"], "frames 5:9 lie outside its 2 frames (0 to 1)"),
    (["--builtin-sequence", "4", "--frames", "4:"], "frames 4: lie outside its 4 frames"),
    ([GOOD, "--frames", "x"], "--frames"),
    ([GOOD, "--frames", "0:2:0"], "--frames"),
    ([GOOD, "--stall", "0.2"], "--stall needs --timing none"),
    (["big", "--timing", "test"], "the 40×30 frames are larger than test's 32×20 active area"),
    (["huge"], "the 1921×2 frames are larger than every video mode (up to 1920×1080): use "
               "--timing none"),
    ([GOOD, "--timing", "1x1@60"], "--timing"),
    ([GOOD, "--max-width", "16"], "the frame is 32 pixels wide, more than --max-width 16"),
    ([GOOD, "--vcd", "w.vcd"], "--vcd is for one image"),
    ([GOOD, "--save-rrd", "out/frames.csv"], "--save-rrd out/frames.csv: the name of an output"),
    ([GOOD, "--check-stages", "some"], "--check-stages"),
    (["a.png", "--frames", "0:1"], "--frames is for a sequence"),
    (["a.png", "--timing", "none"], "--timing is for a sequence"),
    (["a.png", "--check-stages", "all"], "--check-stages is for a sequence"),
    (["--builtin-sequence", "3", "a.png"], "--builtin-sequence takes no PATH, not a.png"),
    (["--builtin-sequence", "0"], "--builtin-sequence"),
    ([GOOD, "--out", "a.png"], "not a directory"),
]


@pytest.fixture
def earlier(tmp_path):
    """An output folder holding an earlier run's files, which a failed run must leave."""
    out = tmp_path / "out"
    out.mkdir()
    for name, data in EARLIER.items():
        (out / name).write_bytes(data)
    yield out
    assert {p.name: p.read_bytes() for p in out.iterdir()} == EARLIER


@pytest.mark.parametrize("argv, words", BAD, ids=[" ".join(a) for a, _ in BAD])
def test_bad_input(tmp_path, earlier, capsys, monkeypatch, argv, words):
    monkeypatch.chdir(_bad_inputs(tmp_path))
    before = sorted(os.listdir(tmp_path))
    code, stdout, stderr = run([*argv, *(["--out", "out"] if "--out" not in argv else [])],
                               capsys)
    assert code == 2
    assert stderr.count("\n") == 1 and words in stderr, stderr
    assert "Traceback" not in stderr and stdout == ""
    assert sorted(os.listdir(tmp_path)) == before


def test_interrupted_sequence_writes_nothing(tmp_path, earlier, capsys, monkeypatch):
    folder = euroc_folder(tmp_path, tiny_frames(2))
    add = SequenceRun.add

    def interrupted(self, result, *, last):
        if result.index == 1:           # a frame in, its outputs begun
            raise KeyboardInterrupt
        return add(self, result, last=last)

    monkeypatch.setattr(SequenceRun, "add", interrupted)
    code, _, stderr = run([folder, "--timing", "none", "--out", earlier, "--save-rrd",
                           tmp_path / "run.rrd"], capsys)
    assert code == 130
    assert stderr.splitlines()[-1] == "python -m harris_fpga.sim: interrupted; nothing written"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mav0", "out"]


def test_mismatch_names_the_frames(tmp_path, capsys, monkeypatch):
    frames = tiny_frames(2)
    folder = euroc_folder(tmp_path, frames)
    from harris_fpga.sim import sequence
    simulate_sequence = sequence.simulate_sequence

    def corrupted(*args, **kwargs):
        for result in simulate_sequence(*args, **kwargs):
            if result.index == 0:
                result.corners = result.corners.copy()
                result.corners[0, 2] += 1
            else:
                result.threshold += 1
            yield result

    monkeypatch.setattr(sequence, "simulate_sequence", corrupted)
    out = tmp_path / "out"
    code, stdout, stderr = run([folder, "--timing", "none", "--out", out, "--viewer", "none"],
                               capsys)
    assert code == 1
    assert stderr.splitlines()[-1] == ("error: the hardware differs from the golden model in "
                                       "frame 0 (corners), frame 1 (threshold)")
    assert "bit exact against the golden model: NO" in stdout
    assert [line.split(",")[-1] for line in (out / "frames.csv").read_text().splitlines()] \
        == ["bit_exact", "0", "0"]
    report = json.loads((out / "report.json").read_text())
    assert report["bit_exact"] is False
    assert [f["differs"] for f in report["per_frame"]] == [["corners"], ["threshold"]]


def test_one_image_keeps_its_outputs(tmp_path, capsys):
    """One image: today's lines and files, and the second agreement figure beside the first
    (a line after its line, ``reference_same_rule`` after ``reference``).
    """
    from harris_fpga.reference import agreements
    gray = tiny_frames(1)[0]
    image = tmp_path / "frame.png"
    Image.fromarray(gray).save(image)
    out = tmp_path / "out"
    code, stdout, stderr = run([image, "--out", out, "--viewer", "none"], capsys)
    assert code == 0, stderr
    lines = stdout.splitlines()
    config = design([gray])
    model = harris_sequence([(gray, config)])[0]["corners"]
    n = len(model)
    assert lines[0] == f"{image}: 32×20, gaussian 3, max width 32"
    assert lines[1].startswith("backend: pysim (chosen: Amaranth's simulator finishes this "
                               "frame in about ")
    assert lines[2].startswith("corners: the 8 strongest per 32-px cell, budget 500")
    assert lines[3].startswith(f"{n} corners, the 8 strongest per 32-px cell")
    assert lines[4].startswith(f"scikit-image agreement ({n} strongest against ")
    figures = agreements(gray, model, config)["same_rule"]
    assert lines[5] == (f"scikit-image agreement under the same grid rule ({n} against its "
                        f"{figures['n']} kept by the hardware's cells and count, 2 px): "
                        f"precision {figures['precision']:.3f}, recall "
                        f"{figures['recall']:.3f}, F1 {figures['f1']:.3f}")
    assert lines[6:] == ["bit exact against the golden model: yes",
                         f"wrote {out}/{{corners.csv,stages.npz,overlay.png,report.json}}"]
    assert sorted(os.listdir(out)) == sorted(OUTPUT_FILES)
    np.testing.assert_array_equal(read_corners_csv((out / "corners.csv").read_text()), model)
    report = json.loads((out / "report.json").read_text())
    assert list(report) == ["width", "height", "backend", "config", "cycles", "pixels",
                            "cycles_per_pixel", "corners", "bit_exact", "reference",
                            "reference_same_rule", "threshold", "wall_s", "timings", "files"]
    assert sorted(report["timings"]) == ["check_wait_s", "compile_s", "dashboard_s",
                                         "decode_s", "reference_wait_s", "run_s"]
    assert report["reference_same_rule"] == dict(
        {key: round(figures[key], 4) for key in ("precision", "recall", "f1")},
        n=figures["n"], ours=n, tolerance_px=2)


@pytest.mark.parametrize("viewer, option", [("web", "server_memory_limit"),
                                            ("spawn", "memory_limit")])
def test_dashboard_bounds_the_viewers_memory(viewer, option, monkeypatch):
    from harris_fpga.dashboard import display_scales
    from harris_fpga.model import harris_stages
    from harris_fpga.sequence_dashboard import MEMORY_LIMIT, SequenceDashboard
    calls = {}
    monkeypatch.setattr(rr.RecordingStream, "serve_grpc",
                        lambda self, **kwargs: calls.setdefault("web", kwargs))
    monkeypatch.setattr(rr, "spawn", lambda **kwargs: calls.setdefault("spawn", kwargs))
    monkeypatch.setattr(rr, "serve_web_viewer", lambda **kwargs: None)
    gray = tiny_frames(1)[0]
    dashboard = SequenceDashboard(gray=gray, scales=display_scales(harris_stages(gray)),
                                  viewer=viewer)
    dashboard.start()
    dashboard.close()
    assert calls[viewer][option] == MEMORY_LIMIT


def test_frame_failing_mid_run_writes_nothing(tmp_path, earlier, capsys):
    """A frame whose header reads but whose pixels do not: known only when it is reached."""
    import io
    folder = euroc_folder(tmp_path, tiny_frames(2))
    data = io.BytesIO()
    Image.fromarray(tiny_frames(3)[2]).save(data, format="PNG")
    cut = folder / "9999999999999999999.png"
    cut.write_bytes(data.getvalue()[:len(data.getvalue()) // 2])
    code, _, stderr = run([folder, "--timing", "none", "--out", earlier, "--viewer", "none"],
                          capsys)
    assert code == 2
    assert stderr.splitlines()[-1] == (f"python -m harris_fpga.sim: error: {cut}: cannot "
                                       f"decode the image (image file is truncated)")
    assert "Traceback" not in stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mav0", "out"]


def test_engine_choice_counts_the_blanking():
    from harris_fpga.sim.choice import PYSIM_CYCLES_PER_S, choose_backend, duration
    from harris_fpga.video_modes import MODES
    config = replace(FRONT_END, max_width=32)
    pixels, cycles = 3 * 32 * 20, 3 * MODES["640x480@60"].frame_cycles
    assert choose_backend(pixels, config, cycles=cycles) == (
        "verilator", f"Amaranth's simulator would need about "
                     f"{duration(cycles / PYSIM_CYCLES_PER_S)} for 1,920 pixels (1,260,000 "
                     f"cycles with blanking)")
    assert choose_backend(pixels, config, cycles=pixels) == (
        "pysim", f"Amaranth's simulator finishes the 1,920 pixels in about "
                 f"{duration(pixels / PYSIM_CYCLES_PER_S)}")
    assert sequence_cli.default_mode(32, 20).name == "640x480@60"
    assert sequence_cli.default_mode(641, 480).name == "800x600@60"
    assert sequence_cli.default_mode(1280, 600).name == "1280x720@60"
    assert sequence_cli.default_mode(1921, 2) is None
