"""Object-free crops of labelled photos (backgrounds from the cutouts' own photos)."""

import numpy as np
import pytest

from synthgen.crops import CropOptions, _largest_free_block, free_rectangles


def _brute_force_largest(free: np.ndarray, min_cols: int, min_rows: int) -> int:
    best = 0
    rows, cols = free.shape
    for r0 in range(rows):
        for c0 in range(cols):
            for r1 in range(r0 + min_rows, rows + 1):
                for c1 in range(c0 + min_cols, cols + 1):
                    if free[r0:r1, c0:c1].all():
                        best = max(best, (r1 - r0) * (c1 - c0))
    return best


@pytest.mark.parametrize("seed", range(6))
def test_the_histogram_scan_finds_the_largest_free_block(seed):
    rng = np.random.default_rng(seed)
    free = rng.random((9, 11)) > 0.25
    for min_cols, min_rows in ((1, 1), (3, 2), (2, 4)):
        block = _largest_free_block(free, min_cols, min_rows)
        best = _brute_force_largest(free, min_cols, min_rows)
        if best == 0:
            assert block is None
            continue
        col, row, n_cols, n_rows = block
        assert free[row:row + n_rows, col:col + n_cols].all()
        assert n_cols >= min_cols and n_rows >= min_rows and n_cols * n_rows == best


def test_crops_keep_clear_of_the_object_by_the_margin_and_of_each_other():
    occupied = np.zeros((720, 320), bool)
    occupied[50:700, 150:210] = True  # an upright trunk in a portrait photo
    options = CropOptions(margin_px=8, min_width_px=64, min_height_px=64, max_per_photo=3)
    boxes = free_rectangles(occupied, options)
    assert 2 <= len(boxes) <= 3
    # The two strips beside the trunk come first: full height, ending before the margin.
    (x0, y0, w0, h0), (x1, y1, w1, h1) = boxes[:2]
    assert (x0, y0, h0) == (0, 0, 720) and x0 + w0 <= 150 - 8
    assert (y1, h1) == (0, 720) and x1 >= 210 + 8 and x1 + w1 == 320
    covered = np.zeros_like(occupied, np.int32)
    ys, xs = np.nonzero(occupied)
    for x, y, w, h in boxes:
        assert w >= 64 and h >= 64
        covered[y:y + h, x:x + w] += 1
        # every object pixel is more than the margin away from the crop
        dx = np.maximum(0, np.maximum(x - xs, xs - (x + w - 1)))
        dy = np.maximum(0, np.maximum(y - ys, ys - (y + h - 1)))
        assert np.hypot(dx, dy).min() > 8
    assert covered.max() == 1  # disjoint


def test_nothing_large_enough_gives_no_crop():
    assert free_rectangles(np.ones((100, 100), bool)) == []
    assert free_rectangles(np.zeros((100, 60), bool), CropOptions(min_width_px=64)) == []
    assert free_rectangles(np.zeros((100, 60), bool), CropOptions(min_width_px=60, min_height_px=100)) == \
        [(0, 0, 60, 100)]  # the whole photo, clipped at its edge (60 is no multiple of the 8 px cells)


def test_bad_options_are_named():
    with pytest.raises(ValueError, match="^margin_px: got -1, expected a value >= 0 pixels$"):
        CropOptions(margin_px=-1)
    with pytest.raises(ValueError, match="^max_per_photo: got 0, expected a value >= 1$"):
        CropOptions(max_per_photo=0)
