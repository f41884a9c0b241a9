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


# --------------------------------------------------------------------------- the flock's bytes
def _bits(a):
    return np.asarray(a, dtype=np.float64).tobytes()


def _beacons_of(block: np.ndarray, ids: list[int], with_raw: list[bool]):
    """Beacons of the rows ``ids`` of one step's PositionRows, with or without their bytes."""
    from duavnet.messages import Beacon
    from duavnet.pair_geometry import PositionRows

    rows = PositionRows(block)
    return [Beacon(i, rows.rows[i], 1, "UAV", -1, 0, False, 0.05, None,
                   rows.raws()[i] if keep else None) for i, keep in zip(ids, with_raw, strict=True)]


@st.composite
def _beacon_groups(draw):
    """Groups of beacons of one step (rows of any floats), some maybe without their bytes."""
    m = draw(st.integers(1, 40))
    block = draw(arrays(np.float64, (m, 3), elements=_ANY))
    sizes = draw(st.lists(st.integers(1, 30), min_size=1, max_size=8))
    ids = [draw(st.integers(0, m - 1)) for _ in range(sum(sizes))]
    missing = draw(st.booleans())
    with_raw = [not (missing and draw(st.booleans())) for _ in ids]
    beacons = _beacons_of(block, ids, with_raw)
    cut = np.cumsum([0, *sizes]).tolist()
    return [beacons[a:b] for a, b in zip(cut[:-1], cut[1:], strict=True)]


@settings(max_examples=200, deadline=None)
@given(_beacon_groups())
def test_flock_means_from_beacon_bytes_equal_the_position_lists(groups):
    """A FLOCK plan's BeaconPositions give the means of the lists of positions, bit for bit
    (stacked from the beacons' bytes, or from the arrays when one has none)."""
    from duavnet.messages import BeaconPositions
    from duavnet.protocols.steering import flock_mean, flock_means_rows

    lists = [[b.pos for b in g] for g in groups]
    with np.errstate(all="ignore"):
        want = flock_means_rows(lists)
        got = flock_means_rows([BeaconPositions(list(g)) for g in groups])
        assert _bits(got) == _bits(want)
        for i, g in enumerate(lists):
            assert _bits(got[i]) == _bits(flock_mean(g))
            assert _bits(flock_mean(BeaconPositions(groups[i]))) == _bits(flock_mean(g))


def test_beacon_bytes_are_the_rows_bytes_and_used_when_all_there(monkeypatch):
    """PositionRows.raws are the rows' tobytes(); a float32 block has none; the stacking takes
    the bytes exactly when every beacon has them."""
    from duavnet.messages import BeaconPositions
    from duavnet.pair_geometry import PositionRows
    from duavnet.protocols import steering

    block = np.arange(12.0).reshape(4, 3) * 0.1
    rows = PositionRows(block)
    assert rows.raws() == [r.tobytes() for r in rows.rows]
    assert PositionRows(block.astype(np.float32)).raws() == [None] * 4
    calls = []
    monkeypatch.setattr(steering, "_stack3_read_only",
                        lambda v: calls.append(len(v)) or steering._stack3(v))
    full = [BeaconPositions(_beacons_of(block, [0, 1, 3], [True] * 3))]
    part = [BeaconPositions(_beacons_of(block, [0, 1, 3], [True, False, True]))]
    assert _bits(steering.flock_means_rows(full)) == _bits(steering.flock_means_rows(part))
    assert calls == [3]  # the group with a beacon without its bytes only
    b = full[0].beacons[0]
    assert b._replace(heard_at=2.0).raw == b.raw
    assert b._replace(pos=np.ones(3)).raw is None  # other floats: their bytes are not these


def test_large_swarm_flock_plans_carry_every_position_s_bytes(monkeypatch):
    """In a large swarm (over DENSE_LIMIT) the BEACONs carry their positions' bytes: the flock
    step stacks them from the bytes, and they are the positions' own."""
    from duavnet.config import build_config
    from duavnet.messages import BeaconPositions
    from duavnet.protocols import mission as mission_mod
    from duavnet.simulation import Simulation

    seen = {"groups": 0, "raw": 0, "entries": 0}
    real = mission_mod.steer_rows

    def counting(ids, plans, pos, vmax, out):
        for p in plans:
            if p[0] == "flock":
                assert type(p[1]) is BeaconPositions
                seen["groups"] += 1
                for b in p[1].beacons:
                    seen["entries"] += 1
                    if b.raw is not None:
                        assert b.raw == b.pos.tobytes()
                        seen["raw"] += 1
        real(ids, plans, pos, vmax, out)

    monkeypatch.setattr(mission_mod, "steer_rows", counting)
    cfg = build_config({}, [("swarm.n_duavs", 150), ("zone.size", [980.0, 980.0, 980.0]),
                            ("sim.max_time", 12.0), ("sim.seed", 0)])
    sim = Simulation(cfg, keep_events=False)
    sim.start()
    sim.env.run(until=12.0)
    assert seen["groups"] > 100
    assert seen["raw"] == seen["entries"] > 0


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(allow_nan=False, width=64) | st.sampled_from([0.0, -0.0]),
                max_size=40))
