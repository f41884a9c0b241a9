"""Clusters as they really are: structure, invariants (SPEC 7) and the cluster metrics.

The pure functions here read only the protocols' public state
(:class:`NodeState`) and compute what the protocol itself cannot know: the
true tree, its clusters, the true branch lengths, and every violation of the
SPEC 7 invariants. :class:`ClusterObserver` applies them during a run (only
when some protocol state changed) and contributes the cluster fields of the
run record.

Definitions used throughout (also in ``docs/model.md``, "Metrics"):

- A *tree link* ``c -> p`` exists when both are alive, ``c.parent == p`` and
  ``p`` lists ``c`` as a child (a CH: as a branch root). One-sided pointers
  are not links.
- A node *is in the cluster of* CH ``h`` when following tree links up from it
  reaches ``h`` (``h`` itself included). Nodes whose links end elsewhere, or
  loop, are in no cluster.
- A *cluster* is a CH with at least one member besides itself (two or more
  dUAVs). *Clusterless*: an alive dUAV in no cluster of two or more.
- The *true length* of a branch is the number of nodes on the longest downward
  path of tree links from its root (the root counts 1); for a chain, its size.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from itertools import compress
from operator import ne
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from duavnet.cluster_tally import ClusterTally, linked_heights
from duavnet.observers import Observer

if TYPE_CHECKING:
    from duavnet.simulation import Simulation


class NodeState(NamedTuple):
    """The public clustering state of one dUAV.

    Attributes:
        id: Node id.
        alive: Whether it is alive.
        role: ``"UAV"``, ``"DUAV"`` or ``"CH"``.
        parent: Parent id or None.
        children: Ids it regards as children (a CH: its branch roots).
        branches: CH only: branch root -> recorded length.
        w_b: Depth on the branch.
        w_k: KHOPCA weight.
        cluster: CH id it believes it belongs to, or -1.
        accept: Whether it accepts a child.
    """

    id: int
    alive: bool
    role: str
    parent: int | None
    children: tuple[int, ...]
    branches: Mapping[int, int]
    w_b: int
    w_k: int
    cluster: int
    accept: bool


def state_of(node_id: int, alive: bool, proto: Any) -> NodeState:
    """Read one protocol instance's public state.

    Args:
        node_id: The node's id.
        alive: Whether the node is alive.
        proto: A :class:`duavnet.protocols.base.ClusteringProtocol`.

    Returns:
        Its :class:`NodeState`. ``children`` comes from the protocol's
        ``children`` attribute if it has one, else from ``branches`` (CH) or
        ``child``.
    """
    kids = getattr(proto, "children", None)
    if kids is None:
        if proto.role == "CH":
            kids = tuple(proto.branches)
        else:
            kids = () if proto.child is None else (proto.child,)
    return NodeState(node_id, bool(alive), proto.role, proto.parent, tuple(kids),
                     dict(proto.branches), int(proto.w_b), int(proto.w_k), int(proto.cluster),
                     bool(proto.accept))


def node_states(sim: Simulation) -> list[NodeState]:
    """Public clustering state of every dUAV of a simulation, indexed by id."""
    return [state_of(node.id, node.alive, node.protocol) for node in sim.nodes]


@dataclass
class Structure:
    """The true cluster structure derived from the public states.

    Attributes:
        links: Tree links, child -> parent.
        kids: Parent -> its linked children (sorted).
        head: Node -> the CH of its cluster, for every node in a cluster
            (CHs map to themselves).
        members: CH -> sorted ids of its cluster (CH included), for every alive CH.
        true_branches: CH -> branch root -> true length, over linked roots.
        cyclic: Nodes whose parent pointers (followed through links) loop.
    """

    links: dict[int, int] = field(default_factory=dict)
    kids: dict[int, list[int]] = field(default_factory=dict)
    head: dict[int, int] = field(default_factory=dict)
    members: dict[int, list[int]] = field(default_factory=dict)
    true_branches: dict[int, dict[int, int]] = field(default_factory=dict)
    cyclic: set[int] = field(default_factory=set)


def structure(states: Sequence[NodeState]) -> Structure:
    """Compute tree links, clusters and true branch lengths (O(n)).

    Args:
        states: Node states indexed by id.

    Returns:
        The :class:`Structure`.
    """
    st = Structure()
    _find_links(states, st)
    resolved = _resolve_heads(states, st)
    for s in states:
        if s.alive and s.role == "CH":
            st.members[s.id] = []
    for x, h in resolved.items():
        if h >= 0:
            st.head[x] = h
            st.members[h].append(x)
    for v in st.members.values():
        v.sort()
    _true_branches(st)
    return st


def _find_links(states: Sequence[NodeState], st: Structure) -> None:
    """Fill ``st.links`` and ``st.kids`` (sorted) with the tree links of ``states``."""
    n = len(states)
    links, kids = st.links, st.kids
    for s in states:
        p = s.parent
        if p is not None and s.alive and 0 <= p < n:
            ps = states[p]
            if ps.alive and s.id in ps.children:
                links[s.id] = p
                if p in kids:
                    kids[p].append(s.id)
                else:
                    kids[p] = [s.id]
    for v in kids.values():
        v.sort()


def _resolve_heads(states: Sequence[NodeState], st: Structure) -> dict[int, int]:
    """Node -> the CH its links lead up to, or -1 (no cluster), for every alive node.

    Walks up the links, memoised; a walk that revisits a node loops, and the
    loop's nodes go into ``st.cyclic``. Keys in the order they are resolved.
    """
    resolved: dict[int, int] = {}
    links = st.links
    for s in states:
        if not s.alive or s.id in resolved:
            continue
        path: list[int] = []
        on_path: set[int] = set()
        x = s.id
        while True:
            if x in resolved:
                result = resolved[x]
                break
            if x in on_path:
                st.cyclic.update(path[path.index(x):])
                result = -1
                break
            path.append(x)
            on_path.add(x)
            up = links.get(x)
            if up is None:
                xs = states[x]
                result = x if xs.role == "CH" and xs.parent is None else -1
                break
            x = up
        for y in path:
            resolved[y] = result
    return resolved


def _true_branches(st: Structure) -> None:
    """Fill ``st.true_branches`` from the links of the CHs in ``st.members``.

    True heights: 1 + the highest linked child (0 without one). A CH's linked
    subtree is a tree (a node has one parent link, and a node below a CH
    reaches it), so its nodes in breadth-first order, reversed, come after
    all their children.
    """
    kids = st.kids
    for h in st.members:
        roots = kids.get(h, ())
        _, height = linked_heights(kids, roots)
        st.true_branches[h] = {r: height[r] for r in roots}


@dataclass(frozen=True)
class Summary:
    """Cluster metrics of one instant.

    Attributes:
        n_clusters: Clusters of two or more dUAVs.
        clusterless: Alive dUAVs in no cluster of two or more.
        largest: Size of the largest cluster (1 if only singletons, 0 if none alive).
        balance_violated: Some CH's true branch lengths differ by more than 1.
        max_branch_len: Longest true branch of any CH (0 if none).
        cluster_mask: Bit mask of the dUAVs in clusters of two or more.
        main_mask: Bit mask of the largest cluster's members if it is the only
            cluster of two or more, else 0.
        alive_mask: Bit mask of the alive dUAVs.
        n_ch: Alive CHs (with or without members).
    """

    n_clusters: int
    clusterless: int
    largest: int
    balance_violated: bool
    max_branch_len: int
    cluster_mask: int
    main_mask: int
    alive_mask: int
    n_ch: int


def summarize(states: Sequence[NodeState], st: Structure | None = None) -> Summary:
    """Cluster metrics of one instant.

    Args:
        states: Node states indexed by id.
        st: Their structure, if already computed.

    Returns:
        The :class:`Summary`.
    """
    if st is None:
        st = structure(states)
    alive_mask = 0
    n_alive = 0
    for s in states:
        if s.alive:
            alive_mask |= 1 << s.id
            n_alive += 1
    big = [m for m in st.members.values() if len(m) >= 2]
    cluster_mask = 0
    for m in big:
        for x in m:
            cluster_mask |= 1 << x
    main_mask = 0
    if len(big) == 1:
        main_mask = cluster_mask
    violated = False
    longest = 0
    for lengths in st.true_branches.values():
        if lengths:
            lo, hi = min(lengths.values()), max(lengths.values())
            longest = max(longest, hi)
            if hi - lo > 1:
                violated = True
    largest = max((len(m) for m in st.members.values()), default=0)
    if largest == 0 and n_alive:
        largest = 1
    in_big = sum(len(m) for m in big)
    return Summary(len(big), n_alive - in_big, largest, violated, longest, cluster_mask,
                   main_mask, alive_mask, len(st.members))


class StateCache:
    """The public state of every dUAV, re-read only where it may have changed.

    One reason: between two mobility steps few of the N protocols change, and
    reading a state (:func:`state_of`) builds a tuple and copies a dict. A
    node's state is read again when its protocol's ``state_version`` (bumped on
    every change of the public state, and at death) or its liveness differs
    from the last read; the list is then what :func:`node_states` returns.
    After each :meth:`read`, :attr:`replaced` holds the states it replaced (id
    order).

    Args:
        nodes: The simulation's nodes, by id.
    """

    __slots__ = ("nodes", "protos", "keys", "versions", "n_alive", "states", "replaced")

    def __init__(self, nodes: Sequence[Any]) -> None:
        self.nodes = nodes
        self.protos = [node.protocol for node in nodes]
        self.keys: list[tuple[int, bool] | None] = [None] * len(nodes)
        self.versions: list[int] = []
        self.n_alive: int | None = None
        self.states: list[NodeState] = []
        self.replaced: list[NodeState] = []

    def read(self, n_alive: int | None = None) -> list[NodeState]:
        """Every node's :class:`NodeState` now, indexed by id (do not modify the list).

        Args:
            n_alive: The number of live nodes now, if the caller knows it: while
                it stays the same, only the nodes whose ``state_version`` moved
                are looked at (versions only grow; a death bumps it). None:
                every node's version and liveness is compared.
        """
        states = self.states
        replaced: list[NodeState] = []
        self.replaced = replaced
        versions = [p.state_version for p in self.protos]
        if not states:
            states.extend(node_states_of(self.nodes))
            self.keys = [(v, node.alive) for v, node in zip(versions, self.nodes, strict=True)]
            self.versions, self.n_alive = versions, n_alive
            return states
        if n_alive is None or n_alive != self.n_alive:
            look: Any = range(len(versions))
        elif versions == self.versions:
            return states
        else:
            # (compress over map(ne): the indices whose version moved, with no bytecode each)
            look = list(compress(range(len(versions)), map(ne, versions, self.versions)))
        self.versions, self.n_alive = versions, n_alive
        keys, nodes = self.keys, self.nodes
        for i in look:
            node = nodes[i]
            key = (versions[i], node.alive)
            if key != keys[i]:
                keys[i] = key
                replaced.append(states[i])
                states[i] = state_of(node.id, node.alive, node.protocol)
        return states


def same_shape(old: NodeState, new: NodeState) -> bool:
    """Whether two states of a node agree on every field :func:`summarize` depends on.

    :func:`structure` and :func:`summarize` read only ``id``, ``alive``,
    ``role``, ``parent`` and ``children`` (weights, depths, cluster ids,
    ``accept`` and the recorded branch lengths only matter to
    :func:`duavnet.cluster_invariants.check_invariants`).
    """
    return (old.alive == new.alive and old.role == new.role and old.parent == new.parent
            and old.children == new.children)


def node_states_of(nodes: Sequence[Any]) -> list[NodeState]:
    """:func:`node_states` of a list of nodes."""
    return [state_of(node.id, node.alive, node.protocol) for node in nodes]


class Segment(NamedTuple):
    """One entry of :attr:`ClusterObserver.history`: the summary in force from ``t`` on.

    Attributes:
        t: The step at which the summary was first observed (tick).
        summary: The cluster summary.
    """

    t: float
    summary: Summary


class ClusterObserver(Observer):
    """Cluster metrics of a run (recomputed only when some protocol state changed).

    Record fields (every run has all of them; NaN when undefined):

    - ``first_ch_time``: time of the first ``ch_elected`` event (tick); if the
      protocol records none, the first step at which a CH exists.
    - ``convergence_time``: the first observed step ``t`` from which, for at
      least ``sim.stable_window`` ticks, exactly one cluster of two or more
      exists and it holds every alive dUAV that is in a cluster of two or more
      at some observed step of the run ("every dUAV that will ever join").
      NaN if no such stretch exists (including runs that end too early and
      runs in which no cluster of two ever forms).
    - ``clusters_end`` / ``clusterless_end``: clusters of two or more, and alive
      dUAVs in none, at the end of the run.
    - ``clusters_at_escort`` / ``clusterless_at_escort``: the same at
      ``sim.escort_start`` (published by the mission), NaN without an escort.
    - ``largest_cluster_end``: dUAVs in the largest cluster at the end.
    - ``balance_violation_time``: total time during which some CH's true branch
      lengths differ by more than 1 (tick); ``balance_violations``: number of
      such episodes; ``restore_time_mean`` / ``restore_time_max``: duration of
      the episodes that ended before the run did (tick).
    - ``rebalance_events``: number of ``rebalance`` events (CH updates of
      Algorithm 5 that cut at least one branch).
    - ``max_branch_len``: longest true branch observed during the run.

    All state-based quantities are sampled after each mobility step, so their
    time resolution is ``sim.dt``.

    Args:
        sim: The simulation observed.
        versioned: Re-read a node's state only when its protocol's
            ``state_version`` moved; None: when every protocol has one. False
            re-reads every step (the plain path the fast one is tested against).
    """

    def __init__(self, sim: Simulation, versioned: bool | None = None) -> None:
        super().__init__(sim)
        self._protos = [node.protocol for node in sim.nodes]
        self._versioned = (all(hasattr(p, "state_version") for p in self._protos)
                           if versioned is None else bool(versioned))
        self._states = StateCache(sim.nodes)
        self._tally: ClusterTally | None = None
        self.first_ch_seen = math.nan
        #: The summaries observed, one :class:`Segment` per change, in time order.
        self.history: list[Segment] = []
        self.ever_mask = 0
        self.max_branch_len = 0
        self._viol_start: float | None = None
        self.episodes: list[tuple[float, float]] = []

    @property
    def first_ch_event(self) -> float:
        """Time of the first ``ch_elected`` event (NaN without one)."""
        return self.sim.event_tally.first.get("ch_elected", math.nan)

    @property
    def rebalance_events(self) -> int:
        """Number of ``rebalance`` events so far."""
        return self.sim.event_tally.counts.get("rebalance", 0)

    def observe(self, now: float) -> None:
        """Record the cluster summary if some protocol state changed since the last step."""
        if self._versioned:
            cache = self._states
            states = cache.read(int(np.count_nonzero(self.sim.kin.alive[: self.sim.n])))
            if self._tally is None:
                self._tally = ClusterTally(states)
            else:
                if not cache.replaced:
                    return  # no node's version or liveness moved: the same summary
                moved = [old for old in cache.replaced if not same_shape(old, states[old.id])]
                if not moved:
                    return  # == summarize(states): the same as the last one
                self._tally.update(moved)
            s = Summary(*self._tally.fields())  # == summarize(states)
        else:
            s = summarize(node_states(self.sim))
        if self.history and self.history[-1].summary == s:
            return
        self.history.append(Segment(now, s))
        self.ever_mask |= s.cluster_mask
        self.max_branch_len = max(self.max_branch_len, s.max_branch_len)
        if s.n_ch and math.isnan(self.first_ch_seen):
            self.first_ch_seen = now
        if s.balance_violated and self._viol_start is None:
            self._viol_start = now
        elif not s.balance_violated and self._viol_start is not None:
            self.episodes.append((self._viol_start, now))
            self._viol_start = None

    # ------------------------------------------------------------------ record
    def convergence_time(self, end: float) -> float:
        """First start of a converged stretch of at least ``sim.stable_window`` (tick)."""
        window = self.sim.cfg.sim.stable_window
        ever = self.ever_mask
        if not ever:
            return math.nan
        start: float | None = None
        for seg in self.history:
            s = seg.summary
            ok = s.n_clusters == 1 and (ever & s.alive_mask & ~s.main_mask) == 0
            if ok and start is None:
                start = seg.t
            elif not ok and start is not None:
                if seg.t - start >= window:
                    return start
                start = None
        if start is not None and end - start >= window:
            return start
        return math.nan

    def at(self, t: float) -> Summary | None:
        """The summary in force at time ``t`` (the last one observed at or before it)."""
        found = None
        for seg in self.history:
            if seg.t <= t + 1e-9:
                found = seg.summary
            else:
                break
        if found is None and self.history:
            found = self.history[0].summary
        return found

    def record(self) -> dict[str, Any]:
        """The cluster fields of the run record (see the class docstring)."""
        end = float(self.sim.env.now)
        nan = math.nan
        last = self.history[-1].summary if self.history else None
        escort = getattr(self.sim, "escort_start", nan)
        esc = self.at(escort) if escort is not None and math.isfinite(escort) else None
        durations = [b - a for a, b in self.episodes]
        total = sum(durations) + (end - self._viol_start if self._viol_start is not None else 0)
        first_ch = self.first_ch_event
        if math.isnan(first_ch):
            first_ch = self.first_ch_seen
        return {
            "first_ch_time": float(first_ch),
            "convergence_time": float(self.convergence_time(end)),
            "clusters_end": last.n_clusters if last else nan,
            "clusterless_end": last.clusterless if last else nan,
            "largest_cluster_end": last.largest if last else nan,
            "clusters_at_escort": esc.n_clusters if esc else nan,
            "clusterless_at_escort": esc.clusterless if esc else nan,
            "balance_violation_time": float(total),
            "balance_violations": len(self.episodes) + int(self._viol_start is not None),
            "rebalance_events": int(self.rebalance_events),
            "restore_time_mean": float(sum(durations) / len(durations)) if durations else nan,
            "restore_time_max": float(max(durations)) if durations else nan,
            "max_branch_len": int(self.max_branch_len),
        }
