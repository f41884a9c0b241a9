"""The mission's steering computed for the whole swarm at once equals the per-dUAV path.

:func:`duavnet.protocols.steering.steer_rows` must return, for every node, the
very floats of :func:`~duavnet.protocols.steering.steer` (the plain reference
path, one dUAV at a time); whole runs with ``PaperMission.batched`` on and off
must give identical records and traces.
"""

from __future__ import annotations

import math
from collections import Counter

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from run_helpers import differing_keys, traced_run

import duavnet.protocols.mission as mission_mod
from duavnet.protocols.mission import PaperMission
from duavnet.protocols.steering import (
    CHASE,
    FLOCK,
    FOLLOW,
    HOVER,
    HOVER_PLAN,
    MOVE,
    chase_force,
    chase_force_rows,
    flock_mean,
    flock_means_rows,
    follow_point,
    follow_points_rows,
    move_to,
    move_to_rows,
    steer,
    steer_rows,
)

coord = st.floats(-1e4, 1e4, allow_nan=False, width=64)
vec = arrays(np.float64, 3, elements=coord)


def _bits(a: np.ndarray) -> bytes:
    return np.ascontiguousarray(a, dtype=np.float64).tobytes()


def _rows(draw, k, near=None):
    """``k`` vectors; with ``near``, some of them equal to the rows of ``near`` (zero offsets)."""
    out = []
    for i in range(k):
        if near is not None and draw(st.booleans()):
            out.append(near[i].copy())  # the degenerate case: no direction
        else:
            out.append(draw(vec))
    return np.array(out).reshape(k, 3)


@st.composite
def pairs(draw):
    k = draw(st.integers(1, 8))
    x = _rows(draw, k)
    return x, _rows(draw, k, near=x)


@settings(max_examples=100, deadline=None)
@given(pairs(), st.lists(st.floats(0.01, 5.0), min_size=8, max_size=8))
def test_move_to_rows_is_move_to_of_each_row(xt, speeds):
    x, t = xt
    vmax = np.array(speeds[:len(x)])
    got = move_to_rows(x, t.copy(), vmax)
    for i in range(len(x)):
        assert _bits(got[i]) == _bits(move_to(x[i], t[i], float(vmax[i])))


@settings(max_examples=100, deadline=None)
@given(pairs(), st.data())
def test_chase_force_rows_is_chase_force_of_each_row(xm, data):
    x, m = xm
    k = len(x)
    pred = _rows(data.draw, k, near=x)
    w0 = np.array([data.draw(st.floats(0.0, 5.0)) for _ in range(k)])
    w1 = np.array([data.draw(st.floats(0.0, 5.0)) for _ in range(k)])
    got = chase_force_rows(x, m, pred, w0, w1)
    for i in range(k):
        want = chase_force(x[i], m[i], pred[i], float(w0[i]), float(w1[i]))
        assert _bits(got[i]) == _bits(want)


@settings(max_examples=100, deadline=None)
@given(pairs(), st.floats(1.0, 100.0))
def test_follow_points_rows_is_follow_point_of_each_row(xp, eps_d):
    x, p = xp
    points, none = follow_points_rows(x, p, np.full(len(x), eps_d))
    for i in range(len(x)):
        want = follow_point(x[i].copy(), p[i], eps_d)
        assert none[i] == (want is None)
        if want is not None:
            assert _bits(points[i]) == _bits(want)


@settings(max_examples=100, deadline=None)
@given(st.lists(st.lists(vec, min_size=1, max_size=25), min_size=1, max_size=6))
def test_flock_means_rows_is_the_mean_of_each_group(groups):
    got = flock_means_rows(groups)
    for i, g in enumerate(groups):
        assert _bits(got[i]) == _bits(flock_mean(g))
        assert _bits(got[i]) == _bits(np.mean(np.array(g), axis=0))  # numpy's own mean


#: finite floats of mixed magnitudes and both zeros: sums whose order shows in the last bits
_mixed = st.one_of(st.floats(-1e300, 1e300, allow_nan=False, allow_infinity=False, width=64),
                   st.sampled_from([0.0, -0.0, 1e16, -1e16, 1.0, -1.0, 5e-324]))


@st.composite
def _wide_groups(draw):
    """Many groups (one row to a few hundred) cut from one drawn block of rows."""
    sizes = draw(st.lists(st.one_of(st.integers(1, 4), st.integers(1, 300)),
                          min_size=1, max_size=30))
    block = draw(arrays(np.float64, (sum(sizes), 3), elements=_mixed))
    block.flags.writeable = False  # rows of one read-only copy, as BEACON positions
    rows = list(block)
    cut = np.cumsum([0, *sizes]).tolist()
    return [rows[a:b] for a, b in zip(cut[:-1], cut[1:], strict=True)]


