from functools import partial

import numpy as np
import pytest
from amaranth.hdl import unsigned

from harris_fpga.gateware.fabric import Fabric
from harris_fpga.gateware.line_memory import LineMemory
from harris_fpga.gateware.stream import Latency
from harris_fpga.gateware.stream_buffer import StreamBuffer
from tests.streams import frame_payloads, run_unit, stream_put


def expected_columns(img, rows, lag=None):
    """Per pixel, its column of ``rows`` values, ``lag`` of them below it (centred by
    default), zero outside the frame.
    """
    below = rows // 2 if lag is None else lag
    above = rows - 1 - below
    h, w = img.shape
    padded = np.pad(img, ((above, below), (0, 0)))
    ok = np.pad(np.ones_like(img), ((above, below), (0, 0)))
    return [(padded[y:y + rows, x].tolist(), ok[y:y + rows, x].tolist())
            for y in range(h) for x in range(w)]


def run_frames(frames, rows, max_width, stall=0.0, seed=0, latency=1, lag=None, gated=True,
               from_register=False, per_buffer=False):
    """``from_register`` as the fabric's choice, or with ``per_buffer`` as the buffer's own
    over a fabric that chooses otherwise.
    """
    fabric = Fabric(line_memory=partial(LineMemory, latency=latency),
                    line_write_from_register=from_register != per_buffer)
    dut = StreamBuffer(unsigned(8), rows=rows, max_width=max_width, lag=lag, gated=gated,
                       fabric=fabric, write_from_register=from_register if per_buffer else None)
    payloads = [p for f in frames for p in frame_payloads(f.tolist())]
    if gated:
        return run_unit(dut, payloads, len(payloads), stall=stall, seed=seed)

    async def send(ctx, rng):
        # Each frame once the one before has flushed, as the detector's frame gate sends them;
        # the input's ready is the output's all along, flushes included.
        for f in frames:
            await stream_put(ctx, dut.i, frame_payloads(f.tolist()), rng=rng, stall=stall)
            for _ in range(200):
                assert ctx.get(dut.i.ready) == ctx.get(dut.o.ready)
                await ctx.tick()

    return run_unit(dut, payloads, len(payloads), stall=stall, seed=seed, send=send)


def check(out, frames, rows, lag=None):
    want = [c for f in frames for c in expected_columns(f, rows, lag)]
    marks = [p for f in frames for p in frame_payloads(f.tolist())]
    assert len(out) == len(want)
    for got, (col, ok), mark in zip(out, want, marks):
        assert [got.value.col[k] for k in range(rows)] == col
        assert [(got.value.row_ok >> k) & 1 for k in range(rows)] == ok
        assert (got.eol, got.eof) == (mark["eol"], mark["eof"])


@pytest.mark.parametrize("from_register", [False, True])
@pytest.mark.parametrize("rows", [3, 5, 7])
def test_random_frame(rows, from_register):
    img = np.random.default_rng(rows).integers(0, 256, (6, 8))
    check(run_frames([img], rows, 8, from_register=from_register), [img], rows)


@pytest.mark.parametrize("from_register", [False, True])
@pytest.mark.parametrize("shape", [(1, 1), (1, 6), (5, 1), (2, 8)])
def test_lower_and_upper_sizes(shape, from_register):
    # A single pixel, one line, one column, and a full-width frame shorter than the window.
    img = np.full(shape, 255)
    check(run_frames([img], 5, 8, from_register=from_register), [img], 5)


@pytest.mark.parametrize("from_register", [False, True])
@pytest.mark.parametrize("latency", [1, 2, 3])
def test_frames_of_different_sizes_back_to_back_with_stalls(latency, from_register):
    # Lines of 1 and 2 pixels: a column is read again before its rewrite has reached the
    # memory.
    rng = np.random.default_rng(7)
    frames = [rng.integers(0, 256, (4, 8)), rng.integers(0, 256, (7, 3)), np.zeros((2, 5), int),
              rng.integers(0, 256, (6, 1)), rng.integers(0, 256, (5, 2))]
    check(run_frames(frames, 5, 8, stall=0.4, seed=3, latency=latency,
                     from_register=from_register), frames, 5)


