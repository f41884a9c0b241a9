"""The speed-ups of issue 17 against their plain reference computations, bit for bit.

Each cache or shared pass has a plain path it must equal exactly: the pairwise
geometry against the per-pair formulas it replaced, and whole runs with every
cache entry rebuilt from scratch at each use against the default runs.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import run_record
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from run_helpers import differing_keys
from vec_strategies import COORD

from duavnet.pair_geometry import PairGeometry


@settings(max_examples=200, deadline=None)
@given(pos=st.integers(2, 40).flatmap(lambda m: arrays(np.float64, (m, 3), elements=COORD)))
def test_pair_geometry_equals_the_formulas_it_replaced(pos):
    g = PairGeometry(pos)
    diff = pos[:, None, :] - pos[None, :, :]
    # the kinematics' dense matrix before the shared pass
    assert np.array_equal(g.dense(), np.sqrt(np.einsum("ijk,ijk->ij", diff, diff)))
    m = len(pos)
    # the network's per-message distance: norm of pos[j] - pos[i], summed in axis order
    ref = np.array([[np.sqrt(np.add.reduce((pos[j] - pos[i]) ** 2)) for j in range(m)]
                    for i in range(m)])
    assert np.array_equal(g.axis_order(), ref)


def _record(overrides: list[str], seed: int) -> dict:
    return run_record(overrides, seed)[1]


CASES = [
    ([], 1),
    (["sim.max_time=300", "protocol.name=khopca"], 2),
    (["sim.max_time=300", "channel.loss=gilbert_elliott"], 3),
    (["sim.max_time=500", 'faults=[{kind = "kill", at = 100.0, node = 3}, '
      '{kind = "kill", at = 250.0, node = 0}]'], 1),
    (["sim.max_time=300", "monitor.source=sensed", "monitor.sense_range=220"], 3),
    (["swarm.n_duavs=60", "zone.size=[740.0, 740.0, 740.0]", "sim.max_time=60"], 0),
]


@pytest.mark.parametrize(("overrides", "seed"), CASES)
def test_runs_with_every_ahead_row_rebuilt_equal_the_incremental_rows(monkeypatch, overrides,
                                                                      seed):
    """AheadRowsDense keeps the rows of senders whose reception code did not change;
    rebuilding every row at every use must give the very same record."""
    from duavnet.network import AheadRowsDense

    fast = _record(overrides, seed)
    kept = {"n": 0}
    update = AheadRowsDense.update

    def rebuild_all(self, code):
        if self.code is not None and np.array_equal(self.code, code):
            kept["n"] += 1  # the fast path would have kept every row
        self.code = None
        return update(self, code)

    monkeypatch.setattr(AheadRowsDense, "update", rebuild_all)
    slow = _record(overrides, seed)
    assert slow.keys() == fast.keys()
    diff = differing_keys(fast, slow)
    assert diff == [], {k: (fast[k], slow[k]) for k in diff}
    # BEACONs are received ahead (and the rows used) only with no loss and no fault schedule
    assert (kept["n"] > 0) == (not any(o.startswith(("channel.loss", "faults"))
                                       for o in overrides))


@pytest.mark.parametrize(("overrides", "seed"), [
    (["sim.max_time=400"], 2),
    (["sim.max_time=300", "protocol.name=khopca"], 3),
    (["sim.max_time=400", "channel.loss=bernoulli", "channel.loss_p=0.3",
      'faults=[{kind = "kill", at = 50.0, node = 1}, {kind = "kill", at = 200.0, node = 4}]'], 4),
])
def test_state_cache_equals_reading_every_state_at_every_step(overrides, seed):
    """ClusterObserver's StateCache re-reads only nodes whose state_version or
    liveness moved; at every step it must equal a full read (node_states)."""
    from duavnet.clusters import StateCache, node_states
    from duavnet.config import load_config
    from duavnet.observers import Observer
    from duavnet.simulation import Simulation

    sim = Simulation(load_config(overrides=overrides, seed=seed))
    steps = {"n": 0, "reread": 0}

    class Check(Observer):
        def __init__(self, sim):
            super().__init__(sim)
            self.cache = StateCache(sim.nodes)

        def observe(self, now):
            before = list(self.cache.keys)
            assert self.cache.read() == node_states(self.sim)
            steps["n"] += 1
            steps["reread"] += sum(a != b for a, b in zip(before, self.cache.keys, strict=True))

    sim.observers.append(Check(sim))
    sim.run()
    assert steps["n"] > 100
    assert 0 < steps["reread"] < steps["n"] * sim.n / 2  # it did skip most reads


def _heights_reference(st):
    """structure()'s true branch lengths as computed before issue 17 (memoised post-order)."""
    height: dict[int, int] = {}

    def h_of(v: int) -> int:
        stack = [(v, False)]
        while stack:
            u, done = stack.pop()
            if done:
                height[u] = 1 + max((height[c] for c in st.kids.get(u, ())), default=0)
                continue
            if u in height:
                continue
            stack.append((u, True))
            stack.extend((c, False) for c in st.kids.get(u, ()) if c not in height)
        return height[v]

    return {h: {r: h_of(r) for r in st.kids.get(h, ())} for h in st.members}


