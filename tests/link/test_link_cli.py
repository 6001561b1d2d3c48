import json
import os
import signal
import socket
import struct
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from PIL import Image
from skimage import data

from harris_fpga import HarrisConfig
from harris_fpga.link.cli import main
from harris_fpga.link.protocol import HEADER_SIZE, SYNC, crc16
from harris_fpga.model import harris_sequence, primed_threshold
from harris_fpga.outputs import read_corners_csv
from harris_fpga.serial.serializer import board_fields
from harris_fpga.wire import (CORNER, END, FLAG_ALL_MAXIMA, HEADER, START, TAG_CORNER, TAG_END,
                              TAG_START)
from tests.interrupts import run_signalled_once_written, start_to_interrupt
from tests.mounts import tmpfs


@pytest.fixture
def crop(tmp_path):
    gray = np.ascontiguousarray(data.camera()[100:118, 200:222])
    path = tmp_path / "crop.png"
    Image.fromarray(gray).save(path)
    return gray, path


class SoftwareBoard:
    """A board stand-in on a local TCP port, answering frames as the protocol says, from the
    golden model run on every frame it has seen (the budget carries over from one to the
    next); pyserial reaches it through a ``socket://`` URL.
    """

    def __init__(self, config, announce=None):
        self.config = config
        # Start-record fields sent in place of the board's own, as a faulty board would.
        self.announce = announce or {}
        self.server = socket.create_server(("127.0.0.1", 0))
        self.url = f"socket://127.0.0.1:{self.server.getsockname()[1]}"
        self.frames = 0
        self.seen = []
        threading.Thread(target=self._serve, daemon=True).start()

    def _records(self, width, height, threshold, budget, flags, pixels):
        gray = np.frombuffer(pixels, dtype=np.uint8).reshape(height, width)
        cfg = self.config
        budget = budget if cfg.budget_unit else 0
        self.seen.append((gray, cfg.at(threshold=threshold, budget=budget,
                                       all_maxima=bool(flags & FLAG_ALL_MAXIMA))))
        frame = harris_sequence(self.seen)[-1]
        body = START.struct.pack(TAG_START, width, height,
                                 *(board_fields(cfg) | self.announce).values())
        for record in frame["corners"].tolist():
            body += CORNER.struct.pack(TAG_CORNER, *record)
        body += END.struct.pack(TAG_END, len(frame["corners"]), frame["threshold"], 0,
                                crc16(pixels), 0)[:END.offset("record_crc")]
        return body + struct.pack("<H", crc16(body))

    def _serve(self):
        conn, _ = self.server.accept()
        buffer = b""
        with conn:
            while True:
                chunk = conn.recv(65536)
                if not chunk:
                    return
                buffer += chunk
                while len(buffer) >= HEADER_SIZE and buffer.startswith(SYNC):
                    _, width, height, threshold, budget, flags, _ = HEADER.struct.unpack(
                        buffer[:HEADER_SIZE])
                    size = HEADER_SIZE + width * height
                    if len(buffer) < size:
                        break
                    conn.sendall(self._records(width, height, threshold, budget, flags,
                                               buffer[HEADER_SIZE:size]))
                    self.frames += 1
                    buffer = buffer[size:]


def _run(args, capsys):
    try:
        code = main([str(a) for a in args])
    except SystemExit as e:    # argparse's own errors
        code = e.code
    return code, capsys.readouterr()


def test_sim_outputs_match_the_model(crop, tmp_path, capsys):
    gray, path = crop
    out = tmp_path / "out"
    code, io = _run(["--sim", path, "--out", out, "--gaussian", "3", "--cell", "8",
                     "--per-cell", "2", "--budget", "12"], capsys)
    assert code == 0, io.err
    report = json.loads((out / "report.json").read_text())
    design = HarrisConfig(max_width=22, gaussian=3, cell=8, per_cell=2, subpixel=True,
                          budget_unit=True)
    # One frame: sent with the threshold the budget picks after seeing the image once.
    primed = primed_threshold(gray, design.at(budget=12))
    config = HarrisConfig.from_json(report["config"])
    assert config == design.at(threshold=primed)
    assert report["config"]["k"] == "13/256" and report["thresholds"] == [primed]
    assert report["bit_exact"] is True
    assert report["link"]["mode"] == "sim" and report["frame_rate_fps"] > 0
    expected = harris_sequence([(gray, config)])[0]["corners"]
    assert 12 <= len(expected)
    np.testing.assert_array_equal(read_corners_csv((out / "corners.csv").read_text()), expected)
    assert report["corners"] == len(expected)
    assert Image.open(out / "overlay.png").size == (22, 18)


