"""The velocity corrections of a mobility step: the speed cap, and the steering clear of intruders.

Helpers of :meth:`duavnet.kinematics.Kinematics.step` (numpy rows of the
whole swarm).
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


def steer_clear_rows(v: np.ndarray, pos: np.ndarray, eps: np.ndarray, alive: np.ndarray,
                     n: int, m: int) -> None:
    """Remove from the velocity of each dUAV ``< n`` near intruder ``m`` its component toward it.

    A live dUAV nearer than its threshold does not head toward the intruder
    (:meth:`~duavnet.kinematics.Kinematics._steer_clear`); ``v`` is changed in place.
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

