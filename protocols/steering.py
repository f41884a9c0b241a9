"""The arithmetic of a dUAV's steering, one node at a time or every node of a step at once.

:class:`~duavnet.protocols.mission.PaperMission` decides, node by node, what
each dUAV does this step (its role, phase and formation target: the side
effects) and states the result as a *plan*, a tuple whose first item names the
rule:

- ``(HOVER,)``: the zero force;
- ``(MOVE, target)``: :func:`move_to` the target;
- ``(FOLLOW, parent_pos, eps_d)``: a member without a formation target keeps
  ``eps_d`` from its parent (:func:`follow_point`, then :func:`move_to`);
- ``(FLOCK, positions)``: :func:`move_to` the mean of the neighbours'
  positions (Algorithm 1, :func:`flock_mean`), a sequence of 3-vectors (a
  mission hands over a :class:`BeaconPositions`);
- ``(CHASE, muav, predicted, w0, w1)``: Algorithm 6 (:func:`chase_force`).

:func:`steer` turns one plan into its force: the plain per-dUAV reference
path. :func:`steer_rows` computes the forces of every plan of a mobility step
in a few numpy passes over the swarm, one per rule, and returns exactly the
floats of :func:`steer` for every node: each row runs the same IEEE operations
in the same order as the scalar path (elementwise operations on rows; norms
and dots as :mod:`duavnet.vec3` sums them; the neighbour mean summed row after
row as ``np.add.reduce`` does along the first axis). tests/test_steering.py
compares the two, function by function and over whole runs.

Pure functions: no state, no randomness. Lengths in u, speeds in u/tick.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from itertools import chain
from operator import attrgetter, itemgetter
from typing import Any

import numpy as np

from duavnet.formation import TINY
from duavnet.messages import BeaconPositions
from duavnet.protocols.flock_layers import layered_means
from duavnet.vec3 import norm3, row_norms3

_sqrt = math.sqrt
_ndarray = np.ndarray
_F64 = np.dtype(np.float64)
_DTYPE = attrgetter("dtype")
_SECOND = itemgetter(1)

HOVER = "hover"
MOVE = "move"
FOLLOW = "follow"
FLOCK = "flock"
CHASE = "chase"
#: The plan of a dUAV that stays where it is (zero force).
HOVER_PLAN = (HOVER,)

Plan = tuple[Any, ...]


# --------------------------------------------------------------------------- one dUAV
def move_to(x: np.ndarray, target: np.ndarray, vmax: float) -> np.ndarray:
    """Steering ``unit(t - x) * min(vmax, |t - x|)`` (u/tick)."""
    d = target - x
    n = norm3(d)
    if n < 1e-12:
        return np.zeros(3)
    if d.dtype != np.float64:
        return d / n * min(vmax, n)
    # == d / n * min(vmax, n) elementwise, without the temporaries
    d /= n
    d *= min(vmax, n)
    return d


def chase_force(x: np.ndarray, muav: np.ndarray, predicted: np.ndarray, w0: float,
                w1: float) -> np.ndarray:
    """Algorithm 6: ``w0 * v_p + w1 * n``.

    ``n = mUAV - x``, ``v = predicted - x`` and ``v_p = v - n_hat (v . n_hat)``,
    the part of ``v`` perpendicular to the heading ``n``.

    Args:
        x: Own position (u).
        muav: Monitored mUAV position (u).
        predicted: Predicted mUAV position (u).
        w0: Weight of ``v_p``.
        w1: Weight of ``n``.

    Returns:
        The weighted force before the speed cap (u/tick).
    """
    return np.array(chase_force_floats(_floats3(x), _floats3(muav), _floats3(predicted), w0, w1))


def _floats3(v: np.ndarray) -> list[float]:
    """The three coordinates of a 3-vector as Python floats (IEEE doubles, as in the array)."""
    if type(v) is _ndarray and v.dtype is _F64:
        return v.tolist()
    if type(v) is tuple and len(v) == 3 and float is type(v[0]) is type(v[1]) is type(v[2]):
        return v  # a tuple of three floats (a mission's target or prediction): the same floats
    return np.asarray(v, dtype=float).tolist()


def follow_point(x: np.ndarray, parent: np.ndarray, eps_d: float) -> np.ndarray | None:
    """Where a member without a formation target steers: ``eps_d`` from its parent.

    Args:
        x: Own position (u).
        parent: The parent's position from its last BEACON (u).
        eps_d: dUAV collision threshold (u).

    Returns:
        ``parent + unit(x - parent) * eps_d`` (u), or None when ``x`` is the
        parent's position (no direction: the member hovers).
    """
    away = x - parent
    na = norm3(away)
    if na < TINY:  # == not unit(x - p).any()
        return None
    away /= na
    away *= eps_d
    away += parent  # == p + unit(x - p) * eps_d
    return away


def flock_mean(positions: Sequence[np.ndarray]) -> np.ndarray:
    """The mean of the neighbours' positions, ``np.mean(positions, axis=0)`` bit for bit.

    numpy's mean is ``add.reduce`` along the first axis (the rows summed one
    after the other), then a division by the count.
    """
    mean = np.add.reduce(np.array(positions), axis=0)
    mean /= len(positions)
    return mean


def steer(plan: Plan, x: np.ndarray, vmax: float) -> np.ndarray:
    """The force of one plan (see the module docstring), the per-dUAV reference path.

    Args:
        plan: The plan.
        x: The dUAV's position (u).
        vmax: Its top speed (u/tick).

    Returns:
        The force (u/tick), a new array.
    """
    kind = plan[0]
    if kind == MOVE:
        return move_to(x, plan[1], vmax)
    if kind == FOLLOW:
        point = follow_point(x, plan[1], plan[2])
        return np.zeros(3) if point is None else move_to(x, point, vmax)
    if kind == FLOCK:
        return move_to(x, flock_mean(plan[1]), vmax)
    if kind == CHASE:
        return chase_force(x, plan[1], plan[2], plan[3], plan[4])
    if kind == HOVER:
        return np.zeros(3)
    raise ValueError(f"unknown steering plan {kind!r}")


# --------------------------------------------------------------------------- one dUAV, floats
# The functions above in plain Python floats, bit for bit: each array operation
# above is elementwise (one IEEE double operation per coordinate), a norm is
# norm3's (x x + y y) + z z, and min() and the comparisons are the same Python
# calls. A few plans are cheaper so than as arrays (:data:`FLOAT_ROWS`).
Floats3 = tuple[float, float, float]
_ZERO3: Floats3 = (0.0, 0.0, 0.0)


def move_to_floats(x: Sequence[float], target: Sequence[float], vmax: float) -> Floats3:
    """:func:`move_to` of three floats (u/tick)."""
    x0, x1, x2 = x
    t0, t1, t2 = target
    d0, d1, d2 = t0 - x0, t1 - x1, t2 - x2
    n = _sqrt((d0 * d0 + d1 * d1) + d2 * d2)
    if n < 1e-12:
        return _ZERO3
    s = min(vmax, n)
    return (d0 / n * s, d1 / n * s, d2 / n * s)


def chase_force_floats(x: Sequence[float], muav: Sequence[float], predicted: Sequence[float],
                       w0: float, w1: float) -> Floats3:
    """:func:`chase_force` of three floats (Algorithm 6, u/tick)."""
    # == n = muav - x; v = predicted - x; nh = unit(n); v_p = v - nh * dot3(v, nh);
    # w0 * v_p + w1 * n, elementwise in the same IEEE operations
    x0, x1, x2 = x
    m0, m1, m2 = muav
    p0, p1, p2 = predicted
    n0, n1, n2 = m0 - x0, m1 - x1, m2 - x2
    v0, v1, v2 = p0 - x0, p1 - x1, p2 - x2
    nn = _sqrt((n0 * n0 + n1 * n1) + n2 * n2)
    if nn < TINY:
        h0 = h1 = h2 = 0.0
    else:
        h0, h1, h2 = n0 / nn, n1 / nn, n2 / nn
    vh = (v0 * h0 + v1 * h1) + v2 * h2
    return (w0 * (v0 - h0 * vh) + w1 * n0,
            w0 * (v1 - h1 * vh) + w1 * n1,
            w0 * (v2 - h2 * vh) + w1 * n2)


def follow_point_floats(x: Sequence[float], parent: Sequence[float],
                        eps_d: float) -> Floats3 | None:
    """:func:`follow_point` of three floats (u), or None."""
    x0, x1, x2 = x
    p0, p1, p2 = parent
    a0, a1, a2 = x0 - p0, x1 - p1, x2 - p2
    na = _sqrt((a0 * a0 + a1 * a1) + a2 * a2)
    if na < TINY:
        return None
    return (a0 / na * eps_d + p0, a1 / na * eps_d + p1, a2 / na * eps_d + p2)


def flock_mean_floats(positions: Sequence[Sequence[float]]) -> Floats3:
    """:func:`flock_mean` of float rows: the rows summed one after the other, then divided.

    numpy's ``add.reduce`` starts from its identity, ``0.0`` (so a column of
    ``-0.0`` sums to ``0.0``), and adds the rows in order along the first axis.
    """
    s0 = s1 = s2 = 0.0
    for r0, r1, r2 in positions:
        s0 += r0
        s1 += r1
        s2 += r2
    k = len(positions)
    return (s0 / k, s1 / k, s2 / k)


def steer_floats(plan: Plan, x: Sequence[float], vmax: float) -> Floats3:
    """:func:`steer` with the dUAV's position as three floats: the same force, as floats."""
    kind = plan[0]
    if kind == MOVE:
        return move_to_floats(x, _floats3(plan[1]), vmax)
    if kind == FOLLOW:
        point = follow_point_floats(x, _floats3(plan[1]), plan[2])
        return _ZERO3 if point is None else move_to_floats(x, point, vmax)
    if kind == FLOCK:  # == [_floats3(p) for p in plan[1]], the usual rows without its call
        rows = [p.tolist() if type(p) is _ndarray and p.dtype is _F64 else _floats3(p)
                for p in plan[1]]
        return move_to_floats(x, flock_mean_floats(rows), vmax)
    if kind == CHASE:
        return chase_force_floats(x, _floats3(plan[1]), _floats3(plan[2]), plan[3], plan[4])
    if kind == HOVER:
        return _ZERO3
    raise ValueError(f"unknown steering plan {kind!r}")


