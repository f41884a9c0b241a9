"""Scheduled faults: node kills, link cuts and jamming spheres.

Faults are given in the configuration as a TOML array of tables
(``[[faults]]``); :func:`parse_faults` validates them at the public edge (against
the specs of :func:`fault_tables`, see :mod:`duavnet.schema`) and
:class:`FaultSchedule` applies them inside the run.
"""

from __future__ import annotations

import functools
import math
from collections import Counter
from collections.abc import Callable, Mapping
from dataclasses import dataclass, fields
from typing import TYPE_CHECKING, Any

import numpy as np

from duavnet.bounds import LENGTH_MAX, TIME_MAX, TINY
from duavnet.errors import ConfigError
from duavnet.network import Blocker
from duavnet.schema import (
    ANY,
    BOOL,
    FINITE,
    FINITE_OR_INF,
    Kind,
    Rule,
    Spec,
    Table,
    integer,
    vector,
)

if TYPE_CHECKING:
    import simpy

FAULT_KINDS = ("kill", "cut_link", "jam")
#: The spec of a fault's ``kind``.
KIND = Spec(ANY, "What the fault does", "name", choices=FAULT_KINDS)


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
        crossing: ``jam`` only: also drop a message whose straight path between
            sender and receiver passes through the sphere (default True, the
            SPEC's "every message crossing it"); False drops only messages
            sent or received inside it.
    """

    kind: str
    at: float
    until: float = math.inf
    node: int = -1
    nodes: tuple[int, ...] = ()
    center: tuple[float, ...] = ()
    radius: float = 0.0
    crossing: bool = True

    def active(self, t: float) -> bool:
        """Whether the fault is in force at time ``t`` (``at <= t < until``)."""
        return self.at <= t < self.until


_DEFAULTS = {f.name: f.default for f in fields(Fault) if f.name not in ("kind", "at")}


def _is_default(name: str, v: Any) -> bool:
    """Whether ``v`` is the :class:`Fault` default of field ``name``.

    ``Config.to_dict`` writes every field of every fault; a field foreign to a
    kind is accepted only with its default value, so configurations round-trip.
    """
    if name not in _DEFAULTS:
        return False
    d = _DEFAULTS[name]
    if isinstance(d, tuple):
        return isinstance(v, (list, tuple)) and len(v) == 0
    if isinstance(d, bool):
        return v is d
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return False
    return v == d


def _duav_id(n_duavs: int) -> Kind:
    """An integer dUAV id in ``0..n_duavs - 1``."""
    def convert(key: str, v: Any) -> Any:
        v = integer("an integer dUAV id").coerce(key, v)
        if not 0 <= v < n_duavs:
            raise ConfigError(key, v, f"a dUAV id in 0..{n_duavs - 1}")
        return v
    return Kind("an integer dUAV id", convert)


#: The fields every fault has (``kind`` is checked first, on its own).
AT = Spec(FINITE, "Start time of the fault", "tick", (Rule(lambda v: v >= 0, "a time >= 0"),),
          bound=(TINY, TIME_MAX), required="a start time 'at'")
UNTIL = Spec(FINITE_OR_INF, "End time of a cut or jam; inf (the default) never ends", "tick",
             bound=(TINY, TIME_MAX), default=math.inf)
CENTER = Spec(vector(3, "three coordinates [x, y, z]", FINITE), "Centre of a jamming sphere",
              "u", bound=(-LENGTH_MAX, LENGTH_MAX))
RADIUS = Spec(FINITE, "Radius of a jamming sphere", "u",
              (Rule(lambda v: v > 0, "a jamming radius > 0"),), bound=(TINY, LENGTH_MAX),
              required="a jamming radius > 0")
CROSSING = Spec(BOOL, "A jam also drops a message whose path crosses the sphere", "bool",
                default=True)


@functools.lru_cache(maxsize=64)
def fault_tables(n_duavs: int) -> dict[str, Table]:
    """The :class:`~duavnet.schema.Table` of each fault kind in a swarm of ``n_duavs``."""
    ident = _duav_id(n_duavs)
    node = Spec(ident, "Killed dUAV", "id", required="the id of the dUAV to kill")
    nodes = Spec(vector(2, "two dUAV ids [a, b]", ident, list), "The two dUAVs of the cut link",
                 "id", (Rule(lambda v: v[0] != v[1], "two different dUAV ids"),))
    specs = {"kill": {"at": AT, "node": node},
             "cut_link": {"at": AT, "until": UNTIL, "nodes": nodes},
             "jam": {"at": AT, "until": UNTIL, "center": CENTER, "radius": RADIUS,
                     "crossing": CROSSING}}
    return {kind: Table(f, unknown=f"a field of a {kind} fault: {{names}}",
                        tolerate=_is_default, extra=("kind",)) for kind, f in specs.items()}


def parse_faults(raw: list[Any], n_duavs: int) -> tuple[Fault, ...]:
    """Validate a list of fault tables against :func:`fault_tables`.

    Args:
        raw: The ``[[faults]]`` tables as parsed from TOML.
        n_duavs: Swarm size, to check node ids.

    Returns:
        The faults, in the order given.

    Raises:
        ConfigError: Unknown kind or field, bad node id, ``until < at``, bad geometry.
    """
    tables = fault_tables(n_duavs)
    out: list[Fault] = []
    for i, item in enumerate(raw):
        key = f"faults[{i}]"
        if not isinstance(item, Mapping):
            raise ConfigError(key, item, "a table with kind = 'kill' | 'cut_link' | 'jam'")
        if "kind" not in item:
            raise ConfigError(f"{key}.kind", None,
                              f"a fault kind, one of {list(FAULT_KINDS)}: every [[faults]] "
                              f"table needs one", f"the table has {sorted(item)}")
        kind = item["kind"]
        KIND.check_value(f"{key}.kind", kind)
        v = tables[kind].validate(key, item)
        until = v.get("until", math.inf)
        if until < v["at"]:
            raise ConfigError(f"{key}.until", until, f"a time >= at ({v['at']})")
        if kind == "kill":
            out.append(Fault(kind, v["at"], node=v["node"]))
        elif kind == "cut_link":
            out.append(Fault(kind, v["at"], until, nodes=tuple(v["nodes"])))
        else:
            out.append(Fault(kind, v["at"], until, center=v["center"], radius=v["radius"],
                             crossing=v["crossing"]))
    return tuple(out)


def check_fault_bounds(faults: tuple[Fault, ...]) -> None:
    """The bounds of the faults' times and geometry (after the whole configuration is built).

    Raises:
        ConfigError: The first fault field out of its bound.
    """
    for i, f in enumerate(faults):
        AT.check_bound(f"faults[{i}].at", f.at, offer_zero=False)
        if math.isfinite(f.until):
            UNTIL.check_bound(f"faults[{i}].until", f.until, offer_zero=False)
        if f.kind == "jam":
            RADIUS.check_bound(f"faults[{i}].radius", f.radius, offer_zero=False)
            lo, hi = CENTER.bound or (0.0, 0.0)
            if any(not lo <= c <= hi for c in f.center):
                raise ConfigError(f"faults[{i}].center", list(f.center),
                                  f"coordinates in [{lo:g}, {hi:g}]")


def _detail(index: int, f: Fault) -> dict[str, Any]:
    """Trace payload of a fault transition."""
    d: dict[str, Any] = {"fault": f.kind, "index": index, "at": f.at}
    if f.kind == "kill":
        d["node"] = f.node
    elif f.kind == "cut_link":
        d["nodes"] = list(f.nodes)
        d["until"] = f.until
    else:
        d["center"] = list(f.center)
        d["radius"] = f.radius
        d["crossing"] = f.crossing
        d["until"] = f.until
    return d


class FaultSchedule(Blocker):
    """Applies the configured faults during a run.

    Every transition is a SimPy timeout scheduled by :meth:`start`: a ``kill``
    calls ``kill(node)`` at ``at``; a ``cut_link`` or ``jam`` joins the active
    set at ``at`` and leaves it at ``until``. Every start and end is reported
    through ``event("fault_start" | "fault_end", detail)`` with
    ``detail["fault"]`` the fault kind, ``detail["index"]`` its position in the
    configuration, and its parameters (``at``; ``node`` of a kill; ``nodes``
    and ``until`` of a cut; ``center``, ``radius``, ``crossing`` and ``until``
    of a jam).

    All transitions are scheduled at once, before the run creates any other
    event, so at equal times they are processed before any message delivery:
    a fault is in force for deliveries at ``at <= t < until``, as
    :meth:`Fault.active` says. :meth:`blocked` only reads the active sets kept
    up to date by the transitions.

    Args:
        env: The SimPy environment.
        faults: The validated faults (``cfg.faults``).
        kill: Called with the dUAV id of each ``kill`` fault at its time.
        event: Called with ``(kind, detail)`` for each fault start and end.
    """

    def __init__(
        self,
        env: simpy.Environment,
        faults: tuple[Fault, ...] | list[Fault],
        kill: Callable[[int], None],
        event: Callable[[str, dict[str, Any]], None],
    ) -> None:
        self.env = env
        self.faults = tuple(faults)
        self._kill = kill
        self._event = event
        self._cuts: Counter[tuple[int, int]] = Counter()
        self._jams: list[int] = []
        self._spheres: tuple[tuple[float, float, float, float], ...] = ()
        self._started = False

    # ------------------------------------------------------------------ schedule
    def start(self) -> None:
        """Schedule every fault transition (call once, before the run starts)."""
        if self._started:
            raise RuntimeError("FaultSchedule.start() called twice")
        self._started = True
        now = self.env.now
        for i, f in enumerate(self.faults):
            self._at(max(f.at - now, 0.0), self._begin, i)
            if f.kind != "kill" and math.isfinite(f.until):
                self._at(max(f.until - now, 0.0), self._end, i)

    def _at(self, delay: float, action: Callable[[int], None], i: int) -> None:
        ev = self.env.timeout(delay)
        ev.callbacks.append(lambda _e: action(i))

    def _begin(self, i: int) -> None:
        f = self.faults[i]
        self._event("fault_start", _detail(i, f))
        if f.kind == "kill":
            self._kill(f.node)
        elif f.kind == "cut_link":
            self._cuts[_pair(*f.nodes)] += 1
        else:
            self._jams.append(i)
            self._update_jams()

    def _end(self, i: int) -> None:
        f = self.faults[i]
        if f.kind == "cut_link":
            key = _pair(*f.nodes)
            self._cuts[key] -= 1
            if self._cuts[key] <= 0:
                del self._cuts[key]
        else:
            self._jams.remove(i)
            self._update_jams()
        self._event("fault_end", _detail(i, f))

    def _update_jams(self) -> None:
        # plain floats: for the few spheres of a schedule, a Python loop over
        # tuples is several times faster per call than numpy on (k, 3) arrays
        self._spheres = tuple((*self.faults[i].center, self.faults[i].radius ** 2,
                               self.faults[i].crossing) for i in self._jams)

    # ------------------------------------------------------------------ queries
    @property
    def active_cuts(self) -> frozenset[tuple[int, int]]:
        """Currently cut links as ``(min id, max id)`` pairs."""
        return frozenset(self._cuts)

    @property
    def active_jams(self) -> tuple[Fault, ...]:
        """Currently active jamming faults."""
        return tuple(self.faults[i] for i in self._jams)

    def blocked(self, src: int, dst: int, t: float, src_pos: np.ndarray,
                dst_pos: np.ndarray) -> str | None:
        """Whether the active faults drop the reception ``src -> dst`` now.

        Args:
            src: Sender id.
            dst: Receiver id.
            t: Delivery time (tick); the active sets already reflect it.
            src_pos: Sender position at delivery (u).
            dst_pos: Receiver position at delivery (u).

        Returns:
            ``"cut"`` if an active ``cut_link`` joins the pair (either
            direction), ``"jammed"`` if an active jamming sphere (closed ball)
            contains the sender or the receiver or, for a ``crossing`` jam,
            meets the straight segment between them; else None.
        """
        if self._cuts and (min(src, dst), max(src, dst)) in self._cuts:
            return "cut"
        if self._spheres:
            sx, sy, sz = src_pos.tolist()
            dx, dy, dz = dst_pos.tolist()
            ux, uy, uz = dx - sx, dy - sy, dz - sz
            uu = ux * ux + uy * uy + uz * uz
            for cx, cy, cz, r2, crossing in self._spheres:
                if ((sx - cx) ** 2 + (sy - cy) ** 2 + (sz - cz) ** 2 <= r2
                        or (dx - cx) ** 2 + (dy - cy) ** 2 + (dz - cz) ** 2 <= r2):
                    return "jammed"
                if crossing and uu > 0.0:
                    # closest point of the segment sender -> receiver to the centre
                    s = ((cx - sx) * ux + (cy - sy) * uy + (cz - sz) * uz) / uu
                    s = min(1.0, max(0.0, s))
                    px, py, pz = sx + s * ux - cx, sy + s * uy - cy, sz + s * uz - cz
                    if px * px + py * py + pz * pz <= r2:
                        return "jammed"
        return None


def _pair(a: int, b: int) -> tuple[int, int]:
    return (a, b) if a <= b else (b, a)
