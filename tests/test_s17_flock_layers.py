"""The flock means summed layer by layer equal the plain per-group mean, bit for bit (issue 17).

:func:`duavnet.protocols.flock_layers.layered_means` (what
:func:`~duavnet.protocols.steering.flock_means_rows` uses over
``steering.LAID_ROWS`` laid-out rows) takes the groups longest first and adds
row ``k`` of every group that has one to the running sums, one layer after the
other; the reference is :func:`~duavnet.protocols.steering.flock_mean` of each
group (numpy's ``add.reduce`` from ``+0.0``, row after row) and a plain Python
loop. Each test runs with ``LAID_ROWS`` as it is (small draws: the laid-out
path) and 0 (every draw: the layers).
"""

from __future__ import annotations

from contextlib import contextmanager

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from duavnet.messages import Beacon, BeaconPositions
from duavnet.pair_geometry import PositionRows
from duavnet.protocols import flock_layers, steering
from duavnet.protocols.steering import flock_mean, flock_means_rows

#: finite floats of mixed magnitudes and both zeros: sums whose order shows in the last bits
_MIXED = st.one_of(st.floats(-1e300, 1e300, allow_nan=False, allow_infinity=False, width=64),
                   st.sampled_from([0.0, -0.0, 1e16, -1e16, 1.0, -1.0, 5e-324]))


def _bits(a) -> bytes:
    return np.ascontiguousarray(a, dtype=np.float64).tobytes()


def _plain_mean(rows) -> bytes:
    """The rows added one after the other from +0.0 in Python floats, divided by their count."""
    s = [0.0, 0.0, 0.0]
    for r in rows:
        for c in range(3):
            s[c] += float(r[c])
    return _bits([v / len(rows) for v in s])


@st.composite
def _groups(draw, max_size: int = 90):
    """Sizes (many equal: runs of one length), a block of rows, and which rows each group has."""
    pool = draw(st.lists(st.integers(1, max_size), min_size=1, max_size=5))
    sizes = draw(st.lists(st.sampled_from(pool), min_size=1, max_size=40))
    m = draw(st.integers(1, 60))
    block = draw(arrays(np.float64, (m, 3), elements=_MIXED))
    rows = [[draw(st.integers(0, m - 1)) for _ in range(n)] for n in sizes]
    return block, rows


#: LAID_ROWS as configured (these small draws: laid out) and 0 (every draw: the layers)
PATHS = pytest.mark.parametrize("laid_rows", [None, 0], ids=["laid", "layers"])


@contextmanager
def _path(laid_rows):
    """flock_means_rows with ``LAID_ROWS = laid_rows`` (None: as it is); yields the layer calls."""
    calls = []
    real = flock_layers.layered_means
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(steering, "layered_means",
                   lambda lists, counts: calls.append(len(lists)) or real(lists, counts))
        if laid_rows is not None:
            mp.setattr(steering, "LAID_ROWS", laid_rows)
        yield calls


def _beacon_groups(block: np.ndarray, rows: list[list[int]], missing: frozenset = frozenset()):
    """BeaconPositions of one step's rows, as a large swarm's plans hold them (bytes carried)."""
    pr = PositionRows(block)
    raws = pr.raws()
    out = []
    for g, ids in enumerate(rows):
        out.append(BeaconPositions([
            Beacon(i, pr.rows[i], 1, "UAV", -1, 0, False, 0.5, None,
                   None if (g, k) in missing else raws[i]) for k, i in enumerate(ids)]))
    return out


@PATHS
@settings(max_examples=200, deadline=None)
@given(drawn=_groups())
def test_layered_means_of_beacon_bytes_are_each_group_s_mean(laid_rows, drawn):
    block, rows = drawn
    groups = _beacon_groups(block, rows)
    with _path(laid_rows) as calls:
        got = flock_means_rows(groups)
    assert calls == ([] if laid_rows is None else [len(rows)])  # the path asked for
    assert got.shape == (len(rows), 3)
    for g, ids in enumerate(rows):
        positions = [block[i] for i in ids]
        assert _bits(got[g]) == _bits(flock_mean(positions)) == _plain_mean(positions)


@PATHS
@settings(max_examples=150, deadline=None)
@given(drawn=_groups(), data=st.data())
def test_a_beacon_without_bytes_takes_the_positions_with_the_same_floats(laid_rows, drawn, data):
    block, rows = drawn
    g = data.draw(st.integers(0, len(rows) - 1))
    k = data.draw(st.integers(0, len(rows[g]) - 1))
    with _path(laid_rows):
        with_bytes = flock_means_rows(_beacon_groups(block, rows))
        without = flock_means_rows(_beacon_groups(block, rows, frozenset({(g, k)})))
        lists = flock_means_rows([[block[i] for i in ids] for ids in rows])
    assert _bits(without) == _bits(with_bytes) == _bits(lists)


@PATHS
@settings(max_examples=150, deadline=None)
@given(drawn=_groups(max_size=40), rnd=st.randoms(use_true_random=False))
def test_the_means_follow_their_groups_in_any_order(laid_rows, drawn, rnd):
    block, rows = drawn
    perm = list(range(len(rows)))
    rnd.shuffle(perm)
    with _path(laid_rows):
        got = flock_means_rows(_beacon_groups(block, rows))
        shuffled = flock_means_rows(_beacon_groups(block, [rows[p] for p in perm]))
    assert _bits(shuffled) == _bits(got[perm])


def test_each_layer_joins_one_row_of_each_group_long_enough(monkeypatch):
    """No stacked block of all rows: layer k joins the bytes of row k of every group with more
    than k rows (longest first), and nothing else."""
    sizes = [3, 1, 5, 3, 2, 5]
    block = np.arange(3.0 * sum(sizes)).reshape(-1, 3) * 0.25
    cut = np.cumsum([0, *sizes]).tolist()
    rows = [list(range(a, b)) for a, b in zip(cut[:-1], cut[1:], strict=True)]
    joined = []
    real = flock_layers.byte_layers

    def spying(by_length, lengths, sizes):
        for layer in real(by_length, lengths, sizes):
            joined.append(layer.copy())
            yield layer

    monkeypatch.setattr(flock_layers, "byte_layers", spying)
    monkeypatch.setattr(steering, "LAID_ROWS", 0)
    got = flock_means_rows(_beacon_groups(block, rows))
    longest_first = [rows[g] for g in (2, 5, 0, 3, 4, 1)]  # stable: equal lengths keep order
    assert len(joined) == max(sizes)
    for k, layer in enumerate(joined):
        want = [block[ids[k]] for ids in longest_first if len(ids) > k]
        assert _bits(layer) == _bits(want)
    for g, ids in enumerate(rows):
        assert _bits(got[g]) == _bits(flock_mean([block[i] for i in ids]))


def test_the_laid_out_path_is_kept_for_few_rows_and_the_layers_above():
    """K_max x G up to LAID_ROWS: laid out (no layers); one more: the layers."""
    block = np.arange(30.0).reshape(-1, 3)
    few = _beacon_groups(block, [[0, 1, 2]] * (steering.LAID_ROWS // 3))
    more = _beacon_groups(block, [[0, 1, 2]] * (steering.LAID_ROWS // 3 + 1))
    with _path(None) as calls:
        a, b = flock_means_rows(few), flock_means_rows(more)
    assert calls == [len(more)]
    assert _bits(a[0]) == _bits(b[-1]) == _bits(flock_mean([block[0], block[1], block[2]]))
