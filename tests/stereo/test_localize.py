"""Robust 3D per detection: outliers, holes, statuses, base, diameter, box-only, refinement."""

import time

import cv2
import numpy as np
import pytest

from stereo.disparity import PRESETS, compute_disparity
from synthloc.stereo_geometry import StereoGeometry
from stereo.localize import STATUSES, LocalizeConfig, localize
from stereo.regions import crop_mask
from synthloc.boxes import boxes_xywh_to_xyxy, mask_bbox_xywh

G = StereoGeometry(focal_px=500.0, cx_px=200.0, cy_px=150.0, baseline_m=0.1)
H, W = 400, 400
Z = 5.0


def trunk_mask() -> np.ndarray:
    """Width 31 px on rows 100-199, 41 px on rows 200-299 (breast height falls in the narrow part)."""
    mask = np.zeros((H, W), bool)
    mask[100:200, 205:236] = True
    mask[200:300, 200:241] = True
    return mask


def boxes_of(masks):
    return boxes_xywh_to_xyxy([mask_bbox_xywh(m) for m in masks])


def test_outliers_and_holes_do_not_move_the_depth():
    rng = np.random.default_rng(0)
    mask = trunk_mask()
    disparity = np.full((H, W), 2.0, np.float32)  # background at 25 m
    disparity[mask] = G.disparity_from_depth(Z)
    ys, xs = np.nonzero(mask)
    pick = rng.random(len(ys))
    disparity[ys[pick < 0.10], xs[pick < 0.10]] = rng.uniform(0.5, 40.0, np.sum(pick < 0.10))  # wild values
    disparity[ys[(pick >= 0.10) & (pick < 0.25)], xs[(pick >= 0.10) & (pick < 0.25)]] = np.nan  # holes
    disparity[120:160, 210:230] = np.nan  # one big hole
    disparity[200:300, 200:206] = G.disparity_from_depth(3.0)  # a strip of foreground fattening
    loc = localize(disparity, G, boxes_of([mask]), masks=mask[None])
    assert loc.status == ("ok",)
    assert loc.location_3d[0, 2] == pytest.approx(Z, rel=1e-3)
    ys_all, xs_all = np.nonzero(mask)
    np.testing.assert_allclose(loc.location_3d[0], G.backproject(xs_all.mean(), ys_all.mean(), Z), rtol=1e-3)
    assert loc.distance_m[0] == pytest.approx(np.linalg.norm(loc.location_3d[0]))
    # Pixel centres sit at integers (OpenCV): the bottom edge of row 299 is y = 299.5.
    np.testing.assert_allclose(loc.base_3d[0], G.backproject(220.0, 299.5, Z), rtol=1e-3)
    assert loc.diameter_m[0] == pytest.approx(31 * Z / G.focal_px, rel=1e-6)  # width at breast height
    assert 0.6 < loc.valid_fraction[0] < 0.85
    # All inliers equal: only the quantisation's rounding error, sigma_d = step / sqrt(12).
    assert loc.depth_std_m[0] == pytest.approx(Z * Z / 16 / np.sqrt(12) / G.fb, rel=0.05)


def test_diameter_falls_back_to_the_widest_reliable_row_when_breast_height_is_not_visible():
    mask = np.zeros((H, W), bool)
    mask[250:300, 200:241] = True  # 50 rows = 0.5 m: breast height (130 rows up) is above it
    mask[260, 150:300] = True  # one stray wide row must not count
    disparity = np.full((H, W), G.disparity_from_depth(Z), np.float32)
    loc = localize(disparity, G, boxes_of([mask]), masks=mask[None])
    assert loc.diameter_m[0] == pytest.approx(41 * Z / G.focal_px, rel=1e-6)


def test_statuses_and_nothing_is_nan_where_a_value_was_measured():
    d = np.full((H, W), G.disparity_from_depth(Z), np.float32)
    d[0:50, 0:50] = np.nan
    d[50:100, 0:50] = 1e-4  # 500 km away
    masks = np.zeros((6, H, W), bool)
    masks[1, 10:40, 10:40] = True  # all NaN
    masks[2, 320:322, 100:102] = True  # 4 pixels
    masks[3, 60:90, 10:40] = True  # out of range
    masks[4, 300:400, 300:340] = True  # touches the bottom: the base is not seen
    masks[5, 200:260, 100:130] = True
    confidence = np.ones((H, W), np.float32)
    confidence[200:260, 100:130] = 0.1  # below min_confidence
    loc = localize(d, G, boxes_of(masks), masks=masks, confidence=confidence, config=LocalizeConfig(max_depth_m=100))
    assert loc.status == ("empty_mask", "no_valid_depth", "too_few_pixels", "out_of_range", "ok", "no_valid_depth")
    assert set(loc.status) <= set(STATUSES)
    assert loc.valid_fraction[0] == 0 and loc.valid_fraction[1] == 0
    assert np.all(np.isnan(loc.location_3d[[0, 1, 2, 3, 5]])) and np.all(np.isfinite(loc.location_3d[4]))
    assert np.all(np.isnan(loc.base_3d[4]))
    assert np.isfinite(loc.diameter_m[4])


