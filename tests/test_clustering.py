"""Balanced clustering: convergence, loss, branch cuts, re-balancing, merging, join races, ARQ."""

from __future__ import annotations

import math

import pytest
from cluster_helpers import FakeNode, StaticRun, beacon, message, static_config

from duavnet.config import ProtocolConfig, build_config
from duavnet.protocols.balanced import Balanced
from duavnet.simulation import Simulation

RECORD_KEYS = {
    "first_ch_time", "convergence_time", "clusters_end", "clusterless_end",
    "largest_cluster_end", "clusters_at_escort", "clusterless_at_escort",
    "balance_violation_time", "balance_violations", "rebalance_events", "restore_time_mean",
    "restore_time_max", "max_branch_len",
}


def _chains(run: StaticRun, ch: int) -> dict[int, list[int]]:
    """Branch root -> the chain of node ids from the root down (true, from the states)."""
    protos = run.protocols()
    out = {}
    for r in protos[ch].branches:
        chain = [r]
        while protos[chain[-1]].child is not None:
            chain.append(protos[chain[-1]].child)
        out[r] = chain
    return out


def _single_ch(run: StaticRun) -> int:
    heads = [s.id for s in run.states() if s.alive and s.role == "CH"]
    assert len(heads) == 1, heads
    return heads[0]


# ---------------------------------------------------------------- convergence
@pytest.mark.parametrize("n,n_b,seed", [(2, 3, 0), (5, 2, 1), (12, 3, 2), (20, 3, 3),
                                        (20, 1, 4), (33, 4, 5), (60, 6, 6), (60, 3, 7)])
def test_static_connected_swarm_converges_to_one_balanced_cluster(n, n_b, seed):
    cfg = static_config(n, n_branches=n_b, seed=seed, stable_window=20.0)
    run = StaticRun(cfg)
    run.run_until(120.0)
    assert not run.invariants()
    ch = _single_ch(run)
    states = run.states()
    assert all(s.cluster == ch for s in states)
    lengths = sorted(states[ch].branches.values())
    assert len(lengths) == min(n_b, n - 1) and sum(lengths) == n - 1
    assert lengths[-1] - lengths[0] <= 1
    assert [len(c) for c in sorted(_chains(run, ch).values(), key=len)] == lengths
    rec = run.record()
    assert math.isfinite(rec["convergence_time"]) and rec["convergence_time"] < 60.0
    assert rec["clusters_end"] == 1 and rec["clusterless_end"] == 0
    assert rec["largest_cluster_end"] == n
    assert rec["balance_violations"] == 0 and rec["rebalance_events"] == 0
    assert rec["max_branch_len"] == lengths[-1]
    assert rec["first_ch_time"] < 1.0


@pytest.mark.parametrize("loss,seed", [(0.2, 0), (0.2, 1), (0.2, 2), (0.1, 9), (0.1, 3)])
def test_converges_under_loss(loss, seed):
    """Bernoulli loss on every message (beacons included), up to p = 0.2.

    With the SPEC default neighbour timeout (3 beacons) a tree link is declared
    lost whenever 3 beacons in a row are lost (p^3 = 0.008 per link and beacon),
    about 0.3 false breaks per tick in a 20-dUAV cluster, so a 50-tick stable
    stretch practically never happens (see docs/model.md). With a timeout of 6
    beacons (p^6 = 6.4e-5) it converges.
    """
    cfg = static_config(20, seed=seed, protocol={"neighbor_timeout": 6.0},
                        channel={"loss": "bernoulli", "loss_p": loss})
    run = StaticRun(cfg)
    run.run_until(400.0)
    rec = run.record()
    assert math.isfinite(rec["convergence_time"]) and rec["convergence_time"] < 300.0
    assert rec["clusters_end"] == 1
    c = run.sim.network.counters
    assert c.dropped[("JOIN_ACK", "lost")] + c.dropped[("CM", "lost")] > 0  # loss did bite


# ---------------------------------------------------------------- branch cut / re-balancing
#: Bound on the time from a branch break to restored balance, default settings:
#: detection ((neighbor_timeout + 1) beacon intervals), the CH's next update
#: (1 interval), CM up and BM_D down (< 1 tick of hop latency), observation step (dt).
RESTORE_BOUND = (ProtocolConfig().neighbor_timeout + 1.0) + 1.0 + 1.0 + 1.0


