"""A UAV forgets the refusals that can no longer matter (session 19).

``Balanced._try_join`` skips a candidate refused at ``r`` while its beacon was
heard at or before ``r``. Once ``r`` is older than the table's timeout every
beacon of the table's view is newer, so the refusal skips nothing again and is
dropped (``BalancedJoin._forget_refusals``) when the dict has grown past its
cap. These tests check that the choice of the JOIN_REQ target is unchanged,
that nothing is dropped when N is not the table's own view, and that whole
runs are unchanged bit for bit.
"""

from __future__ import annotations

import math

from cluster_helpers import FakeNode, beacon, static_config
from hypothesis import given, settings
from hypothesis import strategies as st
from run_helpers import differing_keys

import duavnet.simulation as simulation
from duavnet.config import load_config
from duavnet.neighbors import NeighborTable
from duavnet.protocols import balanced, balanced_join
from duavnet.protocols.balanced import Balanced
from duavnet.protocols.balanced_join import REFUSED_CAP, BalancedJoin

TIMEOUT = 3.0
NOW = 10.0


def _uav(cap: float) -> tuple[FakeNode, Balanced, NeighborTable]:
    node = FakeNode(3, static_config(8))
    node.table = NeighborTable(TIMEOUT)
    p = Balanced(node)
    p._refused_cap = cap
    return node, p, node.table


def _target(node: FakeNode) -> int | None:
    reqs = node.take("JOIN_REQ")
    return reqs[0][0] if reqs else None


# heard times and refusal times on a coarse grid, so that ties with the limit
# (NOW - TIMEOUT = 7.0) and with each other are common
_TIMES = st.sampled_from([6.0, 6.5, 7.0, 7.5, 8.0, 9.0, 9.5])
_BEACON = st.tuples(st.integers(10, 40), _TIMES, st.booleans(),
                    st.floats(-50.0, 50.0, allow_nan=False))


@settings(max_examples=300, deadline=None)
@given(beacons=st.lists(_BEACON, max_size=12, unique_by=lambda b: b[0]),
       refused=st.dictionaries(st.integers(10, 40), _TIMES, max_size=40))
def test_forgetting_old_refusals_never_changes_the_join_target(beacons, refused):
    got = []
    for cap in (-1, math.inf):  # forget at once / never
        node, p, table = _uav(cap)
        for j, at, accept, x in beacons:
            table.heard(beacon(j, pos=(x, 0.0, 0.0), role="DUAV", cluster=0, w_b=1,
                               accept=accept, heard_at=at))
        p._refused = dict(refused)
        p._try_join(NOW, table.view(NOW))
        got.append((_target(node), p._pending))
    assert got[0] == got[1]


def test_old_refusals_are_dropped_and_recent_ones_kept():
    node, p, table = _uav(REFUSED_CAP)
    table.heard(beacon(9, role="DUAV", cluster=0, w_b=1, accept=True, heard_at=8.0))
    old = {j: 1.0 + 0.1 * (j - 100) for j in range(100, 140)}  # all before NOW - TIMEOUT
    recent = {9: 8.0, 200: NOW - TIMEOUT}  # the limit itself still skips a beacon heard then
    p._refused = {**old, **recent}
    p._try_join(NOW, table.view(NOW))
    assert p._refused == recent
    assert p._refused_cap == REFUSED_CAP  # twice 2 entries is below the floor
    assert _target(node) is None  # 9 is still refused: its beacon is not newer


def test_nothing_is_dropped_when_n_is_not_the_tables_own_view():
    node, p, table = _uav(REFUSED_CAP)
    table.heard(beacon(9, role="DUAV", cluster=0, w_b=1, accept=False, heard_at=8.0))
    p._refused = {j: 1.0 for j in range(100, 140)}
    p._try_join(NOW, dict(table.view(NOW)))  # a copy: it may hold anything
    assert len(p._refused) == 40
    p._try_join(NOW, table.view(NOW))
    assert p._refused == {}


def test_the_cap_doubles_with_what_is_kept():
    node, p, table = _uav(REFUSED_CAP)
    p._refused = {j: 9.0 for j in range(50)}  # all recent: nothing to drop
    p._try_join(NOW, table.view(NOW))
    assert len(p._refused) == 50 and p._refused_cap == 100


def _run(overrides: list[str], seed: int) -> dict:
    rec = simulation.Simulation(load_config(overrides=overrides, seed=seed)).run()
    rec.pop("wall_time_s")
    return rec


def test_forgetting_refusals_changes_no_run(monkeypatch):
    # a UAV of so small a swarm collects few refusals (at most 15 in 400 ticks of 300
    # dUAVs): a cap of 2 makes it forget at almost every refusal
    monkeypatch.setattr(balanced, "REFUSED_CAP", 2)
    monkeypatch.setattr(balanced_join, "REFUSED_CAP", 2)
    overrides = ["swarm.n_duavs=150", "zone.size=[900.0, 900.0, 900.0]", "sim.max_time=200"]
    calls = {"dropped": 0}
    real = BalancedJoin._forget_refusals

    def counting(self, table, neighbors, now):
        before = len(self._refused)
        real(self, table, neighbors, now)
        calls["dropped"] += before - len(self._refused)

    monkeypatch.setattr(BalancedJoin, "_forget_refusals", counting)
    fast = _run(overrides, 3)
    assert calls["dropped"] > 20  # refusals were forgotten
    monkeypatch.setattr(BalancedJoin, "_forget_refusals", lambda self, table, neighbors, now: None)
    slow = _run(overrides, 3)
    differ = differing_keys(fast, slow)
    assert differ == [], {k: (fast[k], slow[k]) for k in differ}


def test_the_view_floor_is_given_for_the_tables_own_view_only():
    table = NeighborTable(TIMEOUT)
    table.heard(beacon(9, heard_at=8.0))
    assert table.view_floor(table.view(NOW), NOW) == NOW - TIMEOUT
    assert table.view_floor(dict(table.view(NOW)), NOW) is None
