"""The simulator's KHOPCA weights and CHs equal an independent replay of the SPEC 6 rules.

The oracle (``khopca_oracle``) re-runs the rules with its own code at the
simulator's logged updates, in their order, over the BEACONs each node held;
it must give the same weight after every single update, hence the same CHs.
Scenarios: static and moving graphs, with and without loss, jitter and faults,
for both protocols. At quiescence on the (then static) graph the oracle's
weights are also KHOPCA's fixed point around the oracle's own CHs (networkx).
"""

from __future__ import annotations

import networkx as nx
from chaos import ChaosRun, scenarios
from cluster_helpers import khopca_expected
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from khopca_oracle import oracle_rules

SETTINGS = settings(max_examples=25, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])


def _check_run(run: ChaosRun) -> None:
    rep = run.oracle()
    assert rep.updates > 0
    assert rep.divergence is None, f"first divergence (t, node, oracle, simulator): " \
                                   f"{rep.divergence}"
    alive = {s.id for s in run.states() if s.alive}
    got = {s.id: s.w_k for s in run.states() if s.alive}
    assert got == {i: rep.weights[i] for i in alive}
    heads = rep.heads(run.cfg.khopca_max, alive)
    assert heads == {s.id for s in run.states() if s.alive and s.role == "CH"}


@SETTINGS
@given(sc=scenarios(max_n=16), static=st.booleans())
def test_simulator_weights_equal_the_oracle_replay(sc, static):
    if static:
        sc = dict(sc, speed=0.0, loss="none", jitter=0.0, faults=[])
    run = ChaosRun(sc)
    run.run_until(sc["storm"])
    _check_run(run)


@SETTINGS
@given(sc=scenarios(max_n=12))
def test_oracle_after_calm_is_the_fixed_point_around_its_own_heads(sc):
    run = ChaosRun(sc)
    run.storm_then_calm()
    _check_run(run)
    rep = run.oracle()
    g = run.graph()
    heads = rep.heads(run.cfg.khopca_max, set(g.nodes))
    for a, b in g.edges:
        assert not (a in heads and b in heads), f"neighbouring CHs {a}, {b}"
    assert {i: rep.weights[i] for i in g.nodes} == khopca_expected(g, heads, run.cfg.khopca_max)
    if g.number_of_nodes():
        dist = nx.multi_source_dijkstra_path_length(g, heads)
        assert set(dist) == set(g.nodes)  # nobody orphaned: every node reaches a CH


def test_oracle_rules_by_hand():
    """The oracle's own rules on the SPEC's cases (so the oracle itself is checked)."""
    mx = 8
    assert oracle_rules(0, {}, 3, mx) == mx  # rule 2, isolated
    assert oracle_rules(0, {1: 0}, 3, mx) == mx  # rule 2
    assert oracle_rules(2, {1: 5, 4: 7}, 0, mx) == 6  # rule 1
    assert oracle_rules(5, {1: 5}, 0, mx) == 4  # rule 3
    assert oracle_rules(mx, {1: 3}, 0, mx) == mx  # a CH does not decay
    assert oracle_rules(mx, {1: mx}, 2, mx) == mx - 1  # rule 4: 1 < 2 keeps MAX
    assert oracle_rules(mx, {5: mx}, 2, mx) == mx
    assert oracle_rules(1, {}, 0, mx) == 0  # decays to MIN; rule 2 fires at the next update
