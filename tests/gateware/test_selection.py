from functools import partial

import numpy as np
import pytest
from amaranth.lib import data
from amaranth.sim import Simulator

from harris_fpga import HarrisConfig, fixedpoint as fx, model
from harris_fpga.boards.fabrics import ECP5
from harris_fpga.gateware.fabric import Fabric
from harris_fpga.gateware.line_memory import LineMemory
from harris_fpga.gateware.selection import GridSelection
from tests.streams import frame_payloads, run_unit

LAYOUT = data.StructLayout({"score": fx.SCORE, "mask": 1, "dx": fx.OFFSET, "dy": fx.OFFSET,
                            "taps": data.StructLayout({})})

#: Banks of every latency from 1 to 3: the generic memory, a slower one, the generic one with
#: its inputs in registers, and the ECP5's (a block RAM's output register, then the inputs').
#: A longer latency lengthens the fill path, whose forwarding must still hand each corner the
#: writes of those ahead of it.
BANKS = {"generic": Fabric(), "latency_3": Fabric(line_memory=partial(LineMemory, latency=3)),
         "registered": Fabric(bank_inputs_registered=True), "ecp5": ECP5}


def pixels(scores, threshold=0, seed=0):
    """Thresholded local maxima of ``scores`` with arbitrary offsets, as the unit's input."""
    rng = np.random.default_rng(seed)
    mask = model.local_max(scores) & (scores > threshold)
    half = 1 << (fx.SUBPIXEL_BITS - 1)
    dx = rng.integers(-half, half + 1, scores.shape)
    dy = rng.integers(-half, half + 1, scores.shape)
    rows = [[{"score": int(scores[y, x]), "mask": int(mask[y, x]), "dx": int(dx[y, x]),
              "dy": int(dy[y, x])} for x in range(scores.shape[1])]
            for y in range(scores.shape[0])]
    ys, xs = np.nonzero(mask)
    records = np.stack([xs, ys, scores[ys, xs], dx[ys, xs], dy[ys, xs]], axis=1)
    return frame_payloads(rows), records.reshape(-1, 5).astype(np.int64)


def run(frames, *, cell, per_cell, all_maxima=False, threshold=0, stall=0.0, max_width=24,
        fabric=Fabric()):
    """Several frames back to back; the records of each, and its closing record."""
    dut = GridSelection(LAYOUT, max_width=max_width, cell=cell, per_cell=per_cell,
                        fabric=fabric)
    payloads, want = [], []
    config = HarrisConfig(cell=cell, per_cell=per_cell, all_maxima=all_maxima, subpixel=True)
    for k, scores in enumerate(frames):
        p, records = pixels(scores, threshold, seed=k)
        payloads += p
        want.append(model.select(records, config))
    count = sum(len(w) + 1 for w in want)

    def setup(ctx):
        ctx.set(dut.all_maxima, all_maxima)
        ctx.set(dut.threshold, threshold)

    out = run_unit(dut, payloads, count, stall=stall, setup=setup)
    got, frame = [], []
    for o in out:
        if o.eof:
            assert not o.corner
            got.append((np.array(frame, dtype=np.int64).reshape(-1, 5), (o.x, o.y, o.score)))
            frame = []
        else:
            assert o.corner
            frame.append((o.x, o.y, o.score, o.dx, o.dy))
    return got, want


def scores_of(shape, seed, lo=-50, hi=1000):
    return np.random.default_rng(seed).integers(lo, hi, shape)


@pytest.mark.parametrize("banks", list(BANKS))
@pytest.mark.parametrize("cell,per_cell", [(2, 1), (3, 2), (4, 3), (8, 4), (5, 16), (32, 2)])
def test_against_model(cell, per_cell, banks):
    frames = [scores_of((13, 19), 1), scores_of((7, 24), 2), scores_of((1, 5), 3)]
    got, want = run(frames, cell=cell, per_cell=per_cell, stall=0.3, fabric=BANKS[banks])
    for (records, closing), w, scores in zip(got, want, frames):
        np.testing.assert_array_equal(records, w)
        h, wd = scores.shape
        assert closing == (wd - 1, h - 1, 0)


def test_ties_keep_the_first_in_raster_order():
    scores = np.zeros((6, 6), np.int64)
    scores[0, 4] = scores[2, 1] = scores[4, 3] = 9
    (records, _), = run([scores], cell=8, per_cell=2)[0]
    assert records[:, :2].tolist() == [[4, 0], [1, 2]]


def test_all_maxima_pass_in_raster_order_with_the_threshold():
    frames = [scores_of((9, 14), 5)]
    got, want = run(frames, cell=4, per_cell=1, all_maxima=True, threshold=300, stall=0.3)
    np.testing.assert_array_equal(got[0][0], want[0])
    assert got[0][1][2] == 300 and len(want[0]) > 4


