"""The benchmark end to end at ``--tiny`` scale: it runs, and its outputs keep their schema.

The figures of a tiny run describe nothing, so only their types and consistency are checked,
never their values against a speed.
"""

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from harris_fpga.bench.__main__ import main
from harris_fpga.bench.boards import Variant, build_variant, load_reports
from harris_fpga.bench.markdown import _boards as boards_section
from harris_fpga.bench.markdown import variants_table
from harris_fpga.bench.checkerboard import localisation, render_checkerboard
from harris_fpga.bench.quality import WARPS
from harris_fpga.bench.references import BUCKETED, DETECTORS
from harris_fpga.photos import PHOTOS
from harris_fpga.bench.run import SCHEMA_VERSION, _boards, plan
from harris_fpga.bench.video import VIDEO_MODES, frame_rates
from harris_fpga.config import HarrisConfig

DOCS = Path(__file__).resolve().parents[2] / "docs"
PAGE, NOTES = DOCS / "performance.md", DOCS / "benchmark.md"
TIMED = ("verilator", "golden_model", "skimage", "pysim", "pysim_viewer", "pysim_vcd")


def _positive(value):
    return isinstance(value, (int, float)) and not isinstance(value, bool) and value > 0 \
        and math.isfinite(value)


def _board_report(board, max_width):
    used = lambda u, a: dict(used=u, available=a)
    return dict(board=board, device="test", clock_mhz=50.0, fmax_mhz=60.0, timing_met=True,
                config=HarrisConfig(max_width=max_width).to_json(), luts=used(4000, 5280),
                ffs=used(3000, 5280), brams=used(20, 30), dsps=used(4, 8),
                bitstream="top.bin", build_s=60.0,
                critical_path={"delay_ns": 16.1, "from": "a", "to": "b", "to_input": "data",
                               "logic_levels": 3, "routing_ns": 9.0},
                dsp_timing="timed as registers")


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """One ``--quick --tiny`` run, with one earlier board report for it to reuse."""
    out = tmp_path_factory.mktemp("bench")
    (out / "boards" / "testboard").mkdir(parents=True)
    (out / "boards" / "testboard" / "report.json").write_text(
        json.dumps(_board_report("testboard", 320)))
    # Both sizes fit the 320-pixel design, which the simulator tests compile too.
    code = main(["--out", str(out), "--quick", "--tiny", "--frames", "32x24,48x8"])
    return code, out


def test_tiny_run_writes_both_files(tiny_run, capsys):
    code, out = tiny_run
    assert code == 0
    bench = json.loads((out / "bench.json").read_text())
    markdown = (out / "bench.md").read_text()
    assert bench["schema_version"] == SCHEMA_VERSION
    assert bench["plan"]["quick"] and bench["plan"]["tiny"]
    assert _headings(markdown) == _headings(PAGE.read_text())
    assert "*quoted*" in markdown


def _headings(markdown):
    return [line for line in markdown.splitlines() if line.startswith("#")]


def test_page_links_to_the_notes_on_every_table(tiny_run):
    # The generated page holds the tables; what they measure is said once, in the notes.
    markdown = (tiny_run[1] / "bench.md").read_text()
    anchors = re.findall(r"\(benchmark\.md#([a-z-]+)\)", markdown)
    sections = [line[3:].lower().replace(" ", "-") for line in NOTES.read_text().splitlines()
                if line.startswith("## ")]
    assert anchors == sections
    assert sum(line.startswith("## ") for line in markdown.splitlines()) == len(sections)


def test_throughput_schema(tiny_run):
    bench = json.loads((tiny_run[1] / "bench.json").read_text())
    rows = bench["throughput"]
    assert {(r["width"], r["height"], r["stall"]) for r in rows} == {
        (32, 24, 0.0), (32, 24, 0.3), (48, 8, 0.0), (48, 8, 0.3)}
    for r in rows:
        assert r["pixels"] == r["width"] * r["height"]
        assert r["cycles"] > r["pixels"] and r["latency_cycles"] > 0
        assert r["cycles_per_pixel"] == pytest.approx(r["cycles"] / r["pixels"])
        assert r["max_width"] >= r["width"]


