"""The BEACON loop's fast paths against their plain reference paths, bit for bit.

- a node's BEACON handed to the network field by field
  (``Network.broadcast_beacon``) against its payload dict through
  ``Network.broadcast`` (``Node.direct_beacons = False``): whole runs, records
  and both trace files;
- KHOPCA's weight in plain loops (``khopca_weight``) against
  ``khopca_update_beacons`` (the builtin ``max``) and the rules over a weight map;
- a neighbour table read without a copy (``view``) against ``current``, and
  the incremental ahead rows and candidates (``AheadRowsDense``) against rows
  built afresh from the same reception code.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from run_helpers import differing_keys, traced_run

from duavnet.ahead import AheadRowsDense
from duavnet.config import load_config
from duavnet.messages import Beacon
from duavnet.neighbors import NeighborTable
from duavnet.node import Node
from duavnet.protocols.khopca import khopca_update, khopca_update_beacons, khopca_weight
from duavnet.simulation import Simulation

#: (overrides, seed): the paths a BEACON can take (received ahead, by a delivery
#: event, relaying a sighting, under loss, a fault schedule, a large swarm's rows)
RUNS = [
    (["sim.max_time=400"], 1),
    (["sim.max_time=250", "protocol.name=khopca"], 2),
    (["sim.max_time=300", "channel.loss=bernoulli", "channel.loss_p=0.3"], 3),
    (["sim.max_time=250", "monitor.source=sensed", "monitor.sense_range=220"], 0),
    (["sim.max_time=300", 'faults=[{kind = "kill", at = 60.0, node = 3}, '
      '{kind = "kill", at = 150.0, node = 0}]'], 1),
    (["swarm.n_duavs=150", "zone.size=[1305.0, 1305.0, 1305.0]", "sim.max_time=30"], 0),
]







@pytest.mark.parametrize(("overrides", "seed"), RUNS)
def test_beacons_field_by_field_give_the_records_and_traces_of_the_payload_dict(
        monkeypatch, tmp_path, overrides, seed):
    from duavnet.network import Network

    direct = {"n": 0}
    real = Network.broadcast_beacon

    def counting(self, *args):
        direct["n"] += 1
        real(self, *args)

    monkeypatch.setattr(Network, "broadcast_beacon", counting)
    fast, fast_tables = traced_run(tmp_path, "fast", overrides, seed)
    assert direct["n"] > 0  # the fast path ran
    monkeypatch.setattr(Node, "direct_beacons", False)
    direct["n"] = 0
    slow, slow_tables = traced_run(tmp_path, "slow", overrides, seed)
    assert direct["n"] == 0  # the reference path: every BEACON through broadcast()
    assert slow.keys() == fast.keys()
    diff = differing_keys(fast, slow)
    assert diff == [], {k: (fast[k], slow[k]) for k in diff}
    assert fast_tables == slow_tables


def test_a_wrapped_broadcast_sees_every_beacon():
    """A spy on Network.broadcast (a test's, a tool's) is not bypassed by the fast path."""
    sim = Simulation(load_config(overrides=["sim.max_time=20"], seed=0))
    seen = []
    real = sim.network.broadcast

    def spy(src, kind, data):
        seen.append(kind)
        real(src, kind, data)

    sim.network.broadcast = spy
    sim.run()
    assert seen.count("BEACON") == sim.network.counters.sent["BEACON"] > 0


# --------------------------------------------------------------------------- KHOPCA
WEIGHTS = st.integers(-2, 9)


@settings(max_examples=400, deadline=None)
@given(w=WEIGHTS, own=st.integers(0, 12), max_w=st.integers(1, 8), min_w=st.integers(-1, 1),
       nbrs=st.dictionaries(st.integers(0, 12), WEIGHTS, max_size=8))
def test_khopca_weight_equals_the_builtin_max_and_the_weight_map_rules(w, own, max_w, min_w,
                                                                       nbrs):
    beacons = {j: Beacon(j, np.zeros(3), v, "DUAV", 0, 1, False, 0.0) for j, v in nbrs.items()}
    got = khopca_weight(w, beacons, own, max_w, min_w)
    assert got == khopca_update_beacons(w, beacons, own, max_w, min_w)
    assert got == khopca_update(w, nbrs, own, max_w, min_w)


# --------------------------------------------------------------------------- tables and rows
@settings(max_examples=150, deadline=None)
@given(st.lists(st.integers(0, 5), max_size=30),
       st.lists(st.sampled_from([0.02, 0.1, 0.5, 2.5]), min_size=30, max_size=30))
def test_view_is_what_current_copies(sends, gaps):
    """view() and current() show the same entries in the same order; only current copies."""
    tab = NeighborTable(2.0)
    t = 0.0
    for src, gap in zip(sends, gaps, strict=False):  # one latency: receptions due in order
        tab.expect(Beacon(src, np.zeros(3), 0, "UAV", -1, 0, False, t + 0.05))
        t += gap
        copy = tab.current(t)
        view = tab.view(t)
        assert copy is not view and list(copy.items()) == list(view.items())
        assert view is tab.view(t)  # the table's own map


def _fresh(code: np.ndarray, tables: list) -> tuple:
    rows = AheadRowsDense(tables, 0, code.shape[0])
    out = rows.update(code)
    return out, [rows.candidates(s) for s in range(code.shape[0])]


@settings(max_examples=150, deadline=None)
@given(st.integers(1, 6).flatmap(lambda n: st.lists(
    st.lists(st.lists(st.integers(0, 2), min_size=n + 2, max_size=n + 2), min_size=n,
             max_size=n), min_size=1, max_size=6)), st.booleans())
def test_incremental_rows_and_candidates_equal_rows_built_afresh(codes, missing):
    n, m = len(codes[0]), len(codes[0][0])
    tables: list = [NeighborTable(1.0) for _ in range(m)]
    if missing:
        tables[-1] = None  # a receiver without a table: its senders' rows are None
    rows = AheadRowsDense(tables, 0, n)
    for c in codes:
        code = np.array(c, dtype=np.uint8)
        out = rows.update(code)
        want, cands = _fresh(code, tables)
        assert out == want
        assert [rows.candidates(s) for s in range(n)] == cands
        assert cands == [np.flatnonzero(code[s]).tolist() for s in range(n)]