def _converged(n=16, n_b=3, seed=11, **kw) -> tuple[StaticRun, int, dict[int, list[int]]]:
    run = StaticRun(static_config(n, n_branches=n_b, seed=seed, **kw))
    run.run_until(40.0)
    assert not run.invariants()
    ch = _single_ch(run)
    return run, ch, _chains(run, ch)


@pytest.mark.parametrize("seed", [11, 12, 13, 14])
def test_killing_mid_branch_breaks_balance_and_rebalancing_restores_it(seed):
    run, ch, chains = _converged(seed=seed)
    chain = max(chains.values(), key=len)
    assert len(chain) >= 3
    run.sim.kill(chain[1])  # depth 2: the root becomes a leaf of length 1
    run.run_to_quiescence(41.0, quiet=20.0, limit=400.0)
    obs = run.observer
    rec = run.record()
    assert rec["balance_violations"] >= 1 and rec["rebalance_events"] >= 1
    assert all(a >= 40.0 for a, _ in obs.episodes)
    assert rec["restore_time_max"] <= RESTORE_BOUND
    assert not run.invariants()
    states = run.states()
    assert sum(states[ch].branches.values()) == sum(s.alive for s in states) - 1


def test_cut_link_inside_a_branch_is_repaired_and_rebalanced():
    run, ch, chains = _converged(seed=21)
    chain = max(chains.values(), key=len)
    a, b = chain[0], chain[1]
    cfg = static_config(16, seed=21, faults=[
        {"kind": "cut_link", "at": 40.0, "until": math.inf, "nodes": [a, b]}])
    run = StaticRun(cfg)
    run.run_to_quiescence(41.0, quiet=20.0, limit=400.0)
    rec = run.record()
    assert rec["balance_violations"] >= 1
    assert rec["restore_time_max"] <= RESTORE_BOUND
    assert not run.invariants()
    states = run.states()
    assert states[b].parent != a and b not in states[a].children
    assert all(s.cluster == ch for s in states)


@pytest.mark.parametrize("rebalance", [True, False])
def test_rebalancing_switch(rebalance):
    """Kill a branch's tail: only Algorithm 5 can restore balance (no UAV is left to regrow it)."""
    run, ch, chains = _converged(n=19, seed=31, protocol={"rebalance": rebalance})
    chain = max(chains.values(), key=len)
    for v in chain[1:]:
        run.sim.kill(v)
    run.run_until(200.0)
    rec = run.record()
    assert rec["balance_violations"] >= 1
    if rebalance:
        assert rec["rebalance_events"] >= 1
        assert rec["restore_time_max"] <= RESTORE_BOUND
        assert not run.invariants()
    else:
        assert rec["rebalance_events"] == 0
        assert math.isnan(rec["restore_time_max"])  # never restored
        assert rec["balance_violation_time"] >= 200.0 - 42.0
        assert any("unbalanced" in v for v in run.invariants())


# ---------------------------------------------------------------- merge
def test_two_clusters_merge_when_their_chs_meet():
    a, b = range(0, 6), range(6, 12)
    cuts = [{"kind": "cut_link", "at": 0.0, "until": 40.0, "nodes": [i, j]} for i in a for j in b]
    run = StaticRun(static_config(12, seed=5, faults=cuts))
    run.run_until(39.0)
    heads = sorted(s.id for s in run.states() if s.role == "CH")
    assert len(heads) == 2 and run.record()["clusters_end"] == 2
    run.run_to_quiescence(41.0, quiet=20.0, limit=300.0)
    assert not run.invariants()
    assert _single_ch(run) == heads[0]  # rule 4: the lower id keeps MAX
    merges = [e for e in run.sim.events if e[1] == "merge"]
    assert [(e[2], e[3]["winner"]) for e in merges if e[0] >= 40.0] == [(heads[1], heads[0])]
    assert all(s.cluster == heads[0] for s in run.states())


# ---------------------------------------------------------------- hazard, during a faulty run
def test_members_stay_below_max_and_never_head_a_cluster_at_any_time():
    faults = [{"kind": "kill", "at": 15.0, "node": 3},
              {"kind": "cut_link", "at": 10.0, "until": 25.0, "nodes": [1, 2]},
              {"kind": "cut_link", "at": 12.0, "until": 30.0, "nodes": [4, 7]}]
    run = StaticRun(static_config(15, size=120.0, seed=8, faults=faults))
    mx = run.cfg.khopca_max
    for t in range(1, 120):
        run.run_until(float(t))
        for s in run.states():
            if s.role == "DUAV":
                assert s.w_k < mx and s.parent is not None
            if s.role == "CH":
                assert s.parent is None and s.w_k == mx


