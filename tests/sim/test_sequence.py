"""Frame sequences through one instance of the RTL: bit-exact with the golden model's
``harris_sequence``, the budget carried frame to frame, at a video mode's timing or back to
back, the same cycles in both engines, and the frames read lazily.
"""

import dataclasses
import weakref
from functools import cache
from pathlib import Path

import numpy as np
import pytest

from harris_fpga import HarrisConfig
from harris_fpga.boards.fabrics import ECP5
from harris_fpga.config import FRONT_END
from harris_fpga.gateware.budget import CornerBudget
from harris_fpga.gateware.core import HarrisDetector
from harris_fpga.gateware.corner_stream import CornerStream
from harris_fpga.gateware.stream import SkidBuffer
from harris_fpga.gateware.threshold import ThresholdingUnit
from harris_fpga.model import harris_sequence, primed_threshold
from harris_fpga.sim import simulate, simulate_sequence
from harris_fpga.video_modes import MODES, VideoMode
from tests.images import crop

#: The front end of tests/sim/test_front_end.py (its Verilator model is shared): 8-pixel cells
#: keeping 2 corners each, sub-pixel offsets and the budget.
FRONT = HarrisConfig(max_width=40, cell=8, per_cell=2, subpixel=True, budget_unit=True)
#: None of the front-end units.
PLAIN = HarrisConfig(max_width=40)
BACKENDS = ("pysim", "verilator")


def _moving(count, height=16, width=24, config=FRONT.at(budget=6)):
    """``count`` crops of a photo panning right and down, the first at its primed threshold,
    as the command lines start a sequence.
    """
    grays = [crop("astronaut", height, width, y=100 + 2 * i, x=150 + 3 * i)
             for i in range(count)]
    first = config.at(threshold=primed_threshold(grays[0], config))
    return [(grays[0], first)] + [(g, config) for g in grays[1:]]


def _mode(h_blank, v_blank, width=32, height=20):
    """A made-up mode with the given blanking (all of it back porch)."""
    return VideoMode(f"{width}x{height}+{h_blank}+{v_blank}", width, height, 0, 0, h_blank,
                     0, 0, v_blank, True, True, 1_000_000)


def _assert_sequence_matches(results, frames, tapped=()):
    want = harris_sequence(frames)
    assert [r.index for r in results] == list(range(len(frames)))
    for result, golden in zip(results, want):
        np.testing.assert_array_equal(result.corners, golden["corners"],
                                      err_msg=f"frame {result.index}")
        assert result.threshold == golden["threshold"]
        if result.index in tapped:
            for name, stage in golden["stages"].items():
                np.testing.assert_array_equal(result.stages[name], stage,
                                              err_msg=f"frame {result.index} {name}")
        else:
            assert result.stages is None
    return want


@pytest.mark.parametrize("backend", BACKENDS)
def test_every_frame_is_bit_exact_with_the_budget_carried(backend):
    frames = _moving(5)
    results = list(simulate_sequence(iter(frames), FRONT, backend=backend, mode=MODES["test"],
                                     taps=lambda index: index in (1, 3)))
    want = _assert_sequence_matches(results, frames, tapped=(1, 3))
    # The budget moves the threshold between frames, as harris_sequence does.
    assert len({w["threshold"] for w in want}) > 1
    assert all(len(r.corners) > 2 for r in results)


@pytest.mark.parametrize("mode", ["test", None])
def test_both_engines_agree_cycle_for_cycle(mode):
    frames = _moving(3)
    stall = 0.0 if mode else 0.3
    runs = [list(simulate_sequence(iter(frames), FRONT, backend=backend,
                                   mode=MODES.get(mode), stall=stall, seed=11,
                                   taps=lambda index: index != 1))
            for backend in BACKENDS]
    for slow, fast in zip(*runs):
        for field in dataclasses.fields(slow):
            a, b = getattr(slow, field.name), getattr(fast, field.name)
            if field.name == "wall_s":
                continue
            if field.name == "stages" and a is not None:
                assert set(a) == set(b)
                for name in a:
                    np.testing.assert_array_equal(a[name], b[name], err_msg=name)
            elif isinstance(a, np.ndarray):
                np.testing.assert_array_equal(a, b, err_msg=field.name)
            else:
                assert a == b, field.name
    _assert_sequence_matches(runs[1], frames, tapped=(0, 2))


