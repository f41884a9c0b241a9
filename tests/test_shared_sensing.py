"""The resister's sensing shared with the mission observer equals the plain paths, bit for bit.

``duavnet.muav.SharedSensing`` keeps the resister's ``kin.within`` query and its
table of dots from the mission observer's enclosure test (after a step) for
the resister's escape (before the next step). Compared here: the observer's
shared decision with its own bearings' (``enclosed_plain``) and the gap
itself, the resister's force with a fresh resister's, on random swarms with
dUAVs on the enclosure radius and the sense range, and after a kill or a
hand move between the two (the kept query must not serve them).
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from duavnet.config import load_config
from duavnet.muav import BEHAVIOURS, SharedSensing, escape_bearings
from duavnet.protocols.mission_observer import MissionObserver
from duavnet.simulation import Simulation

_CENTRE = np.array([250.0, 250.0, 250.0])
_AXES = np.vstack([np.eye(3), -np.eye(3)])
#: Distances that meet the radii exactly: the enclosure radius (100), the sense range (150).
_RADII = [0.0, 20.0, 59.0, 99.99999999999999, 100.0, 100.00000000000001, 120.0, 150.0, 151.0]


def _world(seed: int) -> tuple[Simulation, MissionObserver]:
    sim = Simulation(load_config(seed=seed))
    obs = next(o for o in sim.observers if isinstance(o, MissionObserver))
    assert obs.share
    return sim, obs


def _place(sim: Simulation, rows: np.ndarray) -> None:
    kin = sim.kin
    kin.pos[: sim.n] = rows
    kin.pos[sim.n] = _CENTRE
    kin.moved()


def _bits(a: np.ndarray) -> bytes:
    return np.asarray(a, dtype=float).tobytes()


@st.composite
def swarms(draw) -> np.ndarray:
    """20 dUAVs: on the axes at the radii, or at random directions and distances."""
    rows = []
    for _ in range(20):
        if draw(st.booleans()):
            u = _AXES[draw(st.integers(0, 5))]
        else:
            v = np.array(draw(st.tuples(*[st.floats(-1.0, 1.0)] * 3)))
            n = math.sqrt(float(v @ v))
            u = v / n if n > 1e-6 else _AXES[0]
        r = draw(st.one_of(st.sampled_from(_RADII), st.floats(0.0, 200.0)))
        rows.append(_CENTRE + u * r)
    return np.array(rows)


@settings(max_examples=200, deadline=None)
@given(rows=swarms())
def test_shared_enclosure_and_escape_equal_the_plain_paths(rows):
    sim, obs = _world(1)
    _place(sim, rows)
    got = obs.enclosed()  # fills the resister's SharedSensing
    assert got == obs.enclosed_plain() == (obs.enclosure_gap_full() < math.pi)
    shared = obs._closed_shared()
    assert shared is None or shared == got
    fresh = BEHAVIOURS.get("resister")(sim.cfg, np.random.default_rng(0))
    kin, n = sim.kin, sim.n
    assert _bits(sim.muav.force(1.0, kin, n)) == _bits(fresh.force(1.0, kin, n))


def test_a_duav_on_the_enclosure_radius_counts():
    """A tetrahedron encloses; its vertex at exactly 100 u (the radius) is needed for that."""
    sim, obs = _world(1)
    s = math.sqrt(8.0) / 3.0
    tetra = np.array([[0.0, 0.0, 1.0], [s, 0.0, -1.0 / 3.0],
                      [-s / 2.0, s * math.sqrt(3.0) / 2.0, -1.0 / 3.0],
                      [-s / 2.0, -s * math.sqrt(3.0) / 2.0, -1.0 / 3.0]])
    rows = np.vstack([_CENTRE + tetra * np.array([[100.0], [50.0], [50.0], [50.0]]),
                      np.repeat([_CENTRE + [0.0, 0.0, 160.0]], 16, axis=0)])
    _place(sim, rows)
    assert sim.kin.within(sim.n, 100.0, limit=sim.n)[1].tolist()[0] == 100.0
    assert obs._closed_shared() is True
    assert obs.enclosed_plain() is True
    rows[0, 2] = np.nextafter(rows[0, 2], np.inf)  # just beyond the radius
    _place(sim, rows)
    assert sim.kin.within(sim.n, 100.0, limit=sim.n)[0].tolist() == [1, 2, 3]
    assert obs._closed_shared() is False
    assert obs.enclosed_plain() is False


def test_a_kill_or_a_move_between_the_observer_and_the_force_is_seen():
    sim, obs = _world(1)
    rows = np.array([_CENTRE + _AXES[i % 6] * (30.0 + i) for i in range(20)])
    _place(sim, rows)
    kin, n = sim.kin, sim.n
    assert obs.enclosed()  # dUAVs on every axis
    idx, _, _ = sim.muav.sensed(kin, n)
    assert 0 in idx.tolist()
    sim.kill(0)
    assert 0 not in sim.muav.sensed(kin, n)[0].tolist()
    kin.pos[1] = _CENTRE + np.array([0.0, 0.0, 140.0])
    kin.moved()
    fresh = BEHAVIOURS.get("resister")(sim.cfg, np.random.default_rng(0))
    assert _bits(sim.muav.sensed(kin, n)[2]) == _bits(fresh.sensed(kin, n)[2])
    assert _bits(sim.muav.force(1.0, kin, n)) == _bits(fresh.force(1.0, kin, n))


def test_the_kept_table_is_the_one_made_anew_and_read_only():
    held = SharedSensing()
    x = _CENTRE.copy()
    others = _CENTRE + np.array([[10.0, 0.0, 0.0], [0.0, -3.0, 4.0]])
    first = held.get(x, others)
    assert held.get(x.copy(), others.copy()) is first  # the same floats: kept
    moved = others.copy()
    moved[1, 2] = np.nextafter(moved[1, 2], np.inf)
    again = held.get(x, moved)
    assert again is not first
    for a, b in zip(again, escape_bearings(x, moved), strict=True):
        assert _bits(a) == _bits(b) and not a.flags.writeable


def test_whole_default_runs_equal_runs_without_sharing(monkeypatch):
    """Seeds 1 and 4 of the default mission: the same records with the observer's plain path."""
    for seed in (1, 4):
        recs = []
        for share in (True, False):
            with monkeypatch.context() as mp:
                if not share:
                    mp.setattr(MissionObserver, "_closed_shared", lambda self: None)
                rec = Simulation(load_config(seed=seed)).run()
            rec.pop("wall_time_s")
            recs.append(rec)
        assert repr(recs[0]) == repr(recs[1])
