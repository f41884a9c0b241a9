"""Property tests: at quiescence every SPEC 7 invariant holds, whatever happened before.

Random static deployments (cliques and multi-hop), seeds, n_B 1-6, swarm sizes
1-60, random link cuts and dUAV kills. After the last fault the run continues
until no protocol state changed for a while and no control message awaits its
ARQ acknowledgement; then the invariants are checked against the true tree,
and KHOPCA's weights against its fixed point on the true graph.

Storm scenarios (``tests/chaos.py``): Bernoulli and Gilbert-Elliott loss,
latency jitter, kills, link cuts and drifting dUAVs, then calm (loss off,
fixed latency, stopped) until quiescence. The invariant monitor runs
throughout (zero structural violations at every instant), the oracle's
replay must match the simulator, and at the end every SPEC 7 invariant and
the KHOPCA fixed point around the oracle's own CHs hold. The static tests
run fewer examples than before the storm tests came (60 and 40, was 120 and
80) so the file's time stays about the same.
"""

from __future__ import annotations

import chaos
import networkx as nx
import pytest
from cluster_helpers import StaticRun, khopca_expected, static_config
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st


@st.composite
def scenarios(draw):
    n = draw(st.integers(1, 60))
    size = draw(st.sampled_from([50.0, 50.0, 120.0, 200.0, 300.0]))
    n_branches = draw(st.integers(1, 6))
    seed = draw(st.integers(0, 2**20))
    khopca_max = draw(st.sampled_from([0, 0, 0, 6, 10]))
    faults = []
    if n >= 2:
        for _ in range(draw(st.integers(0, 4))):
            a = draw(st.integers(0, n - 1))
            b = draw(st.integers(0, n - 1).filter(lambda x, a=a: x != a))
            at = draw(st.floats(2.0, 60.0))
            dur = draw(st.floats(0.5, 30.0))
            faults.append({"kind": "cut_link", "at": at, "until": at + dur, "nodes": [a, b]})
        for _ in range(draw(st.integers(0, min(3, n - 1)))):
            faults.append({"kind": "kill", "at": draw(st.floats(2.0, 60.0)),
                           "node": draw(st.integers(0, n - 1))})
    return dict(n=n, size=size, n_branches=n_branches, seed=seed, khopca_max=khopca_max,
                faults=faults)


def _run(sc):
    cfg = static_config(sc["n"], size=sc["size"], n_branches=sc["n_branches"], seed=sc["seed"],
                        protocol={"khopca_max": sc["khopca_max"], "repair_branches": True},
                        faults=sc["faults"])
    run = StaticRun(cfg)
    last_fault = max((f.until if f.kind == "cut_link" else f.at for f in cfg.faults),
                     default=0.0)
    quiet = 3 * cfg.protocol.neighbor_timeout * cfg.protocol.beacon_interval + 10
    limit = last_fault + 6 * cfg.khopca_max + 300
    run.run_to_quiescence(last_fault + 1.0, quiet=quiet, limit=limit)
    return cfg, run


@pytest.mark.slow
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenarios())
def test_invariants_hold_at_quiescence(sc):
    cfg, run = _run(sc)
    bad = run.invariants()
    assert not bad, bad
    # KHOPCA: no two neighbouring CHs, and its weights are at their fixed point
    g = run.graph()
    states = run.states()
    heads = {s.id for s in states if s.alive and s.role == "CH"}
    for a, b in g.edges:
        assert not (a in heads and b in heads), f"neighbouring CHs {a}, {b}"
    want = khopca_expected(g, heads, cfg.khopca_max)
    got = {s.id: s.w_k for s in states if s.alive}
    assert got == want
    # every alive dUAV is within MAX hops of a CH (KHOPCA never leaves a node orphaned)
    if heads:
        dist = nx.multi_source_dijkstra_path_length(g, heads)
        assert set(dist) == set(g.nodes)
    else:
        assert g.number_of_nodes() == 0


@pytest.mark.slow
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenarios())
def test_cliques_end_in_one_cluster_after_faults(sc):
    """In a clique (everyone in range) every survivor ends in one single balanced cluster."""
    sc = dict(sc, size=50.0)
    cfg, run = _run(sc)
    assert not run.invariants()
    states = [s for s in run.states() if s.alive]
    heads = [s for s in states if s.role == "CH"]
    assert len(heads) == 1
    h = heads[0].id
    assert all(s.cluster == h for s in states)
    # n_B chains (fewer only without the members to fill them: the CH hears every
    # member, so branch repair fills every slot), balanced within 1, holding the
    # n - 1 members
    lengths = sorted(heads[0].branches.values())
    members = len(states) - 1
    assert sum(lengths) == members
    assert len(lengths) == min(cfg.swarm.n_branches, members)
    if lengths:
        assert lengths[-1] - lengths[0] <= 1