def test_a_frame_is_timed_as_when_run_alone():
    # The next frame waiting behind it changes nothing of the first frame's outputs.
    frames = _moving(2)
    alone = simulate(*frames[0], backend="verilator")
    first = next(simulate_sequence(frames, FRONT, backend="verilator"))
    assert (first.start_cycle, first.cycles) == (0, alone.cycles)
    assert first.end_cycle == first.cycles - 1
    np.testing.assert_array_equal(first.corner_cycles, alone.corner_cycles)


def test_the_640x480_timing_places_every_frame_on_its_period():
    # A small frame in a big mode: the unused part of each line, the unused lines and the
    # blanking are all valid-low cycles, and each frame's first pixel is taken on its period.
    mode = MODES["640x480@60"]
    frames = _moving(3)
    results = list(simulate_sequence(frames, FRONT, backend="verilator", mode=mode,
                                     taps=lambda index: index == 2))
    _assert_sequence_matches(results, frames, tapped=(2,))
    assert [r.start_cycle for r in results] == [n * mode.frame_cycles for n in range(3)]
    # The last pixel comes 15 lines of 800 cycles after the first, so a frame spans as many.
    assert all(r.cycles > 15 * mode.h_total for r in results)
    # The stalls are those of the same frames in the small test mode: blanking costs none.
    small = simulate_sequence(frames, FRONT, backend="verilator", mode=MODES["test"],
                              taps=lambda index: False)
    assert [r.input_stalls for r in results] == [r.input_stalls for r in small]


@pytest.mark.parametrize("config", [PLAIN, FRONT.at(budget=8)], ids=["plain", "front_end"])
def test_line_ends_need_no_blanking(config):
    # Full-size frames with ample vertical blanking: a line straight after another stalls the
    # source no more often than a line after 8 blanking cycles.
    frames = [(g, config) for g, _ in _moving(3, 20, 32)]
    stalls = {}
    for h_blank in (0, 8):
        results = list(simulate_sequence(frames, config, backend="verilator",
                                         mode=_mode(h_blank, 40), taps=lambda index: False))
        _assert_sequence_matches(results, frames)
        stalls[h_blank] = [r.input_stalls for r in results]
    assert stalls[0] == stalls[8]


@pytest.mark.parametrize("config", [PLAIN, FRONT.at(budget=8)], ids=["plain", "front_end"])
def test_a_frame_without_vertical_blanking_stalls_the_camera(config):
    # Each frame's corners leave a few lines after its last pixel, and the next frame waits
    # for them: with no blank lines a camera cannot be kept up with. Its pixels are held until
    # taken, and every frame stays bit-exact.
    frames = [(g, config) for g, _ in _moving(3, 20, 32)]
    runs = {}
    for v_blank in (0, 40):
        runs[v_blank] = list(simulate_sequence(frames, config, backend="verilator",
                                               mode=_mode(8, v_blank),
                                               taps=lambda index: False))
        _assert_sequence_matches(runs[v_blank], frames)
    for tight, loose in zip(runs[0][1:], runs[40][1:]):
        assert tight.input_stalls > loose.input_stalls
        assert tight.first_stall_cycle >= tight.start_cycle


