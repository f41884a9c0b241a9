"""Invariant monitor (``sim.check_invariants``, on by default): SPEC 6-7 checked inside any run.

Two kinds of invariants, over the protocols' public state:

- **Structural**, which must hold at every instant, checked after every
  protocol event that changed a node's state (the protocol's ``watch`` hook),
  on that node and its tree links only (a change elsewhere cannot break them
  here):

  - ``role``: a CH has no parent, ``w_b = 0`` and its own id as cluster; a UAV
    has no parent, no children and cluster -1; a dUAV has a parent;
  - ``max``: a member (any non-CH) is below MAX; a CH of the balanced
    protocol is at MAX;
  - ``n_b``: a CH has at most ``n_B`` branches (balanced protocol), and its
    ``branches`` are its children;
  - ``depth``: on every tree link ``c -> p`` (both alive, ``c.parent == p``,
    ``p`` lists ``c``): ``w_b(c) = w_b(p) + 1`` and the same cluster id;
  - ``cycle``: following tree links up from the node never returns to it;
  - ``root``: the top of the node's chain of tree links is a CH, or a dUAV
    whose own parent pointer is not (any more) a link, i.e. a break its
    parent caused (death, leaving, dropping it) that it has not yet noticed.
    Such a *detached* dUAV must notice within ``detach_limit`` =
    ``(neighbor_timeout + 2) * beacon_interval + ARQ budget`` (its parent's
    beacons time out, or a beacon or BM_D of the parent tells it); one that
    stays detached longer is a violation (``detached``), found at the next
    mobility step after the limit.

- **Balance**, which SPEC 7 requires only at quiescence: once no node's
  structure (role, parent, child, depth, cluster, branches, liveness) has
  changed for ``quiet`` = ``detach_limit`` (a kill or a break just before the
  stretch has then been noticed, which changes the structure, and every CM of
  the last change has arrived or been given up), every CH's true branch lengths must
  differ by at most 1 and equal its recorded ones
  (:func:`duavnet.cluster_invariants.check_invariants` on the whole swarm). Checked
  once per quiet stretch, at the first mobility step of it.

A violation is counted once per episode (per node and invariant, until it
holds again), recorded with its time and node in :attr:`InvariantMonitor.log`
and as an ``invariant_violation`` trace event. Record fields (NaN when the
monitor is off): ``invariant_violations`` (structural episodes),
``invariant_first_time`` (tick), ``quiet_checks`` (quiet stretches checked),
``quiet_violations`` (of those, how many failed the balance check),
``quiet_short_ch`` (of those, how many had a CH with fewer than
``min(n_B, members)`` branches: not a SPEC violation, the repair's target).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

from duavnet.cluster_invariants import check_invariants
from duavnet.clusters import node_states, structure
from duavnet.observers import Observer

if TYPE_CHECKING:
    from duavnet.simulation import Simulation

#: Record fields of the monitor, in order.
FIELDS = ("invariant_violations", "invariant_first_time", "quiet_checks", "quiet_violations",
          "quiet_short_ch")


def _off_observe(now: float) -> None:
    """``observe`` of a monitor that is off."""


def off_record() -> dict[str, Any]:
    """The monitor's record fields of a run without it (all NaN)."""
    return dict.fromkeys(FIELDS, math.nan)


