"""Dot products and norms of 3-vectors that round alike on every CPU.

numpy computes ``a.dot(b)``, ``np.dot``, ``np.vecdot`` and the norm of a 1-D
array through BLAS (``ddot``), and OpenBLAS picks its kernel by the CPU type
at run time: the Nehalem, Sandybridge, Haswell and Zen kernels return the plain
sum ``(a0 b0 + a1 b1) + a2 b2`` for a 3-vector, the Prescott kernel rounds 15 %
of them differently (docs/model.md, "Records across CPU types"), and a swarm
amplifies such a last-bit difference into another record within a few hundred
ticks. These functions compute that plain sum with IEEE double arithmetic,
without BLAS, so they return what the plain-order kernels return, on any CPU.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

_ndarray = np.ndarray
_sqrt = math.sqrt


def dot3(a: np.ndarray | Sequence[float], b: np.ndarray | Sequence[float]) -> float:
    """``(a0 b0 + a1 b1) + a2 b2`` of two 3-vectors, in IEEE double arithmetic.

    Args:
        a: A 3-vector (array, list or tuple).
        b: Another.

    Returns:
        The dot product (the unit's square, e.g. u^2).
    """
    a0, a1, a2 = a.tolist() if type(a) is _ndarray else a
    b0, b1, b2 = b.tolist() if type(b) is _ndarray else b
    return float((a0 * b0 + a1 * b1) + a2 * b2)


def norm3(v: np.ndarray | Sequence[float]) -> float:
    """``sqrt(dot3(v, v))``: the Euclidean length of a 3-vector (its unit)."""
    v0, v1, v2 = v.tolist() if type(v) is _ndarray else v
    return _sqrt(float((v0 * v0 + v1 * v1) + v2 * v2))


def distance3(a: Sequence[float], b: Sequence[float]) -> float:
    """``norm3(np.subtract(a, b))`` of two 3-vectors given as floats, bit for bit (their unit).

    Each difference is the IEEE double subtraction numpy makes elementwise, and
    the sum is :func:`norm3`'s plain order, without making an array.
    """
    a0, a1, a2 = a
    b0, b1, b2 = b
    d0 = a0 - b0
    d1 = a1 - b1
    d2 = a2 - b2
    return _sqrt(float((d0 * d0 + d1 * d1) + d2 * d2))


def row_norms3(d: np.ndarray) -> np.ndarray:
    """The :func:`norm3` of every row of a ``(K, 3)`` array, vectorised (its unit)."""
    d = np.asarray(d, dtype=float)
    x, y, z = d[:, 0], d[:, 1], d[:, 2]
    return np.sqrt((x * x + y * y) + z * z)


def cross_dots3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a @ b.T`` for rows of 3-vectors, as the plain-order sum of each pair, without BLAS.

    ``a @ b.T`` goes through BLAS ``dgemm``, whose kernel (and whether it fuses a
    multiply into an add) depends on the CPU type; this is
    ``(a0 b0 + a1 b1) + a2 b2`` for every pair, elementwise, so it rounds alike on
    every CPU.

    Args:
        a: Shape ``(D, 3)``.
        b: Shape ``(K, 3)``.

    Returns:
        Shape ``(D, K)``: the dot product of every row of ``a`` with every row of ``b``.
    """
    return ((a[:, 0, None] * b[None, :, 0] + a[:, 1, None] * b[None, :, 1])
            + a[:, 2, None] * b[None, :, 2])