# ---------------------------------------------------------------- storm, then calm
def _storm_checks(run):
    """Every SPEC 7 invariant and the KHOPCA fixed point (around the oracle's CHs)."""
    cfg = run.cfg
    balanced = cfg.protocol.name == "balanced"
    if balanced:  # at every instant of the storm and the calm (the baseline has no n_B, chains)
        assert run.structural_violations() == []
    if balanced or cfg.channel.loss == "none":
        # the baseline has no repair of a one-sided link left by asymmetric loss (a
        # parent timed out its child's beacons, the child heard all of its parent's):
        # docs/model.md, known limitations; its weights and CHs are checked below
        bad = run.invariants(chains=balanced)
        assert not bad, bad
    rep = run.oracle()
    assert rep.divergence is None, rep.divergence
    g = run.graph()
    heads = rep.heads(cfg.khopca_max, set(g.nodes))
    assert heads == {s.id for s in run.states() if s.alive and s.role == "CH"}
    for a, b in g.edges:
        assert not (a in heads and b in heads), f"neighbouring CHs {a}, {b}"
    got = {s.id: s.w_k for s in run.states() if s.alive}
    assert got == khopca_expected(g, heads, cfg.khopca_max)


@settings(max_examples=40, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(chaos.scenarios(max_n=14))
def test_invariants_hold_after_loss_jitter_faults_and_motion(sc):
    """Bernoulli / Gilbert-Elliott loss, jitter, kills, cuts and drift, then calm and quiet."""
    run = chaos.ChaosRun(sc)
    run.storm_then_calm()
    _storm_checks(run)


@st.composite
def heavy_loss(draw):
    """A 14-22 dUAV clique, Bernoulli loss 0.1-0.5, up to 3 kills, 20-60 ticks, no motion."""
    n = draw(st.integers(14, 22))
    storm = draw(st.floats(20.0, 60.0))
    kills = [{"kind": "kill", "at": draw(st.floats(2.0, storm)),
              "node": draw(st.integers(0, n - 1))} for _ in range(draw(st.integers(0, 3)))]
    return dict(n=n, protocol="balanced", size=50.0, n_branches=draw(st.integers(1, 4)),
                seed=draw(st.integers(0, 2**20)), khopca_max=0, timeout=3.0, loss="bernoulli",
                loss_p=draw(st.sampled_from([0.1, 0.2, 0.3, 0.5])),
                jitter=draw(st.sampled_from([0.0, 0.0, 0.3])), speed=0.0, storm=storm,
                faults=kills)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(heavy_loss())
def test_clique_under_heavy_loss_ends_in_one_cluster_with_true_lengths(sc):
    """The probe that exposes a CH taking stale CMs: a clique, heavy loss and kills, no motion.

    ARQ re-sends reorder the CMs of a branch here (a lost CM overtaken by a
    newer one, then re-sent). Three rounds of storm (the first with the kills,
    the others ``storm / 2`` long), each followed by calm until quiescence;
    after each, the CH's recorded lengths must be the true ones and every
    survivor in its single cluster.
    """
    run = chaos.ChaosRun(sc)
    t = run.storm_then_calm()
    for rnd in range(3):
        _storm_checks(run)
        states = [s for s in run.states() if s.alive]
        heads = [s for s in states if s.role == "CH"]
        assert len(heads) == 1, (rnd, [s.id for s in heads])
        assert all(s.cluster == heads[0].id for s in states)
        assert sum(heads[0].branches.values()) == len(states) - 1
        assert len(heads[0].branches) == min(sc["n_branches"], len(states) - 1)
        if rnd < 2:
            run.storm_again()
            run.run_until(t + sc["storm"] / 2)
            run.calm()
            t = run.quiesce(run.now + 1.0)


@pytest.mark.xfail(strict=True, reason="known bug of the plain-KHOPCA baseline, found by "
                   "random property search on 2026-12-18: after a jitter storm two dUAVs end "
                   "with a one-sided parent link (dUAV 1's parent 0 does not list it)")
def test_khopca_two_node_jitter_storm_leaves_no_one_sided_parent():
    """The counterexample, kept: it must pass once the baseline's child list is repaired."""
    sc = {"n": 2, "protocol": "khopca", "size": 50.0, "n_branches": 1, "seed": 16353,
          "khopca_max": 0, "timeout": 3.0, "loss": "none", "loss_p": 0.0, "jitter": 0.2,
          "speed": 0.0, "storm": 10.0, "faults": []}
    run = chaos.ChaosRun(sc)
    run.storm_then_calm()
    _storm_checks(run)
