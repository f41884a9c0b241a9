"""Kinematics: wobble, force capping, separation asymmetry, collisions, spatial queries."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from duavnet.kinematics import DENSE_LIMIT, Kinematics
from duavnet.noise import PerlinField


def make(pos, eps=40.0, vmax=0.8, radius=0.0, c=0.0, body=10.0, seed=0):
    pos = np.asarray(pos, dtype=float)
    m = len(pos)
    return Kinematics(pos, np.broadcast_to(eps, m).astype(float), np.full(m, vmax),
                      np.full(m, radius), np.full(m, 0.005), body, c, 1000.0,
                      np.random.default_rng(seed))


def test_noise_is_bounded_and_coherent():
    f = PerlinField(30, 0.005, 5000, np.random.default_rng(1))
    ts = np.arange(0, 5000, 1.0)
    vals = np.array([f(t) for t in ts])
    assert np.all(np.abs(vals) <= 1.0)
    assert vals.std() > 0.05  # not constant
    # coherent: one tick changes the value far less than its range
    assert np.abs(np.diff(vals, axis=0)).max() < 0.05


def test_noise_streams_independent():
    f = PerlinField(2, 0.005, 5000, np.random.default_rng(1))
    vals = np.array([f(t) for t in np.arange(0, 5000, 5.0)])
    assert abs(np.corrcoef(vals[:, 0], vals[:, 1])[0, 1]) < 0.5


def test_start_positions_are_deployed_positions():
    pos = np.array([[10.0, 20.0, 30.0], [100.0, 100.0, 100.0]])
    k = make(pos, radius=50.0)
    np.testing.assert_allclose(k.pos, pos)


def test_speed_capped_but_wobble_not():
    k = make([[0, 0, 0], [500, 500, 500]], radius=0.0)
    k.step(1.0, 1.0, np.array([[100.0, 0, 0], [0, 0, 0]]))
    assert np.linalg.norm(k.pos[0]) == pytest.approx(0.8)
    kw = make([[0, 0, 0]], radius=50.0)
    before, offset0 = kw.pos.copy(), kw.offset.copy()
    assert np.linalg.norm(offset0) > 0.0  # the start position already wobbles
    kw.step(1.0, 1.0, np.zeros((1, 3)))
    # wobble moves it even with no force; anchor does not move
    assert not np.allclose(kw.pos, before)
    np.testing.assert_allclose(kw.anchor, before - offset0)
    np.testing.assert_allclose(kw.pos, kw.anchor + kw.offset)


def test_separation_each_uav_yields_at_own_threshold():
    # d = 50: inside eps_m = 60 of the mUAV (index 1) but outside eps_d = 40 of the dUAV
    k = make([[0, 0, 0], [50, 0, 0]], eps=np.array([40.0, 60.0]), vmax=100.0)
    f = k.separation()
    np.testing.assert_allclose(f[0], 0.0)
    np.testing.assert_allclose(f[1], [60 - 50, 0, 0])
    # d = 30: both yield, each by its own threshold
    k = make([[0, 0, 0], [30, 0, 0]], eps=np.array([40.0, 60.0]), vmax=100.0)
    f = k.separation()
    np.testing.assert_allclose(f[0], [-(40 - 30), 0, 0])
    np.testing.assert_allclose(f[1], [60 - 30, 0, 0])


def test_separation_constant_c():
    k = make([[0, 0, 0], [30, 0, 0]], c=5.0, vmax=100.0)
    np.testing.assert_allclose(k.separation()[1], [40 - 30 + 5, 0, 0])


def test_collision_onsets_counted_once():
    # bodies of radius 10 u, 15 u apart: in contact; separation off (eps tiny)
    k = make([[0, 0, 0], [15, 0, 0]], eps=0.001, vmax=100.0)
    still = np.zeros((2, 3))
    k.step(1.0, 1.0, still)
    assert k.collisions == 1
    k.step(2.0, 1.0, still)
    k.step(3.0, 1.0, still)
    assert k.collisions == 1  # still the same contact
    k.step(4.0, 1.0, np.array([[0.0, 0, 0], [10.0, 0, 0]]))  # 25 u apart: contact ends
    assert k.collisions == 1
    k.step(5.0, 1.0, np.array([[0.0, 0, 0], [-10.0, 0, 0]]))  # 15 u again: a new onset
    assert k.collisions == 2


def test_dead_uav_does_not_move_or_separate():
    k = make([[0, 0, 0], [10, 0, 0]], vmax=100.0)
    k.set_alive(1, False)
    k.step(1.0, 1.0, np.array([[0, 0, 0], [5.0, 0, 0]]))
    np.testing.assert_allclose(k.pos[1], [10, 0, 0])
    np.testing.assert_allclose(k.pos[0], [0, 0, 0])


@settings(max_examples=30, deadline=None)
@given(n=st.integers(2, 60), r=st.floats(5.0, 300.0), seed=st.integers(0, 10_000))
def test_within_iff_distance_at_most_r(n, r, seed):
    rng = np.random.default_rng(seed)
    pos = rng.uniform(0, 500, (n, 3))
    k = make(pos)
    d = np.linalg.norm(pos[:, None] - pos[None], axis=2)
    for i in range(n):
        idx, dist = k.within(i, r)
        expect = np.flatnonzero((d[i] <= r) & (np.arange(n) != i))
        np.testing.assert_array_equal(idx, expect)
        np.testing.assert_allclose(dist, d[i, expect])


def test_kdtree_and_dense_agree():
    rng = np.random.default_rng(5)
    n = DENSE_LIMIT + 40
    pos = rng.uniform(0, 800, (n, 3))
    big = make(pos)
    d = np.linalg.norm(pos[:, None] - pos[None], axis=2)
    i, j, dd = big.pairs_within(60.0)
    iu, ju = np.triu_indices(n, 1)
    ok = d[iu, ju] <= 60.0
    assert set(zip(i.tolist(), j.tolist(), strict=True)) == set(
        zip(iu[ok].tolist(), ju[ok].tolist(), strict=True))
    for q in (0, 17, n - 1):
        idx, _ = big.within(q, 100.0)
        np.testing.assert_array_equal(idx, np.flatnonzero((d[q] <= 100.0) & (np.arange(n) != q)))


def test_noise_does_not_depend_on_the_horizon():
    """The first cells of a longer table are those of a shorter one (same generator seed)."""
    short = PerlinField(6, np.r_[[0.005] * 3, [0.02] * 3], 500, np.random.default_rng(7))
    long_ = PerlinField(6, np.r_[[0.005] * 3, [0.02] * 3], 5000, np.random.default_rng(7))
    assert long_.gradients.shape[1] > short.gradients.shape[1]
    for t in np.arange(0.0, 500.0, 0.7):
        assert np.array_equal(short(t), long_(t))


@settings(max_examples=30, deadline=None)
@given(n=st.integers(2, 60), seed=st.integers(0, 10_000))
def test_distances_from_is_numpy_norm_bit_for_bit(n, seed):
    rng = np.random.default_rng(seed)
    k = make(rng.uniform(0, 500, (n, 3)))
    i = int(rng.integers(n))
    idx = rng.permutation(n)[: int(rng.integers(1, n + 1))]
    expect = np.linalg.norm(k.pos[idx] - k.pos[i], axis=1)
    assert np.array_equal(k.distances_from(i, idx), expect)
    assert np.array_equal(k.distances_from(i, idx.tolist()), expect)