def test_oldest_heard_is_min_of_the_reception_times(times):
    """The table's loop finds min(heard_at), the same float (-0.0 against 0.0 included)."""
    from duavnet.messages import Beacon
    from duavnet.neighbors import oldest_heard

    entries = {i: Beacon(i, np.zeros(3), 0, "UAV", -1, 0, False, t) for i, t in enumerate(times)}
    want = min((b.heard_at for b in entries.values()), default=float("inf"))
    got = oldest_heard(entries)
    assert np.float64(got).tobytes() == np.float64(want).tobytes()


@settings(max_examples=100, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 30), st.booleans(), st.integers(0, 3)), max_size=60))
def test_a_table_s_keys_are_its_beacons_senders(ops):
    """Balanced._try_join reads a candidate's id as b.id, not the key: every key of a
    NeighborTable's view is its beacon's sender, whatever was heard, expected or forgotten."""
    from duavnet.messages import Beacon
    from duavnet.neighbors import NeighborTable

    tab = NeighborTable(6.0)
    t = 0.0
    for sender, ahead, forget in ops:
        t += 0.3
        b = Beacon(sender, np.zeros(3), 0, "UAV", -1, 0, True, t)
        tab.expect(b) if ahead else tab.heard(b)
        if forget == 0:
            tab.forget(sender)
        assert all(k == v.id for k, v in tab.view(t - 0.1).items())
    assert all(k == v.id for k, v in tab.view(t + 1.0).items())


@settings(max_examples=100, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 12), st.sets(st.integers(0, 5), max_size=6),
                          st.booleans()), max_size=40))
def test_hear_all_is_heard_on_every_table(ops):
    """hear_all's loop (heard written out) leaves every table as heard() does: the same
    entries in the same order, the same oldest bound and pending receptions."""
    from duavnet.messages import Beacon
    from duavnet.neighbors import NeighborTable, expect_all, hear_all

    fast = [NeighborTable(6.0) for _ in range(6)]
    slow = [NeighborTable(6.0) for _ in range(6)]
    t = 0.0
    for sender, who, ahead in ops:
        t += 0.25
        b = Beacon(sender, np.zeros(3), 0, "UAV", -1, 0, True, t)
        if ahead:
            expect_all([fast[i] for i in sorted(who)], b)
            expect_all([slow[i] for i in sorted(who)], b)
        else:
            hear_all([fast[i] for i in sorted(who)], b)
            for i in sorted(who):
                slow[i].heard(b)
    for f, s in zip(fast, slow, strict=True):
        assert list(f._entries.items()) == list(s._entries.items())
        assert f._oldest == s._oldest and f._pending == s._pending


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 8), st.floats(0.0, 0.4), st.booleans()), max_size=80),
       st.floats(0.5, 3.0))
def test_pending_receptions_show_as_heard_in_order(ops, timeout):
    """Receptions stored ahead (expect) and read at any time in between (the due prefix, all
    due, none due) leave the table's view as a plain dict fed in order and pruned at reads."""
    from duavnet.messages import Beacon
    from duavnet.neighbors import NeighborTable

    tab = NeighborTable(timeout)
    ref: dict[int, Beacon] = {}
    todo: list[Beacon] = []
    t = 0.0
    for sender, gap, read in ops:
        t += gap
        b = Beacon(sender, np.zeros(3), 0, "UAV", -1, 0, True, t + 0.05)
        tab.expect(b)
        todo.append(b)
        if read:
            now = t + 0.05 * (sender % 3)  # before, at or after the last one's heard_at
            while todo and todo[0].heard_at < now:
                due = todo.pop(0)
                ref[due.id] = due
            for k in [k for k, v in ref.items() if v.heard_at < now - timeout]:
                del ref[k]
            assert list(tab.view(now).items()) == list(ref.items())
            assert tab.in_flight(now) == len(todo)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-10.0, 10.0) | st.sampled_from([0.0, -0.0, 1.0]), max_size=40),
       st.floats(-10.0, 10.0) | st.sampled_from([0.0, -0.0, 1.0]))
def test_prune_stale_is_the_delete_then_the_oldest(times, limit):
    """One pass (prune_stale) leaves the entries, in order, and finds the oldest float of the
    two passes it replaces (delete the stale ones, then oldest_heard)."""
    from duavnet.messages import Beacon
    from duavnet.neighbors import oldest_heard, prune_stale

    beacons = [Beacon(i, np.zeros(3), 0, "UAV", -1, 0, False, t) for i, t in enumerate(times)]
    fast = {b.id: b for b in beacons}
    slow = dict(fast)
    got = prune_stale(fast, limit)
    for k in [k for k, b in slow.items() if b.heard_at < limit]:
        del slow[k]
    want = oldest_heard(slow)
    assert [(k, id(b)) for k, b in fast.items()] == [(k, id(b)) for k, b in slow.items()]
    assert np.float64(got).tobytes() == np.float64(want).tobytes()
