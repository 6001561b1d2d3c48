import dataclasses
import math

import numpy as np
import pytest
from scipy.spatial import cKDTree

from harris_fpga import scene_model as sm
from harris_fpga.config import FRONT_END
from harris_fpga.model import (corner_records, harris_stages, maxima_records, primed_threshold,
                               refined_positions)

WIDTH, HEIGHT = 640, 480
#: Frames round one turn of the scene, a sixteenth of a turn apart, and the first frames whose
#: coordinates wrap (2**24 within the frame) along u and along v.
TURN = list(range(0, 401, 25))
WRAPS = [2722, 6100]


def test_orbit():
    # Walk the motion until (p, q) is back at its start: the walk ends (the orbit is
    # bounded, hence periodic), after MOTION_PERIOD frames, with p and q inside their widths
    # and the steps inside theirs; the scale swings between 1 and 1/2 texel per pixel and
    # the scene turns round and round.
    p = np.zeros(sm.MOTION_PERIOD + 1, np.int64)
    q = np.zeros_like(p)
    count = 0
    for count, state in enumerate(sm.orbit(), 1):
        assert count <= sm.MOTION_PERIOD, "the orbit runs on past MOTION_PERIOD"
        p[count - 1], q[count - 1] = state.p, state.q
    assert count == sm.MOTION_PERIOD
    p, q = p[:count], q[:count]
    assert np.abs(p).max() == sm.P_MAX and np.abs(q).max() == sm.Q_MAX
    limit = 1 << (sm.MOTION_BITS - 1)
    assert -limit <= p.min() and p.max() < limit and -limit <= q.min() and q.max() < limit
    drop = sm.MOTION_FRAC_BITS - sm.FRAC_BITS
    step = 1 << (sm.STEP_BITS - 1)
    assert (np.abs(p >> drop) < step).all() and (np.abs(q >> drop) < step).all()
    scale = np.hypot(p, q) / (1 << sm.MOTION_FRAC_BITS)
    assert 0.49 < scale.min() < 0.51 and 0.99 < scale.max() < 1.01
    turn = np.diff(np.unwrap(np.arctan2(q, p)))
    assert (turn > 0).all()
    assert 0.5 / 64 < turn.mean() < 2 / 64                # about 1/64 rad a frame


def test_motion_steps():
    # The steps as the module documents them, from the start.
    s1, s2 = sm.SHEAR_SHIFTS
    state = sm.START
    for index in range(5):
        assert sm.motion(index) == state
        p = state.p - math.floor(state.q / 2 ** s1)
        q = state.q + math.floor(p / 2 ** s2)
        state = sm.Motion(p, q, (state.pan_u + sm.PAN_STEP[0]) % 2 ** sm.COORD_BITS,
                          (state.pan_v + sm.PAN_STEP[1]) % 2 ** sm.COORD_BITS)
        assert sm.advance(sm.motion(index)) == state


@pytest.mark.parametrize("size, shifts", [((640, 480), (8, 8)), ((1920, 1080), (10, 9)),
                                          ((1280, 720), (9, 8)), ((32, 20), (4, 3)),
                                          ((48, 1), (4, 0)), ((1, 1), (0, 0))])
def test_centre_shifts(size, shifts):
    # The powers of two nearest half of each side, the smaller where two are as near.
    for half, shift in zip((size[0] / 2, size[1] / 2), shifts):
        assert min(range(16), key=lambda s: (abs(2 ** s - half), s)) == shift
    assert sm.centre_shifts(*size) == shifts


def edge_points(gray):
    """The midpoints between every two neighbouring pixels of different levels: each lies
    within half a pixel of an edge of the rendered board.
    """
    gray = gray.astype(np.int64)
    ys, xs = np.nonzero(gray[:, 1:] != gray[:, :-1])
    across = np.stack([xs + 0.5, ys], axis=1)
    ys, xs = np.nonzero(gray[1:, :] != gray[:-1, :])
    down = np.stack([xs, ys + 0.5], axis=1)
    return np.concatenate([across, down])


