"""Scheduled faults: node kills, link cuts and jamming spheres.

Faults are given in the configuration as a TOML array of tables
(``[[faults]]``); :func:`parse_faults` validates them at the public edge and
:class:`FaultSchedule` applies them inside the run.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from duavnet.errors import ConfigError, UnknownNameError
from duavnet.registry import suggest

FAULT_KINDS = ("kill", "cut_link", "jam")
_FIELDS = {
    "kill": {"kind", "at", "node"},
    "cut_link": {"kind", "at", "until", "nodes"},
    "jam": {"kind", "at", "until", "center", "radius"},
}


@dataclass(frozen=True)
class Fault:
    """One scheduled fault.

    Attributes:
        kind: ``kill``, ``cut_link`` or ``jam``.
        at: Start time (tick).
        until: End time (tick); ``inf`` for a kill or an open-ended fault.
        node: Killed dUAV id (``kill``).
        nodes: The two dUAV ids of a cut link (``cut_link``).
        center: Jamming sphere centre (u) (``jam``).
        radius: Jamming sphere radius (u) (``jam``).
    """

    kind: str
    at: float
    until: float = math.inf
    node: int = -1
    nodes: tuple[int, ...] = ()
    center: tuple[float, ...] = ()
    radius: float = 0.0

    def active(self, t: float) -> bool:
        """Whether the fault is in force at time ``t`` (``at <= t < until``)."""
        return self.at <= t < self.until


def _num(key: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ConfigError(key, v, "a finite number")
    return float(v)


def _node(key: str, v: Any, n_duavs: int) -> int:
    if isinstance(v, bool) or not isinstance(v, int):
        raise ConfigError(key, v, "an integer dUAV id")
    if not 0 <= v < n_duavs:
        raise ConfigError(key, v, f"a dUAV id in 0..{n_duavs - 1}")
    return v


def parse_faults(raw: list[Any], n_duavs: int) -> tuple[Fault, ...]:
    """Validate a list of fault tables.

    Args:
        raw: The ``[[faults]]`` tables as parsed from TOML.
        n_duavs: Swarm size, to check node ids.

    Returns:
        The faults, in the order given.

    Raises:
        ConfigError: Unknown kind or field, bad node id, ``until < at``, bad geometry.
    """
    out: list[Fault] = []
    for i, item in enumerate(raw):
        key = f"faults[{i}]"
        if not isinstance(item, Mapping):
            raise ConfigError(key, item, "a table with kind = 'kill' | 'cut_link' | 'jam'")
        kind = item.get("kind")
        if kind not in FAULT_KINDS:
            raise UnknownNameError(f"{key}.kind", kind, f"one of {list(FAULT_KINDS)}",
                                   suggest(str(kind), FAULT_KINDS))
        allowed = _FIELDS[kind]
        for name in item:
            if name not in allowed:
                raise UnknownNameError(f"{key}.{name}", name,
                                       f"a field of a {kind} fault: {sorted(allowed)}",
                                       suggest(str(name), sorted(allowed)))
        if "at" not in item:
            raise ConfigError(f"{key}.at", None, "a start time 'at'")
        at = _num(f"{key}.at", item["at"])
        if at < 0:
            raise ConfigError(f"{key}.at", at, "a time >= 0")
        until = _num(f"{key}.until", item["until"]) if "until" in item else math.inf
        if until < at:
            raise ConfigError(f"{key}.until", until, f"a time >= at ({at})")
        if kind == "kill":
            if "node" not in item:
                raise ConfigError(f"{key}.node", None, "the id of the dUAV to kill")
            out.append(Fault(kind, at, node=_node(f"{key}.node", item["node"], n_duavs)))
        elif kind == "cut_link":
            nodes = item.get("nodes")
            if not isinstance(nodes, (list, tuple)) or len(nodes) != 2:
                raise ConfigError(f"{key}.nodes", nodes, "two dUAV ids [a, b]")
            a, b = (_node(f"{key}.nodes", v, n_duavs) for v in nodes)
            if a == b:
                raise ConfigError(f"{key}.nodes", nodes, "two different dUAV ids")
            out.append(Fault(kind, at, until, nodes=(a, b)))
        else:
            center = item.get("center")
            if not isinstance(center, (list, tuple)) or len(center) != 3:
                raise ConfigError(f"{key}.center", center, "three coordinates [x, y, z]")
            c = tuple(_num(f"{key}.center", v) for v in center)
            if "radius" not in item:
                raise ConfigError(f"{key}.radius", None, "a jamming radius > 0")
            r = _num(f"{key}.radius", item["radius"])
            if r <= 0:
                raise ConfigError(f"{key}.radius", r, "a jamming radius > 0")
            out.append(Fault(kind, at, until, center=c, radius=r))
    return tuple(out)
