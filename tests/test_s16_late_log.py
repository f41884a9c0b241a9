"""The late-phase layers of session 16 on the neighbour tables, each against its plain path.

- ``PendingLog`` (one item per BEACON stored ahead) against ``expect_all`` (a
  pending pair per table), on random interleavings of receptions stored
  ahead, receptions heard at once, reads and deaths;
- ``NeighborTable.none_accepts`` against a walk over the view.
"""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from duavnet.messages import Beacon
from duavnet.neighbors import NeighborTable, PendingLog, expect_all, hear_all

N_TABLES = 4

_step = st.tuples(
    st.sampled_from(["ahead", "ahead", "ahead", "hear", "read", "kill"]),
    st.integers(0, 5),  # sender
    st.sets(st.integers(0, N_TABLES - 1), max_size=N_TABLES),  # receivers
    st.sampled_from([0.0, 0.01, 0.05, 0.3, 1.7]),  # time to the next step
    st.booleans(),  # accept
)


def _beacon(src: int, at: float, accept: bool) -> Beacon:
    return Beacon(src, np.zeros(3), src, "UAV", -1, 0, accept, at)


def _same(fast: NeighborTable, slow: NeighborTable) -> None:
    """The same entries in the same order; the log-fed table's expiry bound a lower bound."""
    assert list(fast._entries.items()) == list(slow._entries.items())
    if fast._entries:
        assert fast._oldest <= min(b.heard_at for b in fast._entries.values())


@settings(max_examples=300, deadline=None)
@given(st.lists(_step, max_size=60), st.sampled_from([0.0, 0.05, 0.2]))
def test_log_is_expect_all(steps, latency):
    """Tables fed by one PendingLog show, at every read, the entries (in order), the
    expiry bound, the receptions in flight and the dead counts of tables fed by
    expect_all; a read of one table may settle the others (never seen in between)."""
    log = PendingLog()
    fast = [NeighborTable(1.0) for _ in range(N_TABLES)]
    slow = [NeighborTable(1.0) for _ in range(N_TABLES)]
    for tab in fast:
        log.feed(tab)
    dead: set[int] = set()
    t = 0.0
    for kind, src, who, gap, accept in steps:
        live = sorted(who - dead)
        if kind == "ahead" and live:
            b = _beacon(src, t + latency, accept)
            log.add([fast[i] for i in live], b)
            expect_all([slow[i] for i in live], b)
        elif kind == "hear" and live:
            b = _beacon(src, t, accept)
            hear_all([fast[i] for i in live], b)
            hear_all([slow[i] for i in live], b)
        elif kind == "read":
            for i in live:
                assert fast[i].in_flight(t) == slow[i].in_flight(t)
                got, want = fast[i].view(t), slow[i].view(t)
                assert list(got.items()) == list(want.items())
                _same(fast[i], slow[i])
        elif kind == "kill" and live:
            i = live[0]
            assert fast[i].cancel_pending(t) == slow[i].cancel_pending(t)
            _same(fast[i], slow[i])
            dead.add(i)
        t += gap
    end = t + 0.5
    for f, s in zip(fast, slow, strict=True):
        assert list(f.view(end).items()) == list(s.view(end).items())
        _same(f, s)


def test_log_keeps_an_item_until_strictly_after_its_time():
    log = PendingLog()
    tab = NeighborTable(5.0)
    log.feed(tab)
    log.add([tab], _beacon(1, 1.0, False))
    assert log.next_at == 1.0
    assert tab.view(1.0) == {} and tab.in_flight(1.0) == 1
    assert list(tab.view(1.5)) == [1] and log.next_at == float("inf")


@settings(max_examples=300, deadline=None)
@given(st.lists(_step, max_size=40), st.sampled_from([0.0, 0.05, 0.2]))
def test_none_accepts_only_when_no_entry_accepts(steps, latency):
    """Whenever none_accepts says True, no beacon of the view accepts; it says False for
    any mapping that is not the table's own dict."""
    log = PendingLog()
    tabs = [NeighborTable(1.0) for _ in range(N_TABLES)]
    for tab in tabs:
        log.feed(tab)
    t = 0.0
    said_true = 0
    for kind, src, who, gap, accept in steps:
        receivers = [tabs[i] for i in sorted(who)]
        if kind in ("ahead", "kill") and receivers:
            log.add(receivers, _beacon(src, t + latency, accept))
        elif kind == "hear" and receivers:
            hear_all(receivers, _beacon(src, t, accept))
        else:
            for tab in tabs:
                view = tab.view(t)
                if tab.none_accepts(view, t):
                    said_true += 1
                    assert not any(b.accept for b in view.values())
                assert not tab.none_accepts(dict(view), t)
        t += gap
    assert said_true >= 0


def test_none_accepts_after_the_timeout():
    tab = NeighborTable(1.0)
    tab.heard(_beacon(1, 0.0, True))
    assert not tab.none_accepts(tab.view(0.5), 0.5)  # an accepting entry is there
    tab.heard(_beacon(2, 0.6, False))
    assert tab.none_accepts(tab.view(1.2), 1.2)  # it expired; the other does not accept
    assert list(tab.view(1.2)) == [2]


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.booleans(), st.integers(0, 3), st.sets(st.integers(0, 3)),
                          st.sampled_from([0.0, 0.05, 0.4])), max_size=30),
       st.lists(st.booleans(), min_size=4, max_size=4))
def test_hear_all_on_mixed_tables_is_heard(steps, fed):
    """hear_all over tables of which some are fed by a log (any order) stores what
    heard() on each one stores, after the log's items due before it."""
    log = PendingLog()
    fast = [NeighborTable(1.0) for _ in range(4)]
    slow = [NeighborTable(1.0) for _ in range(4)]
    for tab, f in zip(fast, fed, strict=True):
        if f:
            log.feed(tab)
    t = 0.0
    for ahead, src, who, gap in steps:
        order = sorted(who, reverse=src % 2 == 1)
        b = _beacon(src, t + (0.05 if ahead else 0.0), src == 2)
        if ahead:
            fed_ones = [i for i in order if fed[i]]
            log.add([fast[i] for i in fed_ones], b)
            expect_all([slow[i] for i in fed_ones], b)
        else:
            hear_all([fast[i] for i in order], b)
            for i in order:
                slow[i].heard(b)
        t += gap
    for f, s in zip(fast, slow, strict=True):
        assert list(f.view(t + 0.1).items()) == list(s.view(t + 0.1).items())
        _same(f, s)