def junction_from_edges(points, near, inner, outer):
    """Where the two edges crossing near ``near`` meet, from the image alone: the edge points
    ``inner`` to ``outer`` px from it split between the two edges by direction (the edges are
    at right angles, so the directions' fourfold mean finds one of them), a line fitted to
    each by least squares, the two lines intersected. The result does not depend on
    ``near`` beyond which points it takes.

    Returns
    -------
    point : numpy.ndarray
        (x, y).
    counts : tuple of int
        The points of each edge.
    """
    offsets = points - near
    radius = np.hypot(offsets[:, 0], offsets[:, 1])
    offsets = offsets[(radius >= inner) & (radius <= outer)]
    angle = np.arctan2(offsets[:, 1], offsets[:, 0])
    direction = np.angle(np.exp(4j * angle).sum()) / 4
    off = (angle - direction) % np.pi
    first = (off < np.pi / 4) | (off > 3 * np.pi / 4)
    lines = []
    for edge in (first, ~first):
        pts = offsets[edge] + near
        centre = pts.mean(axis=0)
        _, _, vt = np.linalg.svd(pts - centre)
        lines.append((centre, vt[0]))
    (c1, t1), (c2, t2) = lines
    along = np.linalg.solve(np.stack([t1, -t2], axis=1), c2 - c1)
    return c1 + along[0] * t1, (int(first.sum()), int((~first).sum()))


def inside(points, margin):
    x, y = points[:, 0], points[:, 1]
    return (x >= margin) & (x <= WIDTH - 1 - margin) & (y >= margin) & (y <= HEIGHT - 1 - margin)


@pytest.mark.parametrize("index", TURN + WRAPS)
def test_junctions_match_image(index):
    # Each junction against the rendered board's edges, found from the image alone. A
    # point-sampled board places an edge only to within the pixel pair it runs between, so
    # the two can differ by up to half a pixel along each axis (where the edges run along
    # the pixel grid), much less where they cross it at an angle. Junctions 14 px inside
    # the frame, so that 12 px of both edges are seen; squares are 32 px or more, so no
    # other edge comes that near.
    gray = sm.frame(index, WIDTH, HEIGHT, "checkerboard")
    truth = sm.junctions(index, WIDTH, HEIGHT)
    truth = truth[inside(truth, 14)]
    assert len(truth) >= 50
    points = edge_points(gray)
    for junction in truth:
        found, counts = junction_from_edges(points, junction, 3, 12)
        # Both arms of each edge: one arm, 9 px long, gives at most 13 points.
        assert min(counts) >= 16, f"junction {junction}: edges of {counts} points"
        assert np.abs(found - junction).max() < 0.5, f"junction {junction}: edges meet at {found}"


@pytest.mark.parametrize("index", TURN + WRAPS)
def test_alternating_blocks_are_junctions(index):
    # The other way round: wherever four pixels around a pixel corner alternate in level, an
    # edge of each direction runs between them (one straight edge cannot part a square's
    # diagonals), the one crossing the square of their centres side to side and the other
    # top to bottom, so they meet inside it: a junction within 1/√2 px of the corner. Each
    # must be listed, and every listed junction must lie inside the frame.
    gray = sm.frame(index, WIDTH, HEIGHT, "checkerboard")
    truth = sm.junctions(index, WIDTH, HEIGHT)
    x, y = truth[:, 0], truth[:, 1]
    assert ((x >= -0.5) & (x < WIDTH - 0.5) & (y >= -0.5) & (y < HEIGHT - 0.5)).all()
    g = gray.astype(np.int64)
    alternate = ((g[:-1, :-1] == g[1:, 1:]) & (g[:-1, 1:] == g[1:, :-1])
                 & (g[:-1, :-1] != g[1:, :-1]))
    ys, xs = np.nonzero(alternate)
    corners = np.stack([xs + 0.5, ys + 0.5], axis=1)
    if len(corners):
        assert cKDTree(truth).query(corners)[0].max() <= math.sqrt(0.5) + 1e-9


