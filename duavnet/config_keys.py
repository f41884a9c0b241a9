"""Keys of the configuration: lookup with did-you-mean, and the hints of a misplaced name.

The functions here know nothing of the sections' fields but what they are given
(the ``sections`` mapping of :data:`duavnet.config.SECTIONS`), so that
:mod:`duavnet.config` can use them without an import cycle. What each key takes
is its spec, :data:`duavnet.config_spec.SPECS`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import fields
from typing import Any

from duavnet.errors import NO_VALUE, ConfigError, UnknownKeyError
from duavnet.registry import suggest

#: Keys whose value is a list of points ``[[x, y, z], ...]``.
POINT_LIST_KEYS = ("muav.starts",)


def _check(key: str, value: Any, ok: bool, expected: str) -> None:
    """A check across keys: raise a ConfigError for ``key`` unless ``ok``."""
    if not ok:
        raise ConfigError(key, value, expected)


#: Section name to its dataclass (:data:`duavnet.config.SECTIONS`).
Sections = Mapping[str, type]


def keys_of(sections: Sections) -> list[str]:
    """Every dotted key ``section.field`` of ``sections``."""
    return [f"{s}.{f.name}" for s, cls in sections.items() for f in fields(cls)]


def split_key(sections: Sections, key: str, value: Any = NO_VALUE) -> tuple[str, str]:
    """Split a dotted key of ``sections``; an unknown one raises with the value it was given."""
    if key.startswith("faults[") or key.startswith("faults."):
        raise UnknownKeyError(key, value, "a key section.name",
                               "faults are set as a whole: [[faults]] tables in a --config "
                               "file, or --set 'faults=[{kind = \"kill\", at = 5, node = 3}]'")
    if "." not in key:
        raise UnknownKeyError(key, value, "a dotted key section.name",
                               suggest(key, keys_of(sections)))
    section, name = key.split(".", 1)
    if section not in sections:
        raise UnknownKeyError(key, value, f"a key in one of {sorted(sections)}",
                               suggest(key, keys_of(sections)))
    names = [f.name for f in fields(sections[section])]
    if not name:  # "swarm.": no name to match, so list them instead of guessing one
        raise UnknownKeyError(key, value, f"a key of [{section}]: one of {names}")
    if name not in names:
        raise UnknownKeyError(key, value, f"a key of [{section}]",
                               suggest(key, keys_of(sections)))
    return section, name


def section_hint(sections: Sections, name: str, content: Any) -> str:
    """The hint for an unknown top-level name ``name`` of a configuration file."""
    if name == "study" or name == "sweeps":
        return "this looks like a study definition: run it with `duavnet study FILE`"
    if not isinstance(content, Mapping):  # a key written outside its [section]
        if name in keys_of(sections):  # "swarm.eps_d" = 50: TOML reads one quoted name
            section, key = name.split(".", 1)
            return (f"a quoted dotted name is one key in TOML: write {section}.{key} without "
                    f"quotes, or {key} under [{section}]")
        owners = [f"{s}.{name}" for s, cls in sections.items()
                  if name in {f.name for f in fields(cls)}]
        if owners:
            return f"did you mean {owners[0]!r}? write it under [{owners[0].split('.')[0]}]"
        hint = suggest(name, keys_of(sections))
        if hint:
            return hint
    return suggest(name, sorted(sections))