@settings(max_examples=150, deadline=None)
@given(_wide_groups())
def test_flock_means_rows_sums_each_group_row_after_row(groups):
    """The layered sum (layers of G x 3 floats) is each group's sequential sum, for any sizes."""
    got = flock_means_rows(groups)
    for i, g in enumerate(groups):
        want = np.zeros(3)  # numpy's add.reduce starts from +0.0
        for row in g:  # the plain sequential sum, one row after the other
            want = want + row
        want /= len(g)
        assert _bits(got[i]) == _bits(flock_mean(g)) == _bits(want)


@st.composite
def plans(draw):
    """A swarm of positions and one plan of every kind at random, as a step would make them."""
    n = draw(st.integers(1, 10))
    pos = _rows(draw, n)
    out = []
    for i in range(n):
        kind = draw(st.sampled_from([HOVER, MOVE, FOLLOW, FLOCK, CHASE]))
        near = pos[i:i + 1]
        if kind == HOVER:
            out.append(HOVER_PLAN)
        elif kind == MOVE:
            out.append((MOVE, _rows(draw, 1, near=near)[0]))
        elif kind == FOLLOW:
            out.append((FOLLOW, _rows(draw, 1, near=near)[0], draw(st.floats(1.0, 60.0))))
        elif kind == FLOCK:
            out.append((FLOCK, list(_rows(draw, draw(st.integers(1, 12))))))
        else:
            out.append((CHASE, _rows(draw, 1, near=near)[0], _rows(draw, 1, near=near)[0],
                        draw(st.floats(0.0, 3.0)), draw(st.floats(0.0, 3.0))))
    return pos, out


@settings(max_examples=150, deadline=None)
@given(plans(), st.floats(0.1, 2.0))
def test_steer_rows_writes_what_steer_returns_for_every_node(swarm, vmax):
    pos, plan_list = swarm
    n = len(pos)
    order = list(range(n))[::-1]  # any node order
    out = np.full((n + 1, 3), np.nan)  # one row more (the mUAV's): left alone
    steer_rows(order, [plan_list[i] for i in order], pos, [vmax] * n, out)
    for i in range(n):
        assert _bits(out[i]) == _bits(steer(plan_list[i], pos[i], vmax))
    assert np.isnan(out[n]).all()


def test_steer_rejects_an_unknown_plan():
    with pytest.raises(ValueError, match="unknown steering plan 'fly'"):
        steer(("fly",), np.zeros(3), 1.0)
    with pytest.raises(ValueError, match="unknown steering plan 'fly'"):
        steer_rows([0], [("fly",)], np.zeros((1, 3)), [1.0], np.zeros((1, 3)))


# --------------------------------------------------------------------------- whole runs
#: (overrides, seed, preset, the rules the batched run must have used)
ALL4 = {MOVE, FOLLOW, FLOCK, CHASE}
RUNS = [
    (["sim.max_time=400"], 1, None, ALL4),  # escort from t = 322
    (["sim.max_time=250", "protocol.name=khopca"], 2, None, ALL4),
    (["sim.max_time=300", "channel.loss=bernoulli", "channel.loss_p=0.3"], 3, None, ALL4),
    (["sim.max_time=250", "monitor.source=sensed", "monitor.sense_range=220",
      "mission.search=guard"], 0, None, ALL4 | {HOVER}),
    # no sighting in 250 ticks: the CHs hover (mission.search = "hover")
    (["sim.max_time=250", "monitor.source=sensed", "monitor.sense_range=150"], 4, None,
     {HOVER, FOLLOW, FLOCK}),
    (["sim.max_time=300"], 0, "literal", ALL4 | {HOVER}),  # escort from t = 191
    (["swarm.n_duavs=60", "zone.size=[740.0, 740.0, 740.0]", "sim.max_time=50"], 0, None, ALL4),
    # a large swarm (over DENSE_LIMIT): the flock means stacked from the BEACONs' bytes
    (["swarm.n_duavs=150", "zone.size=[980.0, 980.0, 980.0]", "sim.max_time=30"], 0, None,
     {MOVE, FLOCK}),
]