# ---------------------------------------------------------------- record
def test_record_fields_are_stable_and_nan_when_undefined():
    cfg = build_config({"swarm": {"n_duavs": 1}, "sim": {"max_time": 30.0}})
    rec = Simulation(cfg).run()
    assert RECORD_KEYS <= set(rec)
    assert math.isnan(rec["convergence_time"])  # no cluster of two ever forms
    assert math.isnan(rec["clusters_at_escort"]) and math.isnan(rec["restore_time_max"])
    assert rec["clusters_end"] == 0 and rec["clusterless_end"] == 1
    rec2 = Simulation(build_config({"sim": {"max_time": 60.0}})).run()
    assert set(rec) == set(rec2)


def test_khopca_baseline_runs_the_mission():
    cfg = build_config({"protocol": {"name": "khopca"}, "sim": {"max_time": 400.0, "seed": 2}})
    rec = Simulation(cfg).run()
    assert RECORD_KEYS <= set(rec)
    assert rec["sent_JOIN_REQ"] == 0 and rec["sent_BM_A"] == 0
    assert rec["first_ch_time"] < 1.0


# ---------------------------------------------------------------- join races (message level)
def _proto(node_id, role="UAV", n_b=3, **state):
    cfg = static_config(8, n_branches=n_b)
    node = FakeNode(node_id, cfg)
    p = Balanced(node)
    p.role = role
    for k, v in state.items():
        setattr(p, k, v)
    return node, p


def test_race_for_the_last_ch_slot_one_joins_one_is_refused():
    node, ch = _proto(0, role="CH", n_b=1, cluster=0, w_k=16, accept=True)
    ch.on_message(message("JOIN_REQ", 5, 0, token=1, t=0.0))
    ch.on_message(message("JOIN_REQ", 6, 0, token=1, t=0.0))
    acks, nacks = node.take("JOIN_ACK"), node.take("JOIN_NACK")
    assert [m[0] for m in acks] == [5] and [m[0] for m in nacks] == [6]
    assert ch.branches == {5: 1} and not ch.accept
    assert acks[0][2]["accept"] is True  # the CH is full: its only branch is minimal


def test_race_for_a_leaf_slot_one_joins_one_is_refused_and_a_cm_goes_up():
    node, leaf = _proto(4, role="DUAV", parent=2, cluster=0, w_b=2, accept=True)
    leaf.on_message(message("JOIN_REQ", 6, 4, token=3, t=0.0))
    leaf.on_message(message("JOIN_REQ", 7, 4, token=9, t=0.0))
    assert [(m[0], m[2]["w_b"], m[2]["cluster"]) for m in node.take("JOIN_ACK")] == [(6, 3, 0)]
    assert [(m[0], m[2]["token"]) for m in node.take("JOIN_NACK")] == [(7, 9)]
    assert [(m[0], m[2]["length"]) for m in node.take("CM")] == [(2, 3)]
    assert leaf.child == 6 and not leaf.accept


def test_unanswered_request_times_out_and_retries_elsewhere():
    node, u = _proto(3)
    near = beacon(1, pos=(1, 0, 0), role="CH", cluster=1, w_k=16, accept=True, heard_at=0.0)
    far = beacon(2, pos=(9, 0, 0), role="DUAV", cluster=1, w_b=1, w_k=15, accept=True,
                 heard_at=0.0)
    nbrs = {1: near, 2: far}
    u.on_update(0.0, nbrs)
    assert [m[0] for m in node.take("JOIN_REQ")] == [1]  # the nearest
    u.on_update(1.0, nbrs)  # still waiting (join_timeout = 2)
    assert not node.take("JOIN_REQ")
    u.on_update(2.5, nbrs)  # timed out: 1's beacon predates the timeout, so ask 2
    assert [m[0] for m in node.take("JOIN_REQ")] == [2]
    # 1 answers late, after we asked 2: we take 1's slot, and decline 2's with a LEAVE
    u.on_message(message("JOIN_ACK", 1, 3, token=1, w_b=1, cluster=1, accept=False, t=0.1))
    assert u.role == "DUAV" and u.parent == 1 and u.w_b == 1
    u.on_message(message("JOIN_ACK", 2, 3, token=2, w_b=2, cluster=1, accept=False, t=2.6))
    assert [m[0] for m in node.take("LEAVE")] == [2]
    assert u.parent == 1


