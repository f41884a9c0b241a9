"""A neighbour table's dict is replaced by a compact copy once its block grew past its entries.

:func:`duavnet.neighbors.compacted` and :func:`~duavnet.neighbors.fresh_size`:
the items and their order are those of a table that never compacts (a
plain dict with the same receptions and expiries), and a table whose
neighbours come and go keeps a block no larger than a fresh copy's.
"""

from __future__ import annotations

import sys

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from duavnet.messages import Beacon
from duavnet.neighbors import NeighborTable, compacted, fresh_size

TIMEOUT = 3.0


def _beacon(src: int, at: float) -> Beacon:
    return Beacon(src, np.zeros(3), src % 7, "UAV", -1, 0, False, at)


def _fresh_size(n: int) -> int:
    fresh: dict[int, None] = {}
    fresh.update(dict.fromkeys(range(n)))
    return sys.getsizeof(fresh)


@settings(max_examples=300, deadline=None)
@given(st.lists(st.tuples(st.sampled_from(["hear", "hear", "hear", "read", "forget"]),
                          st.integers(0, 120), st.sampled_from([0.0, 0.1, 0.7, 2.5])),
                max_size=400))
def test_views_are_those_of_a_plain_dict(steps):
    """Every view shows the plain dict's items in its order, however often it was replaced."""
    table = NeighborTable(TIMEOUT)
    plain: dict[int, Beacon] = {}
    now = 0.0
    for op, src, dt in steps:
        now += dt
        if op == "hear":
            b = _beacon(src, now)
            table.heard(b)
            plain[src] = b
        elif op == "forget":
            table.forget(src)
            plain.pop(src, None)
        else:
            view = table.view(now)
            for k in [k for k, b in plain.items() if b.heard_at < now - TIMEOUT]:
                del plain[k]
            assert list(view.items()) == list(plain.items())
    view = table.view(now + 10 * TIMEOUT)
    assert list(view.items()) == []


def test_a_churning_table_stays_compact():
    """Neighbours that come and go (one new a tick, 29 heard) leave the block of a fresh copy.

    Without the copy CPython's dict grows to a block for three times its
    entries and never shrinks: this loop alone makes it about twice the size.
    """
    table = NeighborTable(TIMEOUT)
    plain: dict[int, Beacon] = {}
    biggest_plain = 0
    for t in range(400):
        now = float(t)
        for src in range(t, t + 29):  # the senders of this tick: one new, one gone
            b = _beacon(src, now)
            table.heard(b)
            plain[src] = b
        view = table.view(now + 0.5)
        for k in [k for k, b in plain.items() if b.heard_at < now + 0.5 - TIMEOUT]:
            del plain[k]
        assert list(view.items()) == list(plain.items())
        assert sys.getsizeof(view) <= _fresh_size(len(view))
        biggest_plain = max(biggest_plain, sys.getsizeof(plain))
    assert sys.getsizeof(table.view(400.5)) == _fresh_size(len(table.view(400.5)))
    assert biggest_plain > _fresh_size(len(plain))  # the plain dict did grow past its entries


def test_compacted_copies_only_a_grown_dict():
    """A fresh dict is returned as it is; a grown one is copied, items in order."""
    d = {k: None for k in range(29)}
    assert compacted(d) is d
    grown: dict[int, None] = {}
    for k in range(200):
        grown[k] = None
    for k in range(180):
        del grown[k]
    out = compacted(grown)
    assert out is not grown
    assert list(out.items()) == list(grown.items())
    assert sys.getsizeof(out) == _fresh_size(20) < sys.getsizeof(grown)
    assert compacted(out) is out
    empty: dict[int, None] = {}
    assert compacted(empty) is empty
    assert fresh_size(20) == _fresh_size(20)
