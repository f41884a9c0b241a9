"""The mobility step's fast paths equal their plain reference paths, bit for bit.

Each fast path of the mobility step (the wobble computed for many steps at
once, the intruder's and the kinematics' plain-float paths) is compared with
the plain path it replaces, on random inputs (hypothesis) and over whole runs.
"""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from test_steering import plans

import duavnet.protocols.steering as steering
from duavnet.config import load_config
from duavnet.formation import (
    angles_of_dots,
    bearing_dots,
    facing_any,
    predict,
    reference_perpendicular,
)
from duavnet.kinematics import Kinematics, cap_speed
from duavnet.muav import (
    BEHAVIOURS,
    ESCAPE_DIRECTIONS,
    FACE_NORMALS,
    border_rule,
    closed_by_wall,
    near_face_keys,
    near_faces,
)
from duavnet.noise import NoiseAhead, PerlinField
from duavnet.pair_geometry import sum_xyz
from duavnet.protocols.mission import DETOUR_ANGLE
from duavnet.protocols.mission_observer import formation_errors, formation_errors_rows
from duavnet.simulation import Simulation
from duavnet.vec3 import cross_dots3, dot3, norm3


def _bits(a: np.ndarray) -> bytes:
    return np.ascontiguousarray(a, dtype=np.float64).tobytes()


@settings(max_examples=60, deadline=None)
@given(n=st.integers(1, 40), seed=st.integers(0, 2**32 - 1),
       freq=st.floats(1e-4, 0.5), t0=st.floats(0.0, 3000.0),
       dt=st.sampled_from([1.0, 0.5, 0.1, 0.25, 1.0 / 3.0, 2.0]),
       jumps=st.lists(st.integers(0, 150), min_size=1, max_size=6))
def test_noise_ahead_equals_the_field_at_every_step(n, seed, freq, t0, dt, jumps):
    """Blocks of steps, restarts off the sequence, and block ends: scale * field(t) each time."""
    rng = np.random.default_rng(seed)
    field = PerlinField(n, rng.uniform(freq / 2, freq, n), 4000.0, rng)
    scale = rng.uniform(0.0, 10.0, n)
    ahead = NoiseAhead(field, scale)
    t = t0
    for steps in jumps:
        for _ in range(steps):
            t = t + dt  # the float the SimPy clock reaches after a timeout of dt
            assert _bits(ahead.at(t, dt)) == _bits(scale * field(t))
        t += 0.75 * dt  # off the sequence: the next time is computed alone


@settings(max_examples=40, deadline=None)
@given(times=arrays(np.float64, st.integers(1, 20), elements=st.floats(0.0, 5000.0)),
       n=st.integers(1, 30), seed=st.integers(0, 2**32 - 1))
def test_field_block_rows_equal_single_times(times, n, seed):
    rng = np.random.default_rng(seed)
    field = PerlinField(n, rng.uniform(1e-3, 0.1, n), 1000.0, rng)
    block = field.block(times)
    for k, t in enumerate(times.tolist()):
        assert _bits(block[k]) == _bits(field(t))


# --------------------------------------------------------------------------- the resister
def _border_rule_arrays(f, pos, anchor, zone, margin):
    """``border_rule`` as written with numpy masks (the plain reference path)."""
    near_low, near_high = near_faces(pos, anchor, zone, margin)
    out = (near_low & (f < 0)) | (near_high & (f > 0))
    if not out.any():
        return f
    f = f.copy()
    f[out] = 0.0
    return f


def _escape_reference(beh, x, others, anchor):
    """``Resister.escape`` as written with the stacked table of dots (the reference path)."""
    rel = others - x
    d = np.sqrt((rel * rel).sum(axis=1))
    bear = rel / np.maximum(d, 1e-9)[:, None]
    a = anchor
    zone = beh.zone.tolist()
    faces = [FACE_NORMALS[axis][high] for axis, ai in enumerate(a.tolist())
             for high, dist in ((0, ai), (1, zone[axis] - ai)) if dist < beh.margin]
    dots = bearing_dots(np.vstack([bear, *faces]) if faces else bear, ESCAPE_DIRECTIONS)
    score = angles_of_dots(dots)
    close = d < beh.avoid
    if close.any():
        blocked = facing_any(bear[close], ESCAPE_DIRECTIONS)
        if beh.faces_close:
            low, high = near_faces(x, a, beh.zone, beh.border)
            for n_f in [sign * np.eye(3)[axis] for axis in range(3)
                        for sign, near in ((-1.0, low[axis]), (1.0, high[axis])) if near]:
                blocked = blocked | closed_by_wall(n_f)
        if blocked.all():
            return np.zeros(3), True
        score = np.where(blocked, -np.inf, score)
    best = int(np.argmax(score))
    if not score[best] > 0.0:
        return np.zeros(3), False
    return ESCAPE_DIRECTIONS[best] * beh.vmax, False