def test_serial_path_against_a_software_board(crop, tmp_path, capsys):
    gray, path = crop
    design = HarrisConfig(max_width=64, gaussian=5, cell=16, per_cell=3, subpixel=True,
                          budget_unit=True)
    board = SoftwareBoard(design)
    out = tmp_path / "out"
    code, io = _run(["--port", board.url, path, "--out", out, "--frames", "3", "--budget",
                     "9"], capsys)
    assert code == 0, io.err
    assert board.frames == 4   # the probe, then the image three times
    report = json.loads((out / "report.json").read_text())
    assert HarrisConfig.from_json(report["config"]) == design.at(budget=9)
    # The first frame starts where the budget would, the others let the board's budget act.
    assert report["thresholds"][0] == primed_threshold(gray, design.at(budget=9))
    assert report["thresholds"][1:] == [report["thresholds"][0]] * 2
    assert report["frames"] == 3 and report["bit_exact"] is True
    assert report["link"]["mode"] == "serial"
    assert "frames/s over the link" in io.out


def test_options_a_board_has_no_unit_for_are_said_to_be_unused(crop, tmp_path, capsys):
    # The iCEBreaker's build: no budget unit, no grid.
    _, path = crop
    design = HarrisConfig(max_width=64, gaussian=3)
    board = SoftwareBoard(design)
    code, io = _run(["--port", board.url, path, "--out", tmp_path / "out", "--budget", "9",
                     "--threshold", "40", "--all-maxima"], capsys)
    assert code == 0, io.err
    assert ("note: the board has no budget unit: --budget 9 is not used, the threshold "
            "stays 40") in io.err.splitlines()
    assert ("note: the board has no grid: every local maximum is emitted, as --all-maxima "
            "asks") in io.err.splitlines()
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    assert report["thresholds"] == [40]          # fixed: the board has no budget to act
    assert report["bit_exact"] is True