@st.composite
def _states(draw):
    from duavnet.clusters import NodeState

    n = draw(st.integers(1, 30))
    out = []
    for i in range(n):
        parent = draw(st.one_of(st.none(), st.integers(-1, n)))
        kids = tuple(sorted(set(draw(st.lists(st.integers(0, n - 1), max_size=4)))))
        role = draw(st.sampled_from(["UAV", "DUAV", "CH", "CH"]))
        if role == "CH":  # as every protocol keeps it (a CH with a parent link could loop)
            parent = None
        out.append(NodeState(i, draw(st.booleans()) or draw(st.booleans()), role, parent, kids,
                             {}, 0, 0, -1, False))
    return out


@settings(max_examples=400, deadline=None)
@given(states=_states())
def test_true_branch_lengths_equal_the_memoised_post_order(states):
    from duavnet.clusters import structure

    got = structure(states)
    ref = _heights_reference(got)
    assert [(h, list(b.items())) for h, b in got.true_branches.items()] == \
        [(h, list(b.items())) for h, b in ref.items()]


@settings(max_examples=300, deadline=None)
@given(states=_states(), data=st.data())
def test_summary_depends_only_on_the_fields_same_shape_compares(states, data):
    """ClusterObserver skips summarize() when every re-read state has the same shape;
    so changing any other field of any node must leave the summary as it was."""
    from duavnet.clusters import NodeState, same_shape, summarize

    other = [NodeState(s.id, s.alive, s.role, s.parent, s.children,
                       data.draw(st.dictionaries(st.integers(0, 30), st.integers(1, 9),
                                                 max_size=3)),
                       data.draw(st.integers(0, 9)), data.draw(st.integers(0, 9)),
                       data.draw(st.integers(-1, 30)), data.draw(st.booleans()))
             for s in states]
    assert all(same_shape(a, b) for a, b in zip(states, other, strict=True))
    assert summarize(other) == summarize(states)
    # and a change of a compared field is seen
    k = data.draw(st.integers(0, len(states) - 1))
    s = states[k]
    moved = s._replace(alive=not s.alive)
    assert not same_shape(s, moved)


SHAPE_CASES = [
    ([], 3),
    (["sim.max_time=400", "protocol.name=khopca"], 2),
    (["sim.max_time=400", "channel.loss=bernoulli", "channel.loss_p=0.3",
      'faults=[{kind = "kill", at = 50.0, node = 1}, {kind = "kill", at = 200.0, node = 4}]'], 4),
]