# --------------------------------------------------------------------------- every dUAV
def move_to_rows(x: np.ndarray, target: np.ndarray, vmax: np.ndarray) -> np.ndarray:
    """:func:`move_to` of every row, bit for bit.

    Args:
        x: Positions, shape ``(K, 3)`` (u).
        target: Targets, shape ``(K, 3)`` (u).
        vmax: Top speeds, shape ``(K,)`` (u/tick).

    Returns:
        The steering of every row, shape ``(K, 3)`` (u/tick).
    """
    d = target - x
    n = row_norms3(d)  # == norm3 of every row (duavnet.vec3: not BLAS)
    if np.isnan(n).any():  # min() and np.minimum treat NaN differently: row by row
        return np.array([move_to(xi, ti, vi) for xi, ti, vi in zip(x, target, vmax.tolist(),
                                                                    strict=True)])
    tiny = n < 1e-12
    d /= np.where(tiny, 1.0, n)[:, None]
    d *= np.minimum(vmax, n)[:, None]
    d[tiny] = 0.0
    return d


def chase_force_rows(x: np.ndarray, muav: np.ndarray, predicted: np.ndarray,
                     w0: np.ndarray, w1: np.ndarray) -> np.ndarray:
    """:func:`chase_force` of every row, bit for bit.

    Args:
        x: Positions, shape ``(K, 3)`` (u).
        muav: Monitored mUAV positions, shape ``(K, 3)`` (u).
        predicted: Predicted mUAV positions, shape ``(K, 3)`` (u).
        w0: Weights of ``v_p``, shape ``(K,)``.
        w1: Weights of ``n``, shape ``(K,)``.

    Returns:
        Shape ``(K, 3)`` (u/tick).
    """
    n = muav - x
    v = predicted - x
    nn = row_norms3(n)
    tiny = nn < TINY  # unit(): the zero vector (a NaN norm is not tiny, as there)
    nh = n / np.where(tiny, 1.0, nn)[:, None]
    nh[tiny] = 0.0
    vn = (v[:, 0] * nh[:, 0] + v[:, 1] * nh[:, 1]) + v[:, 2] * nh[:, 2]  # == dot3(v, nh)
    v_p = v - nh * vn[:, None]
    v_p *= w0[:, None]
    n *= w1[:, None]
    v_p += n  # == w0 * v_p + w1 * n
    return v_p


