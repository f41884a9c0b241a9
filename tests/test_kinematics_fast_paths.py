"""The kinematics step's fast paths equal their plain reference paths, bit for bit.

Each shortcut of :meth:`duavnet.kinematics.Kinematics.step` (the dense
matrix's test of whether an intruder is clear of every dUAV, ...) is compared
with the plain path it replaces, on random inputs (hypothesis) and over whole
runs.
"""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from duavnet.config import load_config
from duavnet.kinematics import Kinematics
from duavnet.simulation import Simulation


def _bits(a: np.ndarray) -> bytes:
    return np.ascontiguousarray(a, dtype=np.float64).tobytes()


def _kinematics(pos: np.ndarray, eps: np.ndarray, seed: int) -> Kinematics:
    m = len(pos)
    return Kinematics(pos, eps=eps, vmax=np.full(m, 0.8), wobble_radius=np.zeros(m),
                      wobble_frequency=np.full(m, 0.005), body_radius=10.0, separation_c=2.5,
                      horizon=10.0, rng=np.random.default_rng(seed))


# offsets of an intruder from a dUAV: exactly at, just inside and just outside a threshold
_EDGE = [40.0, 60.0, np.nextafter(40.0, 0.0), np.nextafter(40.0, 99.0), 0.0, -0.0, 1e-12]


@settings(max_examples=300, deadline=None)
@given(n=st.integers(1, 24), k=st.integers(1, 3), seed=st.integers(0, 2**32 - 1),
       spread=st.floats(5.0, 400.0), dead=st.lists(st.integers(0, 26), max_size=4),
       edge=st.lists(st.tuples(st.integers(0, 23), st.integers(0, 2),
                               st.sampled_from(_EDGE), st.integers(0, 2)), max_size=4),
       eps_kind=st.sampled_from(["two", "nan", "inf", "tiny", "zero", "negative"]))
def test_steer_clear_equals_the_reference(n, k, seed, spread, dead, edge, eps_kind):
    """Random swarms and intruders (on a threshold, dead, odd thresholds): the same velocities."""
    rng = np.random.default_rng(seed)
    m = n + k
    pos = rng.uniform(0.0, spread, (m, 3))
    for i, j, off, axis in edge:  # intruder j at an exact offset from dUAV i
        if i < n:
            pos[n + j % k] = pos[i]
            pos[n + j % k, axis] += off
    eps = np.where(rng.random(m) < 0.3, 60.0, 40.0)
    if eps_kind == "nan":
        eps[rng.integers(0, m)] = np.nan
    elif eps_kind == "inf":
        eps[rng.integers(0, m)] = np.inf
    elif eps_kind == "tiny":
        eps[:] = 1e-160
    elif eps_kind == "zero":
        eps[:] = 0.0
    elif eps_kind == "negative":
        eps[:] = -5.0
    kin = _kinematics(pos, eps, seed)
    for i in dead:
        if i < m:
            kin.set_alive(i, False)
    kin.steer_from = (n, list(range(n, m)))
    v = rng.uniform(-1.0, 1.0, (m, 3))
    v[rng.random(m) < 0.2] = -0.0
    got, want = v.copy(), v.copy()
    kin._steer_clear(got)
    kin._steer_clear_reference(want)
    assert _bits(got) == _bits(want)


@settings(max_examples=200, deadline=None)
@given(d=st.floats(39.0, 41.0), seed=st.integers(0, 2**32 - 1))
def test_clear_of_is_never_wrong_near_the_threshold(d, seed):
    """An intruder at distance about the threshold, in a random direction: never skipped if near."""
    rng = np.random.default_rng(seed)
    u = rng.normal(size=3)
    u /= np.linalg.norm(u)
    pos = np.array([rng.uniform(0.0, 500.0, 3)] * 2)
    pos[1] = pos[0] + d * u
    kin = _kinematics(pos, np.array([40.0, 40.0]), seed)
    rel = pos[1] - pos[0]
    exact = np.sqrt((rel[0] * rel[0] + rel[1] * rel[1]) + rel[2] * rel[2])
    if exact < 40.0:
        assert not kin._clear_of(1, 1)


def _records(overrides: list[str], seed: int, reference: bool, monkeypatch) -> tuple:
    with monkeypatch.context() as mp:
        if reference:
            mp.setattr(Kinematics, "_steer_clear", Kinematics._steer_clear_reference)
        sim = Simulation(load_config(overrides=overrides, seed=seed))
        sim.run()
        return (sim.success, repr(sim.mission_time), _bits(sim.kin.pos), _bits(sim.kin.velocity),
                sim.kin.collisions, repr(sim.events))


def test_whole_runs_equal_the_reference(monkeypatch):
    """Default missions (one intruder, and three): the same end state and events."""
    for overrides, seed in (([], 5), (["sim.max_time=300", "muav.count=3"], 2)):
        assert (_records(overrides, seed, False, monkeypatch)
                == _records(overrides, seed, True, monkeypatch))


@settings(max_examples=300, deadline=None)
@given(m=st.integers(2, 24), seed=st.integers(0, 2**32 - 1), spread=st.floats(1.0, 300.0),
       dead=st.lists(st.integers(0, 23), max_size=5), copies=st.integers(0, 3),
       edge=st.lists(st.tuples(st.integers(0, 23), st.integers(0, 23),
                               st.sampled_from(_EDGE), st.integers(0, 2)), max_size=4),
       odd=st.sampled_from(["none", "nan", "inf", "negzero"]), c=st.sampled_from([0.0, 2.5]))
def test_dense_separation_equals_the_reference(m, seed, spread, dead, copies, edge, odd, c):
    """Hits on a threshold, coincident, dead and non-finite UAVs: the same forces, bit for bit."""
    rng = np.random.default_rng(seed)
    pos = rng.uniform(0.0, spread, (m, 3))
    pos[:copies] = pos[m - 1]  # coincident positions: d = 0
    for i, j, off, axis in edge:  # UAV j at an exact offset from UAV i
        if i < m and j < m and i != j:
            pos[j] = pos[i]
            pos[j, axis] += off
    if odd == "nan":
        pos[rng.integers(0, m), rng.integers(0, 3)] = np.nan
    elif odd == "inf":
        pos[rng.integers(0, m), rng.integers(0, 3)] = np.inf
    elif odd == "negzero":
        pos[pos == 0.0] = -0.0
    eps = np.where(rng.random(m) < 0.3, 60.0, 40.0)
    kin = Kinematics(pos, eps=eps, vmax=np.full(m, 0.8), wobble_radius=np.zeros(m),
                     wobble_frequency=np.full(m, 0.005), body_radius=10.0, separation_c=c,
                     horizon=10.0, rng=np.random.default_rng(seed))
    kin.pos[:] = pos  # exactly these positions (no wobble round trip)
    kin.moved()
    for i in dead:
        if i < m:
            kin.set_alive(i, False)
    with np.errstate(invalid="ignore"):
        assert _bits(kin._separation_dense()) == _bits(kin.separation_reference())
