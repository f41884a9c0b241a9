"""An independent KHOPCA oracle: replays the SPEC 6 rules at the simulator's logged updates.

KHOPCA's fixed point depends on the order of the updates, so the oracle does
not solve for it: it re-runs the rules with its *own* weights, at exactly the
updates the simulation made, in the same order, over exactly the BEACONs each
node had heard. What it takes from the simulation is only what the channel
and the neighbour table decided (which BEACON of whom a node held at each
update) and, for the balanced protocol, the two SPEC rules outside KHOPCA (a
member is held below MAX, a node removed by BM_D restarts at MIN). Every
weight, hence every CH, comes from the oracle's own rule code below, which
does not import the protocol's.

:class:`UpdateLog` records, by wrapping the simulation's objects (nothing in
the package knows about it):

- ``("U", t, node, heard, role_after, w_after)``: a protocol update; ``heard``
  is a tuple of ``(neighbour id, beacon key)``, ``w_after`` the protocol's
  weight after it (used only to report the first divergence);
- ``("B", t, node, key)``: a BEACON sent (it carries the weight of the update
  just before it);
- ``("R", t, node)``: a ``bm_d`` event (the node left by BM_D: w_K = MIN).

A BEACON's key is the identity of its position array, which the node copies
for every BEACON and the receivers' tables keep (the log holds the arrays, so
no identity is reused).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

MIN = 0


def oracle_rules(w: int, heard: dict[int, int], me: int, top_w: int) -> int:
    """SPEC 6 rules 1-4 in order, written from the SPEC's text.

    Args:
        w: The node's weight before the update.
        heard: Neighbour id -> the weight its last BEACON carried.
        me: The node's id.
        top_w: MAX.

    Returns:
        The weight after the four rules.
    """
    m = MIN
    for v in heard.values():
        m = max(m, v)
    new = w
    if m > new:  # rule 1
        new = m - 1
    if m == MIN and new == MIN:  # rule 2
        new = top_w
    if m <= new and new != top_w:  # rule 3
        new = new - 1
    if m == top_w and new == top_w:  # rule 4: the lower id keeps MAX
        rivals = sorted(j for j, v in heard.items() if v == top_w)
        if rivals and rivals[0] < me:
            new = new - 1
    return new


@dataclass
class UpdateLog:
    """The updates, BEACONs and BM_D removals of one simulation, in simulation order."""

    entries: list[tuple[Any, ...]] = field(default_factory=list)
    #: The BEACON position arrays, held so that their ids stay unique for the run.
    keep: list[Any] = field(default_factory=list)

    @classmethod
    def attach(cls, sim: Any) -> UpdateLog:
        """Wrap ``sim``'s protocols, network and event recorder (before it runs)."""
        log = cls()
        out = log.entries
        for node in sim.nodes:
            proto = node.protocol
            inner = proto.on_update

            def on_update(now, neighbors, _i=node.id, _p=proto, _f=inner):
                heard = tuple(sorted((j, id(b.pos)) for j, b in neighbors.items()))
                _f(now, neighbors)
                out.append(("U", float(now), _i, heard, _p.role, _p.w_k))

            proto.on_update = on_update
        network = sim.network
        bcast = network.broadcast

        def broadcast(src, kind, data):
            if kind == "BEACON":
                log.keep.append(data["pos"])
                out.append(("B", float(sim.env.now), src, id(data["pos"])))
            bcast(src, kind, data)

        network.broadcast = broadcast
        record = sim.record_event

        def record_event(kind, detail):
            if kind == "bm_d":
                out.append(("R", float(sim.env.now), int(detail["node"])))
            record(kind, detail)

        sim.record_event = record_event
        return log


@dataclass
class Replay:
    """The oracle's result.

    Attributes:
        weights: Node id -> the oracle's final weight.
        divergence: The first update at which the simulator's weight differed
            from the oracle's, as ``(t, node, oracle, simulator)``, or None.
        updates: Number of updates replayed.
    """

    weights: dict[int, int]
    divergence: tuple[float, int, int, int] | None
    updates: int

    def heads(self, max_w: int, alive: set[int]) -> set[int]:
        """Alive nodes at MAX (KHOPCA's CHs; a balanced member is never at MAX)."""
        return {i for i in alive if self.weights[i] == max_w}


def replay(log: UpdateLog, n: int, max_w: int, balanced: bool) -> Replay:
    """Replay the rules over the log.

    Args:
        log: The simulation's log.
        n: Number of nodes.
        max_w: MAX.
        balanced: Apply the balanced protocol's member clamp and BM_D reset.

    Returns:
        The :class:`Replay`.
    """
    w = dict.fromkeys(range(n), MIN)
    carried: dict[int, int] = {}
    first = None
    count = 0
    for e in log.entries:
        tag = e[0]
        if tag == "U":
            _, t, i, heard, role_after, w_after = e
            new = oracle_rules(w[i], {j: carried[k] for j, k in heard}, i, max_w)
            if balanced and role_after == "DUAV":
                new = min(new, max_w - 1)
            w[i] = new
            count += 1
            if first is None and new != w_after:
                first = (t, i, new, w_after)
        elif tag == "B":
            carried[e[3]] = w[e[2]]
        else:
            if balanced:
                w[e[2]] = MIN
    return Replay(w, first, count)