def test_each_detection_is_measured_on_its_most_confident_pixels_that_are_enough():
    d = np.full((H, W), G.disparity_from_depth(Z), np.float32)
    confidence = np.full((H, W), 0.25, np.float32)  # filled values everywhere ...
    masks = np.zeros((2, H, W), bool)
    masks[0, 50:150, 50:90] = True
    masks[1, 50:150, 250:290] = True
    confidence[50:150, 50:75] = 1.0  # ... but matches on most of the first detection
    d[50:150, 75:90] = G.disparity_from_depth(4.0)  # where its filled values are wrong
    confidence[50:60, 250:290] = 1.0  # the second: matches on a tenth, too few
    d[50:60, 250:290] = G.disparity_from_depth(6.0)
    config = LocalizeConfig(refine=False, erosion_fraction=0.0)
    loc = localize(d, G, boxes_of(masks), masks=masks, confidence=confidence, config=config)
    assert loc.location_3d[0, 2] == pytest.approx(Z, rel=1e-3)  # the filled values are not used
    assert loc.location_3d[1, 2] == pytest.approx(Z, rel=1e-3)  # all usable pixels: the majority at Z
    assert loc.valid_fraction[0] == pytest.approx(25 / 40) and loc.valid_fraction[1] == 1.0
    # Below min_confidence nothing is used, however few the other pixels.
    confidence[50:150, 250:290] = 0.1
    loc = localize(d, G, boxes_of(masks), masks=masks, confidence=confidence, config=config)
    assert loc.status[1] == "no_valid_depth"


def test_location_is_the_surface_at_the_mask_centroid_on_a_slanted_surface():
    ys, xs = np.mgrid[0:H, 0:W]
    d = (10.0 + 0.02 * xs + 0.01 * ys).astype(np.float32)  # a plane seen at an angle
    mask = np.zeros((H, W), bool)
    mask[100:300, 100:140] = True
    mask[100:140, 140:300] = True  # an L: its samples are not centred on its centroid
    loc = localize(d, G, boxes_of([mask]), masks=mask[None], config=LocalizeConfig(refine=False))
    cy, cx = (v.mean() for v in np.nonzero(mask))
    expected = G.depth_from_disparity(10.0 + 0.02 * cx + 0.01 * cy)
    assert loc.location_3d[0, 2] == pytest.approx(expected, rel=1e-4)
    np.testing.assert_allclose(loc.location_3d[0], G.backproject(cx, cy, expected), rtol=1e-4)


def test_box_only_detections_sample_the_inner_box():
    d = np.full((H, W), 2.0, np.float32)
    d[100:300, 200:241] = G.disparity_from_depth(Z)
    d[100:300, 200:205] = 2.0  # the box edge shows background
    boxes = np.array([[200.0, 100.0, 241.0, 300.0], [10.0, 10.0, 10.0, 20.0]])
    loc = localize(d, G, boxes)
    assert loc.status == ("ok", "empty_mask")
    assert loc.location_3d[0, 2] == pytest.approx(Z, rel=1e-3)
    assert loc.diameter_m[0] == pytest.approx(41 * Z / G.focal_px)
    assert loc.base_3d[0, 1] == pytest.approx((299.5 - G.cy_px) * Z / G.focal_px, rel=1e-3)


def test_photometric_refinement_removes_sgbm_pixel_locking(forest, forest_trunks):
    rig, scene, left, right = forest
    g = rig.calibration.rectified_geometry()
    pairs = forest_trunks
    masks = np.stack([m for _, m in pairs])
    truth = np.array([t.depth_m for t, _ in pairs])
    disparity = compute_disparity(left.image, right.image, PRESETS["fast"], 60.0)
    grey = tuple(cv2.cvtColor(v.image, cv2.COLOR_BGR2GRAY).astype(np.float32) for v in (left, right))
    errors = {}
    for refine in (False, True):
        loc = localize(disparity.disparity_px, g, boxes_of(masks), masks=masks, images=grey,
                       disparity_step_px=disparity.step_px, config=LocalizeConfig(refine=refine))
        assert all(s == "ok" for s in loc.status)
        errors[refine] = np.median(np.abs(loc.location_3d[:, 2] - truth) / truth)
    assert errors[True] < 0.005
    assert errors[True] < 0.5 * errors[False]


