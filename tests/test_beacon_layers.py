"""Layers taken off the BEACON loop (issue 17, session 12), each against its plain path.

- ``NeighborTable.view``: the same table as ``_settle`` then the expiry, on
  random interleavings of receptions and reads;
- ``AheadRowsLarge`` (a large swarm's ahead rows from a table array made once)
  against ``large_rows``, over sequences of steps (ball rows, liveness, verdicts);
- ``AheadRowsCache.now`` (the rows of this step without asking the kinematics
  for the key) against ``get`` with the key, on whole large-swarm runs.
"""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from run_helpers import differing_keys

from duavnet.ahead import AheadRowsCache, AheadRowsLarge, large_rows
from duavnet.messages import Beacon
from duavnet.neighbors import NeighborTable


def _reference_view(tab: NeighborTable, now: float) -> dict[int, Beacon]:
    """``view`` as it was: ``_settle`` whenever something is pending, then the expiry."""
    if tab._pending:
        tab._settle(now)
    limit = now - tab.timeout
    if not tab._oldest >= limit:
        entries = tab._entries
        for k in [k for k, b in entries.items() if b.heard_at < limit]:
            del entries[k]
        tab._oldest = min((b.heard_at for b in entries.values()), default=float("inf"))
    return tab._entries


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 5), st.sampled_from([0.0, 0.01, 0.05, 0.3, 1.7]),
                          st.booleans()), max_size=40),
       st.sampled_from([0.0, 0.05, 0.2]))
def test_view_settles_as_settle_does(steps, latency):
    """Receptions (one latency: due in send order) and reads at random times, some at
    exactly a reception's due time: the fast view and the reference give the same
    entries in the same order, the same pending list and the same expiry bound."""
    fast, slow = NeighborTable(1.0), NeighborTable(1.0)
    t = 0.0
    for src, gap, read in steps:
        b = Beacon(src, np.zeros(3), src, "UAV", -1, 0, False, t + latency)
        fast.expect(b)
        slow.expect(b)
        t += gap
        if read:
            got, want = fast.view(t), _reference_view(slow, t)
            assert list(got.items()) == list(want.items())
            assert fast._pending == slow._pending and fast._oldest == slow._oldest


def _ball(m: int, draw) -> tuple[list[int], np.ndarray, np.ndarray]:
    rows = [sorted(draw(st.sets(st.integers(0, m - 1), max_size=5)) - {i}) for i in range(m)]
    starts = [0]
    for row in rows:
        starts.append(starts[-1] + len(row))
    ids = np.array([j for row in rows for j in row], dtype=np.int64)
    return starts, ids, np.zeros(len(ids))


@settings(max_examples=150, deadline=None)
@given(data=st.data(), m=st.integers(1, 12), missing=st.booleans())
def test_large_rows_from_one_table_array_equal_rows_built_afresh(data, m, missing):
    """A sequence of steps, each new ball rows or the same ones again (who reaches whom
    unchanged), with liveness and the range model's verdicts drawn per step."""
    n = data.draw(st.integers(1, m))
    tables: list = [NeighborTable(1.0) for _ in range(m)]
    if missing:
        tables[data.draw(st.integers(0, m - 1))] = None
    kept = AheadRowsLarge(tables, 0)
    ball = _ball(m, data.draw)
    alive = np.ones(m, dtype=bool)
    received = np.ones(len(ball[1]), dtype=bool)
    for _ in range(data.draw(st.integers(1, 6))):
        change = data.draw(st.sampled_from(["same", "ball", "alive", "received"]))
        if change == "ball":
            ball = _ball(m, data.draw)
            received = np.ones(len(ball[1]), dtype=bool)
        elif change == "alive":
            alive = np.array(data.draw(st.lists(st.booleans(), min_size=m, max_size=m)))
        elif change == "received":
            received = np.array(data.draw(st.lists(st.booleans(), min_size=len(ball[1]),
                                                   max_size=len(ball[1]))), dtype=bool)
        ball = (list(ball[0]), ball[1].copy(), ball[2])  # a new step: new arrays
        got = kept.rows(ball, alive, received, n)
        want = large_rows(ball, alive, received, tables, n)
        assert got[1] == want[1]
        assert len(got[0]) == len(want[0]) == n
        for g, w in zip(got[0], want[0], strict=True):
            assert (g is None and w is None) or (g is not None and w is not None
                                                 and len(g) == len(w)
                                                 and all(a is b for a, b in zip(g, w, strict=True)))


def test_rows_of_this_step_are_those_the_key_gives(monkeypatch):
    """A whole 150-dUAV run (large-swarm rows): wherever ``now`` answers, the rows
    are those ``_ahead_rows`` finds with the kinematics' key (the same object), and the
    record is that of a run that always asks with the key."""
    from duavnet.config import build_config
    from duavnet.network_ahead import AheadDelivery
    from duavnet.simulation import Simulation

    over = [("swarm.n_duavs", 150), ("zone.size", [1305.0] * 3), ("sim.max_time", 25.0)]
    checked = {"n": 0}
    real = AheadDelivery._ahead_receivers

    def checking(self, src, now):
        got = self._ahead.now(self.kin.version, self.kin.alive_version, self.channel.range,
                              self._attach_count)
        if got is not False:
            checked["n"] += 1
            assert self._ahead_rows() is got
        return real(self, src, now)

    monkeypatch.setattr(AheadDelivery, "_ahead_receivers", checking)
    fast = Simulation(build_config({}, over)).run()
    assert checked["n"] > 1000
    monkeypatch.setattr(AheadDelivery, "_ahead_receivers", real)
    monkeypatch.setattr(AheadRowsCache, "now", lambda self, *a: False)
    slow = Simulation(build_config({}, over)).run()
    diff = [k for k in differing_keys(fast, slow) if k != "wall_time_s"]
    assert diff == [], {k: (fast[k], slow[k]) for k in diff}
