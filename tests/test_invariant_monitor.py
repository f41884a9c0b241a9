"""The invariant monitor (``sim.check_invariants``): finds what it must, changes nothing.

Violations are injected into a converged static clique by editing one
protocol's public state and announcing the change as the protocol does
(``_sync``); the monitor must name the invariant, the node and the time. The
storm property tests (``test_cluster_properties``) run it during loss, jitter,
faults and motion and require zero structural violations.
"""

from __future__ import annotations

import math
from dataclasses import replace

import pytest
from cluster_helpers import StaticRun, static_config

from duavnet.config import load_config
from duavnet.invariants import FIELDS, InvariantMonitor
from duavnet.record import jsonable
from duavnet.simulation import Simulation


def _monitored(n: int = 9, n_b: int = 2, seed: int = 0) -> tuple[StaticRun, InvariantMonitor]:
    cfg = static_config(n, n_branches=n_b, seed=seed)
    cfg = replace(cfg, sim=replace(cfg.sim, check_invariants=True))
    run = StaticRun(cfg)
    mon = next(o for o in run.sim.observers if isinstance(o, InvariantMonitor))
    run.run_to_quiescence(5.0, quiet=20.0, limit=300.0)
    assert not run.invariants()
    assert mon.log == []  # a healthy convergence breaks nothing
    assert mon.quiet_checks >= 1 and mon.quiet_violations == 0
    return run, mon


def _ch(run: StaticRun) -> int:
    return next(s.id for s in run.states() if s.role == "CH")


def _chain(run: StaticRun, root: int) -> list[int]:
    protos = run.protocols()
    chain = [root]
    while protos[chain[-1]].child is not None:
        chain.append(protos[chain[-1]].child)
    return chain


def _inject(run: StaticRun, mon: InvariantMonitor, node: int, **fields) -> list:
    p = run.protocols()[node]
    for k, v in fields.items():
        setattr(p, k, v)
    before = len(mon.log)
    p.publish()
    return mon.log[before:]


def test_depth_violation_is_reported_with_time_and_node():
    run, mon = _monitored()
    root = min(run.protocols()[_ch(run)].branches)
    chain = _chain(run, root)
    assert len(chain) >= 3
    b, c = chain[1], chain[2]
    new = _inject(run, mon, b, w_b=7)
    # both of b's links are wrong: b under its parent, its child c under b
    assert [(e[0], e[1], e[2]) for e in new] == [(run.now, b, "depth"), (run.now, c, "depth")]
    ev = [e for e in run.sim.events if e[1] == "invariant_violation"]
    assert [(e[0], e[2], e[3]["invariant"]) for e in ev] == [(run.now, b, "depth"),
                                                               (run.now, c, "depth")]


def test_member_at_max_and_extra_branch_are_reported():
    run, mon = _monitored()
    ch = _ch(run)
    member = min(run.protocols()[ch].branches)
    assert [e[2] for e in _inject(run, mon, member, w_k=run.cfg.khopca_max)] == ["max"]
    extra = dict(run.protocols()[ch].branches)
    others = [s.id for s in run.states() if s.id != ch and s.id not in extra]
    extra[others[0]] = 1  # a third branch with n_B = 2
    assert "n_b" in [e[2] for e in _inject(run, mon, ch, branches=extra)]
    assert all(e[1] in (member, ch) for e in mon.log)


def test_cycle_of_tree_links_is_reported():
    run, mon = _monitored()
    root = max(run.protocols()[_ch(run)].branches)
    chain = _chain(run, root)
    assert len(chain) >= 3
    leaf, above = chain[-1], chain[-2]
    run.protocols()[above].parent = leaf  # above -> leaf -> above: a loop of two links
    new = _inject(run, mon, leaf, child=above)
    assert "cycle" in [e[2] for e in new]


def test_detached_member_past_its_limit_is_reported():
    """A parent that drops its child silently (its BM_D lost for good) leaves it detached."""
    run, mon = _monitored()
    root = max(run.protocols()[_ch(run)].branches)
    chain = _chain(run, root)
    parent, leaf = chain[-2], chain[-1]
    t0 = run.now
    assert _inject(run, mon, parent, child=None) == []  # detached is legal for a while
    run.run_until(t0 + mon.detach_limit + 2.0)
    late = [e for e in mon.log if e[2] == "detached"]
    if run.protocols()[leaf].role == "DUAV" and run.protocols()[leaf].parent == parent:
        assert [(e[1], e[2]) for e in late] == [(leaf, "detached")]
        assert t0 + mon.detach_limit < late[0][0] <= t0 + mon.detach_limit + 1.0 + 1e-9
    else:  # the leaf noticed in time: nothing to report
        assert late == []


def test_balance_check_once_quiet():
    """A CH whose recorded length is wrong fails the quiet-time check (once per quiet stretch)."""
    run, mon = _monitored(n=9, n_b=2)
    ch = _ch(run)
    rec = dict(run.protocols()[ch].branches)
    r = min(rec)
    rec[r] += 1  # 4 and 4 recorded as 5 and 4: no re-balancing cut, nothing corrects it
    _inject(run, mon, ch, branches=rec)
    checks = mon.quiet_checks
    run.run_until(run.now + 3 * mon.quiet)
    assert mon.quiet_checks == checks + 1 and mon.quiet_violations == 1
    assert [e[2] for e in mon.log] == ["balance"]


@pytest.mark.parametrize("sets", [[], ["channel.loss=bernoulli", "channel.loss_p=0.3"]])
def test_monitor_changes_nothing_in_the_run(sets):
    """On or off, every other record field and every other event is the same; off is NaN."""
    def go(on: bool):
        cfg = load_config(overrides=[*sets, "sim.max_time=120",
                                     f"sim.check_invariants={str(on).lower()}"], seed=4)
        sim = Simulation(cfg)
        return sim.run(), sim.events

    off, ev_off = go(False)
    on, ev_on = go(True)
    assert all(math.isnan(off[k]) for k in FIELDS)
    skip = {*FIELDS, "config_hash", "wall_time_s"}
    assert jsonable({k: v for k, v in off.items() if k not in skip}) == \
        jsonable({k: v for k, v in on.items() if k not in skip})  # NaN as None
    assert [e for e in ev_on if e[1] != "invariant_violation"] == ev_off
    assert on["invariant_violations"] == 0 and on["quiet_violations"] == 0

