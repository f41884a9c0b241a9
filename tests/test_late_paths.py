"""The late phase of a large swarm (mean degree ~30): fast paths against their plain forms.

Each fast path must give the very floats (and ids, and order) of the plain
code it replaces, bit for bit.
"""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from duavnet.pair_geometry import pair_distances

#: any float, infinities, NaN and both zeros included
_ANY = st.floats(allow_nan=True, allow_infinity=True, width=64) | st.sampled_from(
    [0.0, -0.0, 1e-300, 1e300, 1e154, 1.0])


@settings(max_examples=200, deadline=None)
@given(st.integers(1, 40).flatmap(lambda m: st.tuples(
    arrays(np.float64, (m, 3), elements=_ANY),
    st.lists(st.tuples(st.integers(0, m - 1), st.integers(0, m - 1)), max_size=80))))
def test_pair_distances_equal_the_rows_form(case):
    """By columns, the distances are the (K, 3) form's of Kinematics.within, bit for bit."""
    pos, pairs = case
    rows = np.array([i for i, _ in pairs], dtype=np.int64)
    ids = np.array([j for _, j in pairs], dtype=np.int64)
    diff = pos[ids] - pos[rows]  # == Kinematics.within's pos[idx] - pos[i]
    with np.errstate(all="ignore"):
        want = np.sqrt(np.add.reduce(diff * diff, axis=1))
        got = pair_distances(pos, rows, ids)
    assert got.dtype == want.dtype and got.shape == want.shape
    assert got.tobytes() == want.tobytes()
    with np.errstate(all="ignore"):  # TreePairs.within's norms: pos[i] - pos[j] of pairs (i, j)
        norms = np.linalg.norm(pos[rows] - pos[ids], axis=1)
        assert pair_distances(pos, ids, rows).tobytes() == norms.tobytes()


@settings(max_examples=100, deadline=None)
@given(st.data(), st.integers(1, 16))
def test_large_rows_when_every_candidate_receives(data, m):
    """With every candidate live and received (the rows' shortcut), each row is its
    candidates' tables in id order (None if one has no table) and nothing is out of range."""
    from duavnet.ahead import large_rows

    n = data.draw(st.integers(1, m))
    rows = [sorted(data.draw(st.sets(st.integers(0, m - 1), max_size=6)) - {i})
            for i in range(m)]
    starts = np.cumsum([0, *map(len, rows)]).tolist()
    ids = np.array([j for row in rows for j in row], dtype=np.int64)
    none = data.draw(st.booleans())
    tables = [None if none and j % 3 == 0 else object() for j in range(m)]
    tabs, oor = large_rows((starts, ids, np.zeros(len(ids))), np.ones(m, dtype=bool),
                           np.ones(len(ids), dtype=bool), tables, n)
    assert oor == [0] * n
    for i in range(n):
        got = [tables[j] for j in rows[i]]
        if any(t is None for t in got):
            assert tabs[i] is None
        else:
            assert len(tabs[i]) == len(got)
            assert all(x is y for x, y in zip(tabs[i], got, strict=True))
