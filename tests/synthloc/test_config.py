from dataclasses import dataclass, field
from typing import Literal

import pytest

from synthloc.config import from_dict, load_config, to_dict


@dataclass(frozen=True)
class Inner:
    scale_range: tuple[float, float] = (0.2, 0.5)
    mode: Literal["uniform", "ground"] = "uniform"

    def __post_init__(self):
        if not 0 < self.scale_range[0] <= self.scale_range[1]:
            raise ValueError(f"inner.scale_range {list(self.scale_range)}: expected 0 < low <= high")


@dataclass(frozen=True)
class Outer:
    count: int = 3
    rate: float = 0.5
    flag: bool = False
    name: str | None = None
    weights: dict[str, float] = field(default_factory=lambda: {"hard": 1.0})
    inner: Inner = field(default_factory=Inner)


def test_defaults_yaml_and_overrides_in_that_order(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text("count: 5\ninner:\n  mode: ground\n  scale_range: [0.1, 0.3]\nrate: 1\n")
    config = load_config(Outer, path, {"count": 7, "inner.mode": None, "flag": True})
    assert config == Outer(count=7, rate=1.0, flag=True, inner=Inner((0.1, 0.3), "ground"))
    assert to_dict(config)["inner"] == {"scale_range": [0.1, 0.3], "mode": "ground"}
    assert from_dict(Outer, to_dict(config)) == config


def test_unknown_keys_and_bad_values_are_errors_naming_the_key(tmp_path):
    with pytest.raises(ValueError, match=r"unknown key 'cout' \(valid keys: count, rate"):
        from_dict(Outer, {"cout": 1})
    with pytest.raises(ValueError, match=r"config.inner: unknown key 'mdoe'"):
        from_dict(Outer, {"inner": {"mdoe": "x"}})
    with pytest.raises(ValueError, match=r"config.count: expected an integer, got 'x'"):
        from_dict(Outer, {"count": "x"})
    with pytest.raises(ValueError, match=r"config.flag: expected true or false"):
        from_dict(Outer, {"flag": 1})
    with pytest.raises(ValueError, match=r"'sideways' is not accepted \(expected one of 'uniform', 'ground'\)"):
        from_dict(Outer, {"inner": {"mode": "sideways"}})
    with pytest.raises(ValueError, match=r"expected a list of 2 values"):
        from_dict(Outer, {"inner": {"scale_range": [1]}})
    path = tmp_path / "c.yaml"
    path.write_text("inner:\n  scale_range: [0.5, 0.1]\n")
    with pytest.raises(ValueError, match=r"c.yaml: inner.scale_range \[0.5, 0.1\]"):
        load_config(Outer, path)
    path.write_text("- 1\n- 2\n")
    with pytest.raises(ValueError, match="mapping of keys"):
        load_config(Outer, path)
