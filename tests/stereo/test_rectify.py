"""Rectification of a known distorted, rotated pair against its exact geometry."""

import dataclasses

import cv2
import numpy as np
import pytest

from stereo import synthetic
from stereo.config import RectifyConfig, load_stereo_config
from stereo.pipeline import process_pair
from stereo.rectify import rectification, rectified_calibration, rectify_boxes, rectify_masks, rectify_points
from synthloc.boxes import boxes_xywh_to_xyxy, mask_bbox_xywh
from synthloc.detections import Detections

SIZE, FOCAL, BASELINE = (480, 360), 400.0, 0.12
TRUNK_Z = 2.2


@pytest.fixture(scope="module")
def raw_pair():
    rig = synthetic.raw_rig(SIZE, FOCAL, BASELINE)
    wall = synthetic.Plane((0, 0, 3.5), (0, 0, -1), (1, 0, 0), texel_m=0.012, texture_seed=11)
    trunk = synthetic.Plane((-0.15, -0.6, TRUNK_Z), (0, 0, -1), (1, 0, 0), texel_m=0.004,
                            bounds_uv=(0.0, 0.3, -1.2, 0.0), texture_seed=12)
    scene = synthetic.Scene((wall, trunk))
    left, right = synthetic.render_pair(scene, rig)
    return rig, scene, left, right


def test_points_of_both_views_land_on_one_row_with_the_right_disparity(raw_pair):
    rig = raw_pair[0]
    rect = rectification(rig.calibration)
    rng = np.random.default_rng(0)
    world = np.column_stack([rng.uniform(-0.8, 0.8, 50), rng.uniform(-0.5, 0.5, 50), rng.uniform(1.5, 6.0, 50)])
    calib = rig.calibration
    left_px, _ = cv2.projectPoints(world, np.zeros(3), np.zeros(3), calib.k1, calib.d1)
    rvec, _ = cv2.Rodrigues(rig.right.R)
    right_px, _ = cv2.projectPoints(world, rvec, -rig.right.R @ rig.right.centre, calib.k2, calib.d2)
    left_r = rectify_points(rect, left_px.reshape(-1, 2))
    right_r = cv2.undistortPoints(right_px.reshape(-1, 1, 2), calib.k2, calib.d2,
                                  R=cv2.stereoRectify(calib.k1, calib.d1, calib.k2, calib.d2, SIZE, calib.r,
                                                      calib.t_m.reshape(3, 1), flags=cv2.CALIB_ZERO_DISPARITY,
                                                      alpha=0.0)[1], P=rect.P2).reshape(-1, 2)
    np.testing.assert_allclose(left_r[:, 1], right_r[:, 1], atol=0.02)  # epipolar lines are rows
    disparity = left_r[:, 0] - right_r[:, 0]
    depth_rect = rect.geometry.depth_from_disparity(disparity)
    points_rect = rect.geometry.backproject(left_r[:, 0], left_r[:, 1], depth_rect)
    np.testing.assert_allclose(points_rect @ rect.R1, world, rtol=1e-3, atol=1e-3)  # back in the raw frame


def test_masks_and_boxes_follow_the_rectification(raw_pair):
    rig, scene, left, _ = raw_pair
    rect = rectification(rig.calibration)
    raw_mask = left.object_id == 1
    ideal = synthetic.Camera(rect.P1[:, :3], np.zeros(5), rect.R1, np.zeros(3), SIZE)  # the rectified left camera
    expected = synthetic.render_view(scene.objects, ideal).object_id == 1
    mapped = rectify_masks(rect, raw_mask[None])[0]
    iou = (mapped & expected).sum() / (mapped | expected).sum()
    assert iou > 0.97
    box = rectify_boxes(rect, boxes_xywh_to_xyxy([mask_bbox_xywh(raw_mask)]))[0]
    np.testing.assert_allclose(box, boxes_xywh_to_xyxy([mask_bbox_xywh(expected)])[0], atol=1.5)


def test_rectified_pair_gives_metric_depth_in_the_raw_frame(raw_pair):
    rig, scene, left, right = raw_pair
    mask = left.object_id == 1
    detections = Detections(boxes_xywh_to_xyxy([mask_bbox_xywh(mask)]), mask[None], np.array([True]),
                            np.array([1.0]), np.array([1]), ("trunk",), (None,))
    result = process_pair(left.image, right.image, rig.calibration, load_stereo_config(min_depth_m=1.0), detections)
    assert result.localization.status == ("ok",)
    assert result.localization.location_3d[0, 2] == pytest.approx(TRUNK_Z, rel=0.01)
    # The rectified images are what ideal rectified cameras see (a mis-rectified pair would differ
    # by tens of grey levels on this texture); SGBM's own sub-pixel bias is not rectification's.
    rect = result.rectification
    for image, projection, centre in ((result.left, rect.P1, np.zeros(3)), (result.right, rect.P2, rig.right.centre)):
        ideal = synthetic.render_view(scene.objects, synthetic.Camera(projection[:, :3], np.zeros(5), rect.R1,
                                                                      centre, SIZE))
        assert np.abs(ideal.image.astype(int) - image)[40:-40, 40:-40].mean() < 2.0


def test_rectified_calibration_describes_the_rectified_grid(raw_pair):
    rect = rectification(raw_pair[0].calibration)
    again = rectification(rectified_calibration(rect))
    assert again.identity
    assert again.geometry == rect.geometry
    assert rectification(raw_pair[0].calibration) is rect  # maps are cached per calibration


@pytest.mark.parametrize("alpha", [0.0, 1.0])
def test_a_mask_cut_by_the_raw_image_border_stays_cut_after_rectification(raw_pair, alpha):
    rig, _, left, right = raw_pair
    rect = rectification(rig.calibration, alpha)
    assert rect.observed.shape == (SIZE[1], SIZE[0])
    assert rect.observed.all() if alpha == 0 else not rect.observed.all()  # alpha 1 keeps black borders
    masks = np.zeros((2, SIZE[1], SIZE[0]), bool)
    masks[0, 100:260, 0:90] = True  # on the wall, cut by the raw image's left border
    masks[1, 100:260, 100:190] = True  # the same piece of wall, whole
    detections = Detections(boxes_xywh_to_xyxy([mask_bbox_xywh(m) for m in masks]), masks, np.array([True, True]),
                            np.ones(2), np.ones(2, np.int64), ("wall",) * 2, (None,) * 2)
    config = dataclasses.replace(load_stereo_config(min_depth_m=1.0), rectify=RectifyConfig(alpha=alpha))
    loc = process_pair(left.image, right.image, rig.calibration, config, detections).localization
    assert loc.status == ("ok", "ok")
    assert loc.diameter_status == ("cut_by_image_border", "ok")
