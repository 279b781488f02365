"""Disparity: presets against the tuned baseline, the left-right check, the stereo config (preset < YAML < CLI)."""

import dataclasses
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from stereo import synthetic
from stereo.completion import CONFIDENCE
from stereo.config import StereoConfig, load_stereo_config
from stereo.disparity import (PRESETS, DisparityConfig, compute_disparity, disparity_from_sgbm, left_right_consistent,
                              num_disparities, preset, tuned_sgbm)
from stereo.evaluate import disparity_metrics

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("name", ["fast", "accurate"])
def test_presets_recover_the_scene_disparity(forest, name):
    rig, scene, left, right = forest
    g = rig.calibration.rectified_geometry()
    result = compute_disparity(left.image, right.image, PRESETS[name], 60.0)
    gt = g.disparity_from_depth(left.depth_m)
    d = result.disparity_px
    assert d.shape == gt.shape and d.dtype == np.float32
    assert np.isfinite(d).all()  # completed: every pixel, the left border included
    bad2 = np.mean(~(np.abs(d - gt) <= 2.0))
    assert bad2 < (0.04 if name == "fast" else 0.02)
    assert result.confidence.shape == d.shape and result.confidence.dtype == np.float32
    assert set(np.unique(result.confidence)) <= set(CONFIDENCE.values())
    # The kept matches are the map's values where they exist, and fewer than all pixels.
    matched = np.isfinite(result.matched_px)
    assert 0.5 < matched.mean() < 1.0
    if name == "accurate":
        np.testing.assert_array_equal(d[matched], result.matched_px[matched])
    else:  # both resized back from half size; the matches without their holes' influence
        assert np.median(np.abs(d[matched] - result.matched_px[matched])) < 1e-3
    assert (result.confidence[matched] >= CONFIDENCE["match"]).all()
    assert (result.confidence[~matched] <= CONFIDENCE["own_plane"]).all()
    # The confidence means something: filled pixels are wrong more often than matched ones.
    wrong = ~(np.abs(d - gt) <= 2.0)
    assert wrong[matched].mean() < wrong[~matched].mean()
    assert result.step_px == pytest.approx(1 / 16 if name == "accurate" else 1 / 8)


def test_matches_only_without_the_completion(forest):
    rig, scene, left, right = forest
    config = dataclasses.replace(PRESETS["accurate"], complete=False)
    result = compute_disparity(left.image, right.image, config, 60.0)
    assert result.confidence is None and result.matched_px is None and result.measured_px is result.disparity_px
    assert 0.5 < np.isfinite(result.disparity_px).mean() < 1.0
    # The left-right check only removes matches.
    unchecked = compute_disparity(left.image, right.image, dataclasses.replace(config, lr_check=False), 60.0)
    kept = np.isfinite(result.disparity_px)
    assert kept.sum() < np.isfinite(unchecked.disparity_px).sum()
    np.testing.assert_array_equal(result.disparity_px[kept], unchecked.disparity_px[kept])


def test_left_right_check_keeps_agreeing_matches_inside_the_right_image():
    left = np.array([[np.nan, 2.0, 1.0, 3.0, 1.0]], np.float32)  # x=1, d=2 targets x=-1: outside
    right = np.array([[1.0, 1.0, 3.0, 5.0, 0.0]], np.float32)    # right x=1 sees d=1, right x=0 sees 1
    ok = left_right_consistent(left, right, 1.0)
    # x=2 (d=1 -> right x=1: 1, agrees); x=3 (d=3 -> right x=0: 1, off by 2); x=4 (d=1 -> right 3: 5).
    np.testing.assert_array_equal(ok, [[False, False, True, False, False]])


def test_tuned_sgbm_is_the_baseline_of_the_issue(forest):
    rig, scene, left, right = forest
    d = tuned_sgbm(left.image, right.image, 60.0)
    assert d.dtype == np.float32 and d.shape == left.image.shape[:2]
    assert np.isnan(d[:, :64]).all()  # no padding: the first numDisparities (64) columns are missing
    n = num_disparities(60.0)
    matcher = cv2.StereoSGBM_create(minDisparity=0, numDisparities=n, blockSize=5, P1=8 * 3 * 5 * 5,
                                    P2=32 * 3 * 5 * 5, disp12MaxDiff=1, uniquenessRatio=10, speckleWindowSize=100,
                                    speckleRange=2, mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY)
    np.testing.assert_array_equal(d, disparity_from_sgbm(matcher.compute(left.image, right.image), 0, n))


