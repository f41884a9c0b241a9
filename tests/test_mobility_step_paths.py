"""The mobility step's small-swarm paths (issue 17, session 12) equal their references, bit for bit.

The plans of a small step all in plain floats (``steering.steer_all_floats``),
the pairwise squares held axis first (``PairGeometry``) and the kinematics
step's shortcuts are compared with the plain paths they replace, on random
inputs (hypothesis: signed zeros, coincident UAVs, infinities, NaN).
"""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from test_steering import plans

import duavnet.protocols.steering as steering
from duavnet.pair_geometry import PairGeometry, pair_squares_reference


def _bits(a: np.ndarray) -> bytes:
    return np.ascontiguousarray(a, dtype=np.float64).tobytes()


# --------------------------------------------------------------------------- steering
@settings(max_examples=200, deadline=None)
@given(st.lists(plans(), min_size=1, max_size=3), st.floats(0.1, 2.0), st.booleans())
def test_steer_all_floats_equals_steer_and_the_rule_groups(swarms, vmax, reverse):
    """Every plan of a small step in one float loop: steer()'s floats, the rule groups' floats."""
    pos = np.vstack([p for p, _ in swarms])
    plan_list = [plan for _, ps in swarms for plan in ps]
    n = len(pos)
    order = list(range(n))[::-1] if reverse else list(range(n))
    ordered = [plan_list[i] for i in order]
    got = np.full((n + 1, 3), np.nan)
    steering.steer_all_floats(order, ordered, pos, [vmax] * n, got)
    want = np.full((n + 1, 3), np.nan)
    m_ids, m_targets, m_vmax, hover, by_rule = steering._by_rule(order, ordered, [vmax] * n)
    saved = steering.FLOAT_ROWS
    steering.FLOAT_ROWS = 10**9  # every group in floats, as steer_rows does below FLOAT_ROWS
    try:
        assert steering._steer_small_rules(m_ids, m_targets, m_vmax, by_rule, pos, want) \
            or not m_ids
    finally:
        steering.FLOAT_ROWS = saved
    want[hover] = 0.0
    assert _bits(got) == _bits(want)
    for i in range(n):
        assert _bits(got[i]) == _bits(steering.steer(plan_list[i], pos[i], vmax))


def test_steer_all_floats_rejects_an_unknown_plan_before_writing():
    out = np.full((2, 3), np.nan)
    try:
        steering.steer_all_floats([0, 1], [(steering.MOVE, np.ones(3)), ("fly",)],
                                  np.zeros((2, 3)), [1.0, 1.0], out)
    except ValueError as e:
        assert "unknown steering plan 'fly'" in str(e)
    else:
        raise AssertionError("no error")
    assert np.isnan(out).all()


# --------------------------------------------------------------------------- pair geometry
_coord = st.one_of(st.floats(-5e3, 5e3, width=64),
                   st.sampled_from([0.0, -0.0, 1e-160, -1e-160, 1e300, np.inf, -np.inf, np.nan]))


@settings(max_examples=200, deadline=None)
@given(pos=st.integers(1, 30).flatmap(lambda m: arrays(np.float64, (m, 3), elements=_coord)),
       dup=st.booleans())
def test_pair_squares_axis_first_equal_the_reference(pos, dup):
    """The ``(3, M, M)`` squares and both distance matrices: the ``(M, M, 3)`` floats."""
    if dup and len(pos) > 1:
        pos[1] = pos[0]  # coincident UAVs
    g = PairGeometry(pos)
    ref = pair_squares_reference(pos)
    assert _bits(g.sq.transpose(1, 2, 0)) == _bits(ref)
    dense = ref[..., 0] + ref[..., 2]
    dense += ref[..., 1]
    _same_but_nan_sign(g.dense(), np.sqrt(dense))
    _same_but_nan_sign(g.axis_order(), np.sqrt(np.add.reduce(ref, axis=-1)))


def _same_but_nan_sign(got: np.ndarray, want: np.ndarray) -> None:
    """Bit for bit, except the sign of a NaN: which operand's NaN a sum of two NaNs keeps
    depends on numpy's loop (strided or contiguous); no comparison reads it."""
    nan = np.isnan(want)
    assert np.array_equal(np.isnan(got), nan)
    assert _bits(np.where(nan, 0.0, got)) == _bits(np.where(nan, 0.0, want))


@settings(max_examples=200, deadline=None)
@given(m=st.integers(1, 30), data=st.data())
def test_write_rows_equals_the_fancy_index(m, data):
    """Runs of ids in order (the fast case), any other distinct ids, and non-contiguous out."""
    n = data.draw(st.integers(1, m))
    if data.draw(st.booleans()):
        a = data.draw(st.integers(0, m - n))
        ids = list(range(a, a + n))
    else:
        ids = data.draw(st.permutations(range(m)))[:n]
    flat = data.draw(st.lists(_coord, min_size=3 * n, max_size=3 * n))
    strided = data.draw(st.booleans())
    got = np.full((m, 6), np.nan)[:, ::2] if strided else np.full((m, 3), np.nan)
    want = np.full((m, 3), np.nan)
    steering.write_rows(got, ids, flat)
    want[ids] = np.array(flat).reshape(-1, 3)
    assert _bits(got) == _bits(want)
