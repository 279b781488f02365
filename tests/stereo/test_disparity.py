"""Disparity presets and the stereo config (preset < YAML < command line)."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import yaml

from stereo.config import StereoConfig, load_stereo_config
from stereo.disparity import PRESETS, DisparityConfig, compute_disparity, preset

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("name", ["fast", "accurate"])
def test_presets_recover_the_scene_disparity(forest, name):
    rig, scene, left, right = forest
    g = rig.calibration.rectified_geometry()
    result = compute_disparity(left.image, right.image, PRESETS[name], 60.0)
    gt = g.disparity_from_depth(left.depth_m)
    d = result.disparity_px
    assert d.shape == gt.shape and d.dtype == np.float32
    assert np.isfinite(d).mean() > 0.95  # the left border is matched too (padding)
    assert np.isfinite(d[:, :60]).mean() > 0.9
    bad2 = np.mean(~(np.abs(d - gt) <= 2.0))
    assert bad2 < (0.08 if name == "fast" else 0.04)
    if PRESETS[name].wls:
        assert result.confidence is not None and result.confidence.shape == d.shape
        assert 0.0 <= result.confidence.min() and result.confidence.max() <= 1.0
        assert result.step_px == pytest.approx(1 / 16)
        # Measurements use SGBM's own matches: exactly the unfiltered map of the same matcher.
        unfiltered = compute_disparity(left.image, right.image, dataclasses.replace(PRESETS[name], wls=False), 60.0)
        np.testing.assert_array_equal(result.measured_px, unfiltered.disparity_px)
        assert np.isnan(result.measured_px).mean() > np.isnan(d).mean()  # WLS fills, the matches do not
    else:
        assert result.confidence is None and result.step_px == pytest.approx(1 / 8)
        assert result.matched_px is None and result.measured_px is d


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
    assert flagged.disparity.wls and flagged.disparity.block_size == 7  # YAML still overrides the preset
    assert flagged.max_disparity_px is None and flagged.min_depth_m == 2.0
    assert load_stereo_config(path, max_disparity_px=64).max_disparity_px == 64


def test_unknown_and_bad_keys_name_the_file(tmp_path):
    path = tmp_path / "stereo.yaml"
    path.write_text(yaml.safe_dump({"disparity": {"blocksize": 7}}))
    with pytest.raises(ValueError, match=r"stereo.yaml.*unknown key 'blocksize' \(valid keys: scale, mode"):
        load_stereo_config(path)
    path.write_text(yaml.safe_dump({"rectify": {"alpha": 3}}))
    with pytest.raises(ValueError, match="alpha 3"):
        load_stereo_config(path)
    with pytest.raises(FileNotFoundError, match="config file"):
        load_stereo_config(tmp_path / "missing.yaml")


def test_shipped_default_config_lists_the_defaults():
    path = ROOT / "configs" / "stereo" / "default.yaml"
    assert load_stereo_config(path) == StereoConfig()
    data = yaml.safe_load(path.read_text())
    assert set(data) == {f.name for f in dataclasses.fields(StereoConfig)}