@pytest.mark.parametrize("config", [PLAIN, FRONT.at(budget=8)], ids=["plain", "front_end"])
def test_a_camera_with_ample_blanking_is_never_stalled(config):
    frames = [(g, config) for g, _ in _moving(3, 20, 32)]
    results = list(simulate_sequence(frames, config, backend="verilator",
                                     mode=_mode(40, 40), taps=lambda index: False))
    _assert_sequence_matches(results, frames)
    assert [r.input_stalls for r in results] == [0, 0, 0]
    assert all(r.first_stall_cycle is None for r in results)


def _drain(config, width):
    """Clocks from a frame's last pixel taken to its closing record taken, at most: its
    latency and the corner stream's register, or with the grid selection the corner latency
    and the closing record after the last band's corners.
    """
    detector = HarrisDetector(config)
    if config.cell is None:
        return (detector.latency + CornerStream.LATENCY).at(width)
    return detector.corner_latency.at(width) + 1


@cache
def _latency(config):
    """The detector's latency, built once a configuration: widths are scanned over it."""
    return HarrisDetector(config).latency


def _scan_covered(config, width):
    """Whether a frame's threshold is there before its first pixel reaches the thresholding
    unit: the budget takes the request a clock after the pixel is taken past the input's
    register, answers `answer_latency` clocks later, and the threshold is in its register a
    clock after that, while the pixel has the latency but for those two registers to go.
    """
    if not config.budget_unit:
        return True
    arrives = (_latency(config).at(width) - SkidBuffer.LATENCY.at(width)
               - ThresholdingUnit.LATENCY.at(width))
    return arrives >= 1 + CornerBudget().answer_latency + 1