_ZONE = np.array([1000.0, 1000.0, 1000.0])
# near the border often: coordinates from a few chosen values as well as anywhere
_coord = st.one_of(st.floats(-10.0, 1010.0), st.sampled_from(
    [0.0, 60.0, 150.0, 850.0, 940.0, 1000.0, 59.999999999, 150.00000000001]))
_point = st.tuples(_coord, _coord, _coord).map(lambda p: np.array(p, dtype=float))


@settings(max_examples=300, deadline=None)
@given(f=arrays(np.float64, 3, elements=st.sampled_from([-0.7, -0.0, 0.0, 0.3, np.nan])),
       pos=_point, anchor=_point, margin=st.sampled_from([60.0, 150.0]))
def test_border_rule_floats_equal_the_array_masks(f, pos, anchor, margin):
    got = border_rule(f, pos, anchor, _ZONE, margin)
    want = _border_rule_arrays(f, pos, anchor, _ZONE, margin)
    assert _bits(got) == _bits(want)
    assert (got is f) == (want is f)
    low, high = near_faces(pos, anchor, _ZONE, margin)
    assert near_face_keys(pos.tolist(), anchor.tolist(), _ZONE.tolist(), margin) == tuple(
        (axis, h) for axis in range(3) for h, near in ((0, low[axis]), (1, high[axis])) if near)


@pytest.mark.parametrize("margin", ["wind", "threshold"])
@settings(max_examples=150, deadline=None)
@given(x=_point, offset=arrays(np.float64, 3, elements=st.floats(-40.0, 40.0)),
       others=st.lists(st.tuples(st.floats(-120.0, 120.0), st.floats(-120.0, 120.0),
                                 st.floats(-120.0, 120.0)), min_size=1, max_size=12))
def test_escape_equals_the_stacked_table(margin, x, offset, others):
    cfg = load_config(overrides=["zone.size=[1000.0, 1000.0, 1000.0]",
                                 f"muav.border_margin={margin}"])
    beh = BEHAVIOURS.get("resister")(cfg, np.random.default_rng(0))
    pts = x + np.array(others, dtype=float)
    anchor = x + offset
    f, boxed = beh.escape(x, pts, anchor)
    g, boxed_ref = _escape_reference(beh, x, pts, anchor)
    assert boxed == boxed_ref and _bits(f) == _bits(g)


# --------------------------------------------------------------------------- steering in floats
@pytest.mark.parametrize("float_rows", [1, 6, 24, 10**9])
def test_steer_rows_with_every_split_between_floats_and_arrays(float_rows):
    """Every plan in floats, every plan as numpy rows, and mixes: steer()'s floats each time."""
    saved = steering.FLOAT_ROWS
    steering.FLOAT_ROWS = float_rows
    try:
        _steer_rows_equal_steer()
    finally:
        steering.FLOAT_ROWS = saved


@settings(max_examples=120, deadline=None)
@given(st.lists(plans(), min_size=1, max_size=4), st.floats(0.1, 2.0))
def _steer_rows_equal_steer(swarms, vmax):
    pos = np.vstack([p for p, _ in swarms])  # several swarms as one: long groups too
    plan_list = [plan for _, ps in swarms for plan in ps]
    n = len(pos)
    order = list(range(n))[::-1]
    out = np.full((n + 1, 3), np.nan)
    steering.steer_rows(order, [plan_list[i] for i in order], pos, [vmax] * n, out)
    for i in range(n):
        assert _bits(out[i]) == _bits(steering.steer(plan_list[i], pos[i], vmax))
    assert np.isnan(out[n]).all()


_c = st.one_of(st.floats(-1e4, 1e4, width=64), st.sampled_from([0.0, -0.0, 1e-13, -5e-13]))
_vec = arrays(np.float64, 3, elements=_c)


@settings(max_examples=200, deadline=None)
@given(x=_vec, groups=st.lists(_vec, min_size=1, max_size=120), vmax=st.floats(0.01, 3.0),
       same=st.booleans())
