"""The constraint vocabulary of config dataclasses (used through ``synthloc.config``, which re-exports it).

``setting(default, *checks)`` declares a field with its constraints; ``Config.__post_init__`` checks
them and then ``rules`` (constraints between fields, ``require``). Every failure is a
``ConfigError``, ``key: got X, expected Y``, whose key is relative to the object that raised it;
the loader (``synthloc.config.from_dict``) prefixes the sections above it.
"""

from __future__ import annotations

import dataclasses
import math
import re
import typing
from collections.abc import Callable, Mapping
from typing import Any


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
    """Base of the config dataclasses: checks every field's constraints, then ``rules``.

    ``key_names`` renames fields in messages where users know them by another name (options
    made from command-line flags: ``{"min_area_px": "--min-area"}``); ``key`` gives that name.
    """

    key_names: typing.ClassVar[Mapping[str, str]] = {}

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            value = getattr(self, f.name)
            if value is not None:
                for check in checks_of(type(self), f.name):
                    check.verify(value, self.key(f.name))
        self.rules()

    def key(self, name: str) -> str:
        return self.key_names.get(name, name)

    def rules(self) -> None:
        """Constraints between fields (``require``); none by default."""