@pytest.mark.parametrize("banks", ["generic", "ecp5"])
def test_one_cell_wide_frame_with_corners_across_line_ends(banks):
    # Corners at the end of one line and the start of the next fall in the same cell only
    # when the frame is one cell wide.
    scores = np.array([[0, 0, 9], [8, 0, 0], [0, 0, 7], [6, 0, 0]])
    got, want = run([scores, scores], cell=4, per_cell=3, fabric=BANKS[banks])
    for (records, _), w in zip(got, want):
        np.testing.assert_array_equal(records, w)
    assert len(want[0]) == 3


@pytest.mark.parametrize("banks", ["generic", "ecp5"])
@pytest.mark.parametrize("name", ["narrow", "wide", "column"])
def test_bands_back_to_back_under_back_pressure(name, banks):
    # Dense corners and heavy output stalls make the emitter lag the fill path by a band; a
    # 1-pixel column has bands of two pixels, shorter than the fill path.
    shape = {"narrow": (16, 3), "wide": (12, 24), "column": (9, 1)}[name]
    scores = np.indices(shape).sum(axis=0) % 2 * 5 + scores_of(shape, 9, 0, 3)
    got, want = run([scores, scores[::-1]], cell=2, per_cell=2, stall=0.7,
                    fabric=BANKS[banks])
    for (records, _), w in zip(got, want):
        np.testing.assert_array_equal(records, w)


@pytest.mark.parametrize("banks", list(BANKS))
def test_bands_shorter_than_the_fill_path(banks):
    # A 1-pixel column in 2-pixel cells: a band is two pixels, so, with no stall, a band's
    # first pixel arrives before the band two ahead of it in the same bank has been written.
    scores = np.array([[5], [0], [4], [0], [6], [0], [3], [0], [7]])
    got, want = run([scores, scores], cell=2, per_cell=1, fabric=BANKS[banks])
    for (records, _), w in zip(got, want):
        np.testing.assert_array_equal(records, w)
    assert len(want[0]) == 5


@pytest.mark.parametrize("banks", BANKS)
def test_band_latency_bounds_each_band_and_is_reached_by_a_full_one(banks):
    # Two isolated peaks in every cell of the first two bands fill them; the third is empty.
    cell, per_cell, width = 4, 2, 12
    ys, xs = np.indices((10, width))
    scores = np.where((ys % 2 == 0) & (xs % 4 == ys % 4), 5 + xs + ys, 0)
    scores[8:] = 0
    dut = GridSelection(LAYOUT, max_width=width, cell=cell, per_cell=per_cell,
                        fabric=BANKS[banks])
    payloads, records = pixels(scores)
    kept = model.select(records, HarrisConfig(cell=cell, per_cell=per_cell, subpixel=True))
    taken, offered = [], []

    async def bench(ctx):
        ctx.set(dut.o.ready, 1)
        cycle, sent = 0, 0
        while len(offered) <= len(kept):
            if sent < len(payloads):
                ctx.set(dut.i.payload, payloads[sent])
            ctx.set(dut.i.valid, sent < len(payloads))
            _, _, take, valid, o = await ctx.tick().sample(dut.i.ready, dut.o.valid, dut.o.payload)
            if take and sent < len(payloads):
                taken.append(cycle)
                sent += 1
            if valid:
                offered.append((cycle, o.y))
            cycle += 1

    sim = Simulator(dut)
    sim.add_clock(1e-8)
    sim.add_testbench(bench)
    sim.run()
    lags = {}
    for cycle, y in offered[:-1]:
        band_end = taken[min(y // cell * cell + cell, len(scores)) * width - 1]
        lags[y // cell] = max(lags.get(y // cell, 0), cycle - band_end)
    full = len(kept[kept[:, 1] < 4]) == width // cell * per_cell
    assert full and lags[0] == lags[1] == dut.band_latency.cycles
    assert 2 not in lags


@pytest.mark.parametrize("kwargs,match", [({"cell": 1}, "Cell size"),
                                          ({"per_cell": 0}, "Corners per cell")])
def test_init_wrong_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        GridSelection(LAYOUT, max_width=8, **{"cell": 4, "per_cell": 1, **kwargs})


def test_init_wrong_fabric():
    with pytest.raises(TypeError, match="Fabric must be a Fabric, not None"):
        GridSelection(LAYOUT, max_width=8, cell=4, per_cell=1, fabric=None)


def test_banks_follow_the_fabric():
    # The inputs' registers cost a clock of the bank's latency, only where the fabric asks.
    for fabric, latency in ((Fabric(), 1), (BANKS["registered"], 2), (ECP5, 3)):
        dut = GridSelection(LAYOUT, max_width=8, cell=4, per_cell=1, fabric=fabric)
        assert dut.fabric is fabric
        banks = [dut.elaborate(None).submodules[f"bank{b}"] for b in range(2)]
        assert [bank.latency for bank in banks] == [latency, latency]
