"""The mission fields of the run record: phases, formation and enclosure (SPEC 12, 13).

:class:`MissionObserver` reads the mission state of every node after each
mobility step (never changes it) and contributes the mission fields to the
run record. The behaviour it observes is :mod:`duavnet.protocols.mission`.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from duavnet.formation import largest_gap
from duavnet.observers import Observer
from duavnet.protocols.mission import CHASE, ESCORT, PaperMission
from duavnet.vec3 import distance3, row_norms3

if TYPE_CHECKING:
    from duavnet.simulation import Simulation


class MainClusterCache:
    """The main cluster's CH, size and members, found again only when some protocol state changed.

    One reason: they depend only on the nodes' liveness, roles and cluster
    ids, which are public protocol state and change at few of the steps,
    while finding them walks every node twice. The key is the sum of the
    protocols' ``state_version`` (bumped on every change of the public state,
    and at death; versions only grow, so an equal sum means no change) and
    the number of live dUAVs. Without versioned protocols every step finds
    them anew.

    Args:
        sim: The simulation observed.
    """

    __slots__ = ("sim", "protos", "versioned", "key", "value")

    def __init__(self, sim: Simulation) -> None:
        self.sim = sim
        self.protos = [node.protocol for node in sim.nodes]
        self.versioned = all(hasattr(p, "state_version") for p in self.protos)
        self.key: tuple[int, int] | None = None
        self.value: tuple[int | None, int, list[PaperMission]] = (None, 0, [])

    def get(self) -> tuple[int | None, int, list[PaperMission]]:
        """``(CH id, size, members' missions)`` of :func:`main_cluster` and :func:`members`."""
        if self.versioned:
            key = (sum([p.state_version for p in self.protos]),
                   int(np.count_nonzero(self.sim.kin.alive[: self.sim.n])))
            if key == self.key:
                return self.value
            self.key = key
        main, size = main_cluster(self.sim.nodes)
        self.value = (main, size, [] if main is None else members(self.sim.nodes, main))
        return self.value


#: Up to this many members with a target, :func:`formation_errors` takes plain floats.
ERRORS_FLOATS = 32


def formation_errors(kin: Any, missions: list[PaperMission], now: float) -> list[float]:
    """Distance (u) of each member with a fresh ROTATION target to that target, in list order.

    ``row_norms3(pos[ids] - targets)`` (:func:`formation_errors_rows`, the
    plain reference path, for more than :data:`ERRORS_FLOATS` members) as
    :func:`~duavnet.vec3.distance3` of the rows as floats: the same
    subtractions and plain-order sums, bit for bit.
    """
    held = [mi for mi in missions if mi.has_target(now)]
    if len(held) > ERRORS_FLOATS:
        return _errors_rows(kin, held)
    if not held:
        return []
    rows = kin.position_lists()
    return [distance3(rows[mi.node.id], _floats3(mi.target)) for mi in held]


def formation_errors_rows(kin: Any, missions: list[PaperMission], now: float) -> list[float]:
    """:func:`formation_errors` as one numpy pass over the rows."""
    return _errors_rows(kin, [mi for mi in missions if mi.has_target(now)])


def _errors_rows(kin: Any, held: list[PaperMission]) -> list[float]:
    if not held:
        return []
    # == [norm3(pos[i] - target_i) ...] bit for bit
    return row_norms3(kin.pos[[mi.node.id for mi in held]]
                      - np.array([mi.target for mi in held])).tolist()


def _floats3(v: Any) -> list[float]:
    """A 3-vector's coordinates as floats (IEEE doubles, as numpy would convert them)."""
    return v.tolist() if type(v) is np.ndarray and v.dtype == np.float64 else np.asarray(
        v, dtype=float).tolist()


def main_cluster(nodes: list[Any]) -> tuple[int | None, int]:
    """Id and size of the live cluster with most members (CH included; ties: lower CH id)."""
    counts: dict[int, int] = {}
    heads = set()
    get = counts.get
    for node in nodes:
        if not node.alive:
            continue
        p = node.protocol
        if p.role == "CH":
            heads.add(node.id)
        c = p.cluster
        if c >= 0:
            counts[c] = get(c, 0) + 1
    best: int | None = None
    size = 0
    for ch in sorted(heads):
        c = counts.get(ch, 1)
        if c > size:
            best, size = ch, c
    return best, size


def members(nodes: list[Any], main: int) -> list[PaperMission]:
    """The live members of cluster ``main`` (CH excluded) flying a PaperMission, in id order.

    Returns:
        Their :class:`~duavnet.protocols.mission.PaperMission` instances.
    """
    return [node.mission for node in nodes
            if node.alive and node.protocol.cluster == main and node.id != main
            and isinstance(node.mission, PaperMission)]


class MissionObserver(Observer):
    """Mission fields of the run record (stable keys, NaN when undefined).

    Fields:
        escort_start: First time the main cluster's CH is in escort (tick); also
            published as ``sim.escort_start`` for other observers.
        time_chase / time_escort: Time the main cluster's CH spent in chase /
            escort (tick). The main cluster is the one with most live members
            at each step (ties: lower CH id).
        chase_to_escort / escort_to_chase: Phase transitions made by all CHs.
        formation_error: Mean distance of the main cluster's members with a
            fresh ROTATION target to that target, over steps (u).
        formation_members: Mean number of such members per step.
        escort_axis: Escort direction of the main CH at the end (``"+y"`` ...),
            or ``""`` if it was not escorting.
        main_cluster_size_end: Live dUAVs in the main cluster at the end.
        muav_detected: When a dUAV first got an mUAV sample (tick): 0 with
            ``monitor.source = "global"``; NaN if never (``sensed``).
        sighting_age_mean: Mean over steps of the mean age of the mUAV samples
            the live CHs act on (tick), over the CHs that know one and the
            steps where one does.
        enclosure_gap_escort_start: Largest angular gap (deg) of the live dUAVs
            within ``mission.enclosure_radius`` of the mUAV, seen from the mUAV,
            at escort start (:func:`~duavnet.formation.largest_gap`; 360 with
            fewer than two such dUAVs); NaN without escort.
        enclosed_fraction: Fraction of the main CH's escort time during which the
            mUAV was enclosed (that gap below 180 deg: no half-space free of
            dUAVs); NaN without escort.
        captured: The mUAV left the zone while enclosed.
    """

    def __init__(self, sim: Simulation) -> None:
        super().__init__(sim)
        self.escort_start = math.nan
        self.time_chase = 0.0
        self.time_escort = 0.0
        self._last = 0.0
        self._err_sum = 0.0
        self._err_steps = 0
        self._members_sum = 0
        self._main: int | None = None
        self._main_size = 0
        self._age_sum = 0.0
        self._age_steps = 0
        self.gap_escort_start = math.nan
        self.time_enclosed = 0.0
        self.captured = False
        self._enc_r = sim.cfg.mission.enclosure_radius
        self._main_cache = MainClusterCache(sim)

    def enclosure_gap(self) -> float:
        """Largest angular gap (rad) of the live dUAVs within the enclosure radius of the mUAV."""
        sim = self.sim
        kin = sim.kin
        idx, d = kin.within(sim.n, self._enc_r, limit=sim.n)
        if len(idx) < 2:
            return 2.0 * math.pi
        rel = kin.pos[idx] - kin.pos[sim.n]
        return largest_gap(rel / np.maximum(d, 1e-9)[:, None])

    def main_cluster(self) -> tuple[int | None, int]:
        """Id and size of the live cluster with most members (CH included)."""
        return main_cluster(self.sim.nodes)

    def observe(self, now: float) -> None:
        """Accumulate phase times and formation error of the main cluster."""
        dt = now - self._last
        self._last = now
        main, size, missions = self._main_cache.get()
        self._main, self._main_size = main, size
        if main is None:
            return
        sim = self.sim
        self._observe_age(now, main)
        mission = sim.nodes[main].mission
        if mission.phase == CHASE:
            self.time_chase += dt
        elif mission.phase == ESCORT:
            self.time_escort += dt
            gap = self.enclosure_gap()
            if gap < math.pi:
                self.time_enclosed += dt
            if math.isnan(self.escort_start):
                self.escort_start = now
                sim.escort_start = now
                self.gap_escort_start = math.degrees(gap)
        if sim.outside_zone():
            self.captured = self.enclosure_gap() < math.pi
        errs = formation_errors(sim.kin, missions, now)
        if errs:
            self._err_sum += sum(errs) / len(errs)
            self._err_steps += 1
            self._members_sum += len(errs)

    def _observe_age(self, now: float, main: int) -> None:
        """Add this step's mean age of the samples the CHs act on (if any CH knows one)."""
        monitor = self.sim.monitor
        nodes = self.sim.nodes
        if not monitor.sensed:  # one shared feed: every CH acts on the main CH's sample
            self._age_sum += monitor.age(now, nodes[main])
            self._age_steps += 1
            return
        ages = []
        for node in nodes:
            if node.alive and node.protocol.role == "CH":
                a = monitor.age(now, node)
                if a == a:  # not NaN: it knows a sample
                    ages.append(a)
        if ages:
            self._age_sum += sum(ages) / len(ages)
            self._age_steps += 1

    def record(self) -> dict[str, Any]:
        """The mission fields (see the class docstring)."""
        c2e = e2c = 0
        for node in self.sim.nodes:
            mi = node.mission
            if isinstance(mi, PaperMission):
                c2e += mi.chase_to_escort
                e2c += mi.escort_to_chase
        axis = ""
        if self._main is not None:
            mi = self.sim.nodes[self._main].mission
            e = getattr(mi, "escort_dir", None)
            if e is not None:
                i = int(np.argmax(np.abs(e)))
                axis = ("+" if e[i] > 0 else "-") + "xyz"[i]
        steps = self._err_steps
        return {
            "escort_start": self.escort_start,
            "time_chase": self.time_chase,
            "time_escort": self.time_escort,
            "chase_to_escort": c2e,
            "escort_to_chase": e2c,
            "formation_error": self._err_sum / steps if steps else math.nan,
            "formation_members": self._members_sum / steps if steps else math.nan,
            "escort_axis": axis,
            "main_cluster_size_end": self._main_size,
            "muav_detected": self.sim.monitor.first_seen,
            "sighting_age_mean": (self._age_sum / self._age_steps if self._age_steps
                                  else math.nan),
            "enclosure_gap_escort_start": self.gap_escort_start,
            "enclosed_fraction": (self.time_enclosed / self.time_escort if self.time_escort
                                  else math.nan),
            "captured": self.captured,
        }
