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
    ({"placement": {"ground_band": [0.9, 0.2]}},
     r"^placement.ground_band: got \[0.9, 0.2\], expected \[low, high\] with 0 <= low <= high <= 1.5$"),
    ({"placement": {"max_truncation": 1.0}}, r"^placement.max_truncation: got 1.0, expected a value in \[0, 1\)$"),
    ({"objects": {"max_count": 0}}, r"^objects.max_count: got 0, expected an integer >= 1$"),
    ({"objects": {"min_count": 5, "max_count": 3}}, r"^objects.min_count: got 5, expected an integer 0 <= min_count"),
    ({"objects": {"height_range": [0.0, 0.5]}}, r"^objects.height_range: got \[0.0, 0.5\], expected \[low, high\] with 0 <"),
    ({"objects": {"height_mode": "pixels", "height_range": [0.5, 40]}}, r"^objects.height_range: got \[0.5, 40.0\]"),
    ({"blending": {"hard": 0, "gaussian": 0, "poisson": 0, "motion": 0}}, r"^blending: got .*at least one of hard"),
    ({"blending": {"poisson": -1}}, r"^blending.poisson: got -1.0, expected a value >= 0$"),
    ({"appearance": {"brightness": 1.5}}, r"^appearance.brightness: got 1.5"),
    ({"splits": {"fractions": {"train": 0.5, "val": 0.2}}}, r"^splits.fractions: got .*fractions summing to 1 \(not 0.7\)"),
    ({"splits": {"fractions": {"tr/ain": 1.0}}}, r"^splits.fractions: got 'tr/ain', expected split names of letters"),
    ({"size": [8, 8]}, r"^size\[0\]: got 8, expected a value in \[16, 16384\]$"),
    ({"num_images": 0}, r"^num_images: got 0, expected a value in \[1, 1000000\]$"),
    ({"seed": -1}, r"^seed: got -1, expected a value >= 0$"),
    ({"objects": {"category_size_m": {"trunk": {"height_range_m": [0, 1]}}}},
     r"^objects.category_size_m.trunk.height_range_m: got \[0.0, 1.0\]"),
])
def test_out_of_range_values_name_the_key_and_what_is_accepted(data, message):
    with pytest.raises(ValueError, match=message):
        from_dict(GenerateConfig, data)


def test_unknown_keys_and_wrong_types_are_errors(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text("placement:\n  mdoe: uniform\n")
    with pytest.raises(ValueError, match=r"c.yaml: placement.mdoe: got an unknown key, expected one of the keys mode,"):
        load_config(GenerateConfig, path)
    path.write_text("placement:\n  mode: sideways\n")
    with pytest.raises(ValueError, match=r"c.yaml: placement.mode: got 'sideways', expected one of uniform, ground, camera$"):
        load_config(GenerateConfig, path)
    path.write_text("num_images: many\n")
    with pytest.raises(ValueError, match=r"c.yaml: num_images: got 'many', expected an integer$"):
        load_config(GenerateConfig, path)



def test_generate_precedence_flags_beat_yaml_beat_defaults(tmp_path):
    from synthgen.cli import build_parser, generate_config

    path = tmp_path / "c.yaml"
    path.write_text("seed: 3\nnum_images: 7\nplacement:\n  max_tries: 5\n  max_occlusion: 0.2\n")
    base = ["generate", "--foregrounds", "f", "--backgrounds", "b", "--out", "o", "--config", str(path)]
    config = generate_config(build_parser().parse_args(
        base + ["--seed", "4", "--set", "placement.max_occlusion=0.3", "--set", "appearance.hue_deg=1e1"]))
    assert config.seed == 4 and config.placement.max_occlusion == 0.3  # flags beat the YAML
    assert config.num_images == 7 and config.placement.max_tries == 5  # the YAML beats the defaults
    assert config.appearance.hue_deg == 10.0 and config.size == (640, 480)  # 1e1 is a number; defaults
    with pytest.raises(ValueError, match=r"^--seed \(seed\): got -1, expected a value >= 0$"):
        generate_config(build_parser().parse_args(base + ["--seed", "-1"]))
