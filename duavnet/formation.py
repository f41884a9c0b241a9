"""Formation geometry (paper section "Formation Phase", SPEC 8): pure functions.

The formation of a cluster is a spherical cap of radius ``r_F`` whose pole is
the cluster head (CH). With ``k = unit(mUAV - CH)`` the sphere's centre is
``C = CH + k r_F``. Branch ``i`` (0-based slot here, the paper's ``i - 1``)
lies on the meridian of direction ``v_i = Rodrigues(v, k, 2 pi i / n_B)``,
where ``v`` is a unit vector perpendicular to ``k``. The member at depth ``j``
has polar angle ``a_j = j * beta / max`` and target
``C - k r_F cos(a_j) + v_i r_F sin(a_j)``.

``v`` must change continuously with ``k``. No continuous unit tangent field
exists on the whole sphere (hairy-ball theorem), so a fixed rule ``v = f(k)``
always has a singular direction. duavnet therefore carries ``v`` along with
``k`` by parallel transport (:func:`transport`): each update rotates the
previous ``v`` by the minimal rotation that takes the previous ``k`` to the new
one. A CH starts from :func:`reference_perpendicular` (the zone's z axis
projected on the plane normal to ``k``, or its x axis when ``k`` is nearly
vertical).

All lengths are in the abstract unit u; angles in radians.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from duavnet.vec3 import cross_dots3, dot3, norm3

#: Below this norm a vector is treated as zero.
TINY = 1e-12
#: ``|k x z|`` below which the reference perpendicular switches from z to x.
NEAR_PARALLEL = 0.1


_F64 = np.dtype(np.float64)
_ndarray = np.ndarray
_sqrt = math.sqrt


def _floats(v: np.ndarray | tuple[float, ...]) -> list[float] | tuple[float, ...]:
    """``np.asarray(v, dtype=float).tolist()``, without the conversion for a float64 array.

    A tuple is returned as it is: the callers pass tuples of floats only
    (e.g. a ROTATION's frame, :func:`rodrigues_floats`).
    """
    t = type(v)
    if t is tuple:
        return v
    if t is _ndarray and v.dtype is _F64:
        return v.tolist()
    return np.asarray(v, dtype=float).tolist()


def _dot(a: np.ndarray, b: np.ndarray) -> float:
    """``float(np.dot(a, b))``; ``a.dot(b)`` (the same call) when ``a`` is an array."""
    if len(a) == 3:  # the plain-order sum, not BLAS: the same on every CPU (duavnet.vec3)
        return dot3(a, b)
    return float(a.dot(b) if type(a) is _ndarray else np.dot(a, b))


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.cross`` of two 3-vectors, bit for bit, without its per-call overhead."""
    a0, a1, a2 = (a if type(a) is _ndarray else np.asarray(a)).tolist()
    b0, b1, b2 = (b if type(b) is _ndarray else np.asarray(b)).tolist()
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def unit(v: np.ndarray) -> np.ndarray:
    """``v / |v|``, or the zero vector when ``|v|`` is (almost) zero."""
    n = norm3(v)
    if n < TINY:
        return np.zeros(3)
    return np.asarray(v, dtype=float) / n


def formation_radius(eps_d: float, max_len: int) -> float:
    """``r_F = eps_d / (2 sin(pi / (4 max)))``: consecutive members ``eps_d`` apart.

    Args:
        eps_d: dUAV collision threshold (u).
        max_len: Length of the CH's longest branch.

    Returns:
        The formation radius (u), or NaN when ``max_len`` is 0 (no formation).
    """
    if max_len <= 0:
        return math.nan
    return eps_d / (2.0 * math.sin(math.pi / (4.0 * max_len)))


def rodrigues(v: np.ndarray, k: np.ndarray, theta: float) -> np.ndarray:
    """Rotate ``v`` by ``theta`` around the unit axis ``k`` (right-hand rule).

    ``v cos t + (k x v) sin t + k (k . v)(1 - cos t)``.
    """
    return np.array(rodrigues_floats(v, k, theta))


def rodrigues_floats(v: np.ndarray | tuple[float, float, float],
                     k: np.ndarray | tuple[float, float, float],
                     theta: float) -> tuple[float, float, float]:
    """:func:`rodrigues` as a tuple of three floats (no array made), the same floats.

    Args:
        v: The vector to rotate (array or tuple).
        k: Unit axis (array or tuple).
        theta: Angle (rad).

    Returns:
        The rotated vector's ``(x, y, z)``.
    """
    c, s = math.cos(theta), math.sin(theta)
    k0, k1, k2 = _floats(k)
    v0, v1, v2 = _floats(v)
    kv = (k0 * v0 + k1 * v1) + k2 * v2  # == dot3(k, v)
    # == v * c + (k x v) * s + k * kv * (1 - c) elementwise, bit for bit, in floats
    omc = 1.0 - c
    return (v0 * c + (k1 * v2 - k2 * v1) * s + k0 * kv * omc,
            v1 * c + (k2 * v0 - k0 * v2) * s + k1 * kv * omc,
            v2 * c + (k0 * v1 - k1 * v0) * s + k2 * kv * omc)


def reference_perpendicular(k: np.ndarray) -> np.ndarray:
    """A unit vector perpendicular to the unit vector ``k`` from a fixed reference axis.

    The z axis projected on the plane normal to ``k``; the x axis when ``k`` is
    within about 6 degrees of vertical. Used only to start parallel transport.
    """
    ref = np.array([0.0, 0.0, 1.0])
    if norm3(_cross(k, ref)) < NEAR_PARALLEL:
        ref = np.array([1.0, 0.0, 0.0])
    return unit(ref - k * _dot(k, ref))


def transport(v: np.ndarray, k_old: np.ndarray, k_new: np.ndarray) -> np.ndarray:
    """Parallel-transport the perpendicular ``v`` from axis ``k_old`` to ``k_new``.

    :func:`transport_floats` as an array (see there).
    """
    return np.array(transport_floats(v, k_old, k_new))


def transport_floats(v: np.ndarray | tuple[float, float, float],
                     k_old: np.ndarray | tuple[float, float, float],
                     k_new: np.ndarray | tuple[float, float, float]
                     ) -> tuple[float, float, float]:
    """Parallel-transport the perpendicular ``v`` from axis ``k_old`` to ``k_new``.

    Applies the minimal rotation taking ``k_old`` to ``k_new`` (axis
    ``k_old x k_new``) to ``v``, then re-orthonormalises against ``k_new``.
    The result is continuous in ``k_new`` and equals ``v`` when the axis does
    not change. For an exact reversal (no unique minimal rotation) ``v`` is kept,
    which is still perpendicular to ``-k_old``.

    Args:
        v: Unit vector perpendicular to ``k_old``.
        k_old: Previous unit axis.
        k_new: New unit axis.

    Returns:
        A unit vector perpendicular to ``k_new``, as three floats.
    """
    # == axis = k_old x k_new; s = |axis|; c = k_old . k_new; v = rodrigues(v, axis / s,
    # atan2(s, c)) if s > TINY; w = v - k_new (k_new . v); unit(w), in plain floats: the
    # same IEEE operations in the same order as the arrays (dots as duavnet.vec3 sums)
    a0, a1, a2 = _floats(k_old)
    b0, b1, b2 = _floats(k_new)
    x0, x1, x2 = a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0
    s = _sqrt((x0 * x0 + x1 * x1) + x2 * x2)
    c = (a0 * b0 + a1 * b1) + a2 * b2
    if s > TINY:
        v0, v1, v2 = rodrigues_floats(v, (x0 / s, x1 / s, x2 / s), math.atan2(s, c))
    else:
        v0, v1, v2 = _floats(v)
    kv = (b0 * v0 + b1 * v1) + b2 * v2
    w0, w1, w2 = v0 - b0 * kv, v1 - b1 * kv, v2 - b2 * kv
    nw = _sqrt((w0 * w0 + w1 * w1) + w2 * w2)
    if nw < 1e-6:
        return tuple(reference_perpendicular(np.asarray(k_new, dtype=float)).tolist())
    return (w0 / nw, w1 / nw, w2 / nw)


def branch_directions(v: np.ndarray, k: np.ndarray, n_branches: int) -> np.ndarray:
    """Meridian directions ``v_i = Rodrigues(v, k, 2 pi i / n_B)``, ``i = 0..n_B-1``.

    Returns:
        Array of shape ``(n_branches, 3)``.
    """
    return np.array([rodrigues(v, k, 2.0 * math.pi * i / n_branches)
                     for i in range(n_branches)])


def member_target(ch: np.ndarray, k: np.ndarray, v_i: np.ndarray, r_f: float,
                  alpha: float) -> np.ndarray:
    """Target of a member at polar angle ``alpha`` on meridian ``v_i``.

    ``C - k r_F cos(alpha) + v_i r_F sin(alpha)`` with ``C = ch + k r_F``.

    Args:
        ch: CH position (the cap's pole) (u).
        k: Unit axis towards the mUAV.
        v_i: Unit meridian direction, perpendicular to ``k``.
        r_f: Formation radius (u).
        alpha: Polar angle ``depth * beta / max`` (rad).

    Returns:
        The target position (u).
    """
    # == (ch + k r_F) - k (r_F cos a) + v_i (r_F sin a) elementwise, bit for bit, in floats
    c0, c1, c2 = _floats(ch)
    k0, k1, k2 = _floats(k)
    v0, v1, v2 = _floats(v_i)
    r_f = float(r_f)
    ca = r_f * math.cos(alpha)
    sa = r_f * math.sin(alpha)
    return np.array([(c0 + k0 * r_f) - k0 * ca + v0 * sa,
                     (c1 + k1 * r_f) - k1 * ca + v1 * sa,
                     (c2 + k2 * r_f) - k2 * ca + v2 * sa])


def cap_centre(ch: np.ndarray | tuple[float, float, float],
               k: np.ndarray | tuple[float, float, float],
               r_f: float) -> tuple[float, float, float]:
    """The centre ``C = ch + k r_F`` of a cap, the floats :func:`member_target` computes.

    A CH computes it once per ROTATION (:func:`cap_target` of every member then
    starts from it).
    """
    c0, c1, c2 = _floats(ch)
    k0, k1, k2 = _floats(k)
    r_f = float(r_f)
    return (c0 + k0 * r_f, c1 + k1 * r_f, c2 + k2 * r_f)


def cap_target(centre: tuple[float, float, float], k: tuple[float, float, float],
               v_i: tuple[float, float, float], r_f: float, alpha: float) -> np.ndarray:
    """:func:`member_target` from the cap's :func:`cap_centre`, the same floats.

    Args:
        centre: ``cap_centre(ch, k, r_f)``.
        k: Unit axis towards the mUAV, as floats.
        v_i: Unit meridian direction, as floats.
        r_f: Formation radius (u), a float.
        alpha: Polar angle (rad).

    Returns:
        The target position (u).
    """
    return np.array(cap_target_floats(centre, k, v_i, r_f, alpha))


def cap_target_floats(centre: tuple[float, float, float], k: tuple[float, float, float],
                      v_i: tuple[float, float, float], r_f: float,
                      alpha: float) -> tuple[float, float, float]:
    """:func:`cap_target` as a tuple of three floats (no array made), the same floats."""
    k0, k1, k2 = k
    v0, v1, v2 = v_i
    ca = r_f * math.cos(alpha)
    sa = r_f * math.sin(alpha)
    return (centre[0] - k0 * ca + v0 * sa,
            centre[1] - k1 * ca + v1 * sa,
            centre[2] - k2 * ca + v2 * sa)


def formation_targets(ch: np.ndarray, k: np.ndarray, v: np.ndarray, r_f: float,
                      beta: float, lengths: list[int], n_branches: int) -> list[np.ndarray]:
    """Targets of every member of a frozen formation (for tests and plots).

    Args:
        ch: CH position (u).
        k: Unit axis towards the mUAV.
        v: Unit reference perpendicular (branch slot 0).
        r_f: Formation radius (u).
        beta: Enclosing angle (rad).
        lengths: Length of the branch in each slot (``len <= n_branches``).
        n_branches: n_B, the number of slots around the axis.

    Returns:
        One ``(length, 3)`` array per branch, depth 1 first.
    """
    max_len = max(lengths) if lengths else 0
    dirs = branch_directions(v, k, n_branches)
    out = []
    for slot, length in enumerate(lengths):
        rows = [member_target(ch, k, dirs[slot], r_f, j * beta / max_len)
                for j in range(1, length + 1)]
        out.append(np.array(rows).reshape(-1, 3))
    return out


def nearest_face_normal(x: np.ndarray, zone: np.ndarray) -> np.ndarray:
    """Outward unit normal of the zone face nearest to ``x``.

    The zone is the box ``[0, L]``; faces are checked in the order
    ``-x, +x, -y, +y, -z, +z`` and the first of equally near faces wins.
    """
    d = np.concatenate([x, zone - x])  # distances to the low faces, then the high faces
    f = int(np.argmin(np.r_[d[0], d[3], d[1], d[4], d[2], d[5]]))
    axis, high = f // 2, f % 2
    e = np.zeros(3)
    e[axis] = 1.0 if high else -1.0
    return e


def predict(latest: np.ndarray, previous: np.ndarray | None, gap: float,
            factor: float) -> np.ndarray:
    """Two-sample linear prediction of the mUAV position.

    ``latest + factor * (latest - previous) / gap``: ``factor`` ticks ahead at
    the velocity of the last two monitor samples (with the default 1-tick
    monitor interval this is the paper's "movement vector times a factor").

    Args:
        latest: Latest monitored position (u).
        previous: The sample before, or None (no prediction possible).
        gap: Time between the two samples (tick).
        factor: Look-ahead (tick).

    Returns:
        The predicted position (u).
    """
    got = predict_plan(latest, previous, gap, factor)
    return np.array(got) if type(got) is tuple else got


def predict_plan(latest: np.ndarray, previous: np.ndarray | None, gap: float,
                 factor: float) -> np.ndarray | tuple[float, float, float]:
    """:func:`predict`, as three floats where it computes them in floats (for a steering plan).

    The same floats; a plan's point may be an array or a tuple of three floats
    (:mod:`duavnet.protocols.steering`).
    """
    if previous is None or gap <= 0:
        return np.asarray(latest, dtype=float)
    if (type(latest) is _ndarray and type(previous) is _ndarray and latest.dtype is _F64
            and previous.dtype is _F64 and latest.shape == previous.shape == (3,)):
        return _predict3(latest, previous, gap, factor)
    return latest + factor * (latest - previous) / gap


def _predict3(latest: np.ndarray, previous: np.ndarray, gap: float,
              factor: float) -> tuple[float, float, float]:
    # == the array formula elementwise, in plain floats (the same IEEE operations)
    l0, l1, l2 = latest.tolist()
    p0, p1, p2 = previous.tolist()
    return (l0 + factor * (l0 - p0) / gap, l1 + factor * (l1 - p1) / gap,
            l2 + factor * (l2 - p2) / gap)


def sphere_directions(n: int) -> np.ndarray:
    """``n`` unit vectors spread evenly over the sphere (Fibonacci lattice), deterministic.

    Neighbouring directions are about ``sqrt(4 pi / n)`` rad apart (0.18 rad for 400).

    Args:
        n: Number of directions (>= 1).

    Returns:
        Array of shape ``(n, 3)``.
    """
    i = np.arange(n, dtype=float) + 0.5
    z = 1.0 - 2.0 * i / n
    r = np.sqrt(np.maximum(0.0, 1.0 - z * z))
    phi = i * math.pi * (3.0 - math.sqrt(5.0))  # the golden angle
    out = np.column_stack([r * np.cos(phi), r * np.sin(phi), z])
    out.flags.writeable = False  # shared candidate grids (DirectionColumns keeps their rows)
    return out


class KeptPerArray:
    """A value made from a read-only array once per array (:meth:`of` keeps :meth:`_make`'s).

    Only an array that owns its data and cannot be written to is kept (a
    module constant, such as the grids of :func:`sphere_directions`); for any
    other the value is made per call. Each subclass has its own ``_kept``;
    with ``freeze`` a kept array value is made read-only.
    """

    _kept: dict[int, tuple[np.ndarray, Any]]
    freeze = False

    @classmethod
    def of(cls, arr: np.ndarray) -> Any:
        """:meth:`_make` of ``arr``, kept for a read-only ``arr``."""
        ent = cls._kept.get(id(arr))
        if ent is not None and ent[0] is arr:
            return ent[1]
        value = cls._make(arr)
        if type(arr) is _ndarray and not arr.flags.writeable and arr.base is None:
            if cls.freeze:
                value.flags.writeable = False
            cls._kept[id(arr)] = (arr, value)  # holds arr: its id is not reused
        return value

    @classmethod
    def _make(cls, arr: np.ndarray) -> Any:
        raise NotImplementedError


class DirectionColumns(KeptPerArray):
    """The x, y and z coordinates of a read-only set of candidate directions, each contiguous.

    One reason: :func:`free_angles` multiplies every bearing with every
    candidate's coordinates, and a contiguous row per coordinate makes that
    an inner loop over the candidates; the grids (:func:`sphere_directions`)
    are module constants, so their rows are made once per array.
    ``of(dirs)`` is ``dirs.T`` as a C-contiguous ``(3, D)`` array.
    """

    _kept: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    @classmethod
    def _make(cls, arr: np.ndarray) -> np.ndarray:
        return np.ascontiguousarray(np.asarray(arr, dtype=float).T)


def bearing_dots(bearings: np.ndarray, dirs: np.ndarray) -> np.ndarray:
    """``cross_dots3(dirs, bearings).T``, bit for bit, laid out to run along the candidates.

    Entry ``[j, d]`` is ``(b0 d0 + b1 d1) + b2 d2`` of bearing ``j`` and
    candidate ``d`` (IEEE products commute, so it is the same float as
    :func:`~duavnet.vec3.cross_dots3`'s ``[d, j]``); shape ``(K, D)``, so that
    every operation is an inner loop over the ``D`` candidates.

    Args:
        bearings: Shape ``(K, 3)``.
        dirs: Candidate directions, shape ``(D, 3)``.

    Returns:
        Shape ``(K, D)``.
    """
    dx, dy, dz = DirectionColumns.of(dirs)
    bt = np.asarray(bearings, dtype=float).T
    t = bt[0][:, None] * dx
    t2 = bt[1][:, None] * dy
    t += t2
    np.multiply(bt[2][:, None], dz, out=t2)
    t += t2
    return t


def facing_any(bearings: np.ndarray, dirs: np.ndarray) -> np.ndarray:
    """Per candidate direction: whether it points toward any bearing (a positive dot).

    ``(cross_dots3(dirs, bearings) > 0).any(axis=1)``, computed as :func:`bearing_dots`.

    Args:
        bearings: Unit vectors, shape ``(K, 3)``, ``K >= 1``.
        dirs: Candidate directions, shape ``(D, 3)``.

    Returns:
        Shape ``(D,)``, bool.
    """
    return np.logical_or.reduce(bearing_dots(bearings, dirs) > 0.0, axis=0)


def free_angles(bearings: np.ndarray, dirs: np.ndarray) -> np.ndarray:
    """Angle from each candidate direction to the nearest bearing (rad).

    Args:
        bearings: Unit vectors towards the obstacles, shape ``(K, 3)``.
        dirs: Unit candidate directions, shape ``(D, 3)``.

    Returns:
        Shape ``(D,)``: ``min_j angle(dirs_d, bearings_j)``; pi everywhere when ``K = 0``.
    """
    if len(bearings) == 0:
        return np.full(len(dirs), math.pi)
    return angles_of_dots(bearing_dots(bearings, dirs))


def angles_of_dots(dots: np.ndarray) -> np.ndarray:
    """:func:`free_angles` from the :func:`bearing_dots` of its bearings (rad).

    Args:
        dots: ``bearing_dots(bearings, dirs)``, shape ``(K, D)``, ``K >= 1``.

    Returns:
        Shape ``(D,)``: the angle from each candidate to its nearest bearing.
    """
    # == free_angles_reference bit for bit: the same dots, and max is exact in any order
    return angles_of_cosines(np.maximum.reduce(dots, axis=0))


def angles_of_cosines(cos: np.ndarray) -> np.ndarray:
    """``arccos(clip(cos, -1, 1))`` (rad), in place: :func:`angles_of_dots` of the dots' maximum.

    Args:
        cos: Each candidate's largest dot with a bearing, shape ``(D,)``; overwritten.

    Returns:
        ``cos`` itself, holding the angles.
    """
    np.minimum(cos, 1.0, out=cos)
    np.maximum(cos, -1.0, out=cos)  # == np.clip(cos, -1, 1)
    return np.arccos(cos, out=cos)


def free_angles_reference(bearings: np.ndarray, dirs: np.ndarray) -> np.ndarray:
    """:func:`free_angles` as written first (the plain reference path the tests compare)."""
    if len(bearings) == 0:
        return np.full(len(dirs), math.pi)
    cos = cross_dots3(dirs, bearings).max(axis=1)  # not BLAS: alike on every CPU
    return np.arccos(np.clip(cos, -1.0, 1.0))


#: Candidate directions of :func:`largest_gap` (about 10 degrees apart).
GAP_DIRECTIONS = sphere_directions(400)


def largest_gap(bearings: np.ndarray, dirs: np.ndarray = GAP_DIRECTIONS) -> float:
    """The largest angular gap among obstacles seen from a point (rad, 0..2 pi).

    Twice the half-angle of the widest cone around one of ``dirs`` that holds
    no bearing: ``2 max_d min_j angle(d, b_j)``. It is below pi exactly when
    no half-space is free of obstacles, i.e. the point lies inside the
    convex hull of the bearings: it is enclosed. One obstacle (or none) leaves
    the whole sphere but a point free: 2 pi. The candidate grid makes it
    accurate to about its spacing (0.18 rad for the default 400 directions).

    Args:
        bearings: Unit vectors towards the obstacles, shape ``(K, 3)``.
        dirs: Unit candidate directions.

    Returns:
        The gap (rad).
    """
    if len(bearings) <= 1:
        return 2.0 * math.pi
    return 2.0 * float(free_angles(bearings, dirs).max())
