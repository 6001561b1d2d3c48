"""Both engines drive the run-time ports (threshold, budget, all-maxima) and capture the
corner records whole: offsets, and the grid selection's emission order, against the model;
a board's fabric gives the same results at its own latency.
"""

import numpy as np
import pytest

from harris_fpga import HarrisConfig
from harris_fpga.boards.fabrics import ECP5
from harris_fpga.gateware.core import HarrisDetector
from harris_fpga.model import harris_sequence
from harris_fpga.sim import simulate
from harris_fpga.sim.golden import mismatches
from harris_fpga.sim.pysim import run_pysim_frames
from tests.images import assert_bit_exact, crop

#: A front end small enough for pysim: 8-pixel cells keeping 2 corners each.
FRONT = HarrisConfig(max_width=40, cell=8, per_cell=2, subpixel=True, budget_unit=True)

SETTINGS = {
    "selected": FRONT.at(threshold=100, budget=10),
    "all_maxima": FRONT.at(threshold=100, budget=10, all_maxima=True),
    "threshold_only": FRONT.at(threshold=150),
}


@pytest.mark.parametrize("stall", [0.0, 0.3])
@pytest.mark.parametrize("setting", SETTINGS)
@pytest.mark.parametrize("backend", ["pysim", "verilator"])
def test_engines_capture_the_front_end_bit_exact(backend, setting, stall):
    config = SETTINGS[setting]
    gray = crop("astronaut", 24, 40)
    result = simulate(gray, config, backend=backend, stall=stall, seed=4)
    assert_bit_exact(result, gray, config)
    assert mismatches(result, gray, config, rows=7) == []     # the CLI's band-wise check
    records = result.corners
    assert len(records) > 3 and np.any(records[:, 3:] != 0)
    raster = records[:, 1] * gray.shape[1] + records[:, 0]
    # The grid emits band by band, cell by cell, strongest first: not raster order.
    assert np.all(np.diff(raster) > 0) != config.selects


def test_a_wrong_offset_or_order_is_caught():
    config = SETTINGS["selected"]
    gray = crop("astronaut", 24, 40)
    result = simulate(gray, config)
    offset = result.corners.copy()
    offset[0, 3] += 1
    order = result.corners[[1, 0, *range(2, len(result.corners))]]
    for changed in (offset, order):
        wrong = type(result)(**{**result.__dict__, "corners": changed})
        assert mismatches(wrong, gray, config) == ["corners"]


def test_pysim_frames_back_to_back_follow_the_budget():
    a, b = crop("astronaut", 24, 40), crop("coffee", 20, 32)
    frames = [(a, FRONT.at(budget=12)), (b, FRONT.at(budget=12)), (b, FRONT.at(budget=5)),
              (a, FRONT.at(threshold=50, all_maxima=True))]
    results = run_pysim_frames(frames, FRONT, stall=0.3, seed=9)
    for result, want in zip(results, harris_sequence(frames)):
        np.testing.assert_array_equal(result.corners, want["corners"])
        assert result.threshold == want["threshold"]
    assert len({r.threshold for r in results}) == 4


def test_pysim_frames_must_share_the_design():
    gray = crop("astronaut", 8, 8)
    with pytest.raises(ValueError, match="is not the simulated"):
        run_pysim_frames([(gray, FRONT.at(budget=3)), (gray, HarrisConfig(max_width=40))],
                         FRONT)


@pytest.mark.parametrize("setting", ["selected", "all_maxima"])
def test_the_ecp5_fabric_gives_the_same_results_later(setting):
    # The ULX3S's fabric reads each of the four line memories on a pixel's way to its taps
    # (the stream buffer's, the sub-pixel unit's, the suppression's line and its answers) a
    # clock later, its block RAMs' output register, and its selection's banks later still:
    # every tap leaves exactly that much later, every corner at least that much, and nothing
    # else changes.
    config = SETTINGS[setting]
    gray = crop("astronaut", 16, 24)
    generic, ecp5 = simulate(gray, config), simulate(gray, config, fabric=ECP5)
    for name, stage in generic.stages.items():
        np.testing.assert_array_equal(ecp5.stages[name], stage, err_msg=name)
    np.testing.assert_array_equal(ecp5.corners, generic.corners)
    assert ecp5.threshold == generic.threshold
    later = (HarrisDetector(config, fabric=ECP5).latency.at(gray.shape[1])
             - HarrisDetector(config).latency.at(gray.shape[1]))
    assert later == 4
    np.testing.assert_array_equal(ecp5.pixel_cycles, generic.pixel_cycles + later)
    assert np.all(ecp5.corner_cycles >= generic.corner_cycles + later)
    assert ecp5.cycles >= generic.cycles + later