@pytest.mark.parametrize("config", [PLAIN, FRONT.at(budget=8)], ids=["plain", "front_end"])
def test_vertical_blanking_down_to_the_drain_never_stalls_the_camera(config):
    # A frame's first pixel is taken past the input's register the clock after the frame
    # before's closing record has left: from a frame's last pixel offered to the next one's
    # first there are v_blank lines, the line's horizontal blanking and a clock, which must
    # cover the drain. The budget's scan runs while the first pixel goes down the pipeline,
    # and adds nothing here.
    width, h_blank = 32, 8
    assert _scan_covered(config, width)
    drain = _drain(config, width)
    least = -(-(drain - h_blank - 1) // (width + h_blank))
    frames = [(g, config) for g, _ in _moving(3, 20, width)]
    for v_blank in (least - 1, least, least + 1):
        results = list(simulate_sequence(frames, config, backend="verilator",
                                         mode=_mode(h_blank, v_blank, width=width),
                                         taps=lambda index: False))
        _assert_sequence_matches(results, frames)
        stalls = [r.input_stalls for r in results]
        if v_blank >= least:
            assert stalls == [0, 0, 0], v_blank
        elif config.cell is None:
            # Without the grid the drain is exact: each later frame waits out the difference.
            gap = v_blank * (width + h_blank) + h_blank + 1
            assert stalls == [0] + [drain - gap] * 2
        else:
            assert stalls[0] == 0


def test_frames_are_read_lazily_and_not_held():
    # 200 tiny frames without taps: the source is read a few frames ahead of the results,
    # and the frames already simulated are let go.
    config = PLAIN
    alive, taken = [], [0]

    def frames():
        for i in range(200):
            gray = crop("camera", 6, 8, y=50 + i % 40, x=60)
            alive.append(weakref.ref(gray))
            taken[0] += 1
            yield gray, config

    ahead = held = 0
    for result in simulate_sequence(frames(), config, backend="verilator",
                                    taps=lambda index: False):
        ahead = max(ahead, taken[0] - result.index - 1)
        held = max(held, sum(ref() is not None for ref in alive))
        assert result.stages is None
    assert result.index == 199
    assert ahead <= 4 and held <= 5


def test_a_board_fabric_runs_the_sequence_as_that_board_builds_it():
    # The ULX3S's fabric reads its line memories later (tests/sim/test_front_end.py): the
    # sequence's corners and thresholds are the golden model's, each frame's records later.
    frames = _moving(2)
    generic = list(simulate_sequence(frames, FRONT, taps=lambda index: False))
    ecp5 = list(simulate_sequence(frames, FRONT, taps=lambda index: False, fabric=ECP5))
    _assert_sequence_matches(ecp5, frames)
    for g, e in zip(generic, ecp5):
        assert e.corner_cycles[0] > g.corner_cycles[0] and e.end_cycle > g.end_cycle


def test_pysim_reads_one_frame_ahead_at_most():
    taken = [0]

    def frames():
        for gray, config in _moving(4):
            taken[0] += 1
            yield gray, config

    for result in simulate_sequence(frames(), FRONT, taps=lambda index: False):
        assert taken[0] - result.index - 1 <= 1


def test_progress_reports_the_rows_of_tapped_frames_only():
    calls = []
    frames = _moving(3)
    list(simulate_sequence(frames, FRONT, backend="verilator", taps=lambda index: index == 1,
                           progress=lambda index, rows, partial: calls.append((index, rows))))
    assert calls == [(1, rows) for rows in range(1, 17)]


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_bad_frame_ends_the_sequence_after_the_frames_before(backend):
    frames = _moving(3)
    frames[2] = (frames[2][0][:, :-1], frames[2][1])
    results = simulate_sequence(frames, FRONT, backend=backend, taps=lambda index: False)
    done = []
    with pytest.raises(ValueError, match="frame 2 is 23×16, the sequence 24×16"):
        for result in results:
            done.append(result.index)
    assert done == [0, 1]


@pytest.mark.parametrize("shape", [(20, 33), (21, 32)])
def test_a_frame_larger_than_the_mode_is_refused(shape):
    gray = np.zeros(shape, np.uint8)
    with pytest.raises(ValueError, match="larger than test's 32×20 active area"):
        next(simulate_sequence([(gray, PLAIN)], PLAIN, mode=MODES["test"]))


@pytest.mark.parametrize("arguments, error, match", [
    (dict(mode=MODES["test"], stall=0.1), ValueError, "cannot stall"),
    (dict(mode="test"), TypeError, "VideoMode"),
    (dict(backend="iverilog"), ValueError, "backend"),
    (dict(stall=1.5), ValueError, "stall"),
    (dict(taps=True), TypeError, "taps"),
    (dict(building=lambda: None), ValueError, "building"),
    (dict(fabric="ecp5"), TypeError, "Fabric"),
])
def test_bad_arguments_are_refused_at_once(arguments, error, match):
    def never():
        raise AssertionError("no frame is read for a bad argument")
        yield

    with pytest.raises(error, match=match):
        simulate_sequence(never(), PLAIN, **arguments)


def test_every_frame_must_be_of_the_design():
    gray = crop("astronaut", 8, 8)
    results = simulate_sequence([(gray, PLAIN), (gray, FRONT)], PLAIN)
    assert next(results).index == 0
    with pytest.raises(ValueError, match="frame 1's design"):
        next(results)


def _narrowest_covered(config):
    return next(w for w in range(1, config.max_width + 1) if _scan_covered(config, w))


def test_the_readmes_drain_and_scan_figures_are_the_designs():
    # The README counts a camera's margins from the design's latencies: say them as they are.
    readme = " ".join((Path(__file__).resolve().parents[2] / "README.md")
                      .read_text(encoding="utf-8").split())
    front = dataclasses.replace(FRONT_END, max_width=256)
    plain = dataclasses.replace(front, cell=None, subpixel=False)
    drain = f"{_drain(front, 256):,}".replace(",", " ")
    assert f"({drain} cycles for the default front end at 256-pixel lines" in readme
    assert f"(`CornerBudget.answer_latency`, {CornerBudget().answer_latency} cycles)" in readme
    assert (f"narrower than {_narrowest_covered(front)} pixels for the default front end, "
            f"{_narrowest_covered(plain)} without the grid and the sub-pixel unit") in readme
