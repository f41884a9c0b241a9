"""Pairwise geometry of the UAVs at one step, and the neighbour rows made from it.

Helpers of :class:`~duavnet.kinematics.Kinematics` for its spatial queries:
the squared differences of every pair (small swarms), each UAV's neighbour
rows from a k-d tree's pairs (large swarms), and every position as its own
read-only row (the BEACON payloads). Pure: no state beyond one set of
positions.
"""

from __future__ import annotations

import itertools
import math
from typing import Any

import numpy as np

_any = np.logical_or.reduce


def sum_xyz(sq: np.ndarray) -> np.ndarray:
    """``np.add.reduce(sq, axis=-1)`` of a last axis of length 3, bit for bit, faster.

    numpy adds a 3-term reduction in axis order, ``(x + y) + z``; two adds do the same.
    """
    out = sq[..., 0] + sq[..., 1]
    out += sq[..., 2]
    return out


def none_closer(d: np.ndarray, r: float) -> bool:
    """``not (d < r).any()``, exactly, in one reduction: no distance below ``r``.

    ``fmin`` skips NaN (a NaN distance is below nothing, as in ``d < r``), and
    the ``inf`` start makes an empty ``d`` (below nothing) ``inf < r``: False
    for every ``r``, as for every finite distance not below ``r``.
    """
    return not np.fmin.reduce(d, initial=np.inf) < r


#: :attr:`~duavnet.kinematics.Kinematics._contacts` without a contact (read-only, shared).
NO_CONTACTS = np.empty(0, dtype=np.int64)
NO_CONTACTS.flags.writeable = False


def new_contacts(keys: np.ndarray, contacts: np.ndarray) -> int:
    """How many of this step's sorted contact keys were not contacts at the last step."""
    if len(keys) and len(contacts):
        return int(len(np.setdiff1d(keys, contacts, assume_unique=True)))
    return int(len(keys))


