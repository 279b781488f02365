"""The ground plane: exact ray-plane depths, a RANSAC fit, and localize's fallback policy."""

import math

import numpy as np
import pytest
import yaml

from synthloc.stereo_geometry import StereoGeometry
from stereo.ground import GroundFitConfig, GroundPlane, fit_ground_plane, ground_candidates, ray_depth
from stereo.io import read_ground
from stereo.localize import LocalizeConfig, localize
from synthgen.camera import Rig, base_edge_row

H, W = 300, 400
RIG = Rig(width=W, height=H, focal_px=320.0, cx_px=199.5, cy_px=149.5, baseline_m=0.12, height_m=1.6, pitch_deg=4.0)
G = StereoGeometry(RIG.focal_px, RIG.cx_px, RIG.cy_px, RIG.baseline_m)
PLANE = GroundPlane.from_height_pitch(RIG.height_m, RIG.pitch_deg)


def test_ray_depth_is_synthgens_ground_depth_in_every_column():
    rows = np.arange(H, dtype=np.float64)
    for x in (0.0, 199.5, 399.0):
        expected = RIG.ground_depth(rows)
        got = ray_depth(G, PLANE, x, rows)
        below = np.isfinite(expected)
        np.testing.assert_allclose(got[below], expected[below], rtol=1e-12)
        assert np.all(np.isnan(got[~below]))  # at and above the horizon the ray never meets the ground
    # A point on the ground seen at (u, v) is back at that depth on the plane: height 0.
    z = ray_depth(G, PLANE, 50.0, 250.0)
    assert PLANE.heights_m(G.backproject(50.0, 250.0, z)) == pytest.approx(0.0, abs=1e-12)


def test_plane_from_height_and_pitch_and_its_angles():
    assert PLANE.normal == pytest.approx((0.0, math.cos(math.radians(4.0)), math.sin(math.radians(4.0))))
    assert (PLANE.pitch_deg, PLANE.roll_deg, PLANE.height_m) == pytest.approx((4.0, 0.0, 1.6))
    rolled = GroundPlane((-math.sin(math.radians(3.0)), math.cos(math.radians(3.0)), 0.0), 2.0)
    assert rolled.roll_deg == pytest.approx(3.0) and rolled.pitch_deg == pytest.approx(0.0, abs=1e-12)
    with pytest.raises(ValueError, match="points up"):
        GroundPlane((0.0, -1.0, 0.0), 1.6)
    with pytest.raises(ValueError, match="height_m"):
        GroundPlane((0.0, 1.0, 0.0), 0.0)


def test_ransac_finds_the_ground_among_walls_and_noise():
    rng = np.random.default_rng(3)
    xs, ys = rng.uniform(0, W, 3000), rng.uniform(160, H, 3000)
    ground = G.backproject(xs, ys, ray_depth(G, PLANE, xs, ys))
    ground = ground[ground[:, 2] < 30]
    ground = ground + rng.normal(0, 0.005, ground.shape)
    wall = np.stack([rng.uniform(-1, 1, 1500), rng.uniform(-1, 1.5, 1500), np.full(1500, 4.0)], axis=1)
    junk = rng.uniform([-5, -2, 1], [5, 2, 25], (500, 3))
    plane = fit_ground_plane(np.concatenate([wall, ground, junk]))
    assert plane.height_m == pytest.approx(1.6, abs=0.005)
    assert plane.pitch_deg == pytest.approx(4.0, abs=0.05) and plane.roll_deg == pytest.approx(0.0, abs=0.05)
    assert fit_ground_plane(wall) is None  # a vertical plane is never the ground
    assert fit_ground_plane(ground[:10]) is None  # too few points


def test_ground_is_fitted_exactly_to_synthgens_background_disparity():
    disparity = np.repeat(RIG.background_disparity(60.0)[:, None], W, axis=1)
    plane = fit_ground_plane(ground_candidates(disparity, G), GroundFitConfig())
    assert plane.height_m == pytest.approx(1.6, rel=1e-6)
    assert plane.pitch_deg == pytest.approx(4.0, abs=1e-5)


def trunk_on_ground(depth_m: float, col: int = 150, width: int = 30, height: int = 80):
    """A mask standing on the ground near depth_m, as synthgen places it; returns (mask, exact depth)."""
    row, z = base_edge_row(RIG, depth_m)
    mask = np.zeros((H, W), bool)
    mask[row - height + 1:row + 1, col:col + width] = True
    return mask, z


def boxes(masks):
    out = []
    for m in masks:
        ys, xs = np.nonzero(m)
        out.append([xs.min() - 0.5, ys.min() - 0.5, xs.max() + 0.5, ys.max() + 0.5])
    return np.array(out)


