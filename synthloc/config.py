"""Frozen-dataclass configs: one vocabulary of constraints, one error shape, one precedence.

A package describes its config as (nested) frozen dataclasses deriving from ``Config`` whose field
types are plain: ``int``, ``float``, ``bool``, ``str``, ``Literal[...]``, ``X | None``,
``tuple[float, float]``, ``tuple[str, ...]``, ``dict[str, float]`` and nested dataclasses.

**Constraints** are declared beside the fields: ``alpha: float = setting(0.0, Range(0, 1))``
(``Range``, ``Interval``, ``OneOf``, ``Matches``, ``Each``, ``Keys``, ``Satisfies``; a None value
of an optional field is never checked). Rules between fields go in ``Config.rules`` with
``require``. Every failure is a ``ConfigError`` of one shape, ``section.key: got X, expected Y``,
whose key is the full dotted path: a dataclass names only its own field, and ``from_dict`` adds
the section names on the way up (``disparity.completion.segment_px``), so no prefix is typed by
hand. Flags that set config keys are checked by the same constraints.

**Precedence** (every command that reads a config): dataclass defaults < preset (where a
package has them, e.g. stereo's ``--preset``) < the YAML file (``--config``) < command-line
flags (named flags such as ``--lr``, then each ``--set KEY=VALUE`` in order). ``load_config`` is
the one place that applies it. ``to_dict`` gives back plain YAML/JSON data, which is what gets
saved next to every output.

Numbers: PyYAML (YAML 1.1) reads ``1e-3`` as a string; a float field accepts it (and ``1.5e3``)
as the number it spells, in YAML files and in ``--set`` alike.
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
import types
import typing
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any, TypeVar

from .constraints import (Check, Config, ConfigError, Each, Fraction, Interval, Keys, Matches,  # noqa: F401
                          NonNegative, OneOf, Positive, Range, Satisfies, checks_of, require, setting, setting_from,
                          show)
from .fileio import read_yaml

T = TypeVar("T")
_EXPONENT_NUMBER = re.compile(r"[-+]?(\d+(\.\d*)?|\.\d+)[eE][-+]?\d+")  # what YAML 1.1 leaves a string


# ---------------------------------------------------------------------------------- loading
def from_dict(cls: type[T], data: Mapping[str, Any] | None, where: str = "") -> T:
    """Build dataclass ``cls`` from a mapping, recursively; missing keys keep their defaults.

    Args:
        where: the section ``data`` is, prefixed to every error's key ("" for the top level).

    Raises:
        ConfigError: an unknown key (the message lists the valid ones), a value of the wrong type
            or one outside its constraints, each naming the full dotted key.
    """
    try:
        return _build(cls, data)
    except ConfigError as e:
        raise (e.within(where) if where else e) from None


def _build(cls: type[T], data: Mapping[str, Any] | None) -> T:
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        raise ConfigError("", data, "a mapping of keys to values")
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(data) - set(fields), key=str)
    if unknown:
        raise ConfigError(str(unknown[0]), None, f"one of the keys {', '.join(fields)}", got_text="an unknown key")
    hints = typing.get_type_hints(cls)
    kwargs = {}
    for name, value in data.items():
        try:
            kwargs[name] = _convert(hints[name], value)
        except ConfigError as e:
            raise e.within(name) from None
    return cls(**kwargs)


def _convert(tp: Any, value: Any) -> Any:
    """``value`` as type ``tp``; errors carry the key below the value ("" for the value itself)."""
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if dataclasses.is_dataclass(tp):
        return _build(tp, value)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        errors = []
        for option in (a for a in args if a is not type(None)):
            try:
                return _convert(option, value)
            except ConfigError as e:
                errors.append(e)
        if len(errors) == 1:
            raise errors[0]
        raise ConfigError("", value, " or ".join(e.expected for e in errors))
    if origin is typing.Literal:
        if value not in args:
            raise ConfigError("", value, f"one of {', '.join(map(str, args))}")
        return value
    if origin is tuple:
        return _convert_tuple(args, value)
    if origin is dict:
        if not isinstance(value, Mapping):
            raise ConfigError("", value, "a mapping")
        key_type, value_type = args
        out = {}
        for k, v in value.items():
            try:
                out[_convert(key_type, k)] = _convert(value_type, v)
            except ConfigError as e:
                raise e.within(str(k)) from None
        return out
    if tp is Any:
        return value
    return _convert_scalar(tp, value)


def _convert_tuple(args: tuple, value: Any) -> tuple:
    if not isinstance(value, (list, tuple)):
        raise ConfigError("", value, "a list")
    if len(args) == 2 and args[1] is Ellipsis:
        args = (args[0],) * len(value)
    elif len(value) != len(args):
        raise ConfigError("", value, f"a list of {len(args)} values")
    out = []
    for i, (a, v) in enumerate(zip(args, value)):
        try:
            out.append(_convert(a, v))
        except ConfigError as e:
            raise e.within(f"[{i}]") from None
    return tuple(out)


def _convert_scalar(tp: Any, value: Any) -> Any:
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError("", value, "true or false")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError("", value, "an integer")
        return value
    if tp is float:
        if isinstance(value, str) and _EXPONENT_NUMBER.fullmatch(value.strip()):
            value = float(value)  # 1e-3: a number YAML 1.1 reads as a string
        if isinstance(value, bool) or not isinstance(value, (int, float)) or math.isnan(value):
            # NaN passes every range check (all comparisons are False)
            raise ConfigError("", value, "a number")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError("", value, "a string")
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
    """Set ``data["a"]["b"] = value`` for ``dotted_key="a.b"``, creating mappings on the way.

    Raises:
        ConfigError: a section on the way holds a value, not a mapping.
    """
    *parents, last = dotted_key.split(".")
    node = data
    for i, key in enumerate(parents):
        node = node.setdefault(key, {})
        if not isinstance(node, dict):
            raise ConfigError(".".join(parents[:i + 1]), node, f"a section (mapping) to set {dotted_key} in")
    node[last] = value


def merged(base: Mapping, override: Mapping) -> dict:
    """``base`` with ``override``'s keys, nested sections merged key by key (not replaced)."""
    out = dict(base)
    for key, value in override.items():
        out[key] = merged(out[key], value) if isinstance(value, Mapping) and isinstance(out.get(key), Mapping) \
            else value
    return out