FRONT = dataclasses.replace(FRONT_END, max_width=WIDTH)


@pytest.mark.parametrize("index", TURN + WRAPS)
def test_detector_finds_every_junction(index):
    # The golden detector as the command lines build it (the front end: 32-px cells of 8,
    # sub-pixel offsets, a budget of 500, its threshold primed on the frame itself) finds
    # every junction 6 px or more inside the frame within 1 px. Nearer the edge the zero
    # padding of its windows (the sub-pixel centroid's reaches 3 px, after the Sobel's and
    # the Gaussian's 1 px each) pulls a junction's score or centroid towards the frame's own
    # edge.
    gray = sm.frame(index, WIDTH, HEIGHT, "checkerboard")
    config = FRONT.at(threshold=primed_threshold(gray, FRONT))
    records = corner_records(harris_stages(gray, config), config)
    truth = sm.junctions(index, WIDTH, HEIGHT)
    truth = truth[inside(truth, 6)]
    error, _ = cKDTree(refined_positions(records)).query(truth)
    state = sm.motion(index)
    print(f"frame {index}: turned {math.degrees(math.atan2(state.q, state.p)):7.1f}°, "
          f"{math.hypot(state.p, state.q) / 2 ** sm.MOTION_FRAC_BITS:.3f} texel/px, "
          f"{len(truth)} junctions, {len(records)} corners, error mean {error.mean():.3f} px, "
          f"max {error.max():.3f} px")
    assert error.max() < 1.0


def test_texture_corners():
    # The texture is full of corners of every strength: thousands of local maxima of the
    # score, spread over more than two decades between the tenth and ninetieth percentiles.
    config = FRONT.at(budget=0)
    for index in (0, 150, 300):
        gray = sm.frame(index, WIDTH, HEIGHT, "texture")
        scores = maxima_records(harris_stages(gray, config), config)[:, 2]
        assert len(scores) > 1000
        low, high = np.percentile(scores, [10, 90])
        assert high > 100 * low > 0


def test_patterns_and_levels():
    board = sm.frame(40, 64, 48, "checkerboard")
    assert board.dtype == np.uint8 and board.shape == (48, 64)
    assert set(np.unique(board)) == set(sm.LEVELS)
    texture = sm.frame(40, 64, 48, "texture")
    assert len(np.unique(texture)) > 10


def test_scene_frames_controls():
    # Each frame drawn with its own pattern; a frozen frame's successor repeats its motion.
    controls = [(0, False), (1, True), (1, False), (0, False)]
    frames = list(sm.scene_frames(64, 48, controls, first_frame=10))
    motions = [10, 11, 11, 12]
    for frame, (pattern, _), index in zip(frames, controls, motions, strict=True):
        np.testing.assert_array_equal(frame, sm.frame(index, 64, 48, sm.PATTERNS[pattern]))


@pytest.mark.parametrize("call, error, message", [
    (lambda: sm.motion(-1), ValueError, r"frame_index must be at least 0, not -1"),
    (lambda: sm.motion(1.5), TypeError, r"frame_index must be an integer, not 1.5"),
    (lambda: sm.frame(0, 0, 10), ValueError, r"width must be at least 1, not 0"),
    (lambda: sm.junctions(0, 10, True), TypeError, r"height must be an integer, not True"),
    (lambda: sm.frame(0, 10, 10, "stripes"), ValueError,
     r"pattern must be one of checkerboard, texture, not 'stripes'"),
    (lambda: list(sm.scene_frames(10, 10, [(2, False)])), ValueError,
     r"pattern must be 0 to 1, not 2"),
])
def test_bad_arguments(call, error, message):
    with pytest.raises(error, match=message):
        call()
