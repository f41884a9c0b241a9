"""Several intruders at once (``muav.count > 1``): starts, behaviours, monitors, exits.

The paper defends against one mUAV; with ``muav.count = k`` there are ``k``
intruders, kinematics indices ``n .. n + k - 1`` (``n`` dUAVs first). Intruder
0 is the single mUAV of the paper (its start ``muav.start``, the run's ``muav``
and ``monitor`` streams), so ``count = 1`` is that model unchanged. Every other
intruder ``j`` has its own behaviour instance, monitor and start, each drawing
from its own stream (:meth:`duavnet.rng.RunRandom.intruder`).

An intruder that leaves the zone is *escorted*: its time is recorded and it is
out of the mission (its kinematics entry is set not alive, so it stops and no
UAV senses it any more; its monitor reports it ``gone``). The mission succeeds
when every intruder is escorted.

:class:`IntrudersObserver` adds the per-intruder record fields; it exists only
when ``count > 1``, so single-intruder records keep their keys.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from duavnet.monitor import Monitor
from duavnet.muav import BEHAVIOURS
from duavnet.observers import Observer
from duavnet.registry import load_object

if TYPE_CHECKING:
    from duavnet.config import Config
    from duavnet.muav import MuavBehaviour
    from duavnet.rng import RunRandom
    from duavnet.simulation import Simulation


def start_margin(cfg: Config) -> float:
    """Least distance of a drawn start from every face (u): ``max(wobble_radius, eps_m)``.

    The wind moves an intruder up to ``muav.wobble_radius`` from its anchor and
    it refuses to fly within ``eps_m`` of a face (the border rule), so a start
    nearer than that could be carried out of the zone before anyone escorts it.
    """
    return max(cfg.muav.wobble_radius, cfg.muav.eps_m)


def intruder_starts(cfg: Config, random: RunRandom) -> np.ndarray:
    """The start anchor of every intruder, shape ``(count, 3)`` (u).

    ``muav.starts`` if given; otherwise intruder 0 at ``muav.start`` (the zone
    centre by default) and intruder ``j >= 1`` uniform in the zone shrunk by
    :func:`start_margin` on every side (the whole zone where it is thinner than
    twice the margin), from its own ``start`` stream.
    """
    mu, zone = cfg.muav, cfg.zone
    if mu.starts:
        return np.asarray(mu.starts, dtype=float)
    first = np.asarray(zone.point_or_centre(mu.start), dtype=float)
    size = np.asarray(zone.size, dtype=float)
    margin = start_margin(cfg)
    lo = np.where(size > 2.0 * margin, margin, 0.0)
    hi = size - lo
    rows = [first] + [random.intruder(j, "start").uniform(lo, hi) for j in range(1, mu.count)]
    return np.vstack(rows)


class Intruders:
    """The intruders of a run with ``muav.count > 1`` (intruder 0 is ``sim.muav``).

    Args:
        sim: The simulation; its ``muav`` and ``monitor`` are intruder 0's.

    Attributes:
        count: Number of intruders.
        first: Kinematics index of intruder 0 (the number of dUAVs).
        behaviours: Behaviour of every intruder.
        monitors: Monitor of every intruder.
        escort_time: When each intruder left the zone (tick), NaN while inside.
    """

    def __init__(self, sim: Simulation) -> None:
        cfg = sim.cfg
        self.sim = sim
        self.count = cfg.muav.count
        n = self.first = sim.n
        cls = BEHAVIOURS.get(cfg.muav.behaviour)
        rnd = sim.random
        self.behaviours: list[MuavBehaviour] = [sim.muav] + [
            cls(cfg, rnd.intruder(j, "muav")) for j in range(1, self.count)]
        self.monitors: list[Monitor] = [sim.monitor] + [
            Monitor(sim.env, cfg.monitor, sim.kin, n + j, rnd.intruder(j, "monitor"), n_duavs=n)
            for j in range(1, self.count)]
        self.escort_time = [math.nan] * self.count
        self.assigner: Any = None
        if cfg.mission.assignment == "centralised":
            # the assignment is plugin code: named as data, as duavnet.plugins does
            self.assigner = load_object("duavnet.protocols.assignment:CentralAssigner")(sim)

    def start(self) -> None:
        """Start the monitors of intruders 1.. and the centralised assignment (if chosen)."""
        env = self.sim.env
        for mon in self.monitors[1:]:
            env.process(mon.process())
        if self.assigner is not None:
            self.assigner.start()

    def active(self) -> list[int]:
        """The intruders still in the mission (not escorted)."""
        return [j for j, t in enumerate(self.escort_time) if t != t]

    def forces(self, now: float, desired: np.ndarray) -> None:
        """Own forces of intruders 1.. still in the mission into ``desired`` (u/tick)."""
        kin, n = self.sim.kin, self.first
        for j in range(1, self.count):
            if self.escort_time[j] != self.escort_time[j]:
                desired[n + j] = self.behaviours[j].force(now, kin, n + j)

    def _outside(self, j: int) -> bool:
        x = self.sim.kin.pos[self.first + j]
        return bool((x < 0.0).any() or (x > self.sim.zone).any())

    def all_outside(self) -> bool:
        """Whether every intruder is escorted or outside the zone now (the run ends)."""
        return all(t == t or self._outside(j) for j, t in enumerate(self.escort_time))

    def exits(self, now: float) -> bool:
        """Mark the intruders that left the zone as escorted; True when all are.

        An escorted intruder stops (not alive in the kinematics: nobody senses or
        separates from it any more) and its monitor reports it gone.
        """
        sim = self.sim
        for j in self.active():
            if self._outside(j):
                self.escort_time[j] = now
                sim.kin.set_alive(self.first + j, False)
                self.monitors[j].gone = True
                sim.record_event("escorted", {"intruder": j})
        return not self.active()


class IntrudersObserver(Observer):
    """Per-intruder record fields (only with ``muav.count > 1``).

    Fields:
        intruders: ``muav.count``.
        intruders_escorted: Intruders that left the zone.
        escort_time_<j>: When intruder ``j`` left the zone (tick); NaN if it did not.
        assigned_mean_<j>: Mean number of clusters assigned to intruder ``j``
            (CHs of two or more dUAVs that chose it) over the steps it was in the
            mission.
        assign_coverage: Fraction of the steps with at least as many clusters as
            active intruders in which every active intruder had a cluster.
        assign_doubled: Fraction of those steps in which an active intruder had
            none while another had two or more.
        assign_changes: Times a CH changed its intruder.
        assign_messages: CLAIM and CLAIM_FWD transmissions (0: centralised).
    """

    def __init__(self, sim: Simulation) -> None:
        super().__init__(sim)
        self.world: Intruders = sim.intruders  # type: ignore[assignment]
        k = self.world.count
        self._assigned = [0] * k
        self._steps = [0] * k
        self._enough = 0
        self._covered = 0
        self._doubled = 0

    def observe(self, now: float) -> None:
        """Count the clusters on each active intruder."""
        active = self.world.active()
        if not active:
            return
        per = dict.fromkeys(active, 0)
        clusters = 0
        for node in self.sim.nodes:
            if not node.alive or node.protocol.role != "CH" or not node.protocol.branches:
                continue
            clusters += 1
            j = getattr(node.mission, "intruder", None)
            if j in per:
                per[j] += 1
        for j in active:
            self._assigned[j] += per[j]
            self._steps[j] += 1
        if clusters >= len(active):
            self._enough += 1
            counts = list(per.values())
            if min(counts) > 0:
                self._covered += 1
            elif max(counts) > 1:
                self._doubled += 1

    def record(self) -> dict[str, Any]:
        """The per-intruder fields (see the class docstring)."""
        w = self.world
        rec: dict[str, Any] = {
            "intruders": w.count,
            "intruders_escorted": sum(1 for t in w.escort_time if t == t),
        }
        for j, t in enumerate(w.escort_time):
            rec[f"escort_time_{j}"] = float(t)
        for j in range(w.count):
            rec[f"assigned_mean_{j}"] = (self._assigned[j] / self._steps[j] if self._steps[j]
                                         else math.nan)
        enough = self._enough
        rec["assign_coverage"] = self._covered / enough if enough else math.nan
        rec["assign_doubled"] = self._doubled / enough if enough else math.nan
        changes = 0
        for node in self.sim.nodes:
            a = getattr(node.mission, "assign", None)
            if a is not None:
                changes += a.changes
        rec["assign_changes"] = changes
        sent = self.sim.network.counters.sent
        rec["assign_messages"] = int(sent.get("CLAIM", 0) + sent.get("CLAIM_FWD", 0))
        return rec
