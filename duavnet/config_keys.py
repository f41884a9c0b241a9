"""Keys and values of the configuration: lookup with did-you-mean, coercion, value checks.

The functions here know nothing of the sections' fields but what they are given
(the ``sections`` mapping of :data:`duavnet.config.SECTIONS`), so that
:mod:`duavnet.config` can use them without an import cycle.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import fields
from typing import Any

from duavnet.bounds import INT_MAX
from duavnet.errors import ConfigError, UnknownNameError
from duavnet.registry import suggest

#: Keys whose value is a list of points ``[[x, y, z], ...]``.
POINT_LIST_KEYS = ("muav.starts",)


def _check(key: str, value: Any, ok: bool, expected: str) -> None:
    if not ok:
        raise ConfigError(key, value, expected)


def _one_of(key: str, value: str, choices: Iterable[str]) -> None:
    """``value`` must be one of ``choices``; a misspelt one gets a "did you mean"."""
    choices = list(choices)
    if value not in choices:
        raise UnknownNameError(key, value, f"one of {choices}", suggest(value, choices))


def _point_or_empty(key: str, value: tuple[float, ...]) -> None:
    _check(key, value, len(value) in (0, 3), "[] or three coordinates [x, y, z]")


def _positive(section: str, obj: Any, *names: str) -> None:
    for n in names:
        v = getattr(obj, n)
        _check(f"{section}.{n}", v, math.isfinite(v) and v > 0, "a number > 0")


def _non_negative(section: str, obj: Any, *names: str) -> None:
    for n in names:
        v = getattr(obj, n)
        _check(f"{section}.{n}", v, math.isfinite(v) and v >= 0, "a number >= 0")


def _probability(section: str, obj: Any, *names: str) -> None:
    for n in names:
        v = getattr(obj, n)
        _check(f"{section}.{n}", v, 0.0 <= v <= 1.0, "a probability in [0, 1]")


_NO_VALUE = object()

#: Section name to its dataclass (:data:`duavnet.config.SECTIONS`).
Sections = Mapping[str, type]


def keys_of(sections: Sections) -> list[str]:
    """Every dotted key ``section.field`` of ``sections``."""
    return [f"{s}.{f.name}" for s, cls in sections.items() for f in fields(cls)]


def split_key(sections: Sections, key: str, value: Any = _NO_VALUE) -> tuple[str, str]:
    """Split a dotted key of ``sections``; an unknown one raises with the value it was given."""
    shown = key if value is _NO_VALUE else _UnknownKey(key, value)
    if key.startswith("faults[") or key.startswith("faults."):
        raise UnknownNameError(key, shown, "a key section.name",
                               "faults are set as a whole: [[faults]] tables in a --config "
                               "file, or --set 'faults=[{kind = \"kill\", at = 5, node = 3}]'")
    if "." not in key:
        raise UnknownNameError(key, shown, "a dotted key section.name",
                               suggest(key, keys_of(sections)))
    section, name = key.split(".", 1)
    if section not in sections:
        raise UnknownNameError(key, shown, f"a key in one of {sorted(sections)}",
                               suggest(key, keys_of(sections)))
    names = [f.name for f in fields(sections[section])]
    if not name:  # "swarm.": no name to match, so list them instead of guessing one
        raise UnknownNameError(key, shown, f"a key of [{section}]: one of {names}")
    if name not in names:
        raise UnknownNameError(key, shown, f"a key of [{section}]",
                               suggest(key, keys_of(sections)))
    return section, name


def section_hint(sections: Sections, name: str, content: Any) -> str:
    """The hint for an unknown top-level name ``name`` of a configuration file."""
    if name == "study" or name == "sweeps":
        return "this looks like a study definition: run it with `duavnet study FILE`"
    if not isinstance(content, Mapping):  # a key written outside its [section]
        owners = [f"{s}.{name}" for s, cls in sections.items()
                  if name in {f.name for f in fields(cls)}]
        if owners:
            return f"did you mean {owners[0]!r}? write it under [{owners[0].split('.')[0]}]"
        hint = suggest(name, keys_of(sections))
        if hint:
            return hint
    return suggest(name, sorted(sections))


class _UnknownKey:
    """How an unknown key and its value show in an error: ``unknown key (= 3)``."""

    def __init__(self, key: str, value: Any) -> None:
        self.key, self.value = key, value

    def __repr__(self) -> str:
        return f"unknown key ({self.key} = {self.value!r})"


def _coerce(key: str, value: Any, default: Any) -> Any:
    """Coerce ``value`` to the type of ``default``, or raise ConfigError."""
    if isinstance(default, bool):
        if isinstance(value, bool):
            return value
        raise ConfigError(key, value, "true or false")
    if isinstance(default, int):
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        if isinstance(value, float) and value.is_integer() and abs(value) <= INT_MAX:
            return int(value)
        raise ConfigError(key, value, "an integer")
    if isinstance(default, float):
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            v = _finite(key, value)
            return v
        raise ConfigError(key, value, "a number")
    if isinstance(default, str):
        if isinstance(value, str):
            return value
        raise ConfigError(key, value, "a string")
    if key in POINT_LIST_KEYS:
        if isinstance(value, (list, tuple)) and all(
            isinstance(p, (list, tuple)) and all(
                isinstance(v, (int, float)) and not isinstance(v, bool) for v in p)
            for p in value
        ):
            return tuple(tuple(_finite(key, v) for v in p) for p in value)
        raise ConfigError(key, value, "a list of points [[x, y, z], ...]")
    if isinstance(default, tuple):
        if isinstance(value, (int, float)) and not isinstance(value, bool) and len(default) == 3:
            return (_finite(key, value),) * 3
        if isinstance(value, (list, tuple)) and all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in value
        ):
            return tuple(_finite(key, v) for v in value)
        raise ConfigError(key, value, "a list of numbers")
    raise ConfigError(key, value, f"a value like {default!r}")  # pragma: no cover


def _finite(key: str, value: int | float) -> float:
    """``value`` as a finite float, or a ConfigError (``inf``, ``nan``, an int too large)."""
    try:
        v = float(value)
    except OverflowError:
        v = math.inf
    if not math.isfinite(v):
        raise ConfigError(key, value, "a finite number")
    return v
