"""A CH's distance to the intruder in its step plan (issue 17, session 12) equals its plain form.

``PaperMission.plan`` takes a CH's distance to the intruder as
``mission._distance`` (floats instead of the array ``m - x``). The plain form
is ``norm3(m - x)``; whole runs with it must give the same records and traces.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from run_helpers import differing_keys, traced_run

import duavnet.protocols.mission as mission_mod
from duavnet.vec3 import norm3

_vec = arrays(np.float64, 3, elements=st.floats(allow_nan=True, allow_infinity=True))


def _bits(v: float) -> bytes:
    return np.float64(v).tobytes()


@settings(max_examples=300, deadline=None)
@given(_vec, _vec)
def test_distance_is_norm3_of_the_difference(m, x):
    """Same double as norm3(m - x), signed zeros, infinities and NaN included."""
    with np.errstate(invalid="ignore", over="ignore"):
        want = norm3(m - x)
    got = mission_mod._distance(m, x)
    assert type(got) is float
    if want != want:
        assert got != got
    else:
        assert _bits(got) == _bits(want)


@pytest.mark.parametrize("m", [np.array([1.5, -2.0, 3.25], dtype=np.float32),
                               np.array([1, 2, 3]), [1.5, -2.0, 3.25]])
def test_distance_of_other_inputs_takes_the_array_path(m):
    x = np.array([0.1, 0.2, -0.3])
    assert _bits(mission_mod._distance(m, x)) == _bits(norm3(m - x))


RUNS = [
    (["sim.max_time=400"], 1, None),  # escort from t = 322
    (["sim.max_time=250", "protocol.name=khopca"], 2, None),  # role changes
    (["sim.max_time=300"], 0, "literal"),
]


@pytest.mark.parametrize(("overrides", "seed", "preset"), RUNS)
def test_plan_gives_the_records_and_traces_of_the_plain_distance(
        monkeypatch, tmp_path, overrides, seed, preset):
    fast, fast_tables = traced_run(tmp_path, "fast", overrides, seed, preset)
    monkeypatch.setattr(mission_mod, "_distance", lambda m, x: norm3(m - x))
    plain, plain_tables = traced_run(tmp_path, "plain", overrides, seed, preset)
    assert plain.keys() == fast.keys()
    diff = differing_keys(fast, plain)
    assert diff == [], {k: (fast[k], plain[k]) for k in diff}
    assert fast_tables == plain_tables
