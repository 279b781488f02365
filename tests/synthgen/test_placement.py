"""synthgen.placement: truncation and occlusion bounds, ground anchors and perspective."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from synthgen.config import PlacementConfig
from synthgen.footprint import inside_count
from synthgen.placement import Occupancy, perspective_factor, place, sample_bottom_row


def test_inside_count_counts_footprint_pixels_inside_the_image():
    footprint = np.ones((10, 4), bool)
    assert inside_count(footprint, 0, 0, 20, 20) == 40
    assert inside_count(footprint, -2, 0, 20, 20) == 20
    assert inside_count(footprint, 0, 15, 20, 20) == 20
    assert inside_count(footprint, 30, 0, 20, 20) == 0
    assert inside_count(footprint, -1, -5, 20, 20) == 15


def test_occupancy_tracks_what_later_layers_hide():
    occupancy = Occupancy(20, 10)
    first = np.ones((10, 10), bool)
    occupancy.add(first, 0, 0)
    second = np.ones((10, 4), bool)
    assert occupancy.occlusion_after(second, 8, 0) == pytest.approx(0.2)  # 2 of 10 columns
    occupancy.add(second, 8, 0)
    assert occupancy.occlusion_after(second, 4, 0) == pytest.approx(0.6)  # cumulative for the first
    assert occupancy.occlusion_after(second, 6, 0) == pytest.approx(0.5)  # half of the second
    assert occupancy.occlusion_after(second, 14, 0) == 0.0


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), max_truncation=st.floats(0.0, 0.9), max_occlusion=st.floats(0.0, 1.0),
       ground=st.booleans())
def test_placed_layers_respect_both_bounds(seed, max_truncation, max_occlusion, ground):
    rng = np.random.default_rng(seed)
    config = PlacementConfig(mode="ground" if ground else "uniform", max_truncation=max_truncation,
                             max_occlusion=max_occlusion)
    width, height = 64, 48
    occupancy = Occupancy(width, height)
    placed = []
    for _ in range(8):
        h, w = int(rng.integers(3, height)), int(rng.integers(2, 30))
        footprint = rng.random((h, w)) < 0.8
        footprint[h // 2, w // 2] = True
        bottom = sample_bottom_row(rng, config, height) if ground else None
        position = place(rng, footprint, occupancy, config, bottom)
        if position is None:
            continue
        x, y = position
        assert inside_count(footprint, x, y, width, height) >= (1 - max_truncation - 1e-9) * footprint.sum()
        if ground:
            assert y + np.flatnonzero(footprint.any(axis=1))[-1] == bottom
        occupancy.add(footprint, x, y)
        placed.append((footprint, x, y))
    # Replay: no earlier layer is hidden beyond the bound by the ones after it.
    top = np.full((height, width), -1)
    for k, (footprint, x, y) in enumerate(placed):
        for (r, c) in zip(*np.nonzero(footprint)):
            if 0 <= y + r < height and 0 <= x + c < width:
                top[y + r, x + c] = k
    for k, (footprint, x, y) in enumerate(placed):
        inside = inside_count(footprint, x, y, width, height)
        hidden = inside - int((top == k).sum())
        assert hidden / footprint.sum() <= max_occlusion + 1e-9


def test_ground_rows_fall_in_the_band_and_perspective_grows_downwards():
    config = PlacementConfig(mode="ground", ground_band=(0.5, 1.0), perspective=True, perspective_scale=(0.5, 1.0))
    rng = np.random.default_rng(0)
    rows = [sample_bottom_row(rng, config, 100) for _ in range(200)]
    assert min(rows) >= 50 and max(rows) <= 99
    assert perspective_factor(50, config, 100) == pytest.approx(0.5)
    assert perspective_factor(100, config, 100) == pytest.approx(1.0)
    assert perspective_factor(60, config, 100) < perspective_factor(90, config, 100)
    flat = PlacementConfig(mode="ground", perspective=False)
    assert perspective_factor(90, flat, 100) == 1.0