@pytest.mark.parametrize(("overrides", "seed"), SHAPE_CASES)
def test_observers_without_their_caches_give_the_same_record(monkeypatch, overrides, seed):
    """The plain paths: ClusterObserver summarising at every state change (no shape
    skip) and MissionObserver finding the main cluster at every step."""
    import duavnet.clusters as clusters
    from duavnet.protocols.mission_observer import MainClusterTally

    fast = _record(overrides, seed)
    calls = {"shape": 0}
    real = clusters.same_shape

    def never_same(a, b):
        calls["shape"] += real(a, b)
        return False

    monkeypatch.setattr(clusters, "same_shape", never_same)
    init = MainClusterTally.__init__

    def unversioned(self, sim):
        init(self, sim)
        self.versioned = False

    monkeypatch.setattr(MainClusterTally, "__init__", unversioned)
    slow = _record(overrides, seed)
    assert calls["shape"] > 0  # the fast path would have skipped some summaries
    assert slow.keys() == fast.keys()
    diff = differing_keys(fast, slow)
    assert diff == [], {k: (fast[k], slow[k]) for k in diff}


def test_position_rows_are_the_copies_each_beacon_made():
    """Kinematics.position_row(i) == pos[i].copy() (the BEACON payload before issue 17),
    read-only, shared between steps and new after a step or moved()."""
    from conftest import make_kin

    kin = make_kin(np.random.default_rng(3).uniform(0, 300, (12, 3)))
    before = [kin.position_row(i) for i in range(kin.m)]
    assert all(np.array_equal(r, kin.pos[i]) and r is not kin.pos[i]
               for i, r in enumerate(before))
    assert all(kin.position_row(i) is before[i] for i in range(kin.m))
    with pytest.raises(ValueError):
        before[0][0] = 1.0
    kin.step(1.0, 1.0, np.ones((kin.m, 3)))
    after = [kin.position_row(i) for i in range(kin.m)]
    assert all(np.array_equal(r, kin.pos[i]) for i, r in enumerate(after))
    assert not np.array_equal(after[0], before[0])  # the old rows kept the old positions
    kin.pos[2] += 5.0
    kin.moved()
    assert np.array_equal(kin.position_row(2), kin.pos[2])


FIELD_VALUES = {
    "w_k": st.integers(-2, 8), "role": st.sampled_from(["UAV", "DUAV", "CH"]),
    "parent": st.one_of(st.none(), st.integers(0, 4)),
    "child": st.one_of(st.none(), st.integers(0, 4)), "w_b": st.integers(0, 4),
    "cluster": st.integers(-1, 4), "accept": st.booleans(),
    "branches": st.dictionaries(st.integers(0, 4), st.integers(1, 4), max_size=3),
}


def _public_state(p) -> tuple:
    """Everything a protocol's ``state_version`` stands for, read through public attributes."""
    return (p.role, p.parent, p.child, p.w_b, p.cluster, p.accept, p.w_k, dict(p.branches),
            getattr(p, "child_heights", None))


def _actions(name: str):
    """One change of a protocol's state: a public field set by hand, or (plain KHOPCA) a CM
    or LEAVE from a would-be child, which changes the children it keeps."""
    field_set = st.sampled_from(sorted(FIELD_VALUES)).flatmap(
        lambda key: st.tuples(st.just("set"), st.just(key), FIELD_VALUES[key]))
    if name != "khopca":
        return field_set
    kid = st.integers(1, 4)
    return st.one_of(field_set, st.tuples(st.just("CM"), kid, st.integers(1, 4)),
                     st.tuples(st.just("LEAVE"), kid, st.just(0)))