def test_refusal_is_remembered_until_a_newer_beacon():
    node, u = _proto(3)
    b1 = beacon(1, pos=(1, 0, 0), role="DUAV", cluster=0, w_b=1, w_k=15, accept=True,
                heard_at=0.0)
    u.on_update(0.0, {1: b1})
    u.on_message(message("JOIN_NACK", 1, 3, token=1))
    node.take()
    u.on_update(1.0, {1: b1})  # the stale beacon still says accept: do not ask again
    assert not node.take("JOIN_REQ")
    u.on_update(2.0, {1: b1._replace(heard_at=1.5)})
    assert [m[0] for m in node.take("JOIN_REQ")] == [1]


def test_parent_that_already_accepted_refuses_and_leave_frees_the_slot():
    node, leaf = _proto(4, role="DUAV", parent=2, cluster=0, w_b=2, accept=True)
    leaf.on_message(message("JOIN_REQ", 6, 4, token=1, t=0.0))
    assert dict(leaf.accepted) == {6: 0.0}
    node.env.run(until=1.0)
    leaf.on_message(message("JOIN_REQ", 7, 4, token=1, t=1.0))
    assert [m[0] for m in node.take("JOIN_NACK")] == [7]
    node.take()
    leaf.on_message(message("LEAVE", 6, 4, t=0.5))  # sent after we accepted it (t=0)
    assert leaf.child is None and [(m[0], m[2]["length"]) for m in node.take("CM")] == [(2, 2)]
    leaf.child = 6
    leaf.mark_accepted(6, 1.0)
    leaf.on_message(message("LEAVE", 6, 4, t=0.7))  # an old LEAVE, before a re-acceptance
    assert leaf.child == 6


def test_bm_d_removes_from_depth_k_and_the_node_above_reports_the_new_length():
    node, d2 = _proto(4, role="DUAV", parent=2, cluster=0, w_b=2, child=5)
    d2.mark_linked(0.0)
    node.env.run(until=3.0)
    d2.on_message(message("BM_D", 2, 4, depth=3, t=3.0))
    assert d2.role == "DUAV" and d2.child is None
    assert [(m[0], m[2]["depth"]) for m in node.take("BM_D")] == [(5, 3)]
    assert [(m[0], m[2]["length"]) for m in node.take("CM")] == [(2, 2)]
    node3, d3 = _proto(5, role="DUAV", parent=4, cluster=0, w_b=3, child=6, w_k=12)
    d3.on_message(message("BM_D", 4, 5, depth=3, t=3.0))
    assert d3.role == "UAV" and d3.parent is None and d3.cluster == -1 and d3.w_k == 0
    assert [(m[0], m[2]["depth"]) for m in node3.take("BM_D")] == [(6, 3)]


def test_bm_a_opens_only_the_leaf_it_was_meant_for():
    node, leaf = _proto(4, role="DUAV", parent=2, cluster=0, w_b=3)
    leaf.on_message(message("BM_A", 2, 4, length=2, t=1.0))  # the branch grew meanwhile
    assert not leaf.accept
    leaf.on_message(message("BM_A", 2, 4, length=3, t=1.0))
    assert leaf.accept
    leaf.on_message(message("BM_A", 2, 4, length=0, t=1.0))  # the CH closes it
    assert not leaf.accept


def test_ch_closes_opened_leaves_when_it_drops_below_n_b():
    node, ch = _proto(0, role="CH", n_b=2, cluster=0, w_k=16, accept=True)
    ch.on_message(message("JOIN_REQ", 5, 0, token=1, t=0.0))
    ch.on_message(message("JOIN_REQ", 6, 0, token=1, t=0.0))
    assert ch.open_roots == {5, 6}
    node.env.run(until=1.0)
    node.take()  # including ARQ re-sends (nobody acknowledges here)
    ch.on_message(message("LEAVE", 6, 0, t=1.0))
    assert ch.branches == {5: 1} and ch.accept
    assert [(m[0], m[2]["length"]) for m in node.take("BM_A")] == [(5, 0)]