@pytest.mark.parametrize(("overrides", "seed", "preset", "kinds"), RUNS)
def test_batched_forces_give_the_records_and_traces_of_the_per_duav_path(
        monkeypatch, tmp_path, overrides, seed, preset, kinds):
    used: Counter[str] = Counter()
    real = mission_mod.steer_rows

    def counting(ids, plan_list, pos, vmax, out):
        used.update(p[0] for p in plan_list)
        real(ids, plan_list, pos, vmax, out)

    monkeypatch.setattr(mission_mod, "steer_rows", counting)
    fast, fast_tables = traced_run(tmp_path, "fast", overrides, seed, preset)
    assert kinds <= set(used), used  # the rules this configuration exercises
    monkeypatch.setattr(PaperMission, "batched", False)
    used.clear()
    slow, slow_tables = traced_run(tmp_path, "slow", overrides, seed, preset)
    assert not used  # the reference path: every node's force() in turn
    assert slow.keys() == fast.keys()
    diff = differing_keys(fast, slow)
    assert diff == [], {k: (fast[k], slow[k]) for k in diff}
    assert fast_tables == slow_tables
    assert not math.isnan(fast["min_distance_muav"])


# --------------------------------------------------------------------------- the CH's frame
def _transport_numpy(v, k_old, k_new):
    """duavnet.formation.transport as first written, with arrays (the oracle)."""
    from duavnet.formation import TINY, reference_perpendicular, rodrigues, unit
    from duavnet.vec3 import dot3, norm3

    axis = np.cross(k_old, k_new)
    s = norm3(axis)
    c = dot3(k_old, k_new)
    if s > TINY:
        v = rodrigues(v, axis / s, math.atan2(s, c))
    w = v - k_new * dot3(k_new, v)
    if norm3(w) < 1e-6:
        return reference_perpendicular(k_new)
    return unit(w)


unit_vec = arrays(np.float64, 3, elements=st.floats(-1.0, 1.0, width=64)).filter(
    lambda a: np.linalg.norm(a) > 1e-3).map(lambda a: a / np.linalg.norm(a))


@settings(max_examples=300, deadline=None)
@given(unit_vec, unit_vec, st.sampled_from(["any", "same", "reversed", "near"]), st.data())
def test_transport_in_floats_equals_the_array_formula_bit_for_bit(v0, k_old, case, data):
    from duavnet.formation import reference_perpendicular, transport

    v = v0 - k_old * float(np.dot(v0, k_old))  # perpendicular to k_old, as a CH keeps it
    v = v / np.linalg.norm(v) if np.linalg.norm(v) > 1e-6 else reference_perpendicular(k_old)
    if case == "same":
        k_new = k_old.copy()
    elif case == "reversed":
        k_new = -k_old
    elif case == "near":
        k_new = k_old + data.draw(arrays(np.float64, 3, elements=st.floats(-1e-9, 1e-9)))
    else:
        k_new = data.draw(unit_vec)
    got = transport(v, k_old, k_new)
    assert _bits(got) == _bits(_transport_numpy(v, k_old, k_new))


def _vector(kind: str, data: st.DataObject) -> object:
    """One 3-vector of the kind a stacked sequence may hold."""
    floats = st.floats(allow_nan=True, allow_infinity=True, width=64)
    xs = data.draw(st.lists(floats, min_size=3, max_size=3))
    if kind == "row":  # a row of one read-only copy, as a BEACON position
        block = np.array([xs, xs[::-1]])
        block.flags.writeable = False
        return list(block)[data.draw(st.integers(0, 1))]
    if kind == "fresh":
        return np.array(xs)
    if kind == "strided":  # a non-contiguous float64 view
        return np.array(xs * 2)[::2][:3]
    if kind == "int":  # int64 has float64's size: joining its bytes would be wrong
        return np.array([int(v) if math.isfinite(v) and abs(v) < 1e9 else 0 for v in xs])
    if kind == "float32":
        with np.errstate(over="ignore"):
            return np.array(xs, dtype=np.float32)
    return xs  # a plain list


@settings(max_examples=200, deadline=None)
@given(st.data())
def test_stack3_read_only_equals_stack3(data: st.DataObject) -> None:
    """The byte join gives _stack3's floats, bit for bit, and falls back for any other vector."""
    from duavnet.protocols.steering import _stack3, _stack3_read_only

    kinds = data.draw(st.lists(st.sampled_from(
        ["row", "row", "row", "fresh", "strided", "int", "float32", "list"]),
        min_size=1, max_size=12))
    vectors = [_vector(k, data) for k in kinds]
    want = _stack3(vectors)
    got = _stack3_read_only(vectors)
    assert got.shape == want.shape
    assert got.dtype == want.dtype
    assert got.tobytes() == want.tobytes()