def parse_set(item: str) -> tuple[str, Any]:
    """``KEY=VALUE`` of ``--set`` as (dotted key, value read as YAML: numbers, lists, null...).

    Raises:
        ValueError: no ``=``, no key, or a value that is not YAML.
    """
    import yaml

    key, sep, text = item.partition("=")
    if not sep or not key.strip():
        raise ValueError(f"--set {item!r}: expected KEY=VALUE, e.g. --set seed=3")
    try:
        return key.strip(), yaml.safe_load(text)
    except yaml.YAMLError:
        raise ValueError(f"--set {item!r}: the value is not valid YAML") from None


def add_set_option(parser: Any, example: str) -> None:
    """The ``--set KEY=VALUE`` option of a command that reads a config (``load_config``'s ``sets``)."""
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", dest="set",
                        help=f"any config key, after --config and the other flags, e.g. --set {example}")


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
                overrides: Mapping[str, Any] | None = None, *, sets: Iterable[str | tuple[str, Any]] = (),
                preset: Callable[[Mapping[str, Any]], Mapping[str, Any]] | None = None,
                flags: Mapping[str, str] | None = None) -> T:
    """Resolve a config: defaults < preset < the YAML file < flags (``overrides``, then ``sets``).

    Args:
        cls: the config dataclass.
        path: YAML file or None.
        overrides: ``{"dotted.key": value}`` of named flags; None values (flags not given) are skipped.
        sets: ``--set`` items, ``"KEY=VALUE"`` strings (or ``(key, value)`` pairs), applied in order;
            a null value is kept.
        preset: given the file and flag values, the preset's values (a mapping of sections),
            which they override; None: no presets.
        flags: ``{"dotted.key": "--flag"}``: an error in a value a flag gave names the flag too.

    Raises:
        FileNotFoundError, ValueError: unreadable file, unknown key, bad value (naming the file
            when the file alone is at fault).
    """
    file_data = read_config_file(path) if path is not None else {}
    data = merged({}, file_data)
    given = {key: value for key, value in (overrides or {}).items() if value is not None}
    pairs = [parse_set(item) if isinstance(item, str) else item for item in sets]
    for key, value in [*given.items(), *pairs]:
        set_dotted(data, key, value)
    try:
        if preset is not None:
            data = merged(preset(data), data)
        return from_dict(cls, data)
    except ConfigError as e:
        if path is not None and not _valid_alone(cls, file_data, preset):
            raise ValueError(f"config file {path}: {e}") from None
        flag = next((flags[k] for k in (flags or {})
                     if k in given and (e.key == k or e.key.startswith((k + ".", k + "[")))), None)
        if flag is not None:  # a value a named flag gave: the message names the flag too
            raise ConfigError(f"{flag} ({e.key})", e.got, e.expected, got_text=e.got_text) from None
        raise


def _valid_alone(cls: type, file_data: Mapping[str, Any],
                 preset: Callable[[Mapping[str, Any]], Mapping[str, Any]] | None) -> bool:
    """Whether the config file, without the command line's values, resolves."""
    try:
        data = merged(preset(file_data), file_data) if preset is not None else file_data
        from_dict(cls, data)
    except ValueError:
        return False
    return True


__all__ = ["Check", "Config", "ConfigError", "Each", "Fraction", "Interval", "Keys", "Matches", "NonNegative",
           "OneOf", "Positive", "Range", "Satisfies", "add_set_option", "checks_of", "from_dict", "load_config",
           "merged", "parse_set", "read_config_file", "require", "set_dotted", "setting", "setting_from", "show",
           "to_dict"]
