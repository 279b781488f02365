"""synthloc.config: one vocabulary of constraints, one error shape, one precedence."""

from dataclasses import dataclass
from typing import Literal

import pytest

from synthloc.config import (Config, ConfigError, Each, Interval, NonNegative, OneOf, Range, from_dict, load_config,
                             parse_set, require, setting, setting_from, to_dict)


@dataclass(frozen=True)
class Inner(Config):
    scale_range: tuple[float, float] = setting((0.2, 0.5), Interval(0.0, low_open=True))
    mode: Literal["uniform", "ground"] = "uniform"
    segment_px: int = setting(12, Range(4, 200))


@dataclass(frozen=True)
class Outer(Config):
    count: int = setting(3, NonNegative())
    rate: float = setting(0.5, Range(0, 1))
    flag: bool = False
    name: str | None = setting(None, OneOf("a", "b"))
    weights: dict[str, float] = setting_from(lambda: {"hard": 1.0}, Each(NonNegative()))
    low: int = 0
    high: int = 10
    inner: Inner = setting_from(Inner)

    def rules(self) -> None:
        require(self.low < self.high, "high", self.high, f"a value above low ({self.low})")


def test_defaults_preset_yaml_and_flags_in_that_order(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text("count: 5\ninner:\n  mode: ground\n  scale_range: [0.1, 0.3]\nrate: 1\n")
    preset = lambda data: {"count": 1, "rate": 0.25, "low": 4, "inner": {"segment_px": 20}}  # noqa: E731
    config = load_config(Outer, path, {"count": 7, "inner.mode": None, "flag": True}, preset=preset)
    # default (high) < preset (low, segment_px) < YAML (rate, scale_range, mode) < flags (count, flag)
    assert config == Outer(count=7, rate=1.0, flag=True, low=4, inner=Inner((0.1, 0.3), "ground", 20))
    assert load_config(Outer, path, {"count": 7}, sets=["count=9", "inner.mode=uniform"]).count == 9  # --set last
    assert to_dict(config)["inner"] == {"scale_range": [0.1, 0.3], "mode": "ground", "segment_px": 20}
    assert from_dict(Outer, to_dict(config)) == config


def test_constraints_beside_the_fields_give_one_error_shape_with_the_full_key():
    cases = [
        ({"cout": 1}, r"^cout: got an unknown key, expected one of the keys count, rate, flag"),
        ({"inner": {"mdoe": "x"}}, r"^inner.mdoe: got an unknown key, expected one of the keys scale_range, mode"),
        ({"count": "x"}, r"^count: got 'x', expected an integer$"),
        ({"count": -1}, r"^count: got -1, expected a value >= 0$"),
        ({"flag": 1}, r"^flag: got 1, expected true or false$"),
        ({"name": "c"}, r"^name: got 'c', expected one of a, b$"),
        ({"rate": float("nan")}, r"^rate: got NaN, expected a number$"),
        ({"weights": {"soft": -2}}, r"^weights.soft: got -2.0, expected a value >= 0$"),
        ({"low": 10}, r"^high: got 10, expected a value above low \(10\)$"),
        ({"inner": {"mode": "sideways"}}, r"^inner.mode: got 'sideways', expected one of uniform, ground$"),
        ({"inner": {"scale_range": [1]}}, r"^inner.scale_range: got \[1\], expected a list of 2 values$"),
        ({"inner": {"scale_range": [0.5, "x"]}}, r"^inner.scale_range\[1\]: got 'x', expected a number$"),
        ({"inner": {"scale_range": [0.5, 0.1]}}, r"^inner.scale_range: got \[0.5, 0.1\], expected \[low, high\] with 0 <"),
        ({"inner": {"segment_px": 2}}, r"^inner.segment_px: got 2, expected a value in \[4, 200\]$"),
    ]
    for data, message in cases:
        with pytest.raises(ConfigError, match=message):
            from_dict(Outer, data)
    with pytest.raises(ConfigError, match=r"^segment_px: got 2, expected a value in \[4, 200\]$"):
        Inner(segment_px=2)  # built directly, the key is the field's own
    assert Outer(name=None).name is None  # an optional field's null is never checked


def test_numbers_with_an_exponent_are_numbers_in_yaml_and_set(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text("rate: 5e-1\n")  # PyYAML (YAML 1.1) reads 5e-1 as the string '5e-1'
    assert load_config(Outer, path).rate == 0.5
    assert load_config(Outer, None, sets=["rate=1E-3"]).rate == 0.001
    with pytest.raises(ConfigError, match=r"^count: got '1e3', expected an integer$"):
        load_config(Outer, None, sets=["count=1e3"])  # only float fields read it as a number


def test_errors_name_the_file_only_when_the_file_is_at_fault(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text("inner:\n  scale_range: [0.5, 0.1]\n")
    with pytest.raises(ValueError, match=r"c.yaml: inner.scale_range: got \[0.5, 0.1\]"):
        load_config(Outer, path)
    path.write_text("count: 2\n")
    with pytest.raises(ValueError, match=r"^--count \(count\): got -1, expected a value >= 0$"):
        load_config(Outer, path, {"count": -1}, flags={"count": "--count"})
    with pytest.raises(ValueError, match=r"^count: got -1, expected a value >= 0$"):
        load_config(Outer, path, sets=["count=-1"])
    with pytest.raises(ValueError, match=r"^count: got 2, expected a section \(mapping\) to set count.x in$"):
        load_config(Outer, path, sets=["count.x=1"])
    path.write_text("- 1\n- 2\n")
    with pytest.raises(ValueError, match="mapping of keys"):
        load_config(Outer, path)


def test_set_items_are_key_equals_yaml_value():
    assert parse_set("a.b=[1, 2]") == ("a.b", [1, 2])
    assert parse_set("name=null") == ("name", None)
    with pytest.raises(ValueError, match=r"--set 'seed': expected KEY=VALUE"):
        parse_set("seed")
    with pytest.raises(ValueError, match=r"--set 'a=\[1': the value is not valid YAML"):
        parse_set("a=[1")
