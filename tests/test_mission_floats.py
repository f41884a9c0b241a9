"""The mission's 3-vectors kept as floats (issue 17, session 14) against their arrays, bit for bit.

- a member's ROTATION target (``formation.cap_target_floats``, ``PaperMission._tgt``)
  against ``formation.cap_target`` and ``member_target``;
- the CH's frame perpendicular (``formation.transport_floats``) against ``transport``;
- a CH's chase prediction (``formation.predict_plan``) against ``predict``;
- an escorting CH's goal (``PaperMission._escort_goal_floats``) against ``escort_goal``;
- ``steering._floats3`` of a tuple of three floats;
- whole runs with the arrays back in the plans and the frame against the default runs.
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from run_helpers import differing_keys, traced_run
from vec_strategies import VEC, unit

import duavnet.protocols.mission as mission_mod
from duavnet import formation
from duavnet.formation import (
    cap_centre,
    cap_target,
    cap_target_floats,
    member_target,
    predict,
    predict_plan,
    transport,
    transport_floats,
)
from duavnet.protocols import steering
from duavnet.protocols.mission import PaperMission

# signed zeros, infinities and NaN too: the float paths must give the arrays' floats
ANY = st.floats(allow_nan=True, allow_infinity=True, width=64)
ANY_VEC = st.tuples(ANY, ANY, ANY)


def _bits(v) -> bytes:
    return np.asarray(v, dtype=float).tobytes()


@settings(max_examples=300, deadline=None)
@given(ch=VEC, k=VEC, v=VEC, r_f=st.floats(0.0, 1e4), alpha=st.floats(0.0, math.pi))
def test_cap_target_floats_equal_member_target(ch, k, v, r_f, alpha):
    k, v = unit(k), unit(v)
    got = cap_target_floats(cap_centre(ch, k, r_f), k, v, float(r_f), alpha)
    assert type(got) is tuple and all(type(c) is float for c in got)
    want = member_target(np.array(ch), np.array(k), np.array(v), r_f, alpha)
    assert _bits(got) == want.tobytes() == cap_target(cap_centre(ch, k, r_f), k, v,
                                                      float(r_f), alpha).tobytes()


@settings(max_examples=400, deadline=None)
@given(v=VEC, k_old=VEC, k_new=VEC, arrays=st.booleans())
def test_transport_floats_equal_transport(v, k_old, k_new, arrays):
    k_old, k_new = unit(k_old), unit(k_new)
    args = (np.array(v), np.array(k_old), np.array(k_new)) if arrays else (v, k_old, k_new)
    got = transport_floats(*args)
    assert type(got) is tuple and _bits(got) == transport(*args).tobytes()


@settings(max_examples=400, deadline=None)
@given(latest=ANY_VEC, previous=st.none() | ANY_VEC, gap=ANY, factor=ANY)
def test_predict_plan_equals_predict(latest, previous, gap, factor):
    la = np.array(latest)
    pa = None if previous is None else np.array(previous)
    with np.errstate(all="ignore"):
        want = predict(la, pa, gap, factor)
        got = predict_plan(la, pa, gap, factor)
    assert _bits(got) == _bits(want)


@settings(max_examples=300, deadline=None)
@given(v=ANY_VEC)
def test_steering_floats3_passes_a_float_tuple_through(v):
    assert steering._floats3(v) is v
    assert _bits(steering._floats3(v)) == _bits(np.asarray(v, dtype=float).tolist())


def test_steering_floats3_converts_other_tuples():
    for v in ((1, 2, 3), (np.float32(0.1), 0.2, 0.3), (np.float64(0.1), 0.2, 0.3)):
        got = steering._floats3(v)
        assert got == np.asarray(v, dtype=float).tolist()
        assert all(type(c) is float for c in got)


def test_target_property_gives_the_floats_as_an_array():
    from duavnet.config import load_config
    from duavnet.simulation import Simulation

    mi = Simulation(load_config(overrides=["swarm.n_duavs=4", "sim.max_time=5"], seed=0)
                    ).nodes[1].mission
    assert mi.target is None
    mi.target = np.array([1.0, -0.0, 2.5])
    assert mi._tgt == (1.0, -0.0, 2.5) and math.copysign(1.0, mi._tgt[1]) == -1.0
    t = mi.target
    assert type(t) is np.ndarray and t.tobytes() == np.array([1.0, -0.0, 2.5]).tobytes()
    mi.target = None
    assert mi._tgt is None and mi.target is None


@settings(max_examples=300, deadline=None)
@given(m=VEC, off=VEC, axis=st.integers(0, 2), sign=st.sampled_from([-1.0, 1.0]),
       detour=st.booleans())
def test_escort_goal_floats_equal_escort_goal(m, off, axis, sign, detour):
    from dataclasses import replace

    from duavnet.config import load_config
    from duavnet.simulation import Simulation

    mi = Simulation(load_config(overrides=["swarm.n_duavs=3", "sim.max_time=5"], seed=0)
                    ).nodes[0].mission
    mi.mc = replace(mi.mc, escort_detour=detour)
    e = np.zeros(3)
    e[axis] = sign
    mi.escort_dir = e
    x, mm = np.array(m) + np.array(off) * 1e-2, np.array(m)
    got = mi._escort_goal_floats(x, mm)
    assert type(got) is tuple and _bits(got) == mi.escort_goal(x, mm).tobytes()


# --------------------------------------------------------------------------- whole runs
def test_runs_with_arrays_in_the_plans_equal_the_float_paths(monkeypatch, tmp_path):
    overrides = ["sim.max_time=700"]
    fast, fast_tables = traced_run(tmp_path, "fast", overrides, 1, trace_every=5)
    assert fast["time_escort"] > 0 and fast["formation_members"] > 0  # both paths ran
    calls = {"goal": 0}
    real_goal = PaperMission._escort_goal_floats

    def goal_array(self, x, m):
        calls["goal"] += 1
        return np.array(real_goal(self, x, m))

    monkeypatch.setattr(mission_mod, "cap_target_floats", formation.cap_target)
    monkeypatch.setattr(mission_mod, "transport_floats", formation.transport)
    monkeypatch.setattr(mission_mod, "predict_plan", formation.predict)
    monkeypatch.setattr(PaperMission, "_escort_goal_floats", goal_array)
    slow, slow_tables = traced_run(tmp_path, "slow", overrides, 1, trace_every=5)
    assert calls["goal"] > 0
    assert differing_keys(fast, slow) == []
    assert fast_tables == slow_tables