def test_speed_schema(tiny_run):
    speed = json.loads((tiny_run[1] / "bench.json").read_text())["speed"]
    for key in TIMED:
        row = speed[key]
        assert _positive(row["median_s"]) and _positive(row["pixels_per_s"])
        assert len(row["samples_s"]) >= 1
    for key in ("verilator", "pysim", "pysim_viewer", "pysim_vcd"):
        assert speed[key]["bit_exact"] is True
    assert speed["verilator_compile_s"] is None          # --quick reuses the cached model
    assert all(_positive(v) for v in speed["ratios"].values())
    assert speed["pysim_viewer"]["rrd_bytes"] > 0 and speed["pysim_vcd"]["vcd_bytes"] > 0


def test_pysim_rate_schema(tiny_run):
    rate = json.loads((tiny_run[1] / "bench.json").read_text())["pysim_rate"]
    assert rate["photo"] == "astronaut.jpg" and rate["band"] == [32, 4]
    for key, units in (("front_end", True), ("plain", False)):
        row = rate[key]
        assert row["bit_exact"] is True and row["pixels"] == 32 * 4 < row["cycles"]
        assert len(row["wall_s"]) == len(row["cpu_s"]) == rate["repeats"]
        assert row["cycles_per_cpu_s"] == pytest.approx(row["cycles"] / row["median_cpu_s"])
        assert row["cycles_per_s"] == pytest.approx(row["cycles"] / row["median_wall_s"])
        # The line buffers are the whole photo's, as the main command builds them for it.
        assert row["config"]["max_width"] == rate["photo_size"][0]
        assert (row["config"]["cell"] is not None) == row["config"]["subpixel"] == units
    assert rate["front_end_slowdown"] == pytest.approx(
        rate["plain"]["cycles_per_cpu_s"] / rate["front_end"]["cycles_per_cpu_s"])


def test_sequence_schema(tiny_run):
    seq = json.loads((tiny_run[1] / "bench.json").read_text())["sequence"]
    assert (seq["mode"], seq["frame"], seq["frames"]) == ("test", [32, 20], 4)
    assert seq["bit_exact"] is True and seq["tapped_bit_exact"] is True
    assert seq["mismatched_frames"] == []
    assert seq["active_pixels"] == 4 * 32 * 20
    # The last frame starts on its period, 3 frames of the test mode's 40×24 cycles in.
    assert seq["cycles"] > 3 * 40 * 24 + 19 * 40
    for key in ("run_s", "harness_cpu_s", "pixels_per_s", "cycles_per_s", "pixels_per_cpu_s"):
        assert _positive(seq[key]), key
    assert seq["pixels_per_s"] == pytest.approx(seq["active_pixels"] / seq["run_s"])
    assert all(_positive(v) for v in seq["peak_rss_bytes"].values())
    assert seq["input_stalls"] >= seq["max_frame_stalls"] >= 0
    assert seq["compiled"] == (seq["compile_s"] > 0)
    assert seq["config"]["cell"] and seq["config"]["subpixel"] and seq["config"]["budget"]


def test_sequence_alone(tiny_run, tmp_path, capsys):
    assert main(["--out", str(tmp_path), "--quick", "--tiny", "--sequence-only"]) == 0
    figures = json.loads((tmp_path / "sequence.json").read_text())
    assert figures["sequence"]["bit_exact"] is True and figures["plan"]["tiny"]
    assert not (tmp_path / "bench.json").exists()
    assert "| Input stalls |" in capsys.readouterr().out


def test_agreement_schema(tiny_run):
    bench = json.loads((tiny_run[1] / "bench.json").read_text())
    assert [r["photo"] for r in bench["agreement"]] == list(PHOTOS)
    for r in bench["agreement"]:
        if "error" in r:
            continue
        for g in ("g5", "g3"):
            assert set(r[g]) == {"precision", "recall", "f1", "n", "ours"}
            assert 0 <= r[g]["f1"] <= 1


def test_quality_schema(tiny_run):
    q = json.loads((tiny_run[1] / "bench.json").read_text())["quality"]
    rows = q["localisation"]["rows"]
    assert {r["gaussian"] for r in rows} == {3, 5}
    assert {r["detector"] for r in rows} == set(DETECTORS) - {BUCKETED}
    for r in rows:
        assert 0 <= r["detection_rate"] <= 1 and r["n_true"] > 0
    rep = [r for r in q["repeatability"] if "error" not in r]
    assert {(r["warp"], r["detector"]) for r in rep} == {
        (w, d) for w in WARPS for d in DETECTORS}
    assert all(0 <= v <= 1 for r in rep for v in r["repeatability"].values())
    assert all(0 < r["bucketed"] <= 1 and 0 < r["strongest"] <= 1 for r in q["coverage"])
    for run in q["settling"]["runs"]:
        assert len(run["counts"]) == len(run["thresholds"]) > 1
        assert run["thresholds"][0] == run["start_threshold"]


