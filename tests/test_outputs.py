"""The output files: their contents, and all-or-nothing replacement of an earlier run's."""

import errno
import json
import os
import stat
from dataclasses import fields
from fractions import Fraction

import numpy as np
import pytest
from PIL import Image

from harris_fpga import outputs
from harris_fpga.config import HarrisConfig
from harris_fpga.image import default_image_path, load_gray
from harris_fpga.model import STAGES, corners_from_stages, harris_stages
from harris_fpga.outputs import (LAST_FILE, OUTPUT_FILES, OutputDir, OutputError, make_report,
                                 overlay_image, read_corners_csv, write_outputs)
from harris_fpga.sim.result import SimResult
from tests.mounts import tmpfs

CONFIG = HarrisConfig(max_width=48, gaussian=3, threshold=1000)


@pytest.fixture(scope="module")
def gray():
    return load_gray(default_image_path())[60:92, 120:168]


@pytest.fixture(scope="module")
def result(gray):
    """The golden model's frame packaged as the hardware returns it (one pixel per cycle)."""
    stages = harris_stages(gray, CONFIG)
    h, w = gray.shape
    latency = 2 * w + 9
    pixel_cycles = np.arange(h * w, dtype=np.int64).reshape(h, w) + latency
    corners = corners_from_stages(stages)
    return SimResult(stages=stages, corners=corners, cycles=h * w + latency,
                     pixel_cycles=pixel_cycles,
                     corner_cycles=pixel_cycles[corners[:, 1], corners[:, 0]], backend="pysim",
                     threshold=CONFIG.threshold)


REFERENCE = dict(precision=0.9, recall=0.8, f1=0.847, n=41, ours=44)


def _report(result):
    return make_report(result=result, config=CONFIG, bit_exact=True, reference=REFERENCE,
                       wall_s=1.25)


@pytest.mark.parametrize("config", [
    HarrisConfig(), CONFIG, HarrisConfig(max_width=7, k="1/16", threshold=5),
    HarrisConfig(max_width=65535, gaussian=5, k=0.0625, cell=4096, per_cell=16, subpixel=True,
                 budget_unit=True, threshold=2 ** 31 - 1, budget=65535, all_maxima=True),
    HarrisConfig(k="16383/65536", cell=2, per_cell=1)])
def test_config_round_trips_through_json(config):
    d = json.loads(json.dumps(config.to_json()))
    back = HarrisConfig.from_json(d)
    assert back == config and back.to_json() == d
    assert isinstance(back.k, Fraction) and back.k == config.k
    # Every parameter is recorded, each a plain JSON value.
    assert set(d) == {f.name for f in fields(HarrisConfig)}
    assert all(type(v) in (int, bool, str, type(None)) for v in d.values())


def test_config_json_k_is_exact_fraction():
    assert HarrisConfig().to_json()["k"] == "13/256"
    assert HarrisConfig(k=0.0625).to_json()["k"] == "1/16"


@pytest.mark.parametrize("fields_, error", [
    ([["max_width", 4]], TypeError),
    (dict(max_width=4, colour="red"), TypeError),
    (dict(cell=1), ValueError),
    (dict(k="0.3"), ValueError)])
def test_config_from_json_refuses_what_no_configuration_is(fields_, error):
    with pytest.raises(error):
        HarrisConfig.from_json(fields_)


def test_report(result):
    report = _report(result)
    h, w = result.stages["gray"].shape
    assert report == dict(
        width=w, height=h, backend="pysim", config=CONFIG.to_json(),
        cycles=result.cycles, pixels=h * w, cycles_per_pixel=result.cycles / (h * w),
        corners=len(result.corners), bit_exact=True,
        reference=dict(REFERENCE, tolerance_px=2), threshold=CONFIG.threshold, wall_s=1.25)
    json.dumps(report)


