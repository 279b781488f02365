"""synthgen.config: the default YAML is the dataclass defaults, and bad values name their key."""

from pathlib import Path

import pytest
import yaml

from synthgen.config import GenerateConfig
from synthloc.config import from_dict, load_config, to_dict

DEFAULT_YAML = Path(__file__).resolve().parents[2] / "configs" / "synthgen" / "default.yaml"


def test_default_yaml_equals_the_dataclass_defaults_and_lists_every_key():
    assert load_config(GenerateConfig, DEFAULT_YAML) == GenerateConfig()
    # Every key is written out (not just left to its default), so the file documents them all.
    assert yaml.safe_load(DEFAULT_YAML.read_text()) == to_dict(GenerateConfig())


def test_round_trip_through_plain_data():
    config = from_dict(GenerateConfig, {"size": [320, 200], "placement": {"mode": "uniform"},
                                        "splits": {"fractions": {"train": 0.7, "val": 0.3}}})
    assert from_dict(GenerateConfig, to_dict(config)) == config
    assert config.width == 320 and config.height == 200


@pytest.mark.parametrize("data, message", [
    ({"placement": {"ground_band": [0.9, 0.2]}}, r"placement.ground_band \[0.9, 0.2\]: expected \[low, high\]"),
    ({"placement": {"max_truncation": 1.0}}, r"placement.max_truncation 1.0: expected a fraction 0 <= value < 1"),
    ({"objects": {"max_count": 0}}, r"objects.max_count 0: expected an integer >= 1"),
    ({"objects": {"min_count": 5, "max_count": 3}}, r"objects.min_count 5: expected an integer 0 <= min_count"),
    ({"objects": {"height_range": [0.0, 0.5]}}, r"objects.height_range \[0.0, 0.5\]"),
    ({"objects": {"height_mode": "pixels", "height_range": [0.5, 40]}}, r"objects.height_range \[0.5, 40.0\]"),
    ({"blending": {"hard": 0, "gaussian": 0, "poisson": 0, "motion": 0}}, r"at least one of hard, gaussian"),
    ({"blending": {"poisson": -1}}, r"blending.poisson -1.0: expected a weight >= 0"),
    ({"appearance": {"brightness": 1.5}}, r"appearance.brightness 1.5"),
    ({"splits": {"fractions": {"train": 0.5, "val": 0.2}}}, r"fractions summing to 1 \(not 0.7\)"),
    ({"splits": {"fractions": {"tr/ain": 1.0}}}, r"split names of letters"),
    ({"size": [8, 8]}, r"size \[8, 8\]: expected \[width, height\] with 16 <= each"),
    ({"num_images": 0}, r"num_images 0: expected an integer 1..1000000"),
    ({"seed": -1}, r"seed -1"),
])
def test_out_of_range_values_name_the_key_and_what_is_accepted(data, message):
    with pytest.raises(ValueError, match=message):
        from_dict(GenerateConfig, data)


def test_unknown_keys_and_wrong_types_are_errors(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text("placement:\n  mdoe: uniform\n")
    with pytest.raises(ValueError, match=r"c.yaml: config.placement: unknown key 'mdoe' \(valid keys: mode,"):
        load_config(GenerateConfig, path)
    path.write_text("placement:\n  mode: sideways\n")
    with pytest.raises(ValueError, match=r"'sideways' is not accepted \(expected one of 'uniform', 'ground', 'camera'\)"):
        load_config(GenerateConfig, path)
    path.write_text("num_images: many\n")
    with pytest.raises(ValueError, match=r"config.num_images: expected an integer, got 'many'"):
        load_config(GenerateConfig, path)