def test_reused_board_report(tiny_run):
    bench = json.loads((tiny_run[1] / "bench.json").read_text())
    (board,) = bench["boards"]
    assert board["board"] == "testboard"
    rates = {(r["width"], r["height"]): r for r in board["frame_rates"]}
    assert set(rates) == set(VIDEO_MODES)
    # Lines longer than the build holds get no frame rate.
    assert not any(r["fits"] or r["fps_zero_blanking"] or r["fps_blanking"]
                   for r in rates.values())
    assert "lines over 320 px" in (tiny_run[1] / "bench.md").read_text()


def test_a_board_report_written_flat_is_read_as_the_nested_one(tmp_path):
    # A build that ran before the configuration went under "config" left its parameters
    # beside the other fields; the first reports had the window and the lines alone.
    flat = {key: value for key, value in _board_report("flat", 640).items() if key != "config"}
    reports = {
        "nested": _board_report("nested", 1024),
        "flat": flat | dict(max_width=640, gaussian=5, k="13/256", cell=16, per_cell=3,
                            subpixel=True, budget_unit=False, baud=3_000_000),
        "first": flat | dict(board="first", max_width=800, gaussian=5),
    }
    for name, report in reports.items():
        (tmp_path / name).mkdir()
        (tmp_path / name / "report.json").write_text(json.dumps(report))
    read = {r["board"]: r for r in load_reports(tmp_path)}
    assert {name: HarrisConfig.from_json(r["config"]) for name, r in read.items()} == {
        "nested": HarrisConfig(max_width=1024),
        "flat": HarrisConfig(max_width=640, gaussian=5, cell=16, per_cell=3, subpixel=True),
        "first": HarrisConfig(max_width=800, gaussian=5)}
    assert not any(key in r for r in read.values()
                   for key in ("max_width", "gaussian", "k", "cell", "per_cell"))
    assert read["flat"]["baud"] == 3_000_000 and read["flat"]["luts"] == flat["luts"]
    # Each renders in the boards' table, its own lines and window in its row.
    table = boards_section(dict(boards=[r | dict(frame_rates=[]) for r in read.values()]),
                           tmp_path)
    rows = {line.split(" | ")[0].strip("| "): line for line in table.splitlines()
            if line.startswith("| ") and " | test | " in line}
    assert {name: row.split(" | ")[7:9] for name, row in rows.items()} == {
        "nested": ["1024", "3×3"], "flat": ["640", "5×5"], "first": ["800", "5×5"]}


def test_a_board_report_with_a_configuration_no_build_has_is_an_error(tmp_path):
    report = _board_report("bad", 640)
    report["config"]["cell"] = 1
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "report.json").write_text(json.dumps(report))
    (read,) = load_reports(tmp_path)
    assert read["board"] == "bad"
    assert "cell must be None or an integer in [2, 4096]" in read["error"]


def test_tiny_alone_builds_no_board(tmp_path, monkeypatch):
    # Without --quick too: a --tiny run reuses the reports there are, and builds nothing.
    the_plan = plan(quick=False, tiny=True)
    assert not the_plan.build_boards and the_plan.tiny and not the_plan.quick

    def build_board(*args, **kwargs):
        raise AssertionError("a --tiny run built a board")

    monkeypatch.setattr("harris_fpga.bench.run.build_board", build_board)
    (tmp_path / "testboard").mkdir()
    (tmp_path / "testboard" / "report.json").write_text(
        json.dumps(_board_report("testboard", 320)))
    said = []
    reports = _boards(the_plan, tmp_path, said.append)
    assert [r["board"] for r in reports] == ["testboard"]
    assert said == [f"boards: --tiny reuses 1 report(s) from {tmp_path}"]
    assert plan(quick=False, tiny=False).build_boards


