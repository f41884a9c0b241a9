"""Pure cluster functions (structure, summary, invariants) and the observer's metric definitions."""

from __future__ import annotations

import math
from types import SimpleNamespace

import pytest

from duavnet.cluster_invariants import check_invariants
from duavnet.clusters import (
    ClusterObserver,
    NodeState,
    Segment,
    Summary,
    structure,
    summarize,
)
from duavnet.simulation import EventTally

MAX = 20


def _s(i, role="DUAV", parent=None, children=(), branches=None, w_b=0, cluster=-1, w_k=None,
       accept=False, alive=True):
    if w_k is None:
        w_k = MAX if role == "CH" else MAX - 1 - w_b
    return NodeState(i, alive, role, parent, tuple(children), dict(branches or {}), w_b, w_k,
                     cluster, accept)


def valid():
    """CH 0 with branches 1-2-3 (length 3) and 4-5 (length 2); UAV 6; n_B = 2."""
    return [
        _s(0, "CH", branches={1: 3, 4: 2}, children=(1, 4), cluster=0),
        _s(1, parent=0, children=(2,), w_b=1, cluster=0),
        _s(2, parent=1, children=(3,), w_b=2, cluster=0),
        _s(3, parent=2, w_b=3, cluster=0),
        _s(4, parent=0, children=(5,), w_b=1, cluster=0),
        _s(5, parent=4, w_b=2, cluster=0, accept=True),
        _s(6, "UAV", w_k=5),
    ]


def test_valid_state_has_no_violation_and_correct_structure():
    states = valid()
    assert check_invariants(states, 2, MAX) == []
    st = structure(states)
    assert st.links == {1: 0, 2: 1, 3: 2, 4: 0, 5: 4}
    assert st.members == {0: [0, 1, 2, 3, 4, 5]}
    assert st.true_branches == {0: {1: 3, 4: 2}}
    s = summarize(states, st)
    assert (s.n_clusters, s.clusterless, s.largest, s.balance_violated, s.max_branch_len) == \
        (1, 1, 6, False, 3)
    assert s.main_mask == 0b111111 and s.alive_mask == 0b1111111


def _replace(states, i, **kw):
    states = list(states)
    states[i] = states[i]._replace(**kw)
    return states


@pytest.mark.parametrize("mutate,needle", [
    (lambda s: _replace(s, 0, branches={1: 2, 4: 2}), "records"),
    (lambda s: _replace(s, 3, w_b=4), "w_b 4 != parent 2 w_b 2 + 1"),
    (lambda s: _replace(s, 3, cluster=7), "cluster 7 != parent"),
    (lambda s: _replace(s, 2, children=()), "does not list it as a child"),
    (lambda s: _replace(s, 1, alive=False), "dead parent"),
    (lambda s: _replace(s, 5, children=(6,)), "whose parent is None"),
    (lambda s: _replace(s, 1, accept=True), "accepts although it has a child"),
    (lambda s: _replace(s, 6, parent=2), "UAV 6 has tree pointers"),
    (lambda s: _replace(s, 6, w_k=MAX), "non-CH 6 (UAV) has w_k 20"),
    (lambda s: _replace(s, 0, w_k=MAX - 1), "CH 0 has w_k 19"),
    (lambda s: _replace(_replace(s, 0, branches={1: 3, 4: 1}), 5, alive=False),
     "does not end at a CH"),  # 5 dead: 4 lists a dead child
    (lambda s: _replace(s, 0, accept=True), "accept=True with 2 branches"),
])
def test_each_invariant_violation_is_reported(mutate, needle):
    bad = check_invariants(mutate(valid()), 2, MAX)
    assert bad, "violation not detected"
    if needle != "does not end at a CH":
        assert any(needle in b for b in bad), bad
    else:
        assert any("dead or invalid child 5" in b for b in bad), bad


def test_imbalance_degree_and_cycles_are_reported():
    # branch lengths 3 and 1: unbalanced (the record is true)
    s = valid()
    s = _replace(s, 4, children=())
    s = _replace(s, 5, alive=False)
    s = _replace(s, 0, branches={1: 3, 4: 1})
    bad = check_invariants(s, 2, MAX)
    assert any("unbalanced" in b for b in bad)
    assert summarize(s).balance_violated
    # more roots than n_B
    assert any("> n_B 1" in b for b in check_invariants(valid(), 1, MAX))
    # a cycle of parents 7 -> 8 -> 7 that never reaches a CH
    cyc = valid() + [_s(7, parent=8, children=(8,), w_b=1, cluster=0),
                     _s(8, parent=7, children=(7,), w_b=2, cluster=0)]
    st = structure(cyc)
    assert st.cyclic == {7, 8} and 7 not in st.head
    assert any("(cycle)" in b for b in check_invariants(cyc, 2, MAX))


