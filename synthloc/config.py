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
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any, TypeVar

from .fileio import read_yaml

T = TypeVar("T")
_EXPONENT_NUMBER = re.compile(r"[-+]?(\d+(\.\d*)?|\.\d+)[eE][-+]?\d+")  # what YAML 1.1 leaves a string


# ------------------------------------------------------------------------------------ errors
def show(value: Any) -> str:
    """A value as a user wrote it in YAML: lists for tuples, true/false/null, strings quoted."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if value is None:
        return "null"
    if isinstance(value, (tuple, list)):
        return "[" + ", ".join(show(v) for v in value) + "]"
    if isinstance(value, Mapping):
        return "{" + ", ".join(f"{k}: {show(v)}" for k, v in value.items()) + "}"
    if isinstance(value, float) and math.isnan(value):
        return "NaN"
    return repr(value)


class ConfigError(ValueError):
    """A bad config value: ``key: got X, expected Y``.

    ``key`` is the dotted path below whatever is being built ("" for the value itself);
    ``within`` prefixes a section name, which is how the loader gives the full path.
    """

    def __init__(self, key: str, got: Any, expected: str, *, got_text: str | None = None) -> None:
        self.key, self.got, self.expected = key, got, expected
        self.got_text = show(got) if got_text is None else got_text
        super().__init__(f"{key + ': ' if key else ''}got {self.got_text}, expected {expected}")

    def within(self, section: str) -> ConfigError:
        key = section if not self.key else f"{section}{self.key}" if self.key.startswith("[") \
            else f"{section}.{self.key}"
        return ConfigError(key, self.got, self.expected, got_text=self.got_text)


def require(ok: bool, key: str, got: Any, expected: str) -> None:
    """Raise ``ConfigError(key, got, expected)`` unless ``ok`` (rules between fields)."""
    if not ok:
        raise ConfigError(key, got, expected)


# ------------------------------------------------------------------------------- constraints
def _number(x: float) -> str:
    return f"{x:g}" if isinstance(x, float) else str(x)


@dataclasses.dataclass(frozen=True)
class Check:
    """A constraint on one value: ``ok(value)``, and what is accepted in words."""

    def ok(self, value: Any) -> bool:
        raise NotImplementedError

    @property
    def expected(self) -> str:
        raise NotImplementedError

    def verify(self, value: Any, key: str = "") -> None:
        require(self.ok(value), key, value, self.expected)


@dataclasses.dataclass(frozen=True)
class Range(Check):
    """low <= value <= high (either bound may be None; ``*_open`` makes it strict)."""

    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    unit: str = ""

    def ok(self, value: Any) -> bool:
        low_ok = self.low is None or (value > self.low if self.low_open else value >= self.low)
        high_ok = self.high is None or (value < self.high if self.high_open else value <= self.high)
        return bool(low_ok and high_ok)

    @property
    def expected(self) -> str:
        unit = f" {self.unit}" if self.unit else ""
        if self.low is not None and self.high is not None:
            return (f"a value in {'(' if self.low_open else '['}{_number(self.low)}, {_number(self.high)}"
                    f"{')' if self.high_open else ']'}{unit}")
        if self.low is not None:
            return f"a value {'>' if self.low_open else '>='} {_number(self.low)}{unit}"
        return f"a value {'<' if self.high_open else '<='} {_number(self.high)}{unit}"


def Positive(unit: str = "") -> Range:  # noqa: N802 - reads as a constraint like the classes
    """value > 0."""
    return Range(0, low_open=True, unit=unit)


def NonNegative(unit: str = "") -> Range:  # noqa: N802
    """value >= 0."""
    return Range(0, unit=unit)


def Fraction(high_open: bool = False) -> Range:  # noqa: N802
    """0 <= value <= 1 (or < 1)."""
    return Range(0.0, 1.0, high_open=high_open)


@dataclasses.dataclass(frozen=True)
class Interval(Check):
    """A ``[low, high]`` pair with low <= high inside ``low``..``high`` (None: unbounded)."""

    low: float | None = None
    high: float | None = None
    low_open: bool = False

    def ok(self, value: Any) -> bool:
        a, b = value
        return bool((self.low is None or (a > self.low if self.low_open else a >= self.low)) and a <= b
                    and (self.high is None or b <= self.high))

    @property
    def expected(self) -> str:
        lower = "" if self.low is None else f"{_number(self.low)} {'<' if self.low_open else '<='} "
        upper = "" if self.high is None else f" <= {_number(self.high)}"
        return f"[low, high] with {lower}low <= high{upper}"


@dataclasses.dataclass(frozen=True)
class OneOf(Check):
    """value is one of ``choices`` (a registry's keys, say)."""

    choices: tuple
    what: str = "one of"

    def __init__(self, *choices: Any, what: str = "one of") -> None:
        object.__setattr__(self, "choices", tuple(choices))
        object.__setattr__(self, "what", what)

    def ok(self, value: Any) -> bool:
        return value in self.choices

    @property
    def expected(self) -> str:
        return f"{self.what} {', '.join(map(str, self.choices))}"


@dataclasses.dataclass(frozen=True)
class Matches(Check):
    """A string matching ``pattern`` (whole), described in ``words``."""

    pattern: str
    words: str

    def ok(self, value: Any) -> bool:
        return re.fullmatch(self.pattern, value) is not None

    @property
    def expected(self) -> str:
        return self.words


@dataclasses.dataclass(frozen=True)
class Satisfies(Check):
    """Any predicate, with the accepted values in ``words`` (odd sizes, increasing lists, ...)."""

    predicate: Callable[[Any], bool]
    words: str

    def ok(self, value: Any) -> bool:
        return bool(self.predicate(value))

    @property
    def expected(self) -> str:
        return self.words


@dataclasses.dataclass(frozen=True)
class Each(Check):
    """``check`` on every item of a list (key ``name[i]``) or value of a mapping (``name.k``)."""

    check: Check

    def ok(self, value: Any) -> bool:
        items = value.values() if isinstance(value, Mapping) else value
        return all(self.check.ok(v) for v in items)

    @property
    def expected(self) -> str:
        return self.check.expected

    def verify(self, value: Any, key: str = "") -> None:
        items = value.items() if isinstance(value, Mapping) else enumerate(value)
        for k, v in items:
            try:
                self.check.verify(v)
            except ConfigError as e:
                raise e.within(f"{key}.{k}" if isinstance(value, Mapping) else f"{key}[{k}]") from None


@dataclasses.dataclass(frozen=True)
class Keys(Check):
    """``check`` on every key of a mapping."""

    check: Check

    def ok(self, value: Any) -> bool:
        return all(self.check.ok(k) for k in value)

    @property
    def expected(self) -> str:
        return self.check.expected

    def verify(self, value: Any, key: str = "") -> None:
        for k in value:
            require(self.check.ok(k), key, k, self.expected)


def setting(default: Any, *checks: Check) -> Any:
    """A dataclass field with its constraints: ``x: float = setting(0.5, Range(0, 1))``."""
    return dataclasses.field(default=default, metadata={"checks": checks})


def setting_from(factory: Callable[[], Any], *checks: Check) -> Any:
    """A field whose default is made by ``factory`` (a section, a dict), with its constraints."""
    return dataclasses.field(default_factory=factory, metadata={"checks": checks})


def checks_of(cls: type, name: str) -> tuple[Check, ...]:
    """The constraints of field ``name``; a subclass that only changes a default keeps its base's."""
    for klass in cls.__mro__:
        declared = getattr(klass, "__dataclass_fields__", {}).get(name)
        if declared is not None and declared.metadata.get("checks"):
            return declared.metadata["checks"]
    return ()


class Config:
    """Base of the config dataclasses: checks every field's constraints, then ``rules``."""

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            value = getattr(self, f.name)
            if value is not None:
                for check in checks_of(type(self), f.name):
                    check.verify(value, f.name)
        self.rules()

    def rules(self) -> None:
        """Constraints between fields (``require``); none by default."""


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
        if flags and e.key in flags and e.key in given:
            raise ConfigError(f"{flags[e.key]} ({e.key})", e.got, e.expected, got_text=e.got_text) from None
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


def flag_overrides(args: Any, flag_keys: Mapping[str, str]) -> dict[str, Any]:
    """``{config key: value}`` of the named flags (argparse ``dest`` -> key) of ``args``."""
    return {key: getattr(args, dest, None) for dest, key in flag_keys.items()}


__all__ = ["Check", "Config", "ConfigError", "Each", "Fraction", "Interval", "Keys", "Matches", "NonNegative",
           "OneOf", "Positive", "Range", "Satisfies", "add_set_option", "checks_of", "flag_overrides", "from_dict",
           "load_config", "merged", "parse_set", "read_config_file", "require", "set_dotted", "setting", "setting_from", "show",
           "to_dict"]
