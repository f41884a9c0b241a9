"""The mission fields of the run record: phases, formation and enclosure (SPEC 12, 13).

:class:`MissionObserver` reads the mission state of every node after each
mobility step (never changes it) and contributes the mission fields to the
run record. The behaviour it observes is :mod:`duavnet.protocols.mission`.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from duavnet.direction_scan import closed_all_round, closed_by_table, largest_gap_scan
from duavnet.formation import GAP_DIRECTIONS, largest_gap
from duavnet.kinematics import DENSE_LIMIT
from duavnet.muav import ESCAPE_DIRECTIONS, Resister
from duavnet.observers import Observer
from duavnet.protocols.mission import CHASE, ESCORT, PaperMission
from duavnet.vec3 import row_norms3

if TYPE_CHECKING:
    from duavnet.simulation import Simulation


class MainClusterTally:
    """The main cluster's CH, size and members, updated from the nodes whose state changed.

    One reason: they depend only on the nodes' liveness, roles and cluster
    ids, which are public protocol state and change at few nodes per step,
    while :func:`main_cluster` and :func:`members` walk every node. A node is
    looked at again when its protocol's ``state_version`` moved (bumped on
    every change of the public state, and at death; versions only grow), every
    node when the number of live dUAVs changed without it. The tally keeps,
    per cluster id, the live nodes that believe in it, and the live CHs; the
    members' list is rebuilt when the main CH or its set changed. Without
    versioned protocols every step finds them anew (the plain path).

    Args:
        sim: The simulation observed.
    """

    __slots__ = ("sim", "protos", "versioned", "versions", "n_alive", "seen", "sets", "heads",
                 "value")

    def __init__(self, sim: Simulation) -> None:
        self.sim = sim
        self.protos = [node.protocol for node in sim.nodes]
        self.versioned = all(hasattr(p, "state_version") for p in self.protos)
        self.versions: list[int] | None = None
        self.n_alive = -1
        #: node -> (alive, role, cluster) as last counted.
        self.seen: list[tuple[bool, str, int]] = []
        #: cluster id -> live nodes with that cluster id (no empty sets).
        self.sets: dict[int, set[int]] = {}
        self.heads: set[int] = set()
        self.value: tuple[int | None, int, list[PaperMission]] = (None, 0, [])

    def get(self) -> tuple[int | None, int, list[PaperMission]]:
        """``(CH id, size, members' missions)`` of :func:`main_cluster` and :func:`members`."""
        nodes = self.sim.nodes
        if not self.versioned:
            main, size = main_cluster(nodes)
            self.value = (main, size, [] if main is None else members(nodes, main))
            return self.value
        versions = [p.state_version for p in self.protos]
        n_alive = int(np.count_nonzero(self.sim.kin.alive[: self.sim.n]))
        old = self.versions
        if old is None:
            self.seen = [(False, "", -1)] * len(nodes)
            changed: Any = range(len(nodes))
        elif n_alive != self.n_alive:
            changed = range(len(nodes))
        elif versions == old:
            return self.value
        else:
            changed = [i for i, (a, b) in enumerate(zip(versions, old, strict=True)) if a != b]
        self.versions = versions
        self.n_alive = n_alive
        touched = self._count(changed)
        self._pick(touched, old is None)
        return self.value

    def _count(self, changed: Any) -> set[int]:
        """Recount the nodes in ``changed``; the cluster ids and CHs whose sets moved."""
        nodes, seen, sets, heads = self.sim.nodes, self.seen, self.sets, self.heads
        touched: set[int] = set()
        for i in changed:
            node = nodes[i]
            p = node.protocol
            now = (bool(node.alive), p.role, p.cluster)
            was = seen[i]
            if now == was:
                continue
            seen[i] = now
            touched.add(i)
            if was[0]:
                if was[1] == "CH":
                    heads.discard(i)
                if was[2] >= 0:
                    touched.add(was[2])
                    ids = sets[was[2]]
                    ids.discard(i)
                    if not ids:
                        del sets[was[2]]
            if now[0]:
                if now[1] == "CH":
                    heads.add(i)
                if now[2] >= 0:
                    touched.add(now[2])
                    sets.setdefault(now[2], set()).add(i)
        return touched

    def _pick(self, moved: set[int], anew: bool) -> None:
        """The main CH (as :func:`main_cluster`) and, if it or its set moved, its members."""
        sets = self.sets
        best: int | None = None
        size = 0
        for ch in sorted(self.heads):
            ids = sets.get(ch)
            c = 1 if ids is None else len(ids)
            if c > size:
                best, size = ch, c
        last = self.value[0]
        if best is None:
            self.value = (None, 0, [])
        elif anew or best != last or best in moved:
            nodes = self.sim.nodes
            ids = sorted(sets.get(best, ()))
            self.value = (best, size, [nodes[i].mission for i in ids if i != best
                                       and isinstance(nodes[i].mission, PaperMission)])
        else:
            self.value = (best, size, self.value[2])


_sqrt = math.sqrt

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
    return _errors_floats(kin.position_lists(), held)


def _errors_floats(rows: list[list[float]], held: list[PaperMission]) -> list[float]:
    """``[distance3(rows[mi.node.id], mi._tgt) for mi in held]`` (u), the same floats.

    One reason: a call of :func:`~duavnet.vec3.distance3` per member costs
    more than its three subtractions and a square root; ``_tgt`` is the
    target's floats.
    """
    out = []
    for mi in held:
        a0, a1, a2 = rows[mi.node.id]
        b0, b1, b2 = mi._tgt
        d0 = a0 - b0
        d1 = a1 - b1
        d2 = a2 - b2
        out.append(_sqrt((d0 * d0 + d1 * d1) + d2 * d2))  # == distance3(a, b)
    return out


def formation_errors_rows(kin: Any, missions: list[PaperMission], now: float) -> list[float]:
    """:func:`formation_errors` as one numpy pass over the rows."""
    return _errors_rows(kin, [mi for mi in missions if mi.has_target(now)])


def _errors_rows(kin: Any, held: list[PaperMission]) -> list[float]:
    if not held:
        return []
    # == [norm3(pos[i] - target_i) ...] bit for bit
    return row_norms3(kin.pos[[mi.node.id for mi in held]]
                      - np.array([mi._tgt for mi in held])).tolist()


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


def shares_sensing(sim: Simulation) -> bool:
    """Whether :meth:`MissionObserver.enclosed` can take the rows of the resister's table.

    A resister whose sensed set holds the enclosure set: a sense range at
    least the enclosure radius, the same ids (below ``sim.n``), a dense
    distance matrix (small swarm), and the same grid of directions.
    """
    muav = sim.muav
    return (isinstance(muav, Resister) and sim.kin.m <= DENSE_LIMIT
            and muav.n_duavs == sim.n
            and sim.cfg.muav.sense_range >= sim.cfg.mission.enclosure_radius
            and np.array_equal(ESCAPE_DIRECTIONS, GAP_DIRECTIONS))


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
        self._main_cache = MainClusterTally(sim)
        #: :meth:`enclosed` may use the resister's table (:meth:`_closed_shared`).
        self.share = shares_sensing(sim)

    def enclosure_gap(self) -> float:
        """Largest angular gap (rad) of the live dUAVs within the enclosure radius of the mUAV.

        :func:`~duavnet.formation.largest_gap` of their bearings, by its exact
        shortcut :func:`~duavnet.direction_scan.largest_gap_scan`
        (:meth:`enclosure_gap_full` is the plain reference path).
        """
        bear = self._enclosure_bearings()
        return 2.0 * math.pi if bear is None else largest_gap_scan(bear)

    def enclosed(self) -> bool:
        """``enclosure_gap() < pi``: no half-space around the mUAV free of dUAVs.

        :meth:`enclosed_plain` (the plain reference path), first tried on the
        rows of the resister's table of dots (:meth:`_closed_shared`).
        """
        if self.share:
            got = self._closed_shared()
            if got is not None:
                return got
        return self.enclosed_plain()

    def _closed_shared(self) -> bool | None:
        """:meth:`enclosed` from the resister's (:class:`~duavnet.muav.SharedSensing`), or None.

        The dUAVs within the enclosure radius are those of the resister's
        sensed set (a larger radius, the same dense distance row) with a
        distance up to that radius: ``kin.within`` of a small swarm takes
        ``d <= r`` of one row of the dense matrix. Their bearings equal the
        observer's to an ulp or two (the distance's sum of squares may round
        differently), and the rows of the resister's approximate table decide as
        :func:`~duavnet.direction_scan.closed_all_round` does (its margins are
        a million times that). None: the bounds cannot decide.
        """
        sim = self.sim
        muav = sim.muav
        n = sim.n
        idx, dists, others = muav.sensed(sim.kin, n)
        inner = dists <= self._enc_r
        k = int(np.count_nonzero(inner))
        if k < 2:
            return False  # the gap is 2 pi
        table = muav.shared.get(sim.kin.pos[n], others)[2]
        return closed_by_table(table if k == len(idx) else table[inner])

    def enclosed_plain(self) -> bool:
        """:meth:`enclosed` from the observer's own bearings.

        Decided by :func:`~duavnet.direction_scan.closed_all_round` where its
        bounds can, else by the gap itself (the same truth value).
        """
        bear = self._enclosure_bearings()
        if bear is None:
            return False  # the gap is 2 pi
        got = closed_all_round(bear)
        return largest_gap_scan(bear) < math.pi if got is None else got

    def enclosure_gap_full(self) -> float:
        """:meth:`enclosure_gap` by scoring every candidate direction."""
        bear = self._enclosure_bearings()
        return 2.0 * math.pi if bear is None else largest_gap(bear)

    def _enclosure_bearings(self) -> np.ndarray | None:
        """Unit bearings from the mUAV to the live dUAVs within the radius; None: fewer than 2."""
        sim = self.sim
        kin = sim.kin
        idx, d = kin.within(sim.n, self._enc_r, limit=sim.n)
        if len(idx) < 2:
            return None
        rel = kin.pos[idx] - kin.pos[sim.n]
        return rel / np.maximum(d, 1e-9)[:, None]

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
            if math.isnan(self.escort_start):
                gap = self.enclosure_gap()
                enclosed = gap < math.pi
                self.escort_start = now
                sim.escort_start = now
                self.gap_escort_start = math.degrees(gap)
            else:
                enclosed = self.enclosed()  # == enclosure_gap() < pi
            if enclosed:
                self.time_enclosed += dt
        if sim.outside_zone():
            self.captured = self.enclosed()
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
