"""KHOPCA: the four rules (pure function), the member hazard, the fixed point on static graphs."""

from __future__ import annotations

import itertools

import networkx as nx
from cluster_helpers import FakeNode, StaticRun, beacon, khopca_expected, static_config
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from duavnet.protocols import PROTOCOLS
from duavnet.protocols.balanced import Balanced
from duavnet.protocols.khopca import MIN_WEIGHT, PlainKhopca, khopca_update

MAX = 10


# ---------------------------------------------------------------- the rules
def test_rule2_isolated_node_elects_itself():
    assert khopca_update(0, {}, own_id=3, max_w=MAX) == MAX
    assert khopca_update(0, {1: 0, 2: 0}, own_id=3, max_w=MAX) == MAX


def test_rule1_follows_the_highest_neighbour():
    assert khopca_update(2, {1: 5, 2: 7}, own_id=0, max_w=MAX) == 6
    assert khopca_update(0, {1: MAX}, own_id=0, max_w=MAX) == MAX - 1


def test_rule3_decays_without_a_higher_neighbour():
    assert khopca_update(5, {1: 5}, own_id=0, max_w=MAX) == 4
    assert khopca_update(5, {1: 2}, own_id=0, max_w=MAX) == 4
    assert khopca_update(4, {}, own_id=0, max_w=MAX) == 3  # isolated: decays to MIN, then rule 2
    assert khopca_update(MAX, {1: 3}, own_id=0, max_w=MAX) == MAX  # a CH does not decay


def test_rule4_lower_id_keeps_max():
    assert khopca_update(MAX, {1: MAX}, own_id=2, max_w=MAX) == MAX - 1
    assert khopca_update(MAX, {5: MAX}, own_id=2, max_w=MAX) == MAX
    assert khopca_update(MAX, {5: MAX, 1: MAX - 1}, own_id=2, max_w=MAX) == MAX


def _first_match(w, ws, own_id, max_w, min_w=0):
    """The rules written independently as a first-match chain (they are mutually exclusive)."""
    top = max(ws.values(), default=min_w)
    if top > w:
        return top - 1
    if top == min_w and w == min_w:
        return max_w
    if w != max_w:
        return w - 1
    if top == max_w and min((j for j, v in ws.items() if v == max_w), default=own_id) < own_id:
        return w - 1
    return w


def test_rules_in_order_equal_first_match_exhaustively():
    for max_w in range(2, 7):
        for w in range(0, max_w + 1):
            for k in range(0, 4):
                for ws in itertools.product(range(0, max_w + 1), repeat=k):
                    nb = {j + 1: v for j, v in enumerate(ws)}  # ids 1..k
                    for own in (0, 2, 9):
                        nbx = {j if j != own else 50: v for j, v in nb.items()}
                        got = khopca_update(w, nbx, own, max_w)
                        assert got == _first_match(w, nbx, own, max_w), (w, nbx, own, max_w)
                        assert 0 <= got <= max_w


# ---------------------------------------------------------------- the hazard
def _member(max_w=MAX) -> tuple[FakeNode, Balanced]:
    cfg = static_config(5, protocol={"khopca_max": max_w})
    node = FakeNode(3, cfg)
    p = Balanced(node)
    p.role, p.parent, p.cluster, p.w_b, p.w_k = "DUAV", 1, 1, 1, MIN_WEIGHT
    p.mark_linked(-1.0)
    return node, p


def test_member_never_reaches_max_nor_takes_the_ch_role():
    node, p = _member()
    # all neighbours (stale) at MIN: plain KHOPCA would fire rule 2 and make it MAX
    nbrs = {1: beacon(1, w_k=MIN_WEIGHT, role="CH", cluster=1, w_b=0, heard_at=0.0),
            4: beacon(4, w_k=MIN_WEIGHT, role="DUAV", cluster=1, w_b=2, heard_at=0.0)}
    assert khopca_update(MIN_WEIGHT, {j: b.w_k for j, b in nbrs.items()}, 3, MAX) == MAX
    p.on_update(0.5, nbrs)
    assert p.w_k == MAX - 1
    assert p.role == "DUAV" and p.parent == 1
    # next to its own CH and another MAX node of lower id: still a member below MAX
    nbrs = {1: beacon(1, w_k=MAX, role="CH", cluster=1, w_b=0, heard_at=1.0),
            0: beacon(0, w_k=MAX, role="CH", cluster=0, w_b=0, heard_at=1.0)}
    p.on_update(1.5, nbrs)
    assert p.w_k == MAX - 1 and p.role == "DUAV"
    assert not [e for e in node.events if e[0] in ("ch_elected", "merge")]


