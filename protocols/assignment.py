"""Assignment of clusters to intruders (``muav.count > 1``).

With several intruders every cluster must decide which one it chases. The
paper's rule (chase *the* mUAV) would send every cluster to the nearest one.

**Decentralised** (``mission.assignment = "decentralised"``, the default):
every ``mission.assign_interval`` a CH of a cluster computes its cost for each
intruder still in the mission (its distance to the intruder's latest monitor
sample, u) and chooses with :func:`choose` from the CLAIMs it has heard; it
then broadcasts a CLAIM ``(CH id, intruder, cost, sequence number, hops left)``.
Every dUAV that hears a CLAIM with hops left, and has not relayed that CH's
claim of that sequence number or a later one, relays it once as CLAIM_FWD
(hops left minus one), so a claim reaches the nodes within
``mission.assign_hops`` hops: the neighbouring clusters' CHs. Both messages go
through the lossy channel like every other. A heard claim is forgotten after
``mission.assign_timeout`` (a killed or demoted CH stops claiming, so its
intruder is freed that long after), and replaced by the same CH's newer one.

:func:`choose` is the greedy rule: an intruder is *taken* against CH ``a`` by
a claim of CH ``b`` when ``(cost_b, b) < (cost_a, a)`` (nearer, ties to the
lower id). ``a`` chooses its cheapest intruder not taken against it; if every
intruder is taken (more clusters than intruders) it helps at its cheapest one.
With every claim heard this settles on the greedy matching: the globally
nearest CH-intruder pair first, then the nearest among the rest, ..., so no
two clusters share an intruder while one is free and there are enough clusters.
A CH keeps its current intruder unless another free one is cheaper by more than
:data:`SWITCH_MARGIN` (relative), so that two nearly equal costs do not make it
flap between two intruders; an escorting CH keeps it unless it is taken against
it (an escort is the mission's progress, a switch starts a chase again).

**Centralised** (``"centralised"``, the baseline): every ``assign_interval``
an out-of-band coordinator who knows every CH's position and every monitor
sample solves the assignment with the Hungarian method
(:func:`central_assignment`, :func:`scipy.optimize.linear_sum_assignment`):
one CH per intruder minimising the total distance, then the remaining CHs in
further rounds. It sends no message.

A CH that has no intruder yet (new, or its intruder left the zone) chooses at
once with :func:`choose` from what it has heard (the centralised one too, until
the next round).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from duavnet.formation import norm3

if TYPE_CHECKING:
    from duavnet.messages import Message
    from duavnet.protocols.mission import PaperMission
    from duavnet.simulation import Simulation

#: The CH's announcement of its intruder.
CLAIM = "CLAIM"
#: A relayed CLAIM.
CLAIM_FWD = "CLAIM_FWD"
#: Message kinds of the decentralised assignment.
KINDS = frozenset({CLAIM, CLAIM_FWD})
#: A CH moves from its free current intruder to a cheaper free one only when
#: that one is cheaper by more than this fraction (hysteresis against flapping).
SWITCH_MARGIN = 0.1


class Claim(NamedTuple):
    """A claim a node has heard.

    Attributes:
        ch: The claiming CH.
        intruder: The intruder it chose.
        cost: Its cost for that intruder at sending time (u).
        seq: Its sequence number.
        heard_at: Reception time (tick).
    """

    ch: int
    intruder: int
    cost: float
    seq: int
    heard_at: float


def taken(me: int, costs: Mapping[int, float], claims: Iterable[Claim]) -> set[int]:
    """The intruders taken against CH ``me``: claimed by a CH with a lower ``(cost, id)``.

    Args:
        me: The deciding CH.
        costs: Its cost of every intruder in the mission (u).
        claims: The claims it knows (its own is ignored).

    Returns:
        The taken intruders.
    """
    out = set()
    for c in claims:
        if c.ch != me and c.intruder in costs and (c.cost, c.ch) < (costs[c.intruder], me):
            out.add(c.intruder)
    return out


def choose(me: int, costs: Mapping[int, float], claims: Iterable[Claim],
           current: int | None = None, margin: float = SWITCH_MARGIN) -> int | None:
    """The intruder CH ``me`` chooses (the greedy rule with hysteresis).

    Args:
        me: The deciding CH.
        costs: Its cost of every intruder in the mission (u); empty: none left.
        claims: The claims it knows.
        current: Its current intruder, or None.
        margin: Relative cost advantage a free intruder needs to replace a free
            current one.

    Returns:
        The chosen intruder, or None when ``costs`` is empty.
    """
    if not costs:
        return None
    gone = taken(me, costs, claims)
    pool = [j for j in costs if j not in gone] or list(costs)
    best = min(pool, key=lambda j: (costs[j], j))
    if current is not None and current in pool and current != best \
            and costs[current] <= costs[best] * (1.0 + margin):
        return current
    return best


def central_assignment(cost: np.ndarray) -> list[int]:
    """The centralised baseline: the intruder of every CH.

    Rounds of :func:`scipy.optimize.linear_sum_assignment`: the first gives
    each intruder at most one CH (the least total cost), the next the CHs left
    over, and so on, until every CH has one.

    Args:
        cost: ``cost[c, j]``, CH ``c`` to intruder ``j`` (u), shape ``(C, J)``, ``J >= 1``.

    Returns:
        The intruder (column) of every CH (row).
    """
    from scipy.optimize import linear_sum_assignment

    rows, cols = cost.shape
    out = [-1] * rows
    left = list(range(rows))
    while left:
        r, c = linear_sum_assignment(cost[left])
        for ri, ci in zip(r.tolist(), c.tolist(), strict=True):
            out[left[ri]] = ci
        left = [i for i in left if out[i] < 0]
    return out


class Assigner:
    """The assignment state and messages of one dUAV (``muav.count > 1``).

    Args:
        mission: The node's mission behaviour, whose ``intruder`` it sets.

    Attributes:
        claims: The latest claim heard from each CH, by CH id.
        changes: Times this node, as a CH, changed its intruder.
    """

    def __init__(self, mission: PaperMission) -> None:
        self.mission = mission
        node = self.node = mission.node
        mc = node.cfg.mission
        self.central = mc.assignment == "centralised"
        self.interval = mc.assign_interval
        self.hops = mc.assign_hops
        self.timeout = mc.assign_timeout
        self.clusterless_chase = mc.clusterless_chase
        self.world = node.sim.intruders  # type: ignore[attr-defined]
        self.claims: dict[int, Claim] = {}
        self._relayed: dict[int, int] = {}
        self._seq = 0
        self.changes = 0
        #: Whether ``mission.intruder`` is a CH's choice (False: not chosen yet).
        self.chosen = False

    # ------------------------------------------------------------------ knowledge
    def costs(self) -> dict[int, float]:
        """Distance (u) from this node to the latest sample of every intruder in the mission."""
        x = self.node.position
        out = {}
        for j, mon in enumerate(self.world.monitors):
            if not mon.gone:
                out[j] = norm3(mon.estimate()[0] - x)
        return out

    def fresh_claims(self, now: float) -> list[Claim]:
        """The heard claims younger than ``mission.assign_timeout`` (older ones are dropped)."""
        old = [ch for ch, c in self.claims.items() if now - c.heard_at > self.timeout]
        for ch in old:
            del self.claims[ch]
        return list(self.claims.values())

    def leads(self) -> bool:
        """Whether this node decides for a cluster (a CH with branches, or clusterless chasing)."""
        p = self.mission.protocol
        return p.role == "CH" and (bool(p.branches) or self.clusterless_chase)

    def estimate(self) -> tuple[np.ndarray, np.ndarray | None, float] | None:
        """The monitor estimate of the intruder this node acts on, or None (none left).

        A leading CH acts on its chosen intruder (choosing now if it has none or
        it left the zone); any other node on the nearest intruder in the mission.
        """
        mi = self.mission
        mons = self.world.monitors
        if self.leads():
            if not self.chosen or mons[mi.intruder].gone:
                self.set_intruder(self.decide(self.node.now))
        else:
            self.chosen = False
            costs = self.costs()
            if costs:
                mi.intruder = min(costs, key=lambda j: (costs[j], j))
        if mons[mi.intruder].gone:
            return None
        return mons[mi.intruder].estimate()

    def decide(self, now: float) -> int | None:
        """What :func:`choose` gives from this node's costs and fresh claims."""
        cur = self.mission.intruder if self.chosen else None
        # an escort is kept unless the intruder is taken against this CH
        margin = math.inf if self.mission.phase == "escort" else SWITCH_MARGIN
        return choose(self.node.id, self.costs(), self.fresh_claims(now), cur, margin)

    def set_intruder(self, j: int | None) -> None:
        """Act on intruder ``j`` as this cluster's CH; a change restarts the chase."""
        if j is None:
            return
        mi = self.mission
        if self.chosen and j == mi.intruder:
            return
        if self.chosen:
            self.changes += 1
        old_chosen = self.chosen
        mi.intruder = j
        self.chosen = True
        if old_chosen and mi.phase == "escort":
            mi.restart_chase(self.node.now)
        self.node.event("assign", intruder=j)

    # ------------------------------------------------------------------ messages
    def start(self) -> None:
        """Start the CLAIM loop (decentralised), at a node-dependent phase without randomness.

        The phase ``frac(id * 0.618...) * interval`` (the golden ratio) spreads the
        CHs' claims over the interval without drawing from any random stream.
        """
        if self.central:
            return
        env = self.node.env
        phase = (self.node.id * 0.6180339887498949) % 1.0 * self.interval
        call_later = getattr(env, "call_later", None)
        if call_later is not None:
            call_later(phase, self._tick)
        else:  # a plain simpy.Environment
            def loop():  # noqa: ANN202 - SimPy generator
                yield env.timeout(phase)
                while self.node.alive:
                    self.step(env.now)
                    yield env.timeout(self.interval)

            env.process(loop())

    def _tick(self, _event: object) -> None:
        if not self.node.alive:
            return
        self.step(self.node.env.now)
        self.node.env.call_later(self.interval, self._tick)

    def step(self, now: float) -> None:
        """A leading CH decides and announces its intruder."""
        if not self.leads():
            self.chosen = False
            return
        self.set_intruder(self.decide(now))
        if not self.chosen or self.world.monitors[self.mission.intruder].gone:
            return
        self._seq += 1
        j = self.mission.intruder
        self.node.broadcast(CLAIM, ch=self.node.id, intruder=j, cost=self.costs()[j],
                            seq=self._seq, hops=self.hops - 1)

    def on_message(self, msg: Message) -> None:
        """Remember a heard claim; relay it once while it has hops left."""
        d = msg.data
        ch = d["ch"]
        me = self.node.id
        if ch == me:
            return
        seq = d["seq"]
        old = self.claims.get(ch)
        if old is None or seq > old.seq:
            self.claims[ch] = Claim(ch, d["intruder"], d["cost"], seq, self.node.now)
        if d["hops"] > 0 and self._relayed.get(ch, 0) < seq:
            self._relayed[ch] = seq
            self.node.broadcast(CLAIM_FWD, **{**d, "hops": d["hops"] - 1})