def test_twenty_detections_on_two_megapixels_take_milliseconds_not_seconds():
    h, w = 1218, 1982
    g = StereoGeometry(focal_px=991.0, cx_px=990.5, cy_px=608.5, baseline_m=0.12)
    d = np.full((h, w), 20.0, np.float32)
    masks = np.zeros((20, h, w), bool)
    for k in range(20):
        masks[k, 200:900, 80 * k + 100: 80 * k + 150] = True
    start = time.perf_counter()
    loc = localize(d, g, boxes_of(masks), masks=masks)
    assert all(s == "ok" for s in loc.status)
    assert time.perf_counter() - start < 2.0  # generous for a shared machine; the benchmark measures it


def test_a_mask_cut_by_the_left_or_right_border_has_no_diameter_but_keeps_its_3d():
    disparity = np.full((H, W), G.disparity_from_depth(Z), np.float32)
    masks = np.zeros((3, H, W), bool)
    masks[0, 100:300, 0:30] = True  # cut by the left border
    masks[1, 100:300, W - 25:W] = True  # cut by the right border
    masks[2, 100:300, 100:141] = True  # whole
    loc = localize(disparity, G, boxes_of(masks), masks=masks)
    assert loc.status == ("ok", "ok", "ok")
    assert loc.diameter_status == ("cut_by_image_border", "cut_by_image_border", "ok")
    assert np.isnan(loc.diameter_m[:2]).all() and loc.diameter_m[2] == pytest.approx(41 * Z / G.focal_px)
    assert np.isfinite(loc.location_3d).all() and np.isnan(loc.base_3d[:2]).all()  # base centre unknown too
    # Only the cut rows are left out: a trunk whose top leans out of the image keeps its width.
    leaning = np.zeros((1, H, W), bool)
    leaning[0, 50:100, 0:30] = True
    leaning[0, 100:300, 10:51] = True
    loc = localize(disparity, G, boxes_of(leaning), masks=leaning)
    assert loc.diameter_status == ("ok",) and loc.diameter_m[0] == pytest.approx(41 * Z / G.focal_px)


def test_a_mask_ending_where_the_rectified_frame_shows_no_raw_pixel_is_cut():
    disparity = np.full((H, W), G.disparity_from_depth(Z), np.float32)
    observed = np.ones((H, W), bool)
    observed[:, :20] = False  # alpha > 0: a black band of the rectified frame
    mask = np.zeros((1, H, W), bool)
    mask[0, 100:300, 20:60] = True
    loc = localize(disparity, G, boxes_of(mask), masks=mask, observed=observed)
    assert loc.diameter_status == ("cut_by_image_border",)
    assert localize(disparity, G, boxes_of(mask), masks=mask).diameter_status == ("ok",)


def test_a_mask_beyond_its_box_is_used_whole():
    disparity = np.full((H, W), 2.0, np.float32)
    mask = trunk_mask()
    disparity[mask] = G.disparity_from_depth(Z)
    right = boxes_of([mask])
    small = right.copy()
    small[0, 1] += 120  # a user-made box that misses the mask's top
    whole, cropped = (localize(disparity, G, box, masks=mask[None]) for box in (right, small))
    ys, xs = np.nonzero(mask)
    np.testing.assert_allclose(cropped.location_3d[0], G.backproject(xs.mean(), ys.mean(), Z), rtol=1e-6)
    np.testing.assert_allclose(cropped.location_3d, whole.location_3d)
    crop = crop_mask(mask, small[0])
    assert crop.extent == (100, 300, 200, 241) and crop.mask.sum() == mask.sum()


def test_depth_std_is_the_spread_of_the_refined_points(forest, forest_trunks):
    rig, _, left, right = forest
    g = rig.calibration.rectified_geometry()
    masks = np.stack([m for _, m in forest_trunks])
    disparity = compute_disparity(left.image, right.image, PRESETS["fast"], 60.0)
    grey = tuple(cv2.cvtColor(v.image, cv2.COLOR_BGR2GRAY).astype(np.float32) for v in (left, right))
    std = {refine: localize(disparity.disparity_px, g, boxes_of(masks), masks=masks, images=grey,
                            disparity_step_px=disparity.step_px, config=LocalizeConfig(refine=refine)).depth_std_m
           for refine in (False, True)}
    depth = np.array([t.depth_m for t, _ in forest_trunks])
    quantisation = g.depth_sigma(depth, disparity.step_px / np.sqrt(12))
    # Flat trunks facing the camera: the refined plane is (nearly) one depth, so what remains is
    # about the quantisation; SGBM's raw values scatter more.
    assert np.all(std[True] >= 0.99 * quantisation) and np.all(std[True] < 2 * quantisation)
    assert np.sum(std[True] < 0.5 * std[False]) >= 2