def test_parentless_uav_at_max_becomes_ch_and_ch_losing_max_dissolves():
    cfg = static_config(5, protocol={"khopca_max": MAX})
    node = FakeNode(4, cfg)
    p = Balanced(node)
    p.on_update(0.1, {})  # rule 2
    assert p.role == "CH" and p.w_k == MAX and p.cluster == 4 and p.accept
    p.branches = {2: 3, 3: 2}
    p.mark_accepted(2, 0.0)
    p.mark_accepted(3, 0.0)
    nbrs = {1: beacon(1, w_k=MAX, role="CH", cluster=1, heard_at=1.0),
            2: beacon(2, w_k=MAX - 1, role="DUAV", cluster=4, w_b=1, heard_at=1.0),
            3: beacon(3, w_k=MAX - 1, role="DUAV", cluster=4, w_b=1, heard_at=1.0)}
    node.take()
    p.on_update(1.2, nbrs)  # rule 4 against CH 1: merge
    assert p.role == "UAV" and p.w_k == MAX - 1 and p.cluster == -1 and not p.branches
    bmd = node.take("BM_D")
    assert sorted(d for d, _, _ in bmd) == [2, 3]
    assert all(data["depth"] == 1 for _, _, data in bmd)
    assert ("merge", {"winner": 1, "branches": {2: 3, 3: 2}}) in node.events


# ---------------------------------------------------------------- fixed point (baseline)
def test_baseline_is_registered():
    assert PROTOCOLS.get("khopca") is PlainKhopca


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(n=st.integers(1, 40), size=st.sampled_from([60.0, 150.0, 250.0, 400.0]),
       seed=st.integers(0, 2**20), max_w=st.sampled_from([0, 3, 4, 6]))
def test_khopca_fixed_point_is_max_minus_hop_distance(n, size, seed, max_w):
    cfg = static_config(n, size=size, seed=seed, protocol={"name": "khopca", "khopca_max": max_w})
    run = StaticRun(cfg)
    mx = cfg.khopca_max
    run.run_to_quiescence(5.0, quiet=15.0, limit=8 * mx + 200)
    g = run.graph()
    states = run.states()
    heads = {s.id for s in states if s.role == "CH"}
    # every weight is MAX minus the hop distance to the nearest CH (networkx), floored at MIN
    assert {s.id: s.w_k for s in states} == khopca_expected(g, heads, mx)
    dist = nx.multi_source_dijkstra_path_length(g, heads) if heads else {}
    assert set(dist) == set(g.nodes)  # nobody is farther than MAX from a CH
    assert all(dist[v] <= mx for v in g.nodes)
    for a, b in g.edges:  # rule 4 leaves no two neighbouring CHs
        assert not (a in heads and b in heads)
    # the baseline's tree: parent = highest-weight neighbour (ties: lower id), w_b = hops
    w = {s.id: s.w_k for s in states}
    for s in states:
        if s.role == "CH":
            continue
        best = max(g.neighbors(s.id), key=lambda j: (w[j], -j))
        assert s.parent == best and w[best] == s.w_k + 1
        assert s.w_b == mx - s.w_k == dist[s.id]
    assert not run.invariants(chains=False)


# ---------------------------------------------------------------- the change test
_STATES = st.fixed_dictionaries({
    "role": st.sampled_from(["UAV", "DUAV", "CH"]),
    "parent": st.none() | st.integers(0, 3),
    "child": st.none() | st.integers(0, 3),
    "w_b": st.integers(0, 3),
    "cluster": st.integers(-1, 3),
    "accept": st.booleans(),
    "w_k": st.integers(MIN_WEIGHT, MAX),
    "branches": st.dictionaries(st.integers(0, 3), st.integers(1, 3), max_size=3),
})


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(plain=st.booleans(), before=_STATES, after=_STATES,
       kids=st.dictionaries(st.integers(0, 3), st.integers(1, 3), max_size=2),
       kids_after=st.dictionaries(st.integers(0, 3), st.integers(1, 3), max_size=2))
def test_same_as_is_the_fingerprint_compared(plain, before, after, kids, kids_after):
    """``_same_as(fp)`` (one tuple compared in C) == the fields compared one by one."""
    cfg = static_config(5, protocol={"khopca_max": MAX})
    p = (PlainKhopca if plain else Balanced)(FakeNode(2, cfg))
    for state, k in ((before, kids), (after, kids_after)):
        for name, v in state.items():
            setattr(p, name, dict(v) if name == "branches" else v)
        if plain:
            p._kids = dict(k)
        if state is before:
            fp = p._fingerprint()
            assert p._same_as(fp)
    by_field = all(a == b for a, b in zip(p._fingerprint(), fp, strict=True))
    assert p._same_as(fp) == by_field