def follow_points_rows(x: np.ndarray, parent: np.ndarray,
                       eps_d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`follow_point` of every row, bit for bit.

    Args:
        x: Positions, shape ``(K, 3)`` (u).
        parent: The parents' positions, shape ``(K, 3)`` (u).
        eps_d: Collision thresholds, shape ``(K,)`` (u).

    Returns:
        ``(points, none)``: the points, shape ``(K, 3)`` (u), and where
        :func:`follow_point` returns None (those rows of ``points`` are
        meaningless), shape ``(K,)``.
    """
    away = x - parent
    na = row_norms3(away)
    none = na < TINY
    away /= np.where(none, 1.0, na)[:, None]
    away *= eps_d[:, None]
    away += parent
    return away, none


def _stack3(vectors: Sequence[np.ndarray]) -> np.ndarray:
    """``np.array(vectors)`` of a non-empty sequence of 3-vectors, shape ``(K, 3)``: the same copy.

    A flat block of ``3 k`` floats among them stands for its ``k`` rows.

    One reason: ``np.array`` inspects every element for its shape; one
    ``concatenate`` of the vectors end to end is about 0.8x its time for 800.
    """
    return np.concatenate(vectors).reshape(-1, 3)


def _stack3_read_only(vectors: Sequence[np.ndarray]) -> np.ndarray:
    """:func:`_stack3` of 3-vectors as a read-only array: the same floats, byte for byte.

    One reason: a late flock step of a large swarm stacks some N x degree
    neighbour positions, and ``concatenate`` spends about 300 ns on each small
    array; joining their bytes costs about 120 ns. That is exact only for
    C-contiguous float64 vectors (the BEACON positions are rows of one
    float64 copy per step): any other dtype, a non-contiguous view or a
    non-array (no simple buffer) takes :func:`_stack3`.
    """
    try:
        if set(map(_DTYPE, vectors)) == {_F64}:
            return np.frombuffer(b"".join(vectors), dtype=float).reshape(-1, 3)
    except (AttributeError, BufferError, TypeError, ValueError):
        pass
    return _stack3(vectors)


def _stack_groups(groups: Sequence[Sequence[np.ndarray]], lists: list[list[Any]] | None,
                  counts: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """Each group's length, and :func:`_stack3_read_only` of every group's positions end to end.

    From the beacons' ``raw`` bytes when ``lists`` (the groups' beacon lists,
    ``counts`` their lengths: :func:`flock_means_rows` tells) is given and
    every beacon has them (the same floats: ``raw`` is ``pos.tobytes()`` of a
    float64 3-vector); else from the positions.
    """
    if lists is not None:
        # (a list comprehension: reading a slot so costs half of map(attrgetter("raw")))
        raws = [b.raw for beacons in lists for b in beacons]
        try:
            return counts, np.frombuffer(b"".join(raws), dtype=float).reshape(-1, 3)
        except TypeError:  # a beacon without its bytes (None)
            pass
    counts = np.array([len(g) for g in groups], dtype=np.int64)
    return counts, _stack3_read_only(list(chain.from_iterable(groups)))


def _laid_means(groups: Sequence[Sequence[np.ndarray]], lists: list[list[Any]] | None,
                counts: np.ndarray | None) -> np.ndarray:
    """:func:`flock_means_rows` laid out at once: few rows, or positions without their bytes.

    ``lists`` and ``counts``: as :func:`_stack_groups` takes them.

    The groups are laid out as ``(K_max, G, 3)``: row ``k`` of group ``g`` at
    ``[k, g]``, ``-0.0`` after each group's rows (adding ``-0.0`` leaves every
    float as it is, IEEE). ``add.reduce`` along the first axis adds the layers
    one after the other, elementwise over the contiguous ``G x 3`` floats, so
    each group's sum is its rows' sum row after row, as :func:`flock_mean`'s.
    Group first, ``(G, K_max, 3)``, gives the same floats but numpy then loops
    over 3 floats at a time (about 20x slower at 900 groups of ~30).
    """
    n_groups = len(groups)
    counts, flat = _stack_groups(groups, lists, counts)
    group = np.repeat(np.arange(n_groups), counts)
    place = np.arange(len(flat)) - np.repeat(np.cumsum(counts) - counts, counts)  # k in group
    laid = np.full((int(counts.max()), n_groups, 3), -0.0)
    laid.reshape(-1, 3)[place * n_groups + group] = flat
    mean = np.add.reduce(laid, axis=0)
    mean /= counts.astype(float)[:, None]
    return mean


#: Up to this many laid-out rows (``K_max x G``, 24 B each: 768 KB) the flock means are laid
#: out at once; above, summed by layer (a layer costs ten small-array calls; the block, cache).
LAID_ROWS = 32768


def flock_means_rows(groups: Sequence[Sequence[np.ndarray]]) -> np.ndarray:
    """:func:`flock_mean` of every group of positions, bit for bit.

    Beacons with their bytes, over :data:`LAID_ROWS` laid-out rows:
    :func:`~duavnet.protocols.flock_layers.layered_means`; else :func:`_laid_means`.

    Args:
        groups: ``G`` non-empty sequences of positions (u).

    Returns:
        Shape ``(G, 3)``: the mean of each group (u).
    """
    lists = counts = None  # the groups' beacon lists and lengths, when every group has them
    if set(map(type, groups)) <= {BeaconPositions}:  # == all(type(g) is BeaconPositions ...)
        lists = [g.beacons for g in groups]  # type: ignore[attr-defined]
        counts = np.fromiter(map(len, lists), dtype=np.int64, count=len(lists))
        if int(counts.max()) * len(lists) > LAID_ROWS:
            try:
                return layered_means(lists, counts)
            except TypeError:  # a beacon without its bytes (None): laid out from the positions
                lists = counts = None
    return _laid_means(groups, lists, counts)


#: Below this many plans of one rule a step computes them in plain floats, one dUAV at a
#: time (:func:`steer_floats`, about 1 us a plan): a numpy pass over rows costs some
#: twenty small-array calls whatever its length (the floats are the same either way).
FLOAT_ROWS = 24


def _by_rule(ids: Sequence[int], plans: Sequence[Plan], vmax: Sequence[float]) -> tuple[
        list[int], list[np.ndarray], list[float], list[int],
        dict[str, list[tuple[int, Plan, float]]]]:
    """The plans of a step sorted by rule, in their order.

    Returns:
        The MOVE plans' ids, targets and top speeds, the HOVER plans' ids, and
        ``(id, plan, vmax)`` of the FOLLOW, FLOCK and CHASE plans by rule.
    """
    m_ids: list[int] = []
    m_targets: list[np.ndarray] = []
    m_vmax: list[float] = []
    hover: list[int] = []
    by_rule: dict[str, list[tuple[int, Plan, float]]] = {FOLLOW: [], FLOCK: [], CHASE: []}
    rule = by_rule.get
    for i, plan, vm in zip(ids, plans, vmax, strict=True):
        kind = plan[0]
        group = rule(kind)  # (first: a late swarm's plans are nearly all FLOCK)
        if group is not None:
            group.append((i, plan, vm))
        elif kind == MOVE:
            m_ids.append(i)
            m_targets.append(plan[1])
            m_vmax.append(vm)
        elif kind == HOVER:
            hover.append(i)
        else:
            raise ValueError(f"unknown steering plan {kind!r}")
    return m_ids, m_targets, m_vmax, hover, by_rule


def _steer_small_rules(m_ids: list[int], m_targets: list[np.ndarray], m_vmax: list[float],
                       by_rule: dict[str, list[tuple[int, Plan, float]]], pos: np.ndarray,
                       out: np.ndarray) -> bool:
    """The rules with fewer than :data:`FLOAT_ROWS` plans, in plain floats, into ``out``.

    Every such group of ``by_rule`` is emptied; the MOVE plans (``m_*``) are
    left to the caller, who drops them when this returns True (they were done).
    """
    moves = 0 < len(m_ids) < FLOAT_ROWS
    groups = [g for g in by_rule.values() if 0 < len(g) < FLOAT_ROWS]
    # the plans computed in floats, and only their rows of the positions (a large
    # swarm's pos.tolist() would cost more than the plans)
    f_ids: list[int] = list(m_ids) if moves else []
    for group in groups:
        f_ids.extend(i for i, _, _ in group)
    if not f_ids:
        return moves
    xs = iter(pos.take(f_ids, axis=0).tolist())  # row k: pos[f_ids[k]]
    f_rows: list[Floats3] = []
    if moves:
        f_rows.extend(move_to_floats(next(xs), _floats3(t), vm)
                      for t, vm in zip(m_targets, m_vmax, strict=True))
    for group in groups:
        f_rows.extend(steer_floats(plan, next(xs), vm) for _, plan, vm in group)
        group.clear()
    # one array of the rows (fromiter: cheaper than from a list of tuples)
    out[f_ids] = np.fromiter(chain.from_iterable(f_rows), np.float64,
                             3 * len(f_rows)).reshape(-1, 3)
    return moves


def steer_all_floats(ids: Sequence[int], plans: Sequence[Plan], pos: np.ndarray,
                     vmax: Sequence[float], out: np.ndarray) -> None:
    """:func:`steer_rows` of fewer than :data:`FLOAT_ROWS` plans: each one in plain floats.

    Then every rule has fewer than :data:`FLOAT_ROWS` plans, so
    :func:`steer_rows` would compute each plan by :func:`steer_floats` too
    (its HOVER rows are ``0.0``, :func:`steer_floats`' zeros); this is that
    work in one loop over the plans, without sorting them by rule, the MOVE
    rule (:func:`move_to_floats`) written out, and one write of the rows.
    """
    xs = pos.tolist()
    flat: list[float] = []
    add = flat.extend
    for i, plan, vm in zip(ids, plans, vmax, strict=True):
        if plan[0] == MOVE:
            # == move_to_floats(xs[i], _floats3(plan[1]), vm)
            x0, x1, x2 = xs[i]
            t = plan[1]
            t0, t1, t2 = t.tolist() if type(t) is _ndarray and t.dtype is _F64 else _floats3(t)
            d0, d1, d2 = t0 - x0, t1 - x1, t2 - x2
            n = _sqrt((d0 * d0 + d1 * d1) + d2 * d2)
            if n < 1e-12:
                add(_ZERO3)
            else:
                s = min(vm, n)
                add((d0 / n * s, d1 / n * s, d2 / n * s))
        else:
            add(steer_floats(plan, xs[i], vm))
    if flat:
        write_rows(out, ids, flat)


def write_rows(out: np.ndarray, ids: Sequence[int], flat: list[float]) -> None:
    """``out[ids] = np.array(flat).reshape(-1, 3)``: the same floats in the same rows.

    One reason: a step's ids are mostly every dUAV in order, ``a, a + 1, ...``,
    whose rows of a C-contiguous ``out`` are one run of floats: assigning the
    list there is a third of the time of an array and a fancy index.
    """
    a, n = ids[0], len(ids)
    if (type(ids) is list and out.flags.c_contiguous and out.shape[1:] == (3,)
            and 0 <= a and a + n <= len(out) and ids == list(range(a, a + n))):
        out.reshape(-1)[3 * a:3 * (a + n)] = flat  # a view: out is C-contiguous
    else:
        out[ids] = np.array(flat).reshape(-1, 3)


def steer_rows(ids: Sequence[int], plans: Sequence[Plan], pos: np.ndarray,
               vmax: Sequence[float], out: np.ndarray) -> None:
    """``out[ids[i]] = steer(plans[i], pos[ids[i]], vmax[i])`` for every ``i``, bit for bit.

    One numpy pass per rule over all the plans that use it: the FOLLOW and
    FLOCK plans first become MOVE rows (their points and means), then every
    MOVE row is one :func:`move_to_rows`, every CHASE row one
    :func:`chase_force_rows`. A rule with fewer than :data:`FLOAT_ROWS` plans
    is computed in plain floats, one plan at a time (:func:`steer_floats`;
    fewer plans than that in all: :func:`steer_all_floats`).

    Args:
        ids: Distinct kinematics indices of the dUAVs.
        plans: Their plans (see the module docstring).
        pos: Every position, shape ``(M, 3)`` (u).
        vmax: Their top speeds (u/tick).
        out: Forces, shape ``(M, 3)``; the rows ``ids`` are written (u/tick).
    """
    if len(plans) < FLOAT_ROWS:
        steer_all_floats(ids, plans, pos, vmax, out)
        return
    m_ids, m_targets, m_vmax, hover, by_rule = _by_rule(ids, plans, vmax)
    if _steer_small_rules(m_ids, m_targets, m_vmax, by_rule, pos, out):
        m_ids, m_targets, m_vmax = [], [], []
    follow = by_rule[FOLLOW]
    if follow:
        f_ids = [i for i, _, _ in follow]
        points, none = follow_points_rows(pos[f_ids], np.array([p[1] for _, p, _ in follow]),
                                          np.array([p[2] for _, p, _ in follow], dtype=float))
        for (i, _, vm), point, is_none in zip(follow, points, none.tolist(), strict=True):
            if is_none:
                hover.append(i)
            else:
                m_ids.append(i)
                m_targets.append(point)
                m_vmax.append(vm)
    flock = by_rule[FLOCK]
    if flock:
        # (the columns by zip and map, not three generators over the plans)
        flock_ids, flock_plans, flock_vmax = zip(*flock, strict=True)
        m_ids.extend(flock_ids)
        # the means as one block of 3 K floats: _stack3 lays vectors end to end
        m_targets.append(flock_means_rows(list(map(_SECOND, flock_plans))).reshape(-1))
        m_vmax.extend(flock_vmax)
    if m_ids:
        out[m_ids] = move_to_rows(pos[m_ids], _stack3(m_targets), np.array(m_vmax, dtype=float))
    chase = by_rule[CHASE]
    if chase:
        c_ids = [i for i, _, _ in chase]
        cols = list(zip(*(p[1:] for _, p, _ in chase), strict=True))
        out[c_ids] = chase_force_rows(pos[c_ids], _stack3(cols[0]), _stack3(cols[1]),
                                      np.array(cols[2], dtype=float),
                                      np.array(cols[3], dtype=float))
    if hover:
        out[hover] = 0.0