def ball_rows_from_pairs(pairs: np.ndarray, m: int,
                         limit: int | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every UAV's neighbour rows from the unordered pairs of a k-d tree query.

    One reason: ``query_ball_point`` of all ``m`` positions returns a list of
    Python ints per UAV, 5-6x slower than ``query_pairs`` returning one array;
    each pair ``(i, j)``, ``i < j``, within the radius stands for ``j`` in row
    ``i`` and ``i`` in row ``j``. Sorted by row, then id, this is the
    flattened ``query_ball_point(pos, r, return_sorted=True)`` without each
    UAV itself (:func:`ball_rows_from_lists`, the plain reference path).

    Args:
        pairs: ``(k, 2)`` int array of the pairs ``i < j`` (``query_pairs`` as ndarray).
        m: Number of UAVs (rows).
        limit: Only ids below ``limit`` in the rows (None: all).

    Returns:
        ``(starts, rows, ids)``: row ``i`` is ``ids[starts[i]:starts[i + 1]]``,
        ascending; ``rows`` is each entry's row (int64 arrays).
    """
    a = pairs[:, 0].astype(np.int64)
    b = pairs[:, 1].astype(np.int64)
    rows = np.concatenate((a, b))
    ids = np.concatenate((b, a))
    if limit is not None:
        keep = ids < limit
        rows, ids = rows[keep], ids[keep]
    # the keys are distinct (no tie to break): sorting them is sorting by row, then id,
    # and divmod gives each key's row and id back exactly (about 4x an argsort and two takes)
    key = rows * m + ids
    key.sort()
    rows, ids = np.divmod(key, m)
    starts = np.zeros(m + 1, dtype=np.int64)
    np.cumsum(np.bincount(rows, minlength=m), out=starts[1:])
    return starts, rows, ids


def pair_distances(pos: np.ndarray, rows: np.ndarray, ids: np.ndarray) -> np.ndarray:
    """``|pos[ids[k]] - pos[rows[k]]|`` of every entry, as :meth:`Kinematics.within` computes it.

    ``within`` takes ``d = pos[j] - pos[i]`` and ``sqrt(add.reduce(d * d,
    axis=1))``, which adds the three squares in axis order. Here each
    coordinate is one column (numpy then loops over long contiguous arrays,
    not rows of 3): the same subtractions, products and ``(x + y) + z`` sums,
    elementwise, so the same floats (about 7x faster for 25 000 entries).

    Args:
        pos: Positions, shape ``(M, 3)`` (u).
        rows: Each entry's own UAV ``i``.
        ids: Each entry's other UAV ``j``.

    Returns:
        The distances (u).
    """
    x, y, z = pos.T.copy()
    dx = x[ids] - x[rows]
    dy = y[ids] - y[rows]
    dz = z[ids] - z[rows]
    dx *= dx
    dy *= dy
    dz *= dz
    dx += dy
    dx += dz
    return np.sqrt(dx, out=dx)


def ball_rows_from_lists(lists: list[list[int]], m: int,
                         limit: int | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`ball_rows_from_pairs` from ``query_ball_point(pos, r, return_sorted=True)``.

    The plain reference path (the tests compare the two bit for bit): row
    ``i`` is the sorted list ``lists[i]`` without ``i`` and, with ``limit``,
    without ids ``>= limit``.
    """
    counts = np.fromiter(map(len, lists), dtype=np.int64, count=m)
    flat = np.fromiter(itertools.chain.from_iterable(lists), dtype=np.int64,
                       count=int(counts.sum()))
    rows = np.repeat(np.arange(m), counts)
    keep = flat != rows
    if limit is not None:
        keep &= flat < limit
    flat, rows = flat[keep], rows[keep]
    starts = np.zeros(m + 1, dtype=np.int64)
    np.cumsum(np.bincount(rows, minlength=m), out=starts[1:])
    return starts, rows, flat


class PairGeometry:
    """Every pairwise difference of the UAVs at one set of positions, squared, and its distances.

    One reason: after every step the kinematics (separation, collisions,
    neighbour queries) and the network (reach at delivery time) both need the
    distance between every two UAVs of a small swarm; the differences and
    their squares are computed once for both (:data:`~duavnet.kinematics.DENSE_LIMIT`). The two
    distance matrices are different floats, each the one its user has always
    computed: :meth:`dense` sums the squares as ``(x + z) + y`` (the order of
    ``sqrt(einsum("ijk,ijk->ij", diff, diff))`` on numpy's SIMD loops, checked
    bit for bit by the tests), :meth:`axis_order` as ``(x + y) + z`` (a
    per-message ``norm``). Entry ``[c, i, j]`` of the squares is
    ``(pos[j, c] - pos[i, c])**2``, the same floats as ``(pos[i, c] - pos[j, c])**2``.

    The squares are held axis first, shape ``(3, M, M)``: every operation is
    elementwise, so the layout changes no float, but numpy's loops then run
    over rows of ``M`` contiguous values instead of ``M * M`` runs of 3
    (about 0.65x the time for 21 UAVs). :func:`pair_squares_reference` is the
    plain ``(M, M, 3)`` computation; the tests compare the two bit for bit.

    Args:
        pos: Positions, shape ``(M, 3)`` (u); not kept.
    """

    __slots__ = ("sq", "_dense", "_axis")

    def __init__(self, pos: np.ndarray) -> None:
        cols = pos.T.copy()  # (3, M), each axis contiguous
        sq = cols[:, None, :] - cols[:, :, None]
        sq *= sq
        #: ``sq[c, i, j] == (pos[j, c] - pos[i, c])**2``, shape ``(3, M, M)``.
        self.sq = sq
        self._dense: np.ndarray | None = None
        self._axis: np.ndarray | None = None

    def dense(self) -> np.ndarray:
        """Distances ``[i, j]`` (u) as the kinematics uses them, shape ``(M, M)``."""
        d = self._dense
        if d is None:
            sq = self.sq
            d = sq[0] + sq[2]
            d += sq[1]
            np.sqrt(d, out=d)
            self._dense = d
        return d

    def axis_order(self) -> np.ndarray:
        """Distances ``[i, j]`` (u) summed in axis order, as one message's check computes them."""
        d = self._axis
        if d is None:
            sq = self.sq
            d = sq[0] + sq[1]
            d += sq[2]
            np.sqrt(d, out=d)
            self._axis = d
        return d


def pair_squares_reference(pos: np.ndarray) -> np.ndarray:
    """:class:`PairGeometry`'s squares as ``(M, M, 3)``, ``(pos[j] - pos[i])**2`` at ``[i, j]``.

    The plain reference path: ``PairGeometry(pos).sq.transpose(1, 2, 0)`` holds its floats.
    """
    sq = pos[None, :, :] - pos[:, None, :]
    sq *= sq
    return sq


class PositionRows:
    """Every UAV's position at the current step, each as its own read-only array.

    One reason: every BEACON carries its sender's position at send time, which
    the receivers' tables keep after later steps have moved the sender; one
    copy of all positions per step, cut into rows, replaces a copy of one row
    per BEACON. The rows are read-only, as a payload is (no receiver writes
    to one).

    Args:
        pos: Positions, shape ``(M, 3)`` (u); copied.
    """

    __slots__ = ("rows", "_copy", "_raw")

    def __init__(self, pos: np.ndarray) -> None:
        copy = pos.copy()
        copy.flags.writeable = False
        self.rows: list[np.ndarray] = list(copy)
        self._copy = copy
        self._raw: list[bytes] | list[None] | None = None

    def raws(self) -> list[bytes] | list[None]:
        """Every row's ``tobytes()`` (24 bytes), cut from one ``tobytes`` of the copy (first call).

        All None unless the positions are float64 3-vectors (what the bytes stand for).

        One reason: a large swarm's flock step joins the bytes of some N x
        degree BEACON positions (:class:`~duavnet.messages.BeaconPositions`);
        a 24-byte ``bytes`` joins at about 16 ns, an array row at about 45-245 ns.
        """
        raw = self._raw
        if raw is None:
            copy = self._copy
            if copy.dtype == np.float64 and copy.ndim == 2 and copy.shape[1] == 3:
                flat = copy.tobytes()  # C order: row i is bytes 24 i .. 24 i + 24
                raw = [flat[k:k + 24] for k in range(0, len(flat), 24)]
            else:
                raw = [None] * len(copy)
            self._raw = raw
        return raw


class DirectedPairs:
    """Both orientations of every pair ``i < j`` of ``M`` UAVs, in the order separation sums them.

    One reason: the separation of a small swarm takes its hits from every
    directed pair at once; the pairs, each one's threshold and its bins in the
    flattened ``(M, 3)`` forces are the same every step, so they are made once.
    Entry ``k < P`` is the pair ``(iu[k], ju[k])``, entry ``P + k`` the same pair
    reversed: the order of ``concatenate([i, j])`` of the pairs ``(i, j)``.

    Args:
        iu: First ids of the pairs, ``np.triu_indices(M, 1)[0]``.
        ju: Second ids.
        eps: Each UAV's threshold, shape ``(M,)`` (u); copied per pair.
    """

    __slots__ = ("rows", "cols", "ends", "eps", "bins")

    def __init__(self, iu: np.ndarray, ju: np.ndarray, eps: np.ndarray) -> None:
        #: The UAV each directed pair acts on, and the other one.
        self.rows = np.concatenate((iu, ju))
        self.cols = np.concatenate((ju, iu))
        #: ``rows`` over ``cols``, shape ``(2, 2 P)``: both ends of chosen pairs in one ``take``.
        self.ends = np.stack((self.rows, self.cols))
        #: ``eps[rows]`` (u).
        self.eps = eps[self.rows]
        #: ``3 rows + (0, 1, 2)``: the bins of each pair's force in the flattened forces.
        self.bins = (self.rows * 3)[:, None] + np.arange(3)


#: :meth:`TreePairs.closer` trusts a wider query's pairs unless a pair's squared
#: distance lies within this fraction of the squared extent of the positions
#: (plus ``r**2``) below ``r**2``: a million times more than the tree's rounding.
TREE_MARGIN = 1e-9


class TreePairs:
    """The k-d tree's pairs within each radius asked and their distances, at one set of positions.

    One reason: each step of a large swarm queries the tree at two radii, the
    largest threshold (the separation of the step after: its pairs in the
    tree's order, which its sums follow) and two body radii (the collisions,
    sorted keys: no order); about 1 ms each at 1000 UAVs. :meth:`closer` takes
    the collisions from the wider query when that is exact, so the step after
    finds its separation's query made.

    Args:
        tree: A ``cKDTree`` of ``pos``.
        pos: The positions, shape ``(M, 3)`` (u); not copied (valid until they move).
    """

    __slots__ = ("_tree", "_pos", "_within")

    def __init__(self, tree: Any, pos: np.ndarray) -> None:
        self._tree = tree
        self._pos = pos
        self._within: dict[float, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}

    def within(self, r: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``query_pairs(r)`` as ``(i, j, d)``, ``d`` the norms of ``pos[i] - pos[j]`` (kept)."""
        got = self._within.get(r)
        if got is None:
            pairs = self._tree.query_pairs(r, output_type="ndarray")
            if len(pairs) == 0:
                e = np.empty(0, dtype=np.int64)
                got = (e, e, np.empty(0))
            else:
                i, j = pairs[:, 0], pairs[:, 1]
                # == np.linalg.norm(pos[i] - pos[j], axis=1): sqrt(add.reduce(d * d, axis=1))
                got = (i, j, pair_distances(self._pos, j, i))
            self._within[r] = got
        return got

    def closer(self, r: float, wide: float) -> tuple[np.ndarray, np.ndarray] | None:
        """The pairs of ``within(r)`` with ``d < r``, from ``within(wide)``; None: not sure.

        Exact (as sets; order differs) when no pair's ``d**2`` lies in ``[r**2 -
        tau, r**2)``, ``tau = TREE_MARGIN * (r**2 + E)``, ``E`` the squared
        diagonal of the positions' box, and ``r**2 + 2 tau <= wide**2``. The
        tree decides membership from squared distances whose absolute rounding
        (the pair's own, and the box distances it updates as it descends) stays
        a few hundred ulps of ``E``: a pair with ``d**2 < r**2 - tau`` is in both
        queries, and one with ``d >= r`` fails ``d < r`` in both.
        """
        span = self._tree.maxes - self._tree.mins  # the box of the positions, the tree's root
        tau = TREE_MARGIN * (r * r + float(span @ span))
        if not (r > 0.0 and r * r + 2.0 * tau <= wide * wide < np.inf):  # NaN: not sure
            return None
        i, j, d = self.within(wide)
        inner = math.sqrt(max(r * r - tau, 0.0))
        if _any((d >= inner) & (d < r)):
            return None
        keep = d < r
        return i[keep], j[keep]