class CentralAssigner:
    """The centralised baseline's coordinator (out of band, no messages).

    Args:
        sim: The simulation.
    """

    def __init__(self, sim: Simulation) -> None:
        self.sim = sim
        self.interval = sim.cfg.mission.assign_interval

    def start(self) -> None:
        """Start the assignment rounds, the first half an interval in."""
        self.sim.env.call_later(0.5 * self.interval, self._tick)

    def _tick(self, _event: object) -> None:
        self.step()
        self.sim.env.call_later(self.interval, self._tick)

    def step(self) -> None:
        """Assign every leading CH to an intruder by :func:`central_assignment`."""
        world = self.sim.intruders
        active = [j for j, m in enumerate(world.monitors) if not m.gone]
        leaders: list[Any] = []
        for node in self.sim.nodes:
            a = getattr(node.mission, "assign", None)
            if node.alive and a is not None and a.leads():
                leaders.append(a)
        if not active or not leaders:
            return
        pos = np.array([a.node.position for a in leaders])
        samples = np.array([world.monitors[j].estimate()[0] for j in active])
        diff = pos[:, None, :] - samples[None, :, :]
        cost = np.sqrt((diff * diff).sum(axis=2))
        for a, col in zip(leaders, central_assignment(cost), strict=True):
            a.set_intruder(active[col])


def assigned_counts(missions: Iterable[Any], active: Iterable[int]) -> dict[int, int]:
    """How many leading CHs act on each active intruder (for tests and observers)."""
    out = dict.fromkeys(active, 0)
    for mi in missions:
        a = getattr(mi, "assign", None)
        if a is not None and a.node.alive and a.leads() and a.chosen and mi.intruder in out:
            out[mi.intruder] += 1
    return out

