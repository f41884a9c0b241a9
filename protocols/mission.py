"""The defense mission of one dUAV: formation, chase and escort (SPEC 8-10).

Roles come from the clustering protocol (read only):

- A **CH** decides its cluster's phase. In ``chase`` it runs Algorithm 6 (head
  for the mUAV, plus the component of the predicted position perpendicular to
  that heading); in ``escort`` it steers to ``mUAV - e * s * eps_m`` so the
  mUAV, which yields at ``eps_m``, is pushed along the escort direction ``e``.
  Chase -> escort when ``|CH - mUAV| < r_F``, escort -> chase when
  ``|CH - mUAV| > 2 r_F``. Every ``mission.formation_interval`` it sends a
  ROTATION ``(beta / max, k, v_i, r_F, CH position, phase, time)`` to the root
  of each branch. A CH without branches has no formation and chases alone.
- A **member** (role ``DUAV``) that receives a ROTATION from its parent
  computes its own target on the cap (depth ``w_B`` gives the polar angle),
  forwards the message to its child (Algorithm 7) and steers to the target. A
  lost ROTATION leaves it on its last target; after
  ``mission.formation_timeout`` without one it follows its parent at ``eps_d``.
- A **parent-less UAV** flocks to the mean position of its neighbours
  (Algorithm 1) and hovers when it has none.

:class:`~duavnet.protocols.mission_observer.MissionObserver` adds the mission
fields to the run record.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from duavnet.formation import (
    TINY,
    cap_centre,
    cap_target_floats,
    formation_radius,
    member_target,
    nearest_face_normal,
    predict_plan,
    reference_perpendicular,
    rodrigues_floats,
    transport_floats,
)
from duavnet.messages import BeaconPositions
from duavnet.protocols import MISSIONS
from duavnet.protocols.base import MissionBehaviour
from duavnet.protocols.steering import CHASE as CHASE_PLAN
from duavnet.protocols.steering import (
    FLOCK,
    FOLLOW,
    HOVER_PLAN,
    MOVE,
    Plan,
    steer,
    steer_rows,
)
from duavnet.vec3 import distance3, norm3

if TYPE_CHECKING:
    from duavnet.messages import Message
    from duavnet.protocols.base import ClusteringProtocol, NodeAPI

_sqrt = math.sqrt
_ndarray = np.ndarray
_F64 = np.dtype(np.float64)

CHASE = "chase"
ESCORT = "escort"
CLUSTER = "cluster"
#: Angle (rad) by which a detouring escort CH aims further round the mUAV.
DETOUR_ANGLE = math.pi / 4


def _distance(m: np.ndarray, x: np.ndarray) -> float:
    """``norm3(m - x)`` bit for bit: of two float64 3-vectors in floats, without the array.

    :func:`~duavnet.vec3.distance3` makes numpy's elementwise subtractions and
    norm3's sum in Python floats (the same IEEE doubles); anything else takes
    the array path.
    """
    if type(m) is _ndarray and type(x) is _ndarray and m.dtype is _F64 and x.dtype is _F64:
        return distance3(m.tolist(), x.tolist())
    return norm3(m - x)


@MISSIONS.register("paper")
class PaperMission(MissionBehaviour):
    """Formation, chase and escort as in the paper (SPEC 8-10).

    Attributes:
        phase: ``"cluster"`` (not in a formation), ``"chase"`` or ``"escort"``;
            a CH decides it, members learn it from ROTATION.
        target: A member's current formation target (u), or None.
        escort_dir: A CH's escort direction ``e`` while in escort, else None.
        chase_to_escort: Number of chase -> escort transitions this node made as CH.
        escort_to_chase: Number of escort -> chase transitions this node made as CH.
    """

    name = "paper"
    kinds = frozenset({"ROTATION"})

    def __init__(self, node: NodeAPI, protocol: ClusteringProtocol) -> None:
        super().__init__(node, protocol)
        cfg = node.cfg
        self.mc = cfg.mission
        self.eps_d = cfg.swarm.eps_d
        self.eps_m = cfg.muav.eps_m
        self.vmax = cfg.swarm.speed
        self.n_branches = cfg.swarm.n_branches
        self.zone = np.asarray(cfg.zone.size, dtype=float)
        self.detour_radius = self.eps_m + self.eps_d
        #: Where a ``guard`` CH without a sighting goes (u); None: it hovers.
        self.guard: np.ndarray | None = None if self.mc.search != "guard" else np.asarray(
            cfg.zone.point_or_centre(self.mc.guard_point), dtype=float)
        self._interval = self.mc.formation_interval  # the ROTATION loop's (tick), made here
        # CH state
        self.escort_dir: np.ndarray | None = None
        self.chase_to_escort = 0
        self.escort_to_chase = 0
        self._k: tuple[float, float, float] | None = None  # the last ROTATION's axis
        self._v: tuple[float, float, float] | None = None  # the last ROTATION's v
        self._slots: dict[int, int] = {}
        # member state
        #: The formation target as three floats, or None (:attr:`target` as an array).
        self._tgt: tuple[float, float, float] | None = None
        self._rot_time = -math.inf
        self._rot_parent: int | None = None
        self._rot: dict[str, Any] | None = None
        self._role = protocol.role
        #: The intruder this dUAV acts on (``muav.count > 1``: its CH's choice, see
        #: :mod:`duavnet.protocols.assignment`); always 0 with one intruder.
        self.intruder = 0
        self.assign: Any = None
        if cfg.muav.count > 1:
            from duavnet.protocols.assignment import KINDS, Assigner

            self.assign = Assigner(self)
            self.kinds = PaperMission.kinds | KINDS

    # ------------------------------------------------------------------ helpers
    @property
    def target(self) -> np.ndarray | None:
        """A member's current formation target (u), or None: a new array of its floats.

        One reason for the floats: the target is made by every ROTATION and read
        as floats by the steering and the observer (no array is needed there).
        """
        t = self._tgt
        return None if t is None else np.array(t)

    @target.setter
    def target(self, value: Any) -> None:
        self._tgt = None if value is None else tuple(np.asarray(value, dtype=float).tolist())

    def max_branch(self) -> int:
        """Length of the CH's longest recorded branch (0 without branches)."""
        lengths = self.protocol.branches
        return max(lengths.values()) if lengths else 0  # == max(..., default=0), faster

    def radius(self) -> float:
        """The CH's formation radius r_F (u); NaN without branches."""
        return formation_radius(self.eps_d, self.max_branch())

    def has_target(self, now: float) -> bool:
        """Whether a member holds a ROTATION target fresher than the timeout."""
        return (
            self._tgt is not None
            and self.protocol.role == "DUAV"
            and self.protocol.parent == self._rot_parent
            and now - self._rot_time <= self.mc.formation_timeout
        )

    def estimate(self) -> tuple[np.ndarray, np.ndarray | None, float] | None:
        """The node's estimate of the intruder it acts on (the mUAV with one intruder)."""
        if self.assign is None:
            return self.node.muav_estimate()
        return self.assign.estimate()

    def restart_chase(self, now: float) -> None:
        """A CH's new intruder: an escort of the old one ends, the chase starts again."""
        if self.phase == ESCORT:
            self._set_phase(CHASE, now, self.node.position)

    def _set_phase(self, new: str, now: float, muav: np.ndarray) -> None:
        old = self.phase
        if new == old:
            return
        if old == CHASE and new == ESCORT:
            self.chase_to_escort += 1
            self.escort_dir = nearest_face_normal(muav, self.zone)
        elif old == ESCORT:
            self.escort_to_chase += 1
            self.escort_dir = None
        self.phase = new
        detail: dict[str, Any] = {"phase": new, "from": old}
        if self.escort_dir is not None:
            detail["escort_dir"] = self.escort_dir.tolist()
        self.node.event("phase", **detail)

    # ------------------------------------------------------------------ forces
    #: True: :meth:`forces` computes the arithmetic of all nodes' plans together
    #: (:func:`~duavnet.protocols.steering.steer_rows`); False: every node's
    #: :meth:`force` in turn, the plain per-dUAV reference path (same floats).
    batched: ClassVar[bool] = True

    def force(self, now: float) -> np.ndarray:
        """Weighted force of this dUAV for the next step, by role (u/tick)."""
        return steer(self.plan(now), self.node.position, self.vmax)

    def plan(self, now: float) -> Plan:
        """This step's steering rule and its inputs, by role (:mod:`duavnet.protocols.steering`).

        Everything a step changes in the mission's state (role, phase,
        formation target, the CH's decisions and events) happens here; the
        plan's arithmetic has no side effect.
        """
        role = self.protocol.role
        if role != self._role:  # == self._sync_role(), which acts on a change only
            self._sync_role()
        if role == "CH":
            return self._ch_plan(now)
        if self._k is not None or self.escort_dir is not None:  # == _forget_ch_state's test
            self._forget_ch_state(now)
        if role == "DUAV":
            if self.has_target(now):  # a member on its formation target
                return (MOVE, self._tgt)
            return self._member_plan(now)
        self.phase = CLUSTER
        self._tgt = None
        return self._flock_plan()

    @classmethod
    def forces(cls, missions: list[MissionBehaviour], now: float, out: np.ndarray) -> None:
        """:meth:`force` of every mission: the plans node by node, their arithmetic together.

        The plans are made in list order, as the loop of :meth:`force` calls
        would make them (every side effect in the same order); then one
        numpy pass per steering rule computes all the forces, the same floats
        as :meth:`force` (:func:`~duavnet.protocols.steering.steer_rows`). A
        subclass that overrides :meth:`force`, or ``batched = False``, gets the
        plain loop.
        """
        if not cls.batched or cls.force is not PaperMission.force:
            super().forces(missions, now, out)
            return
        plans = [m.plan(now) for m in missions]  # type: ignore[attr-defined]
        steer_rows([m.node.id for m in missions], plans,
                   missions[0].node.sim.kin.pos,  # type: ignore[attr-defined]
                   [m.vmax for m in missions], out)  # type: ignore[attr-defined]

    def _sync_role(self) -> str:
        """The current role; a changed role starts from scratch.

        A former CH's own phase decision or a former member's formation data
        say nothing about the new position, so phase and target are reset.
        """
        role = self.protocol.role
        if role != self._role:
            self._role = role
            self.phase = CLUSTER
            self._tgt = None
            self._rot_time = -math.inf
        return role

    def _forget_ch_state(self, now: float) -> None:
        """Leave the CH role: drop the decision state (counts stay)."""
        if self._k is not None or self.escort_dir is not None:
            self._k = None
            self._v = None
            self._slots.clear()
            self.escort_dir = None

    def _ch_plan(self, now: float) -> Plan:
        node = self.node
        x = node.position
        self._tgt = None
        if not self.protocol.branches and not self.mc.clusterless_chase:
            # clusterless (SPEC 13): no part in chase or escort, keep looking for a cluster
            if self.phase != CLUSTER:
                self._set_phase(CLUSTER, now, x)
            return self._flock_plan()
        est = self.estimate()
        if est is None:  # sensed monitoring and no sighting known yet: search
            if self.guard is None:
                return HOVER_PLAN  # mission.search = "hover"
            return (MOVE, self.guard)
        m, prev, gap = est
        if self.phase == CLUSTER:
            self.phase = CHASE
        d = _distance(m, x)
        r_f = self.radius()
        if math.isnan(r_f):
            self._set_phase(CHASE, now, m)  # no branches: chase alone
        elif self.phase == CHASE and d < r_f:
            self._set_phase(ESCORT, now, m)
        elif self.phase == ESCORT and d > 2.0 * r_f:
            self._set_phase(CHASE, now, m)
        if self.phase == ESCORT and self.escort_dir is not None:
            return (MOVE, self._escort_goal_floats(x, m))  # == escort_goal(x, m), as floats
        # == predict(...), as floats where it computes them so (the same floats)
        predicted = (predict_plan(m, prev, gap, self.mc.prediction_factor) if self.mc.prediction
                     else m)
        return (CHASE_PLAN, m, predicted, self.mc.w0, self.mc.w1)

    def escort_goal(self, x: np.ndarray, m: np.ndarray) -> np.ndarray:
        """Where an escorting CH steers: the push point, or a detour waypoint.

        The push point is ``m - e * s * eps_m``. A CH that is not yet behind the
        mUAV (its bearing from the mUAV more than ``DETOUR_ANGLE`` away from
        ``-e``) and closer than ``detour_radius`` would push the mUAV the wrong
        way on the straight path; with ``mission.escort_detour`` it instead
        heads for the point at ``detour_radius`` from the mUAV that is
        ``DETOUR_ANGLE`` further round towards ``-e`` (it orbits to the back).
        """
        return np.array(self._escort_goal_floats(x, m))

    def _escort_goal_floats(self, x: np.ndarray, m: np.ndarray) -> tuple[float, float, float]:
        """:meth:`escort_goal` as three floats (a plan's target: no array), the same floats."""
        # == the 3-vector array formulas (goal = m - e * (push eps_m); r_hat = (x - m) / |x - m|;
        # cos_b = dot3(r_hat, -e); tangent = unit(-e - r_hat cos_b); way = r_hat cos(D) +
        # tangent sin(D); m + way * radius) elementwise in plain floats, bit for bit
        e0, e1, e2 = self.escort_dir.tolist()  # type: ignore[union-attr]
        m0, m1, m2 = m.tolist()
        s = self.mc.escort_push * self.eps_m
        goal = (m0 - e0 * s, m1 - e1 * s, m2 - e2 * s)
        if not self.mc.escort_detour:
            return goal
        x0, x1, x2 = x.tolist()
        r0, r1, r2 = x0 - m0, x1 - m1, x2 - m2
        dist = math.sqrt((r0 * r0 + r1 * r1) + r2 * r2)
        radius = self.detour_radius
        if dist < 1e-9 or dist > radius * 1.5:
            return goal
        h0, h1, h2 = r0 / dist, r1 / dist, r2 / dist
        b0, b1, b2 = -e0, -e1, -e2
        cos_b = (h0 * b0 + h1 * b1) + h2 * b2
        if cos_b >= math.cos(DETOUR_ANGLE):
            return goal
        t0, t1, t2 = b0 - h0 * cos_b, b1 - h1 * cos_b, b2 - h2 * cos_b
        tn = math.sqrt((t0 * t0 + t1 * t1) + t2 * t2)
        if tn < 1e-9:  # exactly in front: go round on any side
            t0, t1, t2 = reference_perpendicular(np.array([h0, h1, h2])).tolist()
        else:
            t0, t1, t2 = t0 / tn, t1 / tn, t2 / tn
        cd, sd = math.cos(DETOUR_ANGLE), math.sin(DETOUR_ANGLE)
        return (m0 + (h0 * cd + t0 * sd) * radius, m1 + (h1 * cd + t1 * sd) * radius,
                m2 + (h2 * cd + t2 * sd) * radius)

    def _member_plan(self, now: float) -> Plan:
        """A member's plan without a fresh formation target: follow its parent, or flock."""
        self._tgt = None
        nbrs = self.node.neighbors()
        parent = self.protocol.parent
        if parent is not None and parent in nbrs:
            return (FOLLOW, nbrs[parent].pos, self.eps_d)
        return self._flock_plan()

    def _flock_plan(self) -> Plan:
        """Algorithm 1: move to the mean position of N; search or hover when N is empty.

        With N empty and ``mission.standoff > 0`` it flies to the point at that
        distance from the mUAV on its own side (the chasing clusters are
        around the mUAV); it hovers without a sighting or with ``standoff = 0``.
        """
        nbrs = self.node.neighbors()
        if not nbrs:
            standoff = self.mc.standoff
            est = self.estimate() if standoff > 0.0 else None
            if est is None:
                return HOVER_PLAN
            x = self.node.position
            m = est[0]
            away = x - m
            n = norm3(away)
            if n < TINY:
                return HOVER_PLAN
            return (MOVE, m + away * (standoff / n))
        beacons = nbrs.values()
        if next(iter(beacons)).raw is not None:  # a large swarm's: they carry their bytes
            return (FLOCK, BeaconPositions(list(beacons)))  # == [b.pos for b in beacons]
        return (FLOCK, [b.pos for b in beacons])

    # ------------------------------------------------------------------ ROTATION
    def process(self):  # noqa: ANN201 - SimPy generator
        """The CH's ROTATION loop, every ``mission.formation_interval`` (SimPy process).

        The first update is half an interval in, so ROTATIONs fall between
        mobility steps at the default ``dt = formation_interval = 1``.
        """
        env = self.node.env
        interval = self.mc.formation_interval
        if self.assign is not None:
            self.assign.start()
        yield env.timeout(0.5 * interval)
        while self.node.alive:
            self._rotation_step(env.now)
            yield env.timeout(interval)

    def start_callbacks(self) -> None:
        """Start the loop of :meth:`process` as timed callbacks (no SimPy process).

        Same wake-up times and order as the generators. When it is provably
        equivalent, the loops of all nodes share one event per interval that
        wakes them in start order (see :class:`_RotationClock`); otherwise each
        node has its own chain of callbacks. Needs the run's
        :class:`~duavnet.simulation.CountingEnvironment`.
        """
        env = self.node.env
        interval = self._interval
        if self.assign is not None:
            self.assign.start()
        if self._can_share_clock():
            key = ("rotation_clock", interval)
            clock = env.shared.get(key)
            if clock is None or clock.started_at != env.now:
                clock = env.shared[key] = _RotationClock(env, interval)
            clock.members.append(self)
            return
        env.call_later(0.5 * interval, self._rotation_tick)

    def _can_share_clock(self) -> bool:
        """Whether one shared event can replace the per-node wake-ups exactly.

        The wake-ups of all nodes at one time are consecutive events unless
        something scheduled while they run lands exactly on the next wake-up
        time. While they run only :meth:`send_rotation` schedules (the
        ROTATION deliveries), so a constant latency clearly shorter than the
        interval, and an unmodified wake-up, make the shared clock exact.
        """
        from duavnet.channels.latency import DistanceLatency, FixedLatency

        cls = type(self)
        if (cls._rotation_tick is not PaperMission._rotation_tick
                or cls._rotation_step is not PaperMission._rotation_step
                or cls.send_rotation is not PaperMission.send_rotation
                or cls.process is not PaperMission.process):
            return False
        env = self.node.env
        sim = getattr(self.node, "sim", None)
        if sim is None or not hasattr(env, "shared"):
            return False
        lat = sim.network.channel.latency
        if not (type(lat) is FixedLatency or (type(lat) is DistanceLatency and lat.constant)):
            return False
        delay = float(self.node.cfg.channel.latency)
        return 0.0 <= delay < self._interval * (1.0 - 1e-6)

    def _rotation_step(self, now: float) -> None:
        proto = self.protocol
        if proto.role == "CH" and proto.branches:
            self.send_rotation(now)

    def _rotation_tick(self, _event: object) -> None:
        if not self.node.alive:
            return
        self._rotation_step(self.node.env.now)
        self.node.env.call_later(self._interval, self._rotation_tick)

    def _branch_slots(self) -> dict[int, int]:
        """Stable slot (meridian index) of every branch root; new roots take a free slot."""
        roots = self.protocol.branches
        if self._slots.keys() == roots.keys():
            return self._slots  # unchanged roots keep their slots
        for r in [r for r in self._slots if r not in roots]:
            del self._slots[r]
        for r in sorted(roots):
            if r not in self._slots:
                used = set(self._slots.values())
                free = [s for s in range(max(self.n_branches, len(roots))) if s not in used]
                self._slots[r] = free[0]
        return self._slots

    def axis(self, x: np.ndarray, muav: np.ndarray) -> np.ndarray:
        """The formation axis k = unit(mUAV - CH) (kept when the two coincide).

        The plain array form of what :meth:`send_rotation` computes in floats
        (:meth:`_axis_floats`).
        """
        d = muav - x
        n = norm3(d)
        if n < TINY:  # unit() would give the zero vector
            return np.array(self._k) if self._k is not None else np.array([0.0, 1.0, 0.0])
        d /= n  # == unit(muav - x)
        return d

    def _axis_floats(self, x: list[float], muav: list[float]) -> tuple[float, float, float]:
        """:meth:`axis` of two positions given as floats, as floats: the same IEEE operations."""
        d0, d1, d2 = muav[0] - x[0], muav[1] - x[1], muav[2] - x[2]
        n = _sqrt((d0 * d0 + d1 * d1) + d2 * d2)  # == norm3(d)
        if n < TINY:
            return tuple(self._k) if self._k is not None else (0.0, 1.0, 0.0)
        return (d0 / n, d1 / n, d2 / n)

    def send_rotation(self, now: float) -> None:
        """Send one ROTATION to the root of every branch (CH only).

        The frame (axis ``k``, pole, radius) is computed once, in plain floats:
        the IEEE operations of the array expressions in the comments, in the
        same order.
        """
        node = self.node
        est = self.estimate()
        if est is None:  # no sighting known: no axis, no ROTATION
            return
        x = node.position.tolist()
        m = est[0]
        m = m.tolist() if type(m) is np.ndarray else np.asarray(m, dtype=float).tolist()
        escort = self.phase == ESCORT and self.escort_dir is not None
        if escort and self.mc.escort_axis == "escort":
            k = tuple(self.escort_dir.tolist())  # == escort_dir.copy()
        else:
            k = self._axis_floats(x, m)  # == axis(x, m)
        if self._v is None or self._k is None:
            v = tuple(reference_perpendicular(np.array(k)).tolist())
        else:
            v = transport_floats(self._v, self._k, k)  # == transport(...) as floats
        self._k, self._v = k, v
        max_len = self.max_branch()
        r_f = formation_radius(self.eps_d, max_len)
        if escort and self.mc.escort_formation == "enclose":
            # the cap around the mUAV: pole at the CH's push point, open toward e
            r_f = self.mc.escort_radius
            s = self.mc.escort_push * self.eps_m
            pole = (m[0] - k[0] * s, m[1] - k[1] * s, m[2] - k[2] * s)  # == m - k * s
        else:
            pole = tuple(x)
        beta = self.mc.beta_escort if self.phase == ESCORT else self.mc.beta
        self._send_frame(now, k, v, float(r_f), pole, beta / max_len)

    def _send_frame(self, now: float, k: tuple[float, float, float],
                    v: tuple[float, float, float], r_f: float,
                    pole: tuple[float, float, float], frac: float) -> None:
        """Send the ROTATION of frame ``(k, v, r_f, pole)`` to every branch root."""
        node = self.node
        n_slots = max(self.n_branches, len(self.protocol.branches))
        # the cap's centre, computed once for every member (derived, not sent: no bytes)
        centre = cap_centre(pole, k, r_f)
        phase, ch = self.phase, node.id
        for root, slot in self._branch_slots().items():
            v_i = rodrigues_floats(v, k, 2.0 * math.pi * slot / n_slots)
            node.send_data(root, "ROTATION", {"frac": frac, "k": k, "v": v_i, "r_f": r_f,
                                              "ch_pos": pole, "phase": phase, "time": now,
                                              "ch": ch, "centre": centre})  # == node.send(**it)

    def on_message(self, msg: Message) -> None:
        """ROTATION from the parent: compute own target, then forward to the child."""
        if msg.kind != "ROTATION":
            if self.assign is not None:  # CLAIM, CLAIM_FWD
                self.assign.on_message(msg)
            return
        proto = self.protocol
        role = self._role if proto.role == self._role else self._sync_role()
        parent = proto.parent
        if role != "DUAV" or msg.src != parent:
            return  # stale: not (or no longer) on this chain
        d = msg.data
        self._rot = d
        self._rot_time = self.node.env.now
        self._rot_parent = parent
        self.phase = d["phase"]
        centre = d.get("centre")
        if centre is None:  # a ROTATION made by hand (tests): the frame alone
            self._tgt = tuple(member_target(d["ch_pos"], d["k"], d["v"], d["r_f"],
                                            d["frac"] * proto.w_b).tolist())
        else:  # == member_target(...) of the same frame, bit for bit
            self._tgt = cap_target_floats(centre, d["k"], d["v"], d["r_f"],
                                          d["frac"] * proto.w_b)
        child = proto.child
        if child is not None:
            self.node.forward(child, msg)


class _RotationClock:
    """One event per formation interval that wakes every node's ROTATION loop.

    Members are woken in the order they started, as their separate wake-up
    events would have been processed; a member whose node is dead at its
    wake-up leaves the clock, as its own loop would have ended.
    """

    def __init__(self, env: Any, interval: float) -> None:
        self.env = env
        self.interval = interval
        self.started_at = env.now
        self.members: list[PaperMission] = []
        env.call_later(0.5 * interval, self.tick)

    def tick(self, _event: object) -> None:
        """Wake every live member, then schedule the next wake-up."""
        now = self.env.now
        awake = []
        for mi in self.members:
            if mi.node.alive:
                proto = mi.protocol  # == mi._rotation_step(now) (not overridden: _can_share_clock)
                if proto.role == "CH" and proto.branches:
                    mi.send_rotation(now)
                awake.append(mi)
        self.members = awake
        if awake:
            self.env.call_later(self.interval, self.tick)
