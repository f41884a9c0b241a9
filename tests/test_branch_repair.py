"""Repair of a CH left with fewer than n_B branches while members are available (SPEC 7 gap).

The state is made directly: a clique converges with every node's n_B one lower
than the configured value, then the nodes get the configured n_B back; the CH
now has n_B - 1 balanced branches and members to spare, a state that SPEC 7's
invariants accept and that re-balancing alone never leaves.
"""

from __future__ import annotations

import pytest
from cluster_helpers import StaticRun, static_config
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st


def _short_ch(n: int, n_b: int, seed: int, repair: bool) -> tuple[StaticRun, int]:
    cfg = static_config(n, n_branches=n_b, seed=seed, protocol={"repair_branches": repair})
    run = StaticRun(cfg)
    for p in run.protocols():
        p.n_b = n_b - 1
    run.run_to_quiescence(5.0, quiet=20.0, limit=400.0)
    heads = [s.id for s in run.states() if s.role == "CH"]
    assert len(heads) == 1
    assert len(run.protocols()[heads[0]].branches) == n_b - 1
    for p in run.protocols():
        p.n_b = n_b
        p.accept = p.accept or (p.role == "CH" and len(p.branches) < n_b)
    return run, heads[0]


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(n=st.integers(4, 20), n_b=st.integers(2, 5), seed=st.integers(0, 2**20))
def test_a_ch_short_of_n_b_branches_gets_them_back(n, n_b, seed):
    assume(n - 1 >= n_b)  # members to fill every branch
    run, ch = _short_ch(n, n_b, seed, repair=True)
    run.run_to_quiescence(run.now + 1.0, quiet=30.0, limit=run.now + 600.0)
    assert not run.invariants()
    states = run.states()
    lengths = sorted(states[ch].branches.values())
    members = n - 1
    assert len(lengths) == n_b, lengths
    assert sum(lengths) == members and lengths[-1] - lengths[0] <= 1
    assert all(s.cluster == ch for s in states)
    moves = [e for e in run.sim.events if e[1] == "repair"]
    assert moves and all(e[3]["w_b"] >= 2 for e in moves)


@pytest.mark.parametrize("seed", [0, 1])
def test_without_repair_the_short_ch_stays_short(seed):
    """The ablation (``protocol.repair_branches = false``) keeps n_B - 1 branches."""
    run, ch = _short_ch(9, 3, seed, repair=False)
    run.run_to_quiescence(run.now + 1.0, quiet=30.0, limit=run.now + 600.0)
    assert not run.invariants()
    assert len(run.states()[ch].branches) == 2
    assert not [e for e in run.sim.events if e[1] == "repair"]