def test_config_values_are_checked():
    with pytest.raises(ValueError, match="block_size"):
        DisparityConfig(block_size=4)
    with pytest.raises(ValueError, match="scale"):
        DisparityConfig(scale=1.5)
    with pytest.raises(ValueError, match="expected one of fast, accurate"):
        preset("quick")


def test_preset_yaml_and_flags_precedence(tmp_path):
    path = tmp_path / "stereo.yaml"
    path.write_text(yaml.safe_dump({"preset": "fast", "max_disparity_px": 40, "disparity": {"block_size": 7},
                                    "localize": {"min_pixels": 30}}))
    config = load_stereo_config(path)
    assert config.preset == "fast" and config.disparity.scale == 0.5 and config.disparity.block_size == 7
    assert config.max_disparity_px == 40 and config.localize.min_pixels == 30
    flagged = load_stereo_config(path, preset_name="accurate", min_depth_m=2.0)
    assert flagged.disparity.scale == 1.0 and flagged.disparity.block_size == 7  # YAML still overrides the preset
    assert flagged.max_disparity_px is None and flagged.min_depth_m == 2.0
    assert load_stereo_config(path, max_disparity_px=64).max_disparity_px == 64


def test_yaml_changes_one_completion_key_and_keeps_the_rest(tmp_path):
    path = tmp_path / "stereo.yaml"
    path.write_text(yaml.safe_dump({"preset": "fast", "disparity": {"completion": {"segment_px": 16}}}))
    config = load_stereo_config(path).disparity
    assert config.scale == 0.5 and config.completion.segment_px == 16
    assert config.completion.support_fraction == PRESETS["fast"].completion.support_fraction
    path.write_text(yaml.safe_dump({"disparity": {"completion": {"segmentpx": 16}}}))
    with pytest.raises(ValueError, match=r"disparity.completion.segmentpx: got an unknown key, expected one of the keys segment_px"):
        load_stereo_config(path)


def test_unknown_and_bad_keys_name_the_file(tmp_path):
    path = tmp_path / "stereo.yaml"
    path.write_text(yaml.safe_dump({"disparity": {"blocksize": 7}}))
    with pytest.raises(ValueError, match=r"stereo.yaml: disparity.blocksize: got an unknown key, expected one of the keys scale, mode"):
        load_stereo_config(path)
    path.write_text(yaml.safe_dump({"rectify": {"alpha": 3}}))
    with pytest.raises(ValueError, match=r"stereo.yaml: rectify.alpha: got 3.0, expected a value in \[0, 1\], or -1"):
        load_stereo_config(path)
    with pytest.raises(FileNotFoundError, match="config file"):
        load_stereo_config(tmp_path / "missing.yaml")


def test_shipped_default_config_lists_the_defaults():
    path = ROOT / "configs" / "stereo" / "default.yaml"
    assert load_stereo_config(path) == StereoConfig()
    data = yaml.safe_load(path.read_text())
    assert set(data) == {f.name for f in dataclasses.fields(StereoConfig)}


def test_street_scene_beats_the_tuned_baseline_on_d1():
    # A small KITTI-like street (slanted road, facades, cars, a sky without ground truth).
    rig = synthetic.rectified_rig((414, 125), 240.0, 0.54)
    left, right = synthetic.render_pair(synthetic.driving_scene(np.random.default_rng(3), focal_px=240.0), rig)
    noise = np.random.default_rng(4)
    left, right = synthetic.add_sky(left, noise), synthetic.add_sky(right, noise, gain=1.04)
    with np.errstate(divide="ignore"):
        gt = np.where(np.isfinite(left.depth_m), rig.calibration.rectified_geometry().fb / left.depth_m, np.nan)
    max_d = float(np.nanmax(gt))
    d1_tuned = disparity_metrics(tuned_sgbm(left.image, right.image, max_d), gt)["all"]["d1"]
    figures = disparity_metrics(compute_disparity(left.image, right.image, PRESETS["accurate"], max_d).disparity_px, gt)
    assert figures["density"] == 1.0 and figures["all"]["d1"] <= 0.6 * d1_tuned