def test_bm_a_that_overtakes_its_join_ack_is_applied_on_joining():
    node, u = _proto(3)
    u.await_join(1, 1, 5.0)
    assert u.pending_join == (1, 1, 5.0)
    u.on_message(message("BM_A", 1, 3, length=2, t=1.0, seq=4))  # JOIN_ACK was lost, re-sent
    assert u.role == "UAV" and not u.accept
    u.on_message(message("JOIN_ACK", 1, 3, token=1, w_b=2, cluster=0, accept=False, t=0.9,
                         seq=3))
    assert u.role == "DUAV" and u.accept  # the leaf the CH opened
    assert u.pending_join is None


def test_bm_d_that_overtakes_its_join_ack_still_removes_the_joiner():
    node, u = _proto(3)
    u.await_join(1, 1, 5.0)
    u.on_message(message("BM_D", 1, 3, depth=2, t=1.0, seq=5))
    u.on_message(message("JOIN_ACK", 1, 3, token=1, w_b=2, cluster=0, accept=False, t=0.9,
                         seq=3))
    assert u.role == "UAV" and u.parent is None  # its parent had already cut it


def test_an_older_bm_a_never_overrides_a_newer_one():
    node, leaf = _proto(4, role="DUAV", parent=2, cluster=0, w_b=2)
    leaf.on_message(message("BM_A", 2, 4, length=2, t=2.0))
    leaf.on_message(message("BM_A", 2, 4, length=1, t=1.5))  # a late re-send
    assert leaf.accept


# ---------------------------------------------------------------- ARQ
def test_arq_resends_until_acknowledged_and_drops_duplicates():
    node, p = _proto(1)
    p.arq.send(2, "CM", length=1, t=0.0, hops=1)
    node.env.run(until=1.2)  # interval 0.5: resent at 0.5 and 1.0
    sent = node.take("CM")
    assert len(sent) == 3 and len({m[2]["seq"] for m in sent}) == 1
    p.on_message(message("ARQ_ACK", 2, 1, seq=sent[0][2]["seq"]))
    node.env.run(until=3.0)
    assert not node.take("CM") and not p.arq.pending
    # receiver side: every copy is acknowledged, only the first is handled
    node2, q = _proto(2, role="DUAV", parent=9, cluster=0, w_b=1, child=1)
    for _ in range(2):
        q.on_message(message("CM", 1, 2, length=2, t=0.0, hops=1, seq=7))
    assert len(node2.take("ARQ_ACK")) == 2 and len(node2.take("CM")) == 1


def test_arq_gives_up_after_its_budget():
    node, p = _proto(1)
    p.arq.send(2, "BM_A", length=1, t=0.0)
    node.env.run(until=10.0)
    n = len(node.take("BM_A"))
    assert n == int(p.arq.budget / p.arq.interval)  # first send + resends before the budget
    assert ("arq_give_up", {"dst": 2, "msg": "BM_A"}) in node.events and not p.arq.pending


def test_arq_off_sends_once_without_sequence_numbers():
    cfg = static_config(4, protocol={"retransmit_interval": 0.0})
    node = FakeNode(1, cfg)
    p = Balanced(node)
    p.arq.send(2, "CM", length=1, t=0.0, hops=1)
    node.env.run(until=5.0)
    sent = node.take()
    assert len(sent) == 1 and "seq" not in sent[0][2]


def test_state_hooks_show_what_the_protocol_itself_recorded():
    node, ch = _proto(0, role="CH", n_b=2, cluster=0, w_k=16, accept=True)
    node.env.run(until=2.0)
    ch.on_message(message("JOIN_REQ", 5, 0, token=1, t=2.0))
    assert dict(ch.accepted) == {5: 2.0} and dict(ch.branch_times) == {5: 2.0}
    assert ch.open_roots == frozenset()  # not full yet: the CH takes roots itself
    node.env.run(until=3.0)
    ch.on_message(message("JOIN_REQ", 6, 0, token=1, t=3.0))  # full now: 6 is opened
    assert dict(ch.accepted) == {5: 2.0, 6: 3.0} and ch.open_roots == {5, 6}
    with pytest.raises(TypeError):
        ch.accepted[7] = 0.0  # a read-only view
    node, u = _proto(3)
    u.on_update(0.0, {1: beacon(1, pos=(1, 0, 0), role="CH", cluster=1, w_k=16, accept=True,
                                heard_at=0.0)})
    assert u.pending_join == (1, 1, u.join_timeout)  # what await_join places