def test_one_sided_pointers_are_not_links_and_trees_measure_heights():
    s = [_s(0, "CH", branches={1: 2}, children=(1,), cluster=0),
         _s(1, parent=0, children=(2, 3), w_b=1, cluster=0),
         _s(2, parent=1, w_b=2, cluster=0),
         _s(3, parent=1, w_b=2, cluster=0),
         _s(4, parent=3, w_b=3, cluster=0)]  # 3 does not list 4
    st = structure(s)
    assert 4 not in st.links and 4 not in st.head
    assert st.true_branches == {0: {1: 2}}
    assert summarize(s).clusterless == 1
    # as a KHOPCA tree (no chains) only 4's missing link is wrong
    bad = check_invariants(s, None, MAX, chains=False)
    assert bad and all("4" in b for b in bad)


# ---------------------------------------------------------------- observer metrics
def _summary(n_clusters, main, alive, cluster=None, violated=False):
    return Summary(n_clusters, 0, 0, violated, 0, main if cluster is None else cluster, main,
                   alive, 1)


def _observer(history, window=10.0):
    sim = SimpleNamespace(nodes=[], event_tally=EventTally(), cfg=SimpleNamespace(
        sim=SimpleNamespace(stable_window=window)), kin=None, n=0,
        env=SimpleNamespace(now=100.0))
    obs = ClusterObserver(sim)
    obs.history = [Segment(t, s) for t, s in history]
    for _, s in history:
        obs.ever_mask |= s.cluster_mask
    return obs


def test_convergence_needs_every_future_member_and_a_stable_window():
    all4 = 0b1111
    h = [(1.0, _summary(1, 0b0011, all4)),  # one cluster, but 2 and 3 join later
         (5.0, _summary(1, 0b1111, all4)),  # everyone: converged from 5 ...
         (12.0, _summary(2, 0, all4, cluster=0b1111)),  # ... but only 7 ticks
         (20.0, _summary(1, 0b1111, all4))]  # converged again from 20, stable till the end
    obs = _observer(h)
    assert obs.convergence_time(100.0) == 20.0
    assert math.isnan(obs.convergence_time(29.0))  # the run ended before the window
    # a member that dies no longer counts
    h2 = [(1.0, _summary(1, 0b0111, all4)),
          (2.0, _summary(1, 0b1111, all4)),
          (3.0, _summary(1, 0b0111, all4)),  # node 3 dropped out ...
          (4.0, _summary(1, 0b0111, 0b0111))]  # ... and died
    assert _observer(h2).convergence_time(100.0) == 4.0
    # a dUAV that never joins anything does not prevent convergence
    h3 = [(2.0, _summary(1, 0b0111, all4))]
    assert _observer(h3).convergence_time(100.0) == 2.0
    assert math.isnan(_observer([(2.0, _summary(0, 0, all4, cluster=0))]).convergence_time(99))


def test_observer_records_violation_episodes(monkeypatch):
    import duavnet.clusters as cl

    sim = SimpleNamespace(nodes=[], event_tally=EventTally(), n=0, env=SimpleNamespace(now=50.0),
                          cfg=SimpleNamespace(sim=SimpleNamespace(stable_window=10.0)))
    obs = ClusterObserver(sim, versioned=False)
    monkeypatch.setattr(cl, "node_states", lambda _sim: [])
    seq = {1.0: False, 3.0: True, 6.0: False, 9.0: True, 10.0: True, 12.0: False, 40.0: True}
    for t, v in seq.items():
        monkeypatch.setattr(cl, "summarize",
                            lambda _st, v=v, t=t: Summary(1, 0, 2, v, int(t), 1, 1, 1, 1))
        obs.observe(t)
    rec = obs.record()
    assert obs.episodes == [(3.0, 6.0), (9.0, 12.0)]
    assert rec["balance_violations"] == 3  # two closed, one open at the end
    assert rec["balance_violation_time"] == pytest.approx(3 + 3 + 10)
    assert rec["restore_time_mean"] == 3.0 and rec["restore_time_max"] == 3.0
    assert rec["max_branch_len"] == 40
