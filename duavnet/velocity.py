"""The velocity corrections of a mobility step: the speed cap, and the steering clear of intruders.

Helpers of :meth:`duavnet.kinematics.Kinematics.step`. :func:`cap_speed` is
the speed cap of every swarm; the ``_floats`` functions are a small swarm's
fast paths, each the same floats as the numpy rows it replaces: a small swarm
has some twenty rows, where one comprehension of Python floats costs less than
the masks, selections and ``where=`` divisions of the rows (IEEE double
operations are the same in both). ``tests/test_kinematics_fast_paths.py``
compares each with its reference path bit for bit.
"""

from __future__ import annotations

import numpy as np

from duavnet.pair_geometry import sum_xyz

_any = np.logical_or.reduce


def cap_speed(v: np.ndarray, speed: np.ndarray, vmax: np.ndarray) -> None:
    """``v[over] *= (vmax[over] / speed[over])[:, None]`` with ``over = speed > vmax``, in place.

    One multiply of every row by its factor, 1.0 where the row is not over its
    top speed (``x * 1.0`` is ``x`` in IEEE arithmetic, signed zeros and
    infinities included; a NaN row is never over), instead of four boolean
    selections. tests/test_mobility_fast_paths.py compares it with the masks.

    Args:
        v: Velocities, shape ``(M, 3)`` (u/tick); scaled in place.
        speed: Their norms, shape ``(M,)`` (u/tick).
        vmax: Top speeds, shape ``(M,)`` (u/tick).
    """
    over = speed > vmax
    if not _any(over):
        return
    factor = np.divide(vmax, speed, out=np.ones(len(speed)), where=over)
    v *= factor[:, None]


def cap_speed_floats(v: np.ndarray, speed: np.ndarray, vmax: np.ndarray) -> None:
    """:func:`cap_speed` with its factors computed in plain floats (the same floats).

    ``vmax / speed`` where ``speed > vmax`` (the IEEE division numpy makes),
    ``1.0`` elsewhere (NaN is never over); no row scaled when every factor is
    1.0 (multiplying by 1.0 changes no float). A zero speed over a negative
    top speed, which Python's division refuses, takes :func:`cap_speed`.
    """
    try:
        factor = [m / s if s > m else 1.0 for s, m in zip(speed.tolist(), vmax.tolist(),
                                                         strict=True)]
    except ZeroDivisionError:
        cap_speed(v, speed, vmax)
        return
    if factor.count(1.0) != len(factor):
        v *= np.array(factor)[:, None]


def steer_clear_rows(v: np.ndarray, pos: np.ndarray, eps: np.ndarray, alive: np.ndarray,
                     n: int, m: int) -> None:
    """Remove from the velocity of each dUAV ``< n`` near intruder ``m`` its component toward it.

    The plain path (and large swarms'): a live dUAV nearer than its
    threshold does not head toward the intruder; ``v`` is changed in place.
    """
    rel = pos[m] - pos[:n]
    d = np.sqrt(sum_xyz(rel * rel))
    near = (d < eps[:n]) & alive[:n]
    if not near.any():
        return
    b = rel[near] / np.maximum(d[near], 1e-9)[:, None]
    toward = sum_xyz(v[:n][near] * b)
    inward = toward > 0.0
    if inward.any():
        idx = np.flatnonzero(near)[inward]
        v[idx] -= b[inward] * toward[inward][:, None]


def steer_clear_floats(v: np.ndarray, pos: np.ndarray, d: np.ndarray, eps: np.ndarray,
                       alive: np.ndarray, m: int) -> None:
    """:func:`steer_clear_rows` of the dUAVs ``< len(d)``, the same floats.

    ``d`` holds their distances from intruder ``m`` summed in axis order,
    ``PairGeometry.axis_order()[m, :n]``: the floats of the reference's
    ``sqrt(sum_xyz(rel * rel))`` (``sq[c, m, i]`` is ``(pos[i, c] - pos[m,
    c])**2``, the square of ``-rel[i, c]``, the same float). The few near
    dUAVs are then corrected one by one in plain floats: the bearing ``rel /
    max(d, 1e-9)`` (``d`` is a number below the threshold, never NaN), the dot
    ``(v0 b0 + v1 b1) + v2 b2`` of ``sum_xyz``, and ``v - b * toward`` where
    it is positive; each row is read before it is written, as the reference's
    copies are.
    """
    n = len(d)
    near = d < eps[:n]
    near &= alive[:n]
    idx = np.flatnonzero(near).tolist()
    if not idx:
        return
    p0, p1, p2 = pos[m].tolist()
    for i, (x0, x1, x2), (v0, v1, v2), di in zip(idx, pos.take(idx, axis=0).tolist(),
                                                 v.take(idx, axis=0).tolist(),
                                                 d.take(idx).tolist(), strict=True):
        dh = max(di, 1e-9)
        b0, b1, b2 = (p0 - x0) / dh, (p1 - x1) / dh, (p2 - x2) / dh
        toward = (v0 * b0 + v1 * b1) + v2 * b2
        if toward > 0.0:
            v[i] = (v0 - b0 * toward, v1 - b1 * toward, v2 - b2 * toward)