def test_localize_falls_back_to_the_ground_then_to_mono():
    near, z_near = trunk_on_ground(4.0, col=150)
    far, z_far = trunk_on_ground(9.0, col=300)
    hidden, _ = trunk_on_ground(12.0, col=160, height=40)  # its base row touches the near trunk's top
    hidden = np.roll(hidden, int(np.nonzero(near)[0].min() - np.nonzero(hidden)[0].max() - 1), axis=0)
    cut = np.zeros((H, W), bool)
    cut[240:H, 20:40] = True  # reaches the bottom of the image: its base is not seen
    masks = np.stack([near, far, hidden, cut])
    disparity = np.full((H, W), np.nan, np.float32)  # stereo finds nothing (a fogged right lens)
    disparity[far] = G.disparity_from_depth(z_far)  # ... except on the far trunk
    mono = np.array([4.4, 8.0, 11.0, 3.0])
    auto = localize(disparity, G, boxes(masks), masks=masks, depth_mono_m=mono, ground=PLANE,
                    config=LocalizeConfig(depth="auto", refine=False))
    assert auto.stereo_status == ("no_valid_depth", "ok", "no_valid_depth", "no_valid_depth")
    assert auto.ground_status == ("ok", "ok", "base_occluded", "base_not_visible")
    assert auto.depth_source == ("ground", "stereo", "mono", "mono")
    assert auto.status == ("ok",) * 4
    np.testing.assert_allclose(auto.depth_ground_m[:2], [z_near, z_far], rtol=1e-12)
    np.testing.assert_allclose(auto.location_3d[:, 2], [z_near, z_far, 11.0, 3.0], rtol=1e-6)
    # The ground-placed base lies on the plane; the ground depth's spread is that of +-0.5 px.
    assert PLANE.heights_m(auto.base_3d[0]) == pytest.approx(0.0, abs=1e-9)
    v = np.nonzero(near)[0].max() + 0.5
    spread = abs(ray_depth(G, PLANE, 0, v - 0.5) - ray_depth(G, PLANE, 0, v + 0.5)) / math.sqrt(12)
    assert auto.depth_std_m[0] == pytest.approx(spread) and np.isnan(auto.depth_std_m[2])
    assert np.all(np.isnan(auto.base_3d[3]))  # cut by the image bottom: no base, whatever the source
    np.testing.assert_array_equal(auto.depth_mono_m, mono)

    mono_only = localize(disparity, G, boxes(masks), masks=masks, depth_mono_m=mono, ground=PLANE,
                         config=LocalizeConfig(depth="mono", refine=False))
    assert mono_only.depth_source == ("mono",) * 4
    np.testing.assert_allclose(mono_only.location_3d[:, 2], mono, rtol=1e-6)
    ground_only = localize(disparity, G, boxes(masks), masks=masks, ground=PLANE,
                           config=LocalizeConfig(depth="ground", refine=False))
    assert ground_only.status == ("ok", "ok", "base_occluded", "base_not_visible")
    assert ground_only.depth_source == ("ground", "ground", None, None)
    stereo_only = localize(disparity, G, boxes(masks), masks=masks, depth_mono_m=mono, ground=PLANE,
                           config=LocalizeConfig(refine=False))
    assert stereo_only.status == stereo_only.stereo_status and stereo_only.depth_source == (None, "stereo", None, None)
    assert np.all(np.isnan(stereo_only.location_3d[[0, 2, 3]]))
    no_mono = localize(disparity, G, boxes(masks), masks=masks, config=LocalizeConfig(depth="auto", refine=False))
    assert no_mono.status == ("no_valid_depth", "ok", "no_valid_depth", "no_valid_depth")  # nothing to fall back on


def test_read_ground_accepts_plane_height_pitch_and_synthgen_config(tmp_path):
    (tmp_path / "plane.yaml").write_text(yaml.safe_dump(PLANE.to_dict()))
    assert read_ground(tmp_path / "plane.yaml").normal == pytest.approx(PLANE.normal)
    (tmp_path / "hp.yaml").write_text("height_m: 1.6\npitch_deg: 4.0\n")
    assert read_ground(tmp_path / "hp.yaml").normal == pytest.approx(PLANE.normal)
    (tmp_path / "config.yaml").write_text(yaml.safe_dump({"seed": 0, "camera": {"height_m": 1.6, "pitch_deg": 4.0,
                                                                                "baseline_m": 0.12}}))
    assert read_ground(tmp_path / "config.yaml").height_m == 1.6
    (tmp_path / "bad.yaml").write_text("height_m: -1\n")
    with pytest.raises(ValueError, match="bad.yaml: ground height_m -1"):
        read_ground(tmp_path / "bad.yaml")
    (tmp_path / "none.yaml").write_text("pitch_deg: 3\n")
    with pytest.raises(ValueError, match="none.yaml: expected"):
        read_ground(tmp_path / "none.yaml")
