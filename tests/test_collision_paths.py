"""The collision count's early exit (issue 17, session 12) equals the plain count, bit for bit.

``Kinematics._count_collisions`` of a small swarm first asks
``pair_geometry.none_closer`` whether any pair is closer than two body radii
(the usual case: none) and only then takes ``pairs_within``; the plain path
always takes ``pairs_within``. Both must count the same contacts.
"""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import duavnet.kinematics as kinematics_mod
from duavnet.kinematics import Kinematics
from duavnet.pair_geometry import TreePairs

_dist = st.floats(allow_nan=True, allow_infinity=True)


@settings(max_examples=400, deadline=None)
@given(arrays(np.float64, st.integers(0, 40), elements=_dist), _dist)
def test_none_closer_is_no_distance_below_r(d, r):
    with np.errstate(invalid="ignore"):
        want = not (d < r).any()
    assert kinematics_mod.none_closer(d, r) is want


def _kinematics(pos: np.ndarray, body: float) -> Kinematics:
    m = len(pos)
    return Kinematics(pos, np.full(m, 0.001), np.full(m, 100.0), np.zeros(m), np.full(m, 0.005),
                      body, 0.0, 1000.0, np.random.default_rng(0))


@settings(max_examples=60, deadline=None)
@given(n=st.integers(1, 12), seed=st.integers(0, 10_000), body=st.floats(0.5, 30.0),
       dead=st.lists(st.integers(0, 11), max_size=3))
def test_collision_counts_equal_the_plain_count(n, seed, body, dead):
    """Random walks with contacts starting and ending: the same count and contacts every step."""
    rng = np.random.default_rng(seed)
    pos = rng.uniform(0.0, 60.0, (n, 3))
    fast, plain = _kinematics(pos, body), _kinematics(pos.copy(), body)
    for i in dead:
        if i < n:
            fast.set_alive(i, False)
            plain.set_alive(i, False)
    for t in range(1, 12):
        force = rng.uniform(-20.0, 20.0, (n, 3))
        fast.step(float(t), 1.0, force.copy())
        with _PlainCount():
            plain.step(float(t), 1.0, force.copy())
        assert fast.collisions == plain.collisions
        assert fast._contacts.tolist() == plain._contacts.tolist()


class _PlainCount:
    """A context in which ``none_closer`` always says "maybe": the plain pairs_within path."""

    def __enter__(self):
        self._real = kinematics_mod.none_closer
        kinematics_mod.none_closer = lambda d, r: False
        return self

    def __exit__(self, *exc):
        kinematics_mod.none_closer = self._real


# --------------------------------------------------------------------------- large swarms
_NEAR_R = [20.0, np.nextafter(20.0, 0.0), np.nextafter(20.0, 99.0), 20.0 - 1e-7, 19.0, 0.0]


@settings(max_examples=80, deadline=None)
@given(m=st.integers(2, 300), seed=st.integers(0, 10_000), spread=st.floats(30.0, 2000.0),
       r=st.sampled_from([20.0, 5.0, 0.25]), wide=st.sampled_from([60.0, 20.0, 25.0, np.inf]),
       edge=st.lists(st.tuples(st.integers(0, 299), st.integers(0, 299),
                               st.sampled_from(_NEAR_R), st.integers(0, 2)), max_size=5))
def test_tree_pairs_closer_equals_the_query_at_r(m, seed, spread, r, wide, edge):
    """Pairs on, just inside and outside r: the wider query's pairs closer than r, or None."""
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(seed)
    pos = rng.uniform(0.0, spread, (m, 3))
    for a, b, off, axis in edge:  # UAV b at an exact offset from UAV a
        if a < m and b < m and a != b:
            pos[b] = pos[a]
            pos[b, axis] += off * r / 20.0
    pairs = TreePairs(cKDTree(pos), pos)
    got = pairs.closer(r, wide)
    i, j, d = TreePairs(cKDTree(pos), pos).within(r)
    want = sorted(zip(i[d < r].tolist(), j[d < r].tolist(), strict=True))
    if got is not None:
        assert sorted(zip(got[0].tolist(), got[1].tolist(), strict=True)) == want


def test_large_swarm_collisions_equal_the_query_at_two_body_radii(monkeypatch):
    """A 150-dUAV mission with and without the shortcut: the same record."""
    from duavnet.config import load_config
    from duavnet.simulation import Simulation

    def record(shortcut: bool) -> tuple:
        with monkeypatch.context() as mp:
            if not shortcut:
                mp.setattr(TreePairs, "closer", lambda self, r, wide: None)
            sim = Simulation(load_config(overrides=["swarm.n_duavs=150", "sim.max_time=60"],
                                         seed=3))
            sim.run()
            return (sim.kin.collisions, sim.kin.pos.tobytes(), repr(sim.events))

    assert record(True) == record(False)
