"""Frozen-dataclass configs loaded from YAML: unknown keys are errors, CLI > YAML > defaults.

A package describes its config as (nested) frozen dataclasses whose field types are plain:
``int``, ``float``, ``bool``, ``str``, ``Literal[...]``, ``X | None``, ``tuple[float, float]``,
``tuple[str, ...]``, ``dict[str, float]`` and nested dataclasses. ``from_dict`` converts a parsed
YAML mapping into them, naming the dotted key and the accepted values on any mismatch;
``__post_init__`` of each dataclass checks ranges. ``to_dict`` gives back plain YAML/JSON data,
which is what gets saved next to every output.
"""

from __future__ import annotations

import dataclasses
import math
import os
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypeVar

from .fileio import read_yaml

T = TypeVar("T")


def from_dict(cls: type[T], data: Mapping[str, Any] | None, where: str = "config") -> T:
    """Build dataclass ``cls`` from a mapping, recursively; missing keys keep their defaults.

    Raises:
        ValueError: unknown key (the message lists the valid ones) or a value of the wrong type.
    """
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        raise ValueError(f"{where}: expected a mapping of keys to values, got {type(data).__name__}")
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise ValueError(f"{where}: unknown key {unknown[0]!r} (valid keys: {', '.join(fields)})")
    hints = typing.get_type_hints(cls)
    kwargs = {name: _convert(hints[name], value, f"{where}.{name}") for name, value in data.items()}
    return cls(**kwargs)


def _convert(tp: Any, value: Any, where: str) -> Any:
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if dataclasses.is_dataclass(tp):
        return from_dict(tp, value, where)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        errors = []
        for option in (a for a in args if a is not type(None)):
            try:
                return _convert(option, value, where)
            except ValueError as e:
                errors.append(str(e))
        raise ValueError(errors[0] if len(errors) == 1 else f"{where}: {value!r} fits none of {tp}")
    if origin is typing.Literal:
        if value not in args:
            raise ValueError(f"{where}: {value!r} is not accepted (expected one of {', '.join(map(repr, args))})")
        return value
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise ValueError(f"{where}: expected a list, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(args[0], v, f"{where}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise ValueError(f"{where}: expected a list of {len(args)} values, got {value!r}")
        return tuple(_convert(a, v, f"{where}[{i}]") for i, (a, v) in enumerate(zip(args, value)))
    if origin is dict:
        if not isinstance(value, Mapping):
            raise ValueError(f"{where}: expected a mapping, got {value!r}")
        key_type, value_type = args
        return {_convert(key_type, k, f"{where}") : _convert(value_type, v, f"{where}.{k}")
                for k, v in value.items()}
    if tp is Any:
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ValueError(f"{where}: expected true or false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError(f"{where}: expected an integer, got {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"{where}: expected a number, got {value!r}")
        if math.isnan(value):  # NaN passes every range check (all comparisons are False)
            raise ValueError(f"{where}: expected a number, got NaN")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ValueError(f"{where}: expected a string, got {value!r}")
        return value
    raise TypeError(f"config field type {tp} is not supported")  # a programming error


def to_dict(obj: Any) -> Any:
    """Plain data (dicts, lists, scalars) of a config dataclass, ready for YAML or JSON."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, (list, tuple)):
        return [to_dict(v) for v in obj]
    if isinstance(obj, Mapping):
        return {k: to_dict(v) for k, v in obj.items()}
    return obj


def set_dotted(data: dict, dotted_key: str, value: Any) -> None:
    """Set ``data["a"]["b"] = value`` for ``dotted_key="a.b"``, creating mappings on the way."""
    *parents, last = dotted_key.split(".")
    node = data
    for key in parents:
        node = node.setdefault(key, {})
    node[last] = value


def read_config_file(path: str | os.PathLike) -> dict:
    """The mapping of a YAML config file (``yaml.safe_load``); one of comments only is ``{}``.

    Raises:
        FileNotFoundError: no such file.
        ValueError: an empty file (most likely not the one meant), invalid YAML, or a top level
            that is not a mapping (the message names the file).
    """
    if Path(path).is_file() and not Path(path).read_bytes().strip():
        raise ValueError(f"config file {path} is empty: expected a mapping of keys to values (a file of "
                         "comments only means all defaults), or no --config")
    loaded = read_yaml(path, what="config file")
    if loaded is not None and not isinstance(loaded, dict):
        raise ValueError(f"config file {path}: expected a mapping of keys to values at the top level")
    return dict(loaded or {})


def load_config(cls: type[T], path: str | os.PathLike | None = None,
                overrides: Mapping[str, Any] | None = None) -> T:
    """Resolve a config: dataclass defaults, then the YAML file, then CLI overrides.

    Args:
        cls: the config dataclass.
        path: YAML file or None.
        overrides: ``{"dotted.key": value}`` from the command line; None values are skipped.

    Raises:
        FileNotFoundError, ValueError: unreadable file, unknown key, bad value (naming the file).
    """
    data = read_config_file(path) if path is not None else {}
    for key, value in (overrides or {}).items():
        if value is not None:
            set_dotted(data, key, value)
    try:
        return from_dict(cls, data, "config")
    except ValueError as e:
        if path is None or (overrides and _valid_alone(cls, path)):
            raise  # a command-line value is at fault, not the file: the message does not blame it
        raise ValueError(f"config file {path}: {e}") from None


def _valid_alone(cls: type, path: str | os.PathLike) -> bool:
    """Whether the config file, without the command line's overrides, resolves."""
    try:
        from_dict(cls, read_config_file(path), "config")
    except ValueError:
        return False
    return True