def test_report_rounds_every_agreement_figure(result):
    figures = dict(precision=2 / 3, recall=0.5, f1=4 / 7, n=121, ours=37)
    report = make_report(result=result, config=CONFIG, bit_exact=True, reference=figures,
                         wall_s=1)
    assert report["reference"] == dict(precision=0.6667, recall=0.5, f1=0.5714, n=121,
                                       ours=37, tolerance_px=2)


def _write(path, gray, result):
    with OutputDir(path) as out:
        return write_outputs(out, gray=gray, result=result, report=_report(result))


def test_files(tmp_path, gray, result):
    written = _write(tmp_path / "out", gray, result)
    out = tmp_path / "out"
    assert sorted(os.listdir(out)) == sorted(OUTPUT_FILES)
    assert written == [str(out / name) for name in OUTPUT_FILES]

    records = read_corners_csv((out / "corners.csv").read_text())
    np.testing.assert_array_equal(records[:, :3], result.corners[:, :3])
    assert len(result.corners) > 5

    with np.load(out / "stages.npz") as npz:
        assert sorted(npz.files) == sorted(STAGES)
        for name in STAGES:
            np.testing.assert_array_equal(npz[name], result.stages[name])

    assert json.loads((out / "report.json").read_text()) == _report(result)
    assert sorted(os.listdir(tmp_path)) == ["out"]               # no staging folder left

    overlay = np.asarray(Image.open(out / "overlay.png"))
    assert overlay.shape == gray.shape + (3,)
    np.testing.assert_array_equal(overlay, np.asarray(overlay_image(gray, result.corners)))

    # Plain files for the user, not mkstemp's private ones.
    for name in OUTPUT_FILES:
        assert stat.S_IMODE(os.stat(out / name).st_mode) & 0o044
    assert stat.S_IMODE(os.stat(out).st_mode) & 0o055            # and a plain folder


def test_overlay_marks_every_corner(gray, result):
    overlay = np.asarray(overlay_image(gray, result.corners)).astype(int)
    red = (overlay[..., 0] > 200) & (overlay[..., 1] < 90) & (overlay[..., 2] < 90)
    for x, y, _ in result.corners:
        assert red[max(0, y - 2):y + 3, max(0, x - 2):x + 3].any(), (x, y)
    # Away from corners the image is the input, in gray.
    ys, xs = np.nonzero(~red)
    np.testing.assert_array_equal(overlay[ys, xs, 0], gray[ys, xs])


def _snapshot(directory):
    return {name: (directory / name).read_bytes() for name in sorted(os.listdir(directory))}


def _changed(gray, result):
    """Another run's result on the same image: other files."""
    stages = harris_stages(gray, HarrisConfig(max_width=48, gaussian=5))
    return SimResult(stages=stages, corners=corners_from_stages(stages), cycles=1,
                     pixel_cycles=result.pixel_cycles, corner_cycles=np.zeros(0, np.int64),
                     backend="verilator")


@pytest.mark.parametrize("code", [errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EACCES,
                                  errno.EIO], ids=errno.errorcode.get)
def test_failed_write_keeps_earlier_outputs(tmp_path, gray, result, monkeypatch, code):
    out = tmp_path / "out"
    _write(out, gray, result)
    before = _snapshot(out)

    def failing(path, gray, corners):
        raise OSError(code, os.strerror(code))

    monkeypatch.setattr(outputs, "_overlay_png", failing)
    with pytest.raises(OutputError) as info:
        _write(out, gray, _changed(gray, result))
    assert str(info.value) == (f"{out}: cannot write the outputs: {os.strerror(code)}; the "
                               f"earlier outputs are kept")
    assert _snapshot(out) == before          # nothing replaced
    assert sorted(os.listdir(tmp_path)) == ["out"]   # no temporary files left


def test_failed_write_of_a_first_run_writes_nothing(tmp_path, gray, result, monkeypatch):
    def no_space(path, gray, corners):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(outputs, "_overlay_png", no_space)
    with pytest.raises(OutputError, match="No space left on device; nothing written$"):
        _write(tmp_path / "out", gray, result)
    assert list(tmp_path.iterdir()) == []