def test_serial_refuses_an_image_wider_than_the_board(crop, tmp_path, capsys):
    _, path = crop
    board = SoftwareBoard(HarrisConfig(max_width=16, gaussian=3))
    code, io = _run(["--port", board.url, path, "--out", tmp_path / "out"], capsys)
    assert code == 2
    assert io.err.strip() == ("python -m harris_fpga.link: error: the image is 22 pixels wide; "
                              "the board holds 16")
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("announce, says", [
    (dict(gaussian=7), "the board announced gaussian 7, which no build has"),
    (dict(k_shift=40), "the board announced k = 13/2^40, which no build has"),
    (dict(per_cell=0), "the board announced per_cell 0, which no build has"),
    (dict(max_width=1), "the board announced max_width 1, which no build has"),
])
def test_a_board_announcing_what_no_build_has_is_its_fault(announce, says, crop, tmp_path,
                                                           capsys):
    # Exit status 1, as the hardware's fault, not 2 as if the user had typed a bad option.
    _, path = crop
    board = SoftwareBoard(HarrisConfig(max_width=64, gaussian=3), announce=announce)
    code, io = _run(["--port", board.url, path, "--out", tmp_path / "out"], capsys)
    assert (code, io.err) == (1, f"python -m harris_fpga.link: error: {says}\n")
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("make_args, message", [
    (lambda p, t: ["--sim", t / "missing.png"], "no such file"),
    (lambda p, t: ["--sim", t / "empty.png"], "the file is empty"),
    (lambda p, t: ["--sim", p, "--max-width", "8"], "the image is 22 pixels wide; the design"),
    (lambda p, t: ["--sim", p, "--threshold", "-1"],
     "argument --threshold: must be in 0..2147483647, not -1"),
    (lambda p, t: ["--sim", p, "--frames", "0"], "--frames must be in 1..1000, not 0"),
    (lambda p, t: ["--sim", p, "--frames", "1001"], "--frames must be in 1..1000"),
    (lambda p, t: ["--sim", p, "--frames", "9223372036854775807"], "--frames must be in"),
    (lambda p, t: ["--sim", p, "--frames", "99999999999999999999"], "--frames must be in"),
    (lambda p, t: ["--sim", p, "--baud", "0"], "--baud must be in 300..12000000, not 0"),
    (lambda p, t: ["--sim", p, "--baud", "99999999999999999999"], "--baud must be in"),
    (lambda p, t: ["--sim", p, "--max-width", "99999999999999999999"],
     "argument --max-width: must be in 2..65535"),
    (lambda p, t: ["--sim", p, "--threshold", "99999999999999999999"],
     "argument --threshold: must be in"),
    (lambda p, t: ["--sim", p, "--budget", "70000"], "argument --budget: must be in 0..65535"),
    (lambda p, t: ["--sim", p, "--cell", "1"],
     "argument --cell: must be 0 (no grid) or in 2..4096, not 1"),
    (lambda p, t: ["--sim", p, "--per-cell", "17"], "argument --per-cell: must be in 1..16"),
    (lambda p, t: ["--sim", p, "--cell", "0", "--all-maxima"], "--all-maxima needs a grid"),
    (lambda p, t: ["--port", t / "no-such-tty", p], "cannot use"),
    (lambda p, t: ["--port", t / "no-such-tty", p, "--cell", "4", "--gaussian", "5"],
     "--cell, --gaussian: only with --sim; a board's hardware is its bitstream's"),
    (lambda p, t: [p], "one of the arguments --port --sim is required"),
    (lambda p, t: ["--sim", p, "--timeout", "nan"], "--timeout must be a positive number"),
    (lambda p, t: ["--sim", p, "--timeout", "inf"], "--timeout must be a positive number"),
    (lambda p, t: ["--sim", p, "--timeout", "0"], "--timeout must be a positive number"),
])
def test_bad_input_is_one_line_exit_2_and_leaves_outputs_alone(crop, tmp_path, capsys,
                                                              make_args, message):
    _, path = crop
    (tmp_path / "empty.png").write_bytes(b"")
    out = tmp_path / "out"
    out.mkdir()
    (out / "corners.csv").write_text("previous run\n")
    code, io = _run(make_args(path, tmp_path) + ["--out", out], capsys)
    assert code == 2
    lines = io.err.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], io.err
    assert (out / "corners.csv").read_text() == "previous run\n"
    assert sorted(p.name for p in out.iterdir()) == ["corners.csv"]


def test_sim_says_how_long_and_logs_progress_without_a_terminal(crop, tmp_path, capsys):
    _, path = crop
    code, io = _run(["--sim", path, "--out", tmp_path / "out"], capsys)
    assert code == 0, io.err
    lines = io.err.splitlines()
    assert lines[0].startswith("simulating the board bit by bit: about ")
    assert [line.split(" of")[0] for line in lines[1:]] == [
        f"simulating: {p}%" for p in (25, 50, 75, 100)]


def test_sim_replaces_a_simulation_run_in_the_same_folder(crop, tmp_path, capsys):
    _, path = crop
    out = tmp_path / "out"
    out.mkdir()
    (out / "stages.npz").write_bytes(b"from python -m harris_fpga.sim")
    code, io = _run(["--sim", path, "--out", out], capsys)
    assert code == 0, io.err
    assert sorted(p.name for p in out.iterdir()) == ["corners.csv", "overlay.png", "report.json"]


def test_refuses_a_folder_holding_other_files(crop, tmp_path, capsys):
    _, path = crop
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    code, io = _run(["--sim", path, "--out", out], capsys)
    assert code == 2 and "holds notes.txt" in io.err and io.err.count("\n") == 1
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]


def test_module_entry_point(tmp_path):
    result = subprocess.run([sys.executable, "-m", "harris_fpga.link", "--help"],
                            capture_output=True, text=True, check=True)
    assert "--port" in result.stdout and "--sim" in result.stdout


def _interrupted(proc, out, tmp_path, signum=signal.SIGINT):
    """Checks that ``proc``, sent ``signum``, ended in the one line and left nothing behind."""
    word, status = {signal.SIGINT: ("interrupted", 130), signal.SIGTERM: ("terminated", 143)}[
        signum]
    proc.send_signal(signum)
    _out, err = proc.communicate(timeout=120)
    assert proc.returncode == status, err
    assert err.splitlines()[-1] == f"python -m harris_fpga.link: {word}; nothing written"
    assert "Traceback" not in err and err.count(word) == 1
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["crop.png"]