@pytest.mark.parametrize("name", ["balanced", "khopca"])
@settings(max_examples=200, deadline=None)
@given(data=st.data())
def test_state_version_moves_exactly_when_the_public_state_changes(name, data):
    """KhopcaProtocol compares its state field by field at every sync (a fast path for
    building the whole state tuple); after every change, publish() (or the message
    handler) must bump ``state_version`` exactly when the state read through the public
    attributes differs from the state before."""
    from duavnet.config import load_config
    from duavnet.messages import Message
    from duavnet.simulation import Simulation

    sim = Simulation(load_config(overrides=["swarm.n_duavs=5", f"protocol.name={name}"],
                                 seed=0))
    p = sim.nodes[0].protocol
    before, version = _public_state(p), p.state_version
    for t, (kind, a, b) in enumerate(data.draw(st.lists(_actions(name), max_size=6))):
        if kind == "set":
            setattr(p, a, b)
            p.publish()
        else:
            p.on_message(Message(kind, a, 0, {"height": b, "t": float(t)}))
        now = _public_state(p)
        assert (p.state_version != version) == (now != before), (kind, a, b)
        assert p.state_version - version in (0, 1)
        before, version = now, p.state_version


@settings(max_examples=500, deadline=None)
@given(w=st.integers(-1, 6), own=st.integers(0, 8), max_w=st.integers(2, 6),
       weights=st.dictionaries(st.integers(0, 8), st.integers(-1, 6), max_size=6))
def test_khopca_update_over_beacons_equals_the_rules_over_a_weight_map(w, own, max_w,
                                                                      weights):
    """The protocols' weight update reads the beacons' w_k directly; it must equal the
    four rules applied to the id -> weight map it no longer builds."""
    from duavnet.messages import Beacon
    from duavnet.protocols.khopca import khopca_update, khopca_update_beacons

    beacons = {j: Beacon(j, np.zeros(3), v, "UAV", -1, 0, False, 0.0)
               for j, v in weights.items()}
    for min_w in (-1, 0):
        assert khopca_update_beacons(w, beacons, own, max_w, min_w) == \
            khopca_update(w, weights, own, max_w, min_w)


@settings(max_examples=200, deadline=None)
@given(pos=st.integers(1, 60).flatmap(lambda m: arrays(
           np.float64, (m, 3), elements=st.integers(0, 12).map(lambda k: 10.0 * k) | COORD)),
       r=st.sampled_from([0.0, 10.0, 25.0, 100.0, 3e3]), data=st.data())
def test_ball_rows_from_pairs_equal_the_ball_point_lists(pos, r, data):
    """The bulk neighbour rows come from the tree's pairs; they must equal the rows of
    query_ball_point of every position (duplicates and distances exactly r included)."""
    from scipy.spatial import cKDTree

    from duavnet.pair_geometry import ball_rows_from_lists, ball_rows_from_pairs

    m = len(pos)
    limit = data.draw(st.none() | st.integers(0, m))
    tree = cKDTree(pos)
    got = ball_rows_from_pairs(tree.query_pairs(r, output_type="ndarray"), m, limit)
    ref = ball_rows_from_lists(tree.query_ball_point(pos, r, return_sorted=True), m, limit)
    for a, b in zip(got, ref, strict=True):
        assert a.dtype == b.dtype and np.array_equal(a, b)
    # and the rows are what they say: ids j != i (j < limit) within r, ascending
    starts, _, ids = got
    for i in range(m):
        row = ids[starts[i]:starts[i + 1]].tolist()
        want = [j for j in tree.query_ball_point(pos[i], r) if j != i
                and (limit is None or j < limit)]
        assert row == sorted(want)


