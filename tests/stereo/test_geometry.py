"""The /16 and Q conventions: known disparities give known metric depths."""

import cv2
import numpy as np
import pytest

from stereo import synthetic
from stereo.disparity import PRESETS, compute_disparity, disparity_from_sgbm, num_disparities, search_range
from synthloc.stereo_geometry import StereoGeometry
from stereo.rectify import rectification


def test_sgbm_fixed_point_is_divided_by_16_and_invalid_becomes_nan():
    raw = np.array([[-16, 0, 16, 8 * 16 + 5, 32767]], np.int16)
    d = disparity_from_sgbm(raw, min_disparity=0, n_disparities=64)
    assert np.isnan(d[0, 0]) and np.isnan(d[0, 4])  # SGBM's (min - 1) * 16 marker, WLS overflow
    np.testing.assert_allclose(d[0, 1:4], [0.0, 1.0, 8.3125])
    assert d.dtype == np.float32


def test_q_matches_opencv_reprojection_and_the_depth_formula():
    g = StereoGeometry(focal_px=700.0, cx_px=320.5, cy_px=240.25, baseline_m=0.12, doffs_px=3.0)
    disparity = np.full((4, 5), 17.0, np.float32)
    points = cv2.reprojectImageTo3D(disparity, g.Q)
    z = 700.0 * 0.12 / (17.0 + 3.0)
    np.testing.assert_allclose(points[..., 2], z, rtol=1e-6)
    np.testing.assert_allclose(points[2, 4], g.backproject(4, 2, z), rtol=1e-5)
    np.testing.assert_allclose(g.depth_from_disparity([17.0, -3.0, np.nan]), [z, np.nan, np.nan])
    assert g.disparity_from_depth(z) == pytest.approx(17.0)


def test_geometry_of_stereo_rectify_is_its_q():
    rig = synthetic.raw_rig((320, 240), 300.0, 0.1)
    rect = rectification(rig.calibration)
    np.testing.assert_allclose(rect.geometry.Q, rect.Q, rtol=1e-9, atol=1e-12)
    assert rect.geometry.baseline_m == pytest.approx(0.1, rel=1e-6)  # |T| survives rectification
    assert rect.geometry.doffs_px == 0.0  # CALIB_ZERO_DISPARITY


def test_fronto_parallel_plane_gives_its_metric_depth():
    rig = synthetic.rectified_rig((320, 240), 400.0, 0.1)
    depth_m = 2.5
    wall = synthetic.Plane((0, 0, depth_m), (0, 0, -1), (1, 0, 0), texel_m=0.004, texture_seed=3)
    left, right = synthetic.render_pair(synthetic.Scene((wall,)), rig)
    g = rig.calibration.rectified_geometry()
    d = compute_disparity(left.image, right.image, PRESETS["accurate"], search_range(g, 320, min_depth_m=1.0))
    inner = d.disparity_px[20:-20, 20:-20]
    assert np.isfinite(inner).mean() > 0.98
    assert float(np.median(g.depth_from_disparity(inner))) == pytest.approx(depth_m, rel=0.01)


def test_search_range_from_min_depth_and_rounding():
    g = StereoGeometry(focal_px=1000.0, cx_px=500, cy_px=300, baseline_m=0.12)
    assert search_range(g, 2000, min_depth_m=1.0) == pytest.approx(120.0)
    assert search_range(g, 2000, max_disparity_px=50) == 50.0
    assert search_range(g, 100, min_depth_m=0.1) == 99.0  # capped at the image width
    assert num_disparities(120.0) == 128 and num_disparities(15) == 16 and num_disparities(16) == 32
    with pytest.raises(ValueError, match="--max-disparity"):
        search_range(g, 2000, max_disparity_px=0)
    with pytest.raises(ValueError, match="minimum depth"):
        search_range(g, 2000, min_depth_m=-1)
