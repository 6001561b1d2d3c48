import numpy as np
import pytest

from harris_fpga import HarrisConfig
from harris_fpga.overlay_model import (LEVELS, check_levels, overlay_frame, overlay_frames,
                                       score_bin)

CONFIG = HarrisConfig(max_width=24, cell=16, per_cell=8)
GRAY = np.full((20, 24), 50, np.uint8)


def coloured(rgb, gray=50):
    """``{(x, y): colour}`` of the pixels that are not the plain gray."""
    ys, xs = np.nonzero((rgb != gray).any(axis=2))
    return {(int(x), int(y)): tuple(int(c) for c in rgb[y, x]) for x, y in zip(xs, ys)}


def test_one_ring_by_hand():
    # A corner at (10, 8) of score LEVELS[1] takes the third colour, yellow: a 7×7 ring of
    # 16 pixels, rows 5 to 11 (three across at the top and bottom, two apart 4 and 6 wide).
    got = coloured(overlay_frame(GRAY, [(10, 8, LEVELS[1], 0, 0)], CONFIG))
    ring = [(9, 5), (10, 5), (11, 5), (8, 6), (12, 6), (7, 7), (13, 7), (7, 8), (13, 8),
            (7, 9), (13, 9), (8, 10), (12, 10), (9, 11), (10, 11), (11, 11)]
    assert got == dict.fromkeys(ring, (255, 255, 0))


def test_rings_cut_at_the_frame_corners():
    # At (0, 0) only the ring's lower right quarter is inside: the right ends of its middle
    # rows and the start of its bottom row; at (23, 19) the mirror image.
    got = coloured(overlay_frame(GRAY, [(0, 0, 1, 0, 0), (23, 19, 1, 0, 0)], CONFIG))
    cut = [(3, 0), (3, 1), (2, 2), (0, 3), (1, 3), (20, 19), (20, 18), (21, 17), (22, 16),
           (23, 16)]
    assert got == dict.fromkeys(cut, (0, 128, 255))


@pytest.mark.parametrize("score,colour", [
    (1, (0, 128, 255)), (LEVELS[0] - 1, (0, 128, 255)), (LEVELS[0], (0, 255, 0)),
    (LEVELS[1] - 1, (0, 255, 0)), (LEVELS[1], (255, 255, 0)), (LEVELS[2] - 1, (255, 255, 0)),
    (LEVELS[2], (255, 0, 0)), (2 ** 31 - 1, (255, 0, 0))])
def test_score_colours(score, colour):
    rgb = overlay_frame(GRAY, [(10, 8, score, 0, 0)], CONFIG)
    assert tuple(rgb[5, 10]) == colour


def test_levels_of_ones_own():
    assert score_bin(99, (10, 100, 1000)) == 1
    rgb = overlay_frame(GRAY, [(10, 8, 100, 0, 0)], CONFIG, levels=(10, 100, 1000))
    assert tuple(rgb[5, 10]) == (255, 255, 0)


def test_a_later_corner_is_drawn_over_an_earlier_one():
    # The rings of (10, 8) and (12, 8) share (11, 5): it takes the later one's colour.
    weak, strong = (10, 8, 1, 0, 0), (12, 8, LEVELS[2], 0, 0)
    assert tuple(overlay_frame(GRAY, [weak, strong], CONFIG)[5, 11]) == (255, 0, 0)
    assert tuple(overlay_frame(GRAY, [strong, weak], CONFIG)[5, 11]) == (0, 128, 255)


def test_a_band_draws_the_corners_its_cells_can_keep():
    # 8-pixel cells keeping one each, on a 24-pixel frame: three a band. The fourth corner of
    # the first band is not drawn; the second band's is.
    config = HarrisConfig(max_width=24, cell=8, per_cell=1)
    records = [(3, 2, 1, 0, 0), (12, 2, 1, 0, 0), (20, 4, 1, 0, 0), (12, 6, 1, 0, 0),
               (12, 12, 1, 0, 0)]
    got = coloured(overlay_frame(GRAY, records, config))
    assert (12, 3) not in got and (9, 6) not in got     # the fourth's top and left
    assert {(11, 9), (12, 9), (13, 9)} <= set(got)      # the fifth's top row


def test_grid_tints_the_cells_edges():
    # Gray 100 on a cell's edge keeps 100 − 100 // 4 = 75 and takes 255 // 4 = 63 of green and
    # blue; a marker's pixel is its colour, on the grid too.
    gray = np.full((20, 24), 100, np.uint8)
    rgb = overlay_frame(gray, [(16, 8, 1, 0, 0)], CONFIG, grid=True)
    assert tuple(rgb[5, 0]) == tuple(rgb[0, 5]) == tuple(rgb[16, 16]) == (75, 138, 138)
    assert tuple(rgb[5, 5]) == (100, 100, 100)
    assert tuple(rgb[8, 13]) == (0, 128, 255)        # the ring's left edge
    assert tuple(rgb[8, 16]) == (75, 138, 138)       # inside the ring, on the grid


def test_frames_each_with_their_own_corners():
    frames = [GRAY, GRAY + 1]
    out = overlay_frames(frames, [[(10, 8, 1, 0, 0)], []], CONFIG)
    assert len(coloured(out[0])) == 16 and not coloured(out[1], gray=51)
    with pytest.raises(ValueError):
        overlay_frames(frames, [[]], CONFIG)


@pytest.mark.parametrize("args,kwargs,match", [
    ((GRAY, [], HarrisConfig()), {}, "needs the grid selection"),
    ((GRAY.astype(np.int16), [], CONFIG), {}, "2-D uint8"),
    ((GRAY, [(24, 0, 1, 0, 0)], CONFIG), {}, "outside the 24×20 frame"),
    ((GRAY, [(0, 19, 1, 0, 0), (0, 2, 1, 0, 0)], CONFIG), {}, "band by band"),
    ((GRAY, [(1, 2)], CONFIG), {}, "rows of x, y and score"),
    ((GRAY, [], CONFIG), {"levels": (1, 2)}, "must be 3"),
    ((GRAY, [], CONFIG), {"levels": (1, 3, 2)}, "increase strictly"),
])
def test_bad_input(args, kwargs, match):
    with pytest.raises(ValueError, match=match):
        overlay_frame(*args, **kwargs)


def test_levels_must_be_integers():
    with pytest.raises(TypeError, match="integers"):
        check_levels((1.0, 2, 3))
    with pytest.raises(TypeError, match="sequence of integers"):
        check_levels(5)