def test_steer_floats_equal_steer_for_every_rule(x, groups, vmax, same):
    tgt = x.copy() if same else groups[0]  # the degenerate case: no direction
    for plan in [(steering.MOVE, tgt), (steering.FOLLOW, tgt, 40.0), (steering.FLOCK, groups),
                 (steering.CHASE, tgt, groups[-1], 0.3, 1.2), steering.HOVER_PLAN]:
        got = np.array(steering.steer_floats(plan, x.tolist(), vmax))
        assert _bits(got) == _bits(steering.steer(plan, x.copy(), vmax))
    mean = np.array(steering.flock_mean_floats([g.tolist() for g in groups]))
    assert _bits(mean) == _bits(steering.flock_mean(groups))


# --------------------------------------------------------------------------- kinematics
@settings(max_examples=150, deadline=None)
@given(m=st.integers(2, 24), seed=st.integers(0, 2**32 - 1), spread=st.floats(5.0, 300.0),
       dead=st.lists(st.integers(0, 23), max_size=4), copies=st.integers(0, 2))
def test_dense_separation_equals_the_pair_reference(m, seed, spread, dead, copies):
    """Random swarms (coincident UAVs, dead ones, two thresholds): the same forces, bit for bit."""
    rng = np.random.default_rng(seed)
    pos = rng.uniform(0.0, spread, (m, 3))
    pos[:copies] = pos[m - 1]  # coincident positions: d = 0
    eps = np.where(rng.random(m) < 0.3, 60.0, 40.0)
    kin = Kinematics(pos, eps=eps, vmax=np.full(m, 0.8), wobble_radius=np.zeros(m),
                     wobble_frequency=np.full(m, 0.005), body_radius=10.0, separation_c=2.5,
                     horizon=10.0, rng=rng)
    for i in dead:
        if i < m:
            kin.set_alive(i, False)
    assert _bits(kin.separation()) == _bits(kin.separation_reference())


@settings(max_examples=200, deadline=None)
@given(x=_point, others=st.lists(st.tuples(st.floats(-80.0, 80.0), st.floats(-80.0, 80.0),
                                          st.sampled_from([0.0, -0.0, 1e-12, 30.0, -59.9])),
                                min_size=1, max_size=40),
       c=st.sampled_from([0.0, 2.5]), same=st.booleans())
def test_yield_force_floats_equal_the_rows(x, others, c, same):
    cfg = load_config(overrides=[f"swarm.separation_c={c}"])
    beh = BEHAVIOURS.get("resister")(cfg, np.random.default_rng(0))
    pts = x + np.array(others, dtype=float)
    if same:
        pts[0] = x  # a dUAV on the mUAV: d = 0
    assert _bits(beh.yield_force(x, pts)) == _bits(beh.yield_rows(x, pts))
    assert _bits(beh.yield_floats(x, pts)) == _bits(beh.yield_rows(x, pts))


@settings(max_examples=100, deadline=None)
@given(b=arrays(np.float64, st.tuples(st.integers(1, 30), st.just(3)),
                elements=st.floats(-1.0, 1.0)))
def test_bearing_dots_equal_the_plain_cross_dots(b):
    assert _bits(bearing_dots(b, ESCAPE_DIRECTIONS)) == _bits(
        cross_dots3(ESCAPE_DIRECTIONS, b).T)


@settings(max_examples=200, deadline=None)
@given(latest=_vec, previous=_vec, gap=st.sampled_from([1.0, 0.5, 3.0, 1e-3, 7.25]),
       factor=st.sampled_from([0.0, 1.0, 2.5, 10.0, 3]))
def test_predict_in_floats_equals_the_array_formula(latest, previous, gap, factor):
    assert _bits(predict(latest, previous, gap, factor)) == _bits(
        latest + factor * (latest - previous) / gap)


@settings(max_examples=100, deadline=None)
@given(m=st.integers(2, 20), seed=st.integers(0, 2**32 - 1), r=st.floats(0.0, 200.0),
       limit=st.one_of(st.none(), st.integers(0, 20)), dead=st.lists(st.integers(0, 19),
                                                                      max_size=3))