def test_a_full_disk_keeps_earlier_outputs(tmp_path, gray, result):
    # Four pages: the earlier run's report, and room for part of the next run's files only.
    with tmpfs(tmp_path / "disk", "16k") as disk:
        for out in (disk / "out", disk):             # beside --out, and on its mount point
            out.mkdir(exist_ok=True)
            (out / "report.json").write_text("{}\n")
            with pytest.raises(OutputError, match="No space left on device; the earlier"):
                _write(out, gray, result)
            assert _snapshot(out) == {"report.json": b"{}\n"}
            if out != disk:
                assert sorted(os.listdir(disk)) == ["out"]
                (out / "report.json").unlink()
                out.rmdir()


def test_a_failed_swap_leaves_no_staging(tmp_path, gray, result, monkeypatch):
    out = tmp_path / "out"
    _write(out, gray, result)
    before = _snapshot(out)

    def refused(a, b):
        raise OSError(errno.EACCES, os.strerror(errno.EACCES), a)

    monkeypatch.setattr(outputs, "_exchange", refused)
    with pytest.raises(OutputError, match="Permission denied; the earlier outputs are kept"):
        _write(out, gray, _changed(gray, result))
    assert _snapshot(out) == before
    assert sorted(os.listdir(tmp_path)) == ["out"]


def _earlier_run(out):
    """An earlier simulation run's files, with a stray one that a command writes."""
    out.mkdir(exist_ok=True)
    for name in OUTPUT_FILES:
        (out / name).write_text(f"earlier {name}")


def _replace_with_three(out):
    """The board link's files in ``out``; returns the OutputDir."""
    three = ("corners.csv", "overlay.png", "report.json")
    with OutputDir(out, names=three) as staging:
        for name in three:
            staging.write(name, f"new {name}".encode())
    assert _snapshot(out) == {name: f"new {name}".encode() for name in three}
    return staging


def test_a_mount_point_is_replaced_file_by_file(tmp_path):
    with tmpfs(tmp_path / "mnt") as mnt:
        _earlier_run(mnt)
        out = _replace_with_three(mnt)          # stages.npz, not written again, is gone
        assert out.written and os.path.ismount(mnt)
        assert sorted(os.listdir(tmp_path)) == ["mnt"]


@pytest.mark.parametrize("code", [errno.EBUSY, errno.EXDEV], ids=errno.errorcode.get)
def test_a_mount_point_ismount_misses(tmp_path, monkeypatch, code):
    """A bind mount of a folder of the same file system: the swap's rename fails, and the files
    are replaced one by one, the earlier report removed first and the new one renamed last.
    """
    out = tmp_path / "out"
    _earlier_run(out)

    def busy(a, b):
        raise OSError(code, os.strerror(code), a)

    monkeypatch.setattr(outputs, "_exchange", busy)
    rename, replace, renamed = os.rename, os.replace, []

    def across(source, target):
        # Into another mount, a rename fails: the staged files are copied instead.
        if code == errno.EXDEV and os.path.dirname(target) != os.path.dirname(source):
            raise OSError(errno.EXDEV, os.strerror(errno.EXDEV), source)
        rename(source, target)

    def watched(source, target):
        renamed.append((os.path.basename(target), (out / LAST_FILE).exists()))
        replace(source, target)

    monkeypatch.setattr(outputs.os, "rename", across)
    monkeypatch.setattr(outputs.os, "replace", watched)
    _replace_with_three(out)
    monkeypatch.undo()
    assert renamed == [("corners.csv", False), ("overlay.png", False), ("report.json", False)]
    assert sorted(os.listdir(tmp_path)) == ["out"]


@pytest.mark.parametrize("target", ["real", "missing"])
def test_writes_through_a_symbolic_link(tmp_path, gray, result, target):
    if target == "real":
        _earlier_run(tmp_path / "real")
    (tmp_path / "link").symlink_to(target)
    _write(tmp_path / "link", gray, result)
    assert os.readlink(tmp_path / "link") == target
    assert sorted(os.listdir(tmp_path / target)) == sorted(OUTPUT_FILES)
    assert sorted(os.listdir(tmp_path)) == sorted(["link", target])
    assert json.loads((tmp_path / target / "report.json").read_text()) == _report(result)