class InvariantMonitor(Observer):
    """Checks the invariants of the module docstring during a run.

    Off (``sim.check_invariants = false``, a protocol other than ``balanced``,
    or one without the ``watch`` hook) it does nothing and records NaN.

    Args:
        sim: The simulation; its protocols must offer the ``watch`` hook
            (:class:`duavnet.protocols.khopca.KhopcaProtocol` does).

    Attributes:
        enabled: ``sim.check_invariants``.
        log: Every violation episode as ``(t, node, invariant, detail)``.
    """

    def __init__(self, sim: Simulation) -> None:
        super().__init__(sim)
        cfg = sim.cfg
        # a protocol without the watch hook (a plugin's) cannot be checked per event; the
        # plain-KHOPCA baseline re-derives its tree from beacons every update (no
        # handshake), so its depths lag by design: SPEC 7's invariants are the balanced tree's
        self.enabled = bool(cfg.sim.check_invariants) and cfg.protocol.name == "balanced" and all(
            hasattr(node.protocol, "watch") for node in sim.nodes)
        if not self.enabled:
            self.observe = _off_observe  # type: ignore[method-assign]
            return
        pc = cfg.protocol
        self.protos = [node.protocol for node in sim.nodes]
        self.nodes = sim.nodes
        self.balanced = pc.name == "balanced"
        self.n_b = cfg.swarm.n_branches
        self.max_w = cfg.khopca_max
        budget = (pc.neighbor_timeout + 1.0) * pc.beacon_interval
        self.detach_limit = (pc.neighbor_timeout + 2.0) * pc.beacon_interval + budget
        self.quiet = self.detach_limit
        self.log: list[tuple[float, int, str, str]] = []
        self._active: set[tuple[int, str]] = set()
        self._kids: dict[int, tuple[int, ...]] = {}
        self._struct: dict[int, tuple[Any, ...]] = {}
        self._detached: dict[int, float] = {}
        self._changed_at = 0.0
        self._checked_quiet = False
        self.quiet_checks = 0
        self.quiet_violations = 0
        self.quiet_short_ch = 0
        for p in self.protos:
            p.watch = self.changed

    # ------------------------------------------------------------------ helpers
    def _kids_of(self, p: Any) -> tuple[int, ...]:
        return tuple(p.children)

    def _linked(self, c: int, p: int | None) -> bool:
        """Whether ``c -> p`` is a tree link (pure reads: the order of the tests is free)."""
        if p is None or not 0 <= p < len(self.protos):
            return False
        protos, nodes = self.protos, self.nodes
        return (protos[c].parent == p and nodes[c].alive and nodes[p].alive
                and c in protos[p].children)

    def _report(self, now: float, node: int, inv: str, detail: str, bad: set[tuple[int, str]]
                ) -> None:
        key = (node, inv)
        bad.add(key)
        if key in self._active:
            return
        self._active.add(key)
        self.log.append((now, node, inv, detail))
        self.sim.record_event("invariant_violation",
                              {"node": node, "invariant": inv, "detail": detail})

    # ------------------------------------------------------------------ structural
    def changed(self, proto: Any) -> None:
        """The protocol's ``watch`` hook: ``proto``'s public state just changed."""
        i = proto.node.id
        now = float(self.sim.env.now)
        alive = self.nodes[i].alive
        kids = self._kids_of(proto) if alive else ()
        old_kids = self._kids.get(i, ())
        self._kids[i] = kids
        branches = proto.branches
        fp = (alive, proto.role, proto.parent, kids, proto.w_b, proto.cluster,
              tuple(sorted(branches.items())) if branches else ())
        if self._struct.get(i) != fp:
            self._struct[i] = fp
            self._changed_at = now
            self._checked_quiet = False
        # children this node dropped (or all of them, if it died) that still point at it
        for c in old_kids:
            if c not in kids and self.nodes[c].alive and self.protos[c].parent == i:
                self._detached.setdefault(c, now)
        if not alive:
            return
        bad: set[tuple[int, str]] = set()
        self._check_node(i, proto, kids, now, bad)
        if self._active:  # episodes of i that no longer hold end
            for key in [k for k in self._active if k[0] == i and k[1] != "detached"]:
                if key not in bad:
                    self._active.discard(key)

    def _check_node(self, i: int, p: Any, kids: tuple[int, ...], now: float,
                    bad: set[tuple[int, str]]) -> None:
        role = p.role
        mx = self.max_w
        if role == "CH":
            if p.parent is not None or p.w_b != 0 or p.cluster != i:
                self._report(now, i, "role", f"CH with parent {p.parent}, w_b {p.w_b}, "
                             f"cluster {p.cluster}", bad)
            if self.balanced and p.w_k != mx:
                self._report(now, i, "max", f"CH at w_k {p.w_k} != MAX {mx}", bad)
            if self.balanced and len(p.branches) > self.n_b:
                self._report(now, i, "n_b", f"{len(p.branches)} branches > n_B {self.n_b}", bad)
            if set(p.branches) != set(kids):
                self._report(now, i, "n_b", f"branches {sorted(p.branches)} != children "
                             f"{sorted(kids)}", bad)
        else:
            if p.w_k >= mx:
                self._report(now, i, "max", f"{role} at w_k {p.w_k} >= MAX {mx}", bad)
            if role == "UAV" and (p.parent is not None or kids or p.cluster != -1):
                self._report(now, i, "role", f"UAV with parent {p.parent}, children "
                             f"{list(kids)}, cluster {p.cluster}", bad)
            if role == "DUAV" and p.parent is None:
                self._report(now, i, "role", "dUAV without parent", bad)
        linked_up = self._linked(i, p.parent)
        if role != "DUAV" or linked_up:
            self._detached.pop(i, None)
            self._active.discard((i, "detached"))
        # tree links touching i: depth and cluster
        protos = self.protos
        if linked_up:
            q = protos[p.parent]
            if p.w_b != q.w_b + 1 or p.cluster != q.cluster:
                self._report(now, i, "depth", f"w_b {p.w_b} / cluster {p.cluster} under "
                             f"parent {p.parent} at w_b {q.w_b} / cluster {q.cluster}", bad)
        for c in kids:
            if self._linked(c, i):
                q = protos[c]
                if q.w_b != p.w_b + 1 or q.cluster != p.cluster:
                    self._report(now, c, "depth", f"w_b {q.w_b} / cluster {q.cluster} under "
                                 f"parent {i} at w_b {p.w_b} / cluster {p.cluster}", bad)
        # walk up the links: no cycle; the top is a CH or a detached dUAV
        seen = {i}
        x = i
        up = linked_up  # == self._linked(x, protos[x].parent) for x = i
        while up:
            x = protos[x].parent
            if x in seen:
                self._report(now, i, "cycle", f"tree links from {i} loop through {x}", bad)
                return
            seen.add(x)
            up = self._linked(x, protos[x].parent)
        top = protos[x]
        if top.role == "UAV" and x != i:
            self._report(now, i, "root", f"chain from {i} ends at UAV {x}", bad)

    # ------------------------------------------------------------------ per step
    def observe(self, now: float) -> None:
        """Detached dUAVs past their limit; the balance check once the structure is quiet."""
        if self._detached:
            for c, since in list(self._detached.items()):
                p = self.protos[c]
                if (not self.nodes[c].alive or p.role != "DUAV"
                        or self._linked(c, p.parent)):
                    del self._detached[c]
                elif now - since > self.detach_limit:
                    self._report(now, c, "detached", f"parent {p.parent} dropped it at "
                                 f"t={since:.2f}, not noticed in {self.detach_limit:g} ticks",
                                 set())
                    del self._detached[c]
        if self._checked_quiet or now - self._changed_at < self.quiet:
            return
        self._checked_quiet = True
        self.quiet_checks += 1
        states = node_states(self.sim)
        bad = check_invariants(states, self.n_b if self.balanced else None, None,
                               self.balanced)
        if bad:
            self.quiet_violations += 1
            self.log.append((now, -1, "balance", "; ".join(bad[:3])))
            self.sim.record_event("invariant_violation",
                                  {"node": -1, "invariant": "balance", "detail": bad[:3]})
        if self.balanced:
            st = structure(states)
            for h, members in st.members.items():
                if len(st.true_branches.get(h, {})) < min(self.n_b, len(members) - 1):
                    self.quiet_short_ch += 1
                    break

    def record(self) -> dict[str, Any]:
        """The monitor's record fields (see the module docstring)."""
        if not self.enabled:
            return off_record()
        structural = [e for e in self.log if e[2] != "balance"]
        return {
            "invariant_violations": len(structural),
            "invariant_first_time": structural[0][0] if structural else math.nan,
            "quiet_checks": self.quiet_checks,
            "quiet_violations": self.quiet_violations,
            "quiet_short_ch": self.quiet_short_ch,
        }