@pytest.mark.parametrize("from_register", [False, True])
def test_ungated_frames_one_at_a_time_with_stalls(from_register):
    rng = np.random.default_rng(8)
    frames = [rng.integers(0, 256, (4, 8)), rng.integers(0, 256, (3, 1)), np.full((5, 6), 255)]
    check(run_frames(frames, 5, 8, stall=0.3, seed=2, gated=False,
                     from_register=from_register), frames, 5)


def test_latency():
    assert StreamBuffer(unsigned(8), rows=5, max_width=8).latency == Latency(lines=2, cycles=3)
    slower = Fabric(line_memory=partial(LineMemory, latency=2))
    assert StreamBuffer(unsigned(8), rows=7, max_width=8, lag=1,
                        fabric=slower).latency == Latency(1, 4)


@pytest.mark.parametrize("rows, lag", [(2, 1), (2, 0), (3, 0), (3, 2), (4, 3)])
def test_rows_and_lags(rows, lag):
    rng = np.random.default_rng(rows + lag)
    frames = [rng.integers(0, 256, (5, 6)), rng.integers(0, 256, (3, 1)),
              rng.integers(0, 256, (1, 4))]
    check(run_frames(frames, rows, 8, stall=0.3, lag=lag), frames, rows, lag)


def test_init_wrong_shape():
    with pytest.raises(TypeError, match="Shape must be a shape-castable object, not 'u8'"):
        StreamBuffer("u8", rows=3, max_width=8)


@pytest.mark.parametrize("rows, error, message", [
    ("3", TypeError, "Row count must be an integer, not '3'"),
    (1, ValueError, "Row count must be an integer of at least 2, not 1"),
])
def test_init_wrong_rows(rows, error, message):
    with pytest.raises(error, match=message):
        StreamBuffer(unsigned(8), rows=rows, max_width=8)


@pytest.mark.parametrize("lag, error, message", [
    (1.0, TypeError, "Lag must be an integer or None, not 1.0"),
    (-1, ValueError, r"Lag must be an integer in \[0, 2\], not -1"),
    (3, ValueError, r"Lag must be an integer in \[0, 2\], not 3"),
])
def test_init_wrong_lag(lag, error, message):
    with pytest.raises(error, match=message):
        StreamBuffer(unsigned(8), rows=3, max_width=8, lag=lag)


@pytest.mark.parametrize("max_width, error, message", [
    (8.0, TypeError, "Maximum width must be an integer, not 8.0"),
    (0, ValueError, "Maximum width must be a positive integer, not 0"),
])
def test_init_wrong_max_width(max_width, error, message):
    with pytest.raises(error, match=message):
        StreamBuffer(unsigned(8), rows=3, max_width=max_width)


def test_init_wrong_gated():
    with pytest.raises(TypeError, match="Gated must be a bool, not 0"):
        StreamBuffer(unsigned(8), rows=3, max_width=4, gated=0)


def test_init_wrong_fabric():
    with pytest.raises(TypeError, match="Fabric must be a Fabric, not True"):
        StreamBuffer(unsigned(8), rows=3, max_width=4, fabric=True)


def test_init_wrong_write_from_register():
    with pytest.raises(TypeError, match="Write from register must be a bool or None, not 1"):
        StreamBuffer(unsigned(8), rows=3, max_width=4, write_from_register=1)


@pytest.mark.parametrize("from_register", [False, True])
def test_a_buffer_writes_from_where_it_is_told_whatever_the_fabric(from_register):
    # The sub-pixel unit's six lines write from the register on every fabric.
    rng = np.random.default_rng(5)
    frames = [rng.integers(0, 256, (5, 7), dtype=np.uint8) for _ in range(2)]
    out = run_frames(frames, 5, 7, stall=0.3, latency=2, from_register=from_register,
                     per_buffer=True)
    check(out, frames, 5)


def test_properties():
    fabric = Fabric(line_write_from_register=True)
    dut = StreamBuffer(unsigned(8), rows=5, max_width=9, fabric=fabric)
    assert (dut.shape, dut.rows, dut.lag, dut.max_width, dut.gated, dut.fabric) == (
        unsigned(8), 5, 2, 9, True, fabric)
    assert dut.write_from_register is True
    assert StreamBuffer(unsigned(8), rows=5, max_width=9, fabric=fabric,
                        write_from_register=False).write_from_register is False