def test_lone_dense_within_equals_the_filtered_row(m, seed, r, limit, dead):
    """A single query of a small swarm: ids and distances of the row, filtered as before."""
    rng = np.random.default_rng(seed)
    kin = Kinematics(rng.uniform(0.0, 150.0, (m, 3)), eps=np.full(m, 40.0),
                     vmax=np.full(m, 0.8), wobble_radius=np.zeros(m),
                     wobble_frequency=np.full(m, 0.005), body_radius=10.0, separation_c=0.0,
                     horizon=10.0, rng=rng)
    for i in dead:
        if i < m:
            kin.set_alive(i, False)
    for i in range(m):
        kin.moved()  # a lone query each time (no bulk rows)
        idx, d = kin.within(i, r, limit)
        row = kin.geometry().dense()[i]
        want = np.flatnonzero(row <= r)
        if limit is not None:
            want = want[want < limit]
        want = want[(want != i) & kin.alive[want]]
        assert idx.tolist() == want.tolist() and _bits(d) == _bits(row[want])


@settings(max_examples=200, deadline=None)
@given(v=arrays(np.float64, st.tuples(st.integers(1, 25), st.just(3)), elements=st.one_of(
           st.floats(-3.0, 3.0), st.sampled_from([0.0, -0.0, np.inf, -np.inf]))),
       vmax=st.floats(0.1, 2.0))
def test_speed_cap_equals_the_masked_rows(v, vmax):
    speed = np.sqrt(sum_xyz(v * v))
    top = np.full(len(v), vmax)
    want = v.copy()
    over = speed > top
    with np.errstate(invalid="ignore"):  # an infinite row: inf * 0 is NaN in both
        if over.any():
            want[over] *= (top[over] / speed[over])[:, None]
        cap_speed(v, speed, top)
    assert _bits(v) == _bits(want)


# --------------------------------------------------------------------------- mission
def _escort_goal_arrays(mi, x, m):
    """``PaperMission.escort_goal`` as written with 3-vector arrays (the reference path)."""
    e = mi.escort_dir
    goal = m - e * (mi.mc.escort_push * mi.eps_m)
    if not mi.mc.escort_detour:
        return goal
    rel = x - m
    dist = norm3(rel)
    radius = mi.detour_radius
    if dist < 1e-9 or dist > radius * 1.5:
        return goal
    r_hat = rel / dist
    back = -e
    cos_b = dot3(r_hat, back)
    if cos_b >= math.cos(DETOUR_ANGLE):
        return goal
    tangent = back - r_hat * cos_b
    tn = norm3(tangent)
    if tn < 1e-9:
        tangent = reference_perpendicular(r_hat)
    else:
        tangent /= tn
    way = r_hat * math.cos(DETOUR_ANGLE) + tangent * math.sin(DETOUR_ANGLE)
    return m + way * radius


@functools.cache
def _missions():
    """A node's mission with and without the escort detour."""
    return tuple(Simulation(load_config(overrides=[f"mission.escort_detour={d}"])).nodes[0].mission
                 for d in ("true", "false"))


@settings(max_examples=300, deadline=None)
@given(m=_point, off=st.one_of(
           arrays(np.float64, 3, elements=st.floats(-160.0, 160.0)),
           st.sampled_from([np.array([0.0, 0.0, 0.0]), np.array([0.0, 50.0, 0.0]),
                            np.array([0.0, -50.0, 0.0]), np.array([30.0, 0.0, -40.0])])),
       axis=st.integers(0, 2), sign=st.sampled_from([-1.0, 1.0]), detour=st.booleans())
def test_escort_goal_in_floats_equals_the_array_formulas(m, off, axis, sign, detour):
    mi = _missions()[0 if detour else 1]
    e = np.zeros(3)
    e[axis] = sign
    mi.escort_dir = e
    x = m + off
    assert _bits(mi.escort_goal(x, m)) == _bits(_escort_goal_arrays(mi, x, m))


def test_formation_errors_in_floats_equal_the_rows():
    """Over a whole run, every step: the floats' errors are the numpy pass's, bit for bit."""
    sim = Simulation(load_config(overrides=["sim.max_time=400"], seed=1))  # escort from 322
    sim.start()
    nodes = [node.mission for node in sim.nodes]
    steps = 0
    for t in range(1, 400, 7):
        sim.env.run(until=t + 0.5)
        got = formation_errors(sim.kin, nodes, sim.env.now)
        want = formation_errors_rows(sim.kin, nodes, sim.env.now)
        assert _bits(np.array(got)) == _bits(np.array(want))
        steps += bool(got)
    assert steps > 10  # members with targets at most of these steps
