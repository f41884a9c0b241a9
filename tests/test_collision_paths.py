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
            fast.alive[i] = plain.alive[i] = False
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
