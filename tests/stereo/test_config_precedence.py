"""stereo disparity / localize: defaults < preset < YAML < flags (``--set`` last), and the ground section."""

import pytest
import yaml

from stereo.cli import _config, build_parser
from stereo.config import PRESETS, GroundFitConfig, StereoConfig

PAIR = ["--calib", "c.yaml", "--left", "l.png", "--right", "r.png"]


@pytest.mark.parametrize("command", [["disparity", "--out", "d.pfm"], ["localize", "--out", "r.json",
                                                                       "--detections", "d.json"]])
def test_flags_beat_yaml_beat_preset_beat_defaults(tmp_path, command):
    path = tmp_path / "stereo.yaml"
    path.write_text(yaml.safe_dump({"preset": "fast", "disparity": {"block_size": 5, "uniqueness_ratio": 12},
                                    "localize": {"min_pixels": 30}, "ground": {"iterations": 64}}))
    argv = command[:1] + PAIR + command[1:] + ["--config", str(path), "--set", "disparity.block_size=7",
                                               "--set", "localize.outlier_mad=2.5e0"]
    config = _config(build_parser().parse_args(argv))
    assert config.disparity.block_size == 7 and config.localize.outlier_mad == 2.5  # --set beats the YAML
    assert config.disparity.uniqueness_ratio == 12 and config.localize.min_pixels == 30  # YAML beats the preset
    assert config.disparity.scale == PRESETS["fast"].scale == 0.5  # the preset beats the defaults
    assert config.ground == GroundFitConfig(iterations=64) and config.rectify == StereoConfig().rectify
    flagged = _config(build_parser().parse_args(argv + ["--preset", "accurate"]))
    assert flagged.disparity.scale == 1.0 and flagged.disparity.uniqueness_ratio == 12


def test_set_errors_name_the_full_key(tmp_path):
    argv = ["disparity", *PAIR, "--out", "d.pfm", "--set", "disparity.completion.segment_px=2"]
    with pytest.raises(ValueError, match=r"^disparity.completion.segment_px: got 2, expected a value in \[4, 200\]$"):
        _config(build_parser().parse_args(argv))
    argv = ["localize", *PAIR, "--out", "r.json", "--detections", "d.json", "--set", "ground.max_tilt_deg=90"]
    with pytest.raises(ValueError, match=r"^ground.max_tilt_deg: got 90.0, expected a value in \(0, 90\) degrees$"):
        _config(build_parser().parse_args(argv))