def test_a_later_run_accepts_the_files_an_earlier_report_lists(tmp_path):
    out = tmp_path / "out"
    with OutputDir(out, extra=("run.rrd", "")) as first:
        assert first.files == OUTPUT_FILES + ("run.rrd",)
        first.write("run.rrd", b"a recording")
        first.write("report.json", json.dumps({"files": list(first.files)}).encode())
    OutputDir(out).check()                     # run.rrd is the earlier run's own
    with OutputDir(out) as second:
        second.write("report.json", b"{}")
    assert sorted(os.listdir(out)) == ["report.json"]
    # A file no report lists is the user's.
    (out / "run.rrd").write_bytes(b"mine")
    with pytest.raises(OutputError, match="holds run.rrd"):
        OutputDir(out).check()


@pytest.mark.parametrize("report", [b"not json", b"[1]", b'{"files": "run.rrd"}',
                                    b"[" * 100_000])
def test_an_unreadable_report_lists_nothing(tmp_path, report):
    out = tmp_path / "out"
    out.mkdir()
    (out / "report.json").write_bytes(report)
    (out / "run.rrd").write_bytes(b"mine")
    with pytest.raises(OutputError, match="holds run.rrd"):
        OutputDir(out).check()


def test_encoding_error_writes_nothing(tmp_path, gray, result):
    broken = SimResult(stages=result.stages, corners=np.zeros((2, 2)), cycles=1,
                       pixel_cycles=result.pixel_cycles, corner_cycles=np.zeros(0, np.int64),
                       backend="pysim")
    with pytest.raises(ValueError):
        _write(tmp_path / "out", gray, broken)
    assert list(tmp_path.iterdir()) == []


def test_run_replaces_the_directory_whole(tmp_path, gray, result):
    out = tmp_path / "out"
    out.mkdir()
    (out / "stages.npz").write_bytes(b"an earlier run's")
    (out / "run.rrd").write_bytes(b"a recording")
    with OutputDir(out, names=("corners.csv", "report.json"), extra=("run.rrd",)) as staging:
        (tmp_path / "out" / "report.json").write_bytes(b"old")
        with open(staging.file("report.json"), "w") as f:
            f.write("{}")
        assert sorted(os.listdir(out)) == ["report.json", "run.rrd", "stages.npz"]  # kept
    # Nothing of the earlier run is mixed in with this one's files.
    assert sorted(os.listdir(out)) == ["report.json"]
    assert sorted(os.listdir(tmp_path)) == ["out"]


@pytest.mark.parametrize("setup, message", [
    (lambda out: (out / "notes.txt").write_text("mine"), "holds notes.txt"),
    (lambda out: (out / "stages.npz").mkdir(), "stages.npz is a directory"),
])
def test_refuses_to_replace_what_it_did_not_write(tmp_path, setup, message):
    out = tmp_path / "out"
    out.mkdir()
    setup(out)
    before = sorted(os.listdir(out))
    with pytest.raises(ValueError, match=message):
        OutputDir(out).check()
    with pytest.raises(ValueError, match=message):
        with OutputDir(out):
            pass
    assert sorted(os.listdir(out)) == before
    assert sorted(os.listdir(tmp_path)) == ["out"]


@pytest.mark.parametrize("path, message", [("", "empty path"), ("missing/out", "does not exist")])
def test_refuses_unusable_paths(tmp_path, monkeypatch, path, message):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ValueError, match=message):
        OutputDir(path).check()


def test_swap_without_renameat2(tmp_path, gray, result, monkeypatch):
    monkeypatch.setattr(outputs, "_exchange", lambda a, b: False)
    out = tmp_path / "out"
    _write(out, gray, result)
    _write(out, gray, result)
    assert sorted(os.listdir(out)) == sorted(OUTPUT_FILES)
    assert sorted(os.listdir(tmp_path)) == ["out"]
