"""Formation geometry (SPEC 8), tested against independently computed expectations."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from duavnet.formation import (
    branch_directions,
    formation_radius,
    formation_targets,
    member_target,
    nearest_face_normal,
    predict,
    reference_perpendicular,
    rodrigues,
    transport,
    unit,
)

EPS_D = 40.0


def _frozen(ch=(100.0, 50.0, 200.0), muav=(250.0, 250.0, 250.0), lengths=(7, 6, 6), n_b=3,
            beta=math.pi / 2):
    ch, muav = np.array(ch), np.array(muav)
    k = unit(muav - ch)
    v = reference_perpendicular(k)
    r_f = formation_radius(EPS_D, max(lengths))
    return ch, k, v, r_f, formation_targets(ch, k, v, r_f, beta, list(lengths), n_b)


def test_radius_formula_values():
    # regular 4*max-gon with side eps_d: r = a / (2 sin(pi / n))
    assert formation_radius(EPS_D, 1) == pytest.approx(40.0 / math.sqrt(2.0))
    assert formation_radius(EPS_D, 2) == pytest.approx(40.0 / (2 * math.sin(math.pi / 8)))
    assert formation_radius(EPS_D, 7) == pytest.approx(178.628, abs=0.001)
    assert math.isnan(formation_radius(EPS_D, 0))


def test_rodrigues_known_rotations():
    x, y, z = np.eye(3)
    assert rodrigues(x, z, math.pi / 2) == pytest.approx(y)
    assert rodrigues(x, z, math.pi) == pytest.approx(-x)
    assert rodrigues(z, z, 1.234) == pytest.approx(z)
    # against the rotation matrix about an arbitrary axis
    k = unit(np.array([1.0, 2.0, -0.5]))
    v = np.array([0.3, -1.0, 2.0])
    t = 0.7
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    rot = np.eye(3) + math.sin(t) * kx + (1 - math.cos(t)) * kx @ kx
    assert rodrigues(v, k, t) == pytest.approx(rot @ v)


def test_targets_lie_on_the_sphere_around_c():
    ch, k, v, r_f, branches = _frozen()
    centre = ch + k * r_f
    for b in branches:
        assert np.linalg.norm(b - centre, axis=1) == pytest.approx(np.full(len(b), r_f))
    # the CH is the pole: depth 0 is the CH itself
    assert member_target(ch, k, v, r_f, 0.0) == pytest.approx(ch)


def test_consecutive_members_eps_d_apart_at_beta_half_pi():
    ch, _, _, _, branches = _frozen()
    longest = np.vstack([ch, branches[0]])  # CH, depth 1 .. 7
    gaps = np.linalg.norm(np.diff(longest, axis=0), axis=1)
    assert gaps == pytest.approx(np.full(7, EPS_D))
    # the leaf of the longest branch sits on the equator (polar angle pi/2)
    centre = ch + _frozen()[1] * _frozen()[3]
    assert float(np.dot(branches[0][-1] - centre, _frozen()[1])) == pytest.approx(0.0, abs=1e-9)


def test_polar_angle_grows_by_beta_over_max():
    ch, k, v, r_f, branches = _frozen(beta=3 * math.pi / 4)
    centre = ch + k * r_f
    for j, t in enumerate(branches[0], start=1):
        cos_a = float(np.dot(t - centre, -k)) / r_f
        assert math.acos(max(-1.0, min(1.0, cos_a))) == pytest.approx(j * 3 * math.pi / 4 / 7)


@pytest.mark.parametrize("n_b", [2, 3, 4, 5])
def test_branches_evenly_spaced_around_the_axis(n_b):
    ch, k, v, r_f, branches = _frozen(lengths=(3,) * n_b, n_b=n_b)
    centre = ch + k * r_f
    for depth in range(3):
        radial = [b[depth] - centre for b in branches]
        radial = [unit(r - k * np.dot(r, k)) for r in radial]  # projection onto the plane
        for i in range(n_b):
            a, b = radial[i], radial[(i + 1) % n_b]
            ang = math.atan2(float(np.dot(np.cross(a, b), k)), float(np.dot(a, b)))
            assert ang % (2 * math.pi) == pytest.approx(2 * math.pi / n_b)


def test_branch_directions_perpendicular_and_unit():
    k = unit(np.array([0.2, 0.9, -0.4]))
    dirs = branch_directions(reference_perpendicular(k), k, 3)
    assert np.linalg.norm(dirs, axis=1) == pytest.approx(np.ones(3))
    assert dirs @ k == pytest.approx(np.zeros(3), abs=1e-12)
    assert dirs.sum(axis=0) == pytest.approx(np.zeros(3), abs=1e-12)  # 120 degrees apart


def _path(n=400):
    """A smooth path of axes passing exactly through vertical (+z) at its middle."""
    s = np.linspace(-1.0, 1.0, n)
    return np.array([unit(np.array([0.8 * t, 0.3 * t * t, 1.0 - 0.5 * t * t])) for t in s])


def test_transported_v_is_continuous_where_the_reference_jumps():
    ks = _path()
    v = reference_perpendicular(ks[0])
    vs = [v]
    for a, b in zip(ks[:-1], ks[1:], strict=True):
        v = transport(v, a, b)
        vs.append(v)
    vs = np.array(vs)
    dk = np.linalg.norm(np.diff(ks, axis=0), axis=1)
    dv = np.linalg.norm(np.diff(vs, axis=0), axis=1)
    assert (np.abs(np.einsum("ij,ij->i", vs, ks)) < 1e-9).all()
    assert np.linalg.norm(vs, axis=1) == pytest.approx(np.ones(len(vs)))
    assert (dv <= 1.01 * dk + 1e-12).all()  # parallel transport turns v no more than k
    ref = np.array([reference_perpendicular(k) for k in ks])
    assert np.linalg.norm(np.diff(ref, axis=0), axis=1).max() > 0.5  # the fixed rule jumps


@settings(max_examples=100, deadline=None)
@given(st.lists(st.floats(-1, 1), min_size=3, max_size=3),
       st.lists(st.floats(-0.05, 0.05), min_size=3, max_size=3))
def test_transport_small_turn_small_change(k0, dk):
    k_old = unit(np.array(k0))
    if not k_old.any():
        return
    k_new = unit(k_old + np.array(dk))
    v = reference_perpendicular(k_old)
    w = transport(v, k_old, k_new)
    assert abs(float(np.dot(w, k_new))) < 1e-9
    assert float(np.linalg.norm(w - v)) <= float(np.linalg.norm(k_new - k_old)) + 1e-9
    assert transport(v, k_old, k_old) == pytest.approx(v)


def test_nearest_face_normal():
    zone = np.array([500.0, 500.0, 500.0])
    assert nearest_face_normal(np.array([250.0, 20.0, 250.0]), zone) == pytest.approx([0, -1, 0])
    assert nearest_face_normal(np.array([250.0, 250.0, 490.0]), zone) == pytest.approx([0, 0, 1])
    assert nearest_face_normal(np.array([480.0, 250.0, 10.0]), zone) == pytest.approx([0, 0, -1])
    assert nearest_face_normal(np.array([250.0, 250.0, 250.0]), zone) == pytest.approx([-1, 0, 0])
    assert nearest_face_normal(np.array([-5.0, 250.0, 250.0]), zone) == pytest.approx([-1, 0, 0])


def test_prediction_two_samples():
    latest, prev = np.array([10.0, 0.0, 0.0]), np.array([9.0, 0.5, 0.0])
    assert predict(latest, prev, 1.0, 20.0) == pytest.approx([30.0, -10.0, 0.0])
    assert predict(latest, prev, 2.0, 20.0) == pytest.approx([20.0, -5.0, 0.0])
    assert predict(latest, None, 0.0, 20.0) == pytest.approx(latest)


_bearing_sets = st.lists(st.tuples(*[st.floats(-1.0, 1.0, allow_nan=False)] * 3),
                         min_size=1, max_size=40)


@settings(max_examples=60, deadline=None)
@given(_bearing_sets, st.sampled_from(["grid", "random", "writable"]))
def test_free_angles_and_facing_equal_the_plain_reference_bit_for_bit(raw, which):
    from duavnet.formation import (
        GAP_DIRECTIONS,
        facing_any,
        free_angles,
        free_angles_reference,
    )
    from duavnet.vec3 import cross_dots3

    b = np.array(raw, dtype=float)
    if which == "grid":
        dirs = GAP_DIRECTIONS
    else:
        dirs = np.random.default_rng(len(raw)).normal(size=(37, 3))
        if which == "random":
            dirs.flags.writeable = False
    assert free_angles(b, dirs).tobytes() == free_angles_reference(b, dirs).tobytes()
    expected = [any(float(x) > 0.0 for x in row) for row in cross_dots3(dirs, b)]
    assert facing_any(b, dirs).tolist() == expected


def test_direction_grids_are_read_only_and_a_written_array_is_not_kept():
    from duavnet.formation import GAP_DIRECTIONS, free_angles, sphere_directions

    assert not GAP_DIRECTIONS.flags.writeable
    with pytest.raises(ValueError):
        sphere_directions(10)[0, 0] = 1.0
    dirs = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    b = np.array([[1.0, 0.0, 0.0]])
    assert free_angles(b, dirs).tolist() == [0.0, math.pi / 2]
    dirs[0] = [-1.0, 0.0, 0.0]  # a caller's array may change between calls
    assert free_angles(b, dirs).tolist() == [math.pi, math.pi / 2]


_vec = st.tuples(*[st.floats(-1e3, 1e3, allow_nan=False)] * 3)


@settings(max_examples=100, deadline=None)
@given(_vec, _vec, st.floats(-7.0, 7.0), _vec, st.floats(0.0, 500.0), st.floats(0.0, 3.2))
def test_rotation_frame_in_floats_equals_the_numpy_formula_bit_for_bit(v, k, theta, ch, r_f,
                                                                       alpha):
    from duavnet.formation import rodrigues_floats
    from duavnet.vec3 import dot3

    va, ka = np.array(v), np.array(k)
    c, s = math.cos(theta), math.sin(theta)
    expected = va * c + np.cross(ka, va) * s + ka * dot3(ka, va) * (1.0 - c)
    got = rodrigues_floats(v, k, theta)
    assert type(got) is tuple
    assert np.array(got).tobytes() == expected.tobytes()
    assert rodrigues(va, ka, theta).tobytes() == expected.tobytes()
    # a member's target from the frame as floats (a ROTATION's payload) or as arrays
    assert (member_target(ch, k, got, r_f, alpha).tobytes()
            == member_target(np.array(ch), ka, expected, r_f, alpha).tobytes())
