"""The SPEC 7 invariants of the balanced cluster tree, checked on the public states.

:func:`check_invariants` lists every violation of the invariants in a set of
node states (:class:`~duavnet.clusters.NodeState`), against the true tree of
:func:`~duavnet.clusters.structure`; the invariant monitor
(:mod:`duavnet.invariants`) and the tests apply it at quiescence.
"""

from __future__ import annotations

from collections.abc import Sequence

from duavnet.clusters import NodeState, Structure, structure


def check_invariants(
    states: Sequence[NodeState],
    n_branches: int | None = None,
    max_w: int | None = None,
    chains: bool = True,
) -> list[str]:
    """Every violation of the SPEC 7 invariants (meant for quiescence).

    Checked for alive nodes: roles and their fields; every dUAV's parent is
    alive, lists it as a child, has depth ``w_b - 1`` and the same cluster id;
    every chain of parents ends at a CH with no cycle; a CH has no parent,
    ``w_b = 0``, its own id as cluster and at most ``n_branches`` roots, each
    linked; with ``chains`` every dUAV has at most one child, linked, and
    ``accept`` only as a leaf; the CH's recorded branch lengths equal the true
    lengths; with ``chains`` the true lengths of a CH's branches differ by at
    most 1; with ``max_w`` a CH has ``w_k = max_w`` and every other node less.

    Args:
        states: Node states indexed by id.
        n_branches: n_B, or None to skip the degree bound.
        max_w: KHOPCA MAX, or None to skip the weight checks.
        chains: Check the balanced tree's chain shape and balance (False for
            the plain-KHOPCA baseline, whose clusters are arbitrary trees).

    Returns:
        Human-readable violations; empty when every invariant holds.
    """
    st = structure(states)
    bad: list[str] = []
    for s in states:
        if not s.alive:
            continue
        if max_w is not None:
            _weight_violations(s, max_w, bad)
        if s.role == "UAV":
            _uav_violations(s, chains, bad)
            continue
        if s.role == "CH":
            _ch_violations(s, n_branches, chains, bad)
        elif s.role == "DUAV":
            if not _duav_violations(s, states, st, chains, bad):
                continue
        else:
            bad.append(f"node {s.id} has unknown role {s.role!r}")
        _children_violations(s, states, bad)
    _branch_violations(states, st, chains, bad)
    return bad


def _weight_violations(s: NodeState, max_w: int, bad: list[str]) -> None:
    """KHOPCA weights: a CH has ``w_k = max_w``, every other node less."""
    if s.role == "CH" and s.w_k != max_w:
        bad.append(f"CH {s.id} has w_k {s.w_k} != MAX {max_w}")
    if s.role != "CH" and s.w_k >= max_w:
        bad.append(f"non-CH {s.id} ({s.role}) has w_k {s.w_k} >= MAX {max_w}")


def _uav_violations(s: NodeState, chains: bool, bad: list[str]) -> None:
    """A UAV has no tree pointers, no cluster and (with ``chains``) accepts no child."""
    i = s.id
    if s.parent is not None or s.children or s.branches:
        bad.append(f"UAV {i} has tree pointers (parent {s.parent}, children "
                   f"{s.children})")
    if s.cluster != -1:
        bad.append(f"UAV {i} has cluster {s.cluster}")
    if s.accept and chains:
        bad.append(f"UAV {i} accepts children")


def _ch_violations(s: NodeState, n_branches: int | None, chains: bool, bad: list[str]) -> None:
    """A CH: no parent, ``w_b = 0``, its own cluster, at most n_B branches, ``accept`` by n_B."""
    i = s.id
    if s.parent is not None:
        bad.append(f"CH {i} has parent {s.parent}")
    if s.w_b != 0 or s.cluster != i:
        bad.append(f"CH {i} has w_b {s.w_b}, cluster {s.cluster}")
    if n_branches is not None and len(s.branches) > n_branches:
        bad.append(f"CH {i} has {len(s.branches)} branches > n_B {n_branches}")
    if set(s.branches) != set(s.children):
        bad.append(f"CH {i} branches {sorted(s.branches)} != children "
                   f"{sorted(s.children)}")
    if n_branches is not None and chains and s.accept != (len(s.branches) < n_branches):
        bad.append(f"CH {i} accept={s.accept} with {len(s.branches)} branches")


def _duav_violations(s: NodeState, states: Sequence[NodeState], st: Structure, chains: bool,
                     bad: list[str]) -> bool:
    """A dUAV's parent link, depth, cluster and chain shape; False if it has no valid parent."""
    i = s.id
    p = s.parent
    if p is None or not 0 <= p < len(states):
        bad.append(f"dUAV {i} has no valid parent ({p})")
        return False
    ps = states[p]
    if not ps.alive:
        bad.append(f"dUAV {i} has dead parent {p}")
    elif i not in ps.children:
        bad.append(f"dUAV {i}'s parent {p} does not list it as a child")
    if ps.role == "UAV":
        bad.append(f"dUAV {i}'s parent {p} is a UAV")
    if s.w_b != ps.w_b + 1:
        bad.append(f"dUAV {i} w_b {s.w_b} != parent {p} w_b {ps.w_b} + 1")
    if s.cluster != ps.cluster:
        bad.append(f"dUAV {i} cluster {s.cluster} != parent {p} cluster {ps.cluster}")
    if i not in st.head:
        bad.append(f"dUAV {i}'s chain of parents does not end at a CH"
                   + (" (cycle)" if i in st.cyclic else ""))
    elif st.head[i] != s.cluster:
        bad.append(f"dUAV {i} believes cluster {s.cluster}, is in {st.head[i]}")
    if chains:
        if len(s.children) > 1:
            bad.append(f"dUAV {i} has {len(s.children)} children")
        if s.accept and s.children:
            bad.append(f"dUAV {i} accepts although it has a child")
    return True


def _children_violations(s: NodeState, states: Sequence[NodeState], bad: list[str]) -> None:
    """Every child a node lists is alive and has it as parent."""
    n = len(states)
    for c in s.children:
        if not 0 <= c < n or not states[c].alive:
            bad.append(f"node {s.id} lists dead or invalid child {c}")
        elif states[c].parent != s.id:
            bad.append(f"node {s.id} lists child {c} whose parent is {states[c].parent}")


def _branch_violations(states: Sequence[NodeState], st: Structure, chains: bool,
                       bad: list[str]) -> None:
    """Recorded branch lengths equal the true ones; with ``chains`` they differ by at most 1."""
    for h, true in st.true_branches.items():
        rec = dict(states[h].branches)
        linked = {r: rec[r] for r in true if r in rec}
        if linked != true:
            bad.append(f"CH {h} records {dict(sorted(rec.items()))}, true lengths "
                       f"{dict(sorted(true.items()))}")
        if chains and true and max(true.values()) - min(true.values()) > 1:
            bad.append(f"CH {h} unbalanced: {dict(sorted(true.items()))}")