def test_large_swarm_run_with_ball_point_rows_equals_the_pair_rows(monkeypatch):
    """A swarm above DENSE_LIMIT takes its bulk rows from query_pairs; the same run with
    the rows of query_ball_point (the plain path) must give the very same record."""
    import duavnet.kinematics as kin
    from duavnet.pair_geometry import ball_rows_from_lists

    overrides = ["swarm.n_duavs=150", "zone.size=[940.0, 940.0, 940.0]", "sim.max_time=25"]
    fast = _record(overrides, 0)
    calls = {"n": 0}

    def from_lists(pairs, m, limit):
        calls["n"] += 1
        tree = kin.Kinematics._kdtree(sim_kin["k"])
        return ball_rows_from_lists(
            tree.query_ball_point(sim_kin["k"].pos, sim_kin["r"], return_sorted=True), m, limit)

    sim_kin: dict = {}
    ball_rows = kin.Kinematics._ball_rows

    def spy(self, r, limit):
        sim_kin["k"], sim_kin["r"] = self, r
        return ball_rows(self, r, limit)

    monkeypatch.setattr(kin.Kinematics, "_ball_rows", spy)
    monkeypatch.setattr(kin, "ball_rows_from_pairs", from_lists)
    slow = _record(overrides, 0)
    assert calls["n"] > 0
    diff = differing_keys(fast, slow)
    assert diff == [], {k: (fast[k], slow[k]) for k in diff}


@settings(max_examples=100, deadline=None)
@given(data=st.data(), m=st.integers(1, 16))
def test_large_rows_equal_each_senders_receivers_read_one_by_one(data, m):
    """large_rows gathers every sender's receiving tables at once; each row must be the
    tables of its live, received candidates in id order (None if one has no table) and
    the count of its live candidates out of range."""
    from duavnet.ahead import large_rows

    n = data.draw(st.integers(1, m))
    rows = [sorted(data.draw(st.sets(st.integers(0, m - 1), max_size=6)) - {i})
            for i in range(m)]
    starts = [0]
    for row in rows:
        starts.append(starts[-1] + len(row))
    ids = np.array([j for row in rows for j in row], dtype=np.int64)
    alive = np.array(data.draw(st.lists(st.booleans(), min_size=m, max_size=m)), dtype=bool)
    received = np.array(data.draw(st.lists(st.booleans(), min_size=len(ids),
                                           max_size=len(ids))), dtype=bool)
    tables = [None if data.draw(st.booleans()) and j % 3 == 0 else object() for j in range(m)]
    tabs, oor = large_rows((starts, ids, np.zeros(len(ids))), alive, received, tables, n)
    assert len(tabs) == len(oor) == n
    for i in range(n):
        a, b = starts[i], starts[i + 1]
        pairs = list(zip(ids[a:b].tolist(), received[a:b].tolist(), strict=True))
        got = [tables[j] for j, ok in pairs if alive[j] and ok]
        if any(t is None for t in got):
            assert tabs[i] is None
        else:
            assert len(tabs[i]) == len(got)
            assert all(x is y for x, y in zip(tabs[i], got, strict=True))
        assert oor[i] == sum(bool(alive[j]) and not ok for j, ok in pairs)


@settings(max_examples=500, deadline=None)
@given(a=arrays(np.float64, 3, elements=COORD), b=arrays(np.float64, 3, elements=COORD))
def test_distance3_of_float_rows_equals_norm3_of_the_array_difference(a, b):
    """The large swarm's delivery-time range check subtracts the positions as Python
    floats (Kinematics.position_lists); it must equal norm3 of the numpy difference."""
    from duavnet.vec3 import distance3, norm3

    assert distance3(a.tolist(), b.tolist()) == norm3(a - b)
    assert distance3(a.tolist(), a.tolist()) == 0.0


def test_position_lists_follow_every_step_and_moved():
    """position_lists is pos.tolist() of the current step: a new list after step() and
    moved(), and the same list object in between."""
    from duavnet.config import load_config
    from duavnet.simulation import Simulation

    sim = Simulation(load_config(overrides=["swarm.n_duavs=5", "sim.max_time=3"], seed=0))
    kin = sim.kin
    first = kin.position_lists()
    assert first == kin.pos.tolist() and kin.position_lists() is first
    sim.run()
    now = kin.position_lists()
    assert now == kin.pos.tolist() and now is not first and now != first
    kin.pos[0] += 1.0
    kin.moved()
    assert kin.position_lists() == kin.pos.tolist()
