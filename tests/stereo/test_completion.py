"""Plane completion: robust planes per superpixel, hand-on to unmatched superpixels, occlusions."""

import numpy as np
import pytest

from stereo.completion import CONFIDENCE, CompletionConfig, complete, fit_planes, hand_on_planes, superpixels

H, W = 96, 128


def blocks(colours, width=W):
    """(H, W, 3) uint8 image of vertical bands of the given BGR colours, with a little noise."""
    image = np.zeros((H, width, 3), np.uint8)
    edges = np.linspace(0, width, len(colours) + 1).astype(int)
    for (a, b), colour in zip(zip(edges[:-1], edges[1:]), colours):
        image[:, a:b] = colour
    noise = np.random.default_rng(0).integers(-4, 5, image.shape)
    return np.clip(image.astype(int) + noise, 0, 255).astype(np.uint8)


def slanted(a=20.0, b=0.05, c=0.1):
    ys, xs = np.mgrid[0:H, 0:W]
    return (a + b * xs + c * ys).astype(np.float32)


def test_superpixels_cover_the_image_and_follow_colour_edges():
    image = blocks([(200, 40, 40), (40, 200, 40)])
    sp = superpixels(image, 12)
    labels = sp.full_labels()
    assert labels.shape == (H, W) and labels.dtype == np.int32
    assert set(np.unique(labels)) == set(range(sp.count)) and sp.count > 20
    # No superpixel spans the colour edge at x = 64 (a pixel or two of slack).
    assert not set(np.unique(labels[:, :62])) & set(np.unique(labels[:, 66:]))
    small = superpixels(image, 12, max_pixels=H * W // 4)  # segmented on a half-size copy
    assert small.factor == pytest.approx(0.5) and small.full_labels().shape == (H, W)


def test_plane_fit_ignores_outliers_and_flags_unsupported_superpixels():
    image = blocks([(128, 128, 128)])
    sp = superpixels(image, 16)
    truth = slanted()
    d = truth.copy()
    rng = np.random.default_rng(1)
    outliers = rng.random((H, W)) < 0.2
    d[outliers] += rng.uniform(5, 30, outliers.sum())  # 20 % gross errors
    valid = np.ones((H, W), bool)
    valid[:, :32] = False  # no matches in the left quarter
    planes = fit_planes(sp, d, valid, CompletionConfig())
    fitted = planes.evaluate(sp.full_labels())
    well = planes.supported[sp.full_labels()]
    assert well[:, 64:].all() and not well[:, :16].any()
    np.testing.assert_allclose(fitted[well], truth[well], atol=0.05)


def test_holes_of_a_slanted_surface_are_filled_from_its_planes():
    image = blocks([(180, 60, 60), (60, 180, 60), (60, 60, 180)])
    truth = slanted()
    valid = np.random.default_rng(2).random((H, W)) < 0.7
    valid[30:50, 10:40] = False  # a hole larger than a superpixel
    valid[:, :8] = False  # the left border: nothing matched there
    dense, confidence = complete(image, np.where(valid, truth, np.nan).astype(np.float32), valid)
    assert np.isfinite(dense).all() and dense.dtype == np.float32
    np.testing.assert_array_equal(dense[valid], truth[valid])
    np.testing.assert_allclose(dense, truth, atol=0.3)
    # Superpixels mostly inside the hole have too few matches for a plane of their own.
    assert (confidence[valid] == CONFIDENCE["match_on_plane"]).mean() > 0.95
    assert set(np.unique(confidence[~valid])) <= {CONFIDENCE["own_plane"], CONFIDENCE["neighbour_plane"]}


def test_a_large_image_is_completed_on_a_coarser_grid_and_keeps_its_matches():
    image = blocks([(180, 60, 60), (60, 180, 60), (60, 60, 180)])
    truth = slanted()
    valid = np.random.default_rng(2).random((H, W)) < 0.7
    valid[30:50, 10:40] = False
    d = np.where(valid, truth, np.nan).astype(np.float32)
    dense, confidence = complete(image, d, valid, CompletionConfig(max_pixels=H * W // 4, min_support_px=4))
    np.testing.assert_array_equal(dense[valid], truth[valid])
    np.testing.assert_allclose(dense, truth, atol=0.3)
    assert (confidence[valid] == CONFIDENCE["match_on_plane"]).mean() > 0.95


def test_a_wrong_match_off_its_plane_loses_confidence():
    image = blocks([(128, 128, 128)])
    truth = slanted()
    d = truth.copy()
    d[40:43, 60:63] += 8.0
    dense, confidence = complete(image, d, np.ones((H, W), bool))
    assert (confidence[40:43, 60:63] == CONFIDENCE["match"]).all()
    assert (confidence[:30] == CONFIDENCE["match_on_plane"]).all()


def test_occluded_strip_takes_the_background_not_the_foreground():
    # Background (d = 10) on the left half, a foreground object (d = 30) on the right; the strip
    # left of its edge is seen by the left camera only (occluded), painted like the foreground.
    image = blocks([(40, 40, 200), (200, 200, 40), (200, 200, 40)], width=W)
    d = np.where(np.arange(W)[None, :] < 64, 10.0, 30.0).astype(np.float32) * np.ones((H, 1), np.float32)
    valid = np.ones((H, W), bool)
    valid[:, 44:64] = False  # the occluded strip (20 px = the disparity step)
    dense, confidence = complete(image, np.where(valid, d, np.nan).astype(np.float32), valid)
    assert np.all(dense[:, 44:64] <= 10.0 + 1e-4)
    assert (confidence[:, 44:64] == CONFIDENCE["neighbour_plane"]).all()


def test_a_superpixel_without_matches_takes_the_most_similar_neighbours_plane():
    # Blue background (d = 5) | an unmatched red band | a red object (d = 25): the red band
    # touches both and must take the red object's plane.
    image = blocks([(200, 40, 40), (40, 40, 200), (45, 45, 205)])
    sp = superpixels(image, 12)
    labels = sp.full_labels()
    third = W // 3
    d = np.where(np.arange(W)[None, :] < third, 5.0, 25.0).astype(np.float32) * np.ones((H, 1), np.float32)
    valid = np.ones((H, W), bool)
    valid[:, third:2 * third] = False
    planes, source = hand_on_planes(fit_planes(sp, d, valid, CompletionConfig()), sp, image)
    inside = np.unique(labels[:, third + 3:2 * third - 3])
    assert (source[inside] != inside).any() and (source >= 0).all()
    np.testing.assert_allclose(planes.evaluate(labels)[:, third + 6:2 * third], 25.0, atol=0.5)


def test_nothing_to_complete_from():
    dense, confidence = complete(blocks([(1, 2, 3)]), np.full((H, W), np.nan, np.float32), np.zeros((H, W), bool))
    assert np.isnan(dense).all() and (confidence == 0).all()


def test_config_values_are_checked():
    with pytest.raises(ValueError, match=r"^segment_px: got 2, expected a value in \[4, 200\]"):
        CompletionConfig(segment_px=2)
    with pytest.raises(ValueError, match=r"^support_fraction: got 0.0, expected a value in \(0, 1\]"):
        CompletionConfig(support_fraction=0.0)