def _start(path, out):
    return start_to_interrupt("harris_fpga.link", "--sim", path, "--out", out)


@pytest.mark.parametrize("delay", [0.5, 1.5])
def test_ctrl_c_during_start_up_is_one_line(crop, tmp_path, delay):
    _, path = crop
    proc = _start(path, tmp_path / "out")
    time.sleep(delay)
    _interrupted(proc, tmp_path / "out", tmp_path)


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_stopped_mid_simulation_is_one_line(crop, tmp_path, signum):
    _, path = crop
    proc = _start(path, tmp_path / "out")
    assert any(line.startswith("simulating the board bit by bit") for line in proc.stderr)
    _interrupted(proc, tmp_path / "out", tmp_path, signum)


def test_sigterm_during_start_up_is_one_line(crop, tmp_path):
    _, path = crop
    proc = _start(path, tmp_path / "out")
    time.sleep(0.5)
    _interrupted(proc, tmp_path / "out", tmp_path, signal.SIGTERM)


LINK_FILES = ["corners.csv", "overlay.png", "report.json"]


def _board():
    """A software board's port: the golden model answers at once, with no simulation."""
    return SoftwareBoard(HarrisConfig(max_width=64, gaussian=5, cell=16, per_cell=3,
                                      subpixel=True, budget_unit=True)).url


def _check_link_outputs(out, gray):
    """The files of a one-frame run on ``gray``, against the golden model."""
    assert sorted(os.listdir(out)) == LINK_FILES
    report = json.loads((out / "report.json").read_text())
    assert report["bit_exact"] is True and sorted(report["files"]) == LINK_FILES
    expected = harris_sequence([(gray, HarrisConfig.from_json(report["config"]))])[0]["corners"]
    assert len(expected) > 0
    np.testing.assert_array_equal(read_corners_csv((out / "corners.csv").read_text()), expected)


def test_out_on_a_mount_point(crop, tmp_path, capsys):
    gray, path = crop
    with tmpfs(tmp_path / "mnt") as mnt:
        for name in ("corners.csv", "stages.npz", "report.json"):   # a simulation run's
            (mnt / name).write_text("earlier\n")
        code, io = _run(["--port", _board(), path, "--out", mnt], capsys)
        assert code == 0, io.err
        _check_link_outputs(mnt, gray)                # stages.npz, not written again, is gone
        assert os.path.ismount(mnt)
        assert sorted(os.listdir(tmp_path)) == ["crop.png", "mnt"]


def test_out_through_a_symbolic_link(crop, tmp_path, capsys):
    gray, path = crop
    (tmp_path / "real").mkdir()
    (tmp_path / "real" / "corners.csv").write_text("previous run\n")
    (tmp_path / "link").symlink_to("real")
    code, io = _run(["--port", _board(), path, "--out", tmp_path / "link"], capsys)
    assert code == 0, io.err
    assert os.readlink(tmp_path / "link") == "real"
    _check_link_outputs(tmp_path / "real", gray)
    assert sorted(os.listdir(tmp_path)) == ["crop.png", "link", "real"]


def test_a_full_disk_keeps_the_earlier_outputs(crop, tmp_path, capsys):
    _, path = crop
    # Three pages of 4 KiB: the earlier file's, and two of the three files to come.
    with tmpfs(tmp_path / "disk", "12k") as disk:
        out = disk / "out"
        out.mkdir()
        (out / "corners.csv").write_text("previous run\n")
        code, io = _run(["--port", _board(), path, "--out", out], capsys)
        assert code == 2
        assert io.err.splitlines() == [
            f"python -m harris_fpga.link: error: --out {out}: cannot write the outputs: No "
            f"space left on device; the earlier outputs are kept"]
        assert (out / "corners.csv").read_text() == "previous run\n"
        assert os.listdir(out) == ["corners.csv"] and os.listdir(disk) == ["out"]


def test_ctrl_c_once_the_outputs_are_written_says_so(crop, tmp_path):
    gray, path = crop
    out = tmp_path / "out"
    done = run_signalled_once_written("SIGINT", "harris_fpga.link", "--port", _board(), path,
                                      "--out", out)
    assert done.returncode == 130, done.stderr
    assert done.stderr.splitlines()[-1] == (
        f"python -m harris_fpga.link: interrupted; the outputs were already written to {out}")
    assert "Traceback" not in done.stderr
    _check_link_outputs(out, gray)