def test_frame_rates_use_measured_cycles():
    rows = [dict(width=640, height=480, stall=0.0, cycles=310_000, latency_cycles=2_600)]
    vga, svga, _ = frame_rates(100.0, 800, rows)
    assert vga["fps_zero_blanking"] == pytest.approx(100e6 / 310_000)
    assert vga["fps_blanking"] == pytest.approx(100e6 / (800 * 525))
    assert vga["latency_fits_blanking"] is True
    # Fits the build but not simulated: nothing made up without blanking.
    assert svga["fits"] and svga["fps_zero_blanking"] is None
    late = [dict(rows[0], latency_cycles=800 * 45 + 161)]
    assert frame_rates(100.0, 800, late)[0]["fps_blanking"] is None


def test_checkerboard_truth():
    gray, junctions = render_checkerboard(64, 48, square=8, angle_deg=30,
                                          centre_offset=(0.25, 0.5))
    assert gray.dtype == np.uint8 and gray.shape == (48, 64)
    # Anti-aliased: edge pixels take values between the two levels.
    assert len(np.unique(gray)) > 10
    exact = np.column_stack([junctions, np.ones(len(junctions))])
    summary = localisation(exact, junctions, gray.shape, margin=6)
    assert summary["detection_rate"] == 1.0 and summary["false"] == 0
    assert summary["max_px"] == 0.0


def _exit_code(argv):
    """main()'s exit status, whether it returns it or argparse raises it."""
    try:
        return main(argv)
    except SystemExit as e:
        return e.code


@pytest.mark.parametrize("argv, message", [
    (["--out", "{tmp}/file"], "exists and is not a directory"),
    (["--out", "{tmp}/missing/out"], "does not exist"),
    (["--out", "{tmp}/o", "--frames", "640by480"], "expected sizes like"),
    (["--out", "{tmp}/o", "--frames", "4000x10"], "width must be in"),
])
def test_bad_input(tmp_path, capsys, argv, message):
    (tmp_path / "file").write_text("")
    assert _exit_code([a.format(tmp=tmp_path) for a in argv]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()


def test_a_variant_too_large_is_refused_up_front(tmp_path):
    # Every detector option given, so that none is fitted: 4096-pixel lines need more block RAM
    # than the UP5K has, whatever else.
    variant = Variant("icebreaker --max-width 4096", "icebreaker",
                      ("--max-width", "4096", "--gaussian", "3", "--cell", "0", "--per-cell",
                       "1", "--no-subpixel", "--no-budget-unit"))
    row = build_variant(variant, tmp_path / "v", lambda message: None)
    assert row["refused"].startswith("the iCE40UP5K has 30 block RAMs, this configuration "
                                     "needs ") and "report" not in row
    assert not (tmp_path / "v").exists()
    assert f"| refused up front: {row['refused']} |" in variants_table([row])


def test_variant_rows():
    report = dict(_board_report("ulx3s", 1920), clock_mhz=150.0, fmax_mhz=151.35,
                  placements=[dict(seed=1, met=True), dict(seed=3, met=False),
                              dict(seed=2, met=True)])
    checked = ["LFE5U-25F: needs 53 of 56 block RAMs"]
    table = variants_table([
        dict(name="a", command="boards/ulx3s.py", up_front=checked, report=report),
        dict(name="b", command="boards/ulx3s.py --variant 12F", up_front=checked),
        dict(name="c", command="boards/ulx3s.py --variant 45F", up_front=checked,
             report=dict(board="ulx3s", error="build failed (exit 1): ERROR: x")),
    ]).splitlines()
    assert table[2].startswith("| boards/ulx3s.py | LFE5U-25F: needs 53 of 56 block RAMs | "
                               "150.0 | 151.35 | +0.9 % | 2 of 3 (1, 2) | 4,000 / 5,280 |")
    assert "| not built |" in table[3] and "| build failed (exit 1): ERROR: x |" in table[4]


def test_an_unwritable_model_cache_is_bad_input(tmp_path, capsys, monkeypatch):
    (tmp_path / "cache").write_text("a file\n")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    # The first model the run asks the default cache for, as --quick does.
    assert _exit_code(["--out", str(tmp_path / "o"), "--quick", "--tiny"]) == 2
    # After the progress lines (the benchmark logs each step it starts), one line.
    lines = capsys.readouterr().err.splitlines()
    assert lines[-1].startswith("python -m harris_fpga.bench: error: cannot write the "
                                "Verilator model cache at "), lines
    assert all(line.startswith("[bench ") for line in lines[:-1])
    assert not (tmp_path / "o" / "bench.json").exists()
