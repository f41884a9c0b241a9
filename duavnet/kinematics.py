"""Vectorised kinematics of all UAVs (paper section "Implementation", SPEC 3).

Every UAV ``i`` has an anchor ``p_i`` that it controls and a wobble offset
``o_i(t) = R_i * n_i(t)`` from coherent noise; its position is ``x_i = p_i + o_i``.
Each step sums the weighted behaviour forces with the separation forces, caps
the magnitude at the UAV's top speed and moves the anchor: ``p += v_sum * dt``.
Positions are held constant between steps (sample and hold), so range checks at
message times use the latest step's positions.

Index convention: dUAVs are ``0..N-1``, the mUAV is ``N``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from duavnet.noise import NoiseAhead, PerlinField
from duavnet.pair_geometry import (
    NO_CONTACTS,
    DirectedPairs,
    PairGeometry,
    PositionRows,
    TreePairs,
    ball_rows_from_pairs,
    new_contacts,
    none_closer,
    pair_distances,
    sum_xyz,
)
from duavnet.vec3 import norm3
from duavnet.velocity import cap_speed, steer_clear_rows

if TYPE_CHECKING:
    from scipy.spatial import cKDTree

#: Above this many UAVs, spatial queries use a k-d tree instead of a dense matrix.
DENSE_LIMIT = 128
#: After this many single :meth:`Kinematics.within` queries of one radius
#: between two steps, the k-d tree answers them for every UAV at once.
BULK_AFTER = 8
#: The same for the dense distance matrix (small swarms), where it is cheaper.
DENSE_BULK_AFTER = 2
_XYZ = np.arange(3)
_any = np.logical_or.reduce
_all = np.logical_and.reduce
#: Relative margin above the largest threshold beyond which :meth:`Kinematics._clear_of`
#: trusts the dense distances (their sum order differs from the exact test's by ulps).
_CLEAR_MARGIN = 1e-9


class Kinematics:
    """State and stepping of every UAV.

    Args:
        positions: Initial positions, shape ``(M, 3)`` (u).
        eps: Collision threshold of each UAV, shape ``(M,)`` (u).
        vmax: Top speed of each UAV, shape ``(M,)`` (u/tick).
        wobble_radius: Wobble amplitude of each UAV, shape ``(M,)`` (u).
        wobble_frequency: Noise frequency of each UAV, shape ``(M,)`` (1/tick).
        body_radius: Body radius (u); pairs closer than twice it collide.
        separation_c: Constant added to separation magnitudes (u).
        horizon: Last time that will be simulated (tick).
        rng: The run's wobble stream.
    """

    __slots__ = ("m", "pos", "alive", "_dense", "_geom", "_pos_rows", "_pos_lists", "version",
                 "_triu_d", "_directed", "_ball_calls", "_dense_cache", "_id_rows", "__dict__")
    # the most read in slots: the rest (<= 29) keep CPython's shared keys
    alive_version = 0  #: the liveness's version, bumped by set_alive() (caches compare it)

    def __init__(
        self,
        positions: np.ndarray,
        eps: np.ndarray,
        vmax: np.ndarray,
        wobble_radius: np.ndarray,
        wobble_frequency: np.ndarray,
        body_radius: float,
        separation_c: float,
        horizon: float,
        rng: np.random.Generator,
    ) -> None:
        self.m = m = positions.shape[0]
        self.eps = np.asarray(eps, dtype=float)
        self._eps_max = float(self.eps.max())
        # _clear_of's bound, or None: no shortcut for NaN, inf or tiny thresholds
        self._clear_above: float | None = (
            self._eps_max * (1.0 + _CLEAR_MARGIN)
            if 1e-100 <= self._eps_max < float("inf") else None)
        self.vmax = np.asarray(vmax, dtype=float)
        self.radius = np.asarray(wobble_radius, dtype=float)
        self.body_radius = float(body_radius)
        self.c = float(separation_c)
        self.alive = np.ones(m, dtype=bool)
        self.alive.flags.writeable = False  # written by set_alive only
        self.noise = PerlinField(3 * m, np.repeat(wobble_frequency, 3), horizon + 1.0, rng)
        self._ahead = NoiseAhead(self.noise, np.repeat(self.radius, 3))
        self.t = 0.0
        self.offset = self._wobble(0.0)
        self.anchor = np.asarray(positions, dtype=float) - self.offset
        self.pos = self.anchor + self.offset
        self.velocity = np.zeros((m, 3))
        #: Index of a UAV whose own behaviour avoids collisions (no separation force), or None.
        self.steers_clear: int | None = None
        #: ``swarm.avoidance = "steer"``: ``(number of dUAVs, intruder indices)``; the
        #: dUAVs' velocity loses its component toward an intruder nearer than their
        #: threshold (:meth:`_steer_clear`). None: separation alone.
        self.steer_from: tuple[int, list[int]] | None = None
        self._contacts: np.ndarray = NO_CONTACTS
        self.collisions = 0
        self._tree: cKDTree | None = None
        self._pairs: TreePairs | None = None
        self._dense: np.ndarray | None = None
        self._geom: PairGeometry | None = None
        self._triu: tuple[np.ndarray, np.ndarray] | None = None
        self._triu_flat = NO_CONTACTS  # _triu_indices() sets it
        self._triu_d: tuple[np.ndarray, np.ndarray] | None = None  # (dense matrix, its triu)
        self._directed: DirectedPairs | None = None
        self._others_mask: dict[int | None, np.ndarray] = {}
        # (radius, limit) -> (row starts, ids, distances, positions they hold for as bytes)
        self._ball: dict[tuple[float, int | None], tuple[list[int], np.ndarray, np.ndarray]] = {}
        self._ball_calls: dict[tuple[float, int | None], int] = {}
        self._ball_last: set[tuple[float, int | None]] = set()  # made in bulk the step before
        self._dense_cache: dict[tuple[float, int | None], tuple[list[int], np.ndarray,
                                                                np.ndarray, np.ndarray]] = {}
        # (radius, limit) -> (dense matrix, alive_version, id list of every row)
        self._id_rows: dict[tuple[float, int | None], tuple[np.ndarray, int, list[list[int]]]] = {}
        self._pos_rows: PositionRows | None = None
        self._pos_lists: list[list[float]] | None = None
        self.version = 0  #: the positions' version, bumped by moved() (caches compare it)

    # ------------------------------------------------------------------ stepping
    def _wobble(self, t: float) -> np.ndarray:
        """The wobble offsets at time ``t`` (u), shape ``(M, 3)``: the plain reference path."""
        return self.radius[:, None] * self.noise(t).reshape(self.m, 3)

    def _wobble_step(self, t: float, dt: float) -> np.ndarray:
        """:meth:`_wobble` at the end ``t`` of a step of length ``dt``, bit for bit (read-only)."""
        return self._ahead.at(t, dt).reshape(self.m, 3)

    def step(self, t_new: float, dt: float, desired: np.ndarray) -> None:
        """Advance every live UAV by one mobility step.

        Args:
            t_new: Time at the end of the step (tick).
            dt: Step length (tick).
            desired: Weighted sum of behaviour forces, shape ``(M, 3)`` (u/tick).
        """
        sep = self.separation()
        if self.steers_clear is not None:
            sep[self.steers_clear] = 0.0
        v = desired + sep
        if self.steer_from is not None:
            self._steer_clear(v)
        # == np.linalg.norm(v, axis=1) (its real 2-norm path), without the call overhead
        speed = sum_xyz(v * v)
        np.sqrt(speed, out=speed)
        cap_speed(v, speed, self.vmax)
        moving = self.alive
        all_alive = bool(_all(moving))
        if not all_alive:
            v[~moving] = 0.0
        self.velocity = v
        self.anchor += v * dt
        self.offset = self._wobble_step(t_new, dt)
        if all_alive:
            np.add(self.anchor, self.offset, out=self.pos)
        else:
            self.pos[moving] = self.anchor[moving] + self.offset[moving]
        self.t = t_new
        self.moved()
        self._count_collisions()

    def _steer_clear(self, v: np.ndarray) -> None:
        """Remove from each dUAV's velocity its component toward a near intruder (in place).

        A dUAV nearer than its threshold to an intruder does not head toward it
        (the paper: a UAV "can only move in a given direction if there is no
        other UAV"). The intruders are taken in index order; the velocity only
        loses components, so the speed cap still holds.

        Small swarms skip an intruder whose row of the dense matrix (the
        positions :meth:`separation` just used) is beyond every threshold by a
        margin (:meth:`_clear_of`); the rest is :meth:`_steer_clear_reference`'s
        work, bit for bit (tests/test_kinematics_fast_paths.py).
        """
        n, intruders = self.steer_from  # type: ignore[misc]
        dense = self.m <= DENSE_LIMIT
        for m in intruders:
            if self.alive[m] and not (dense and self._clear_of(m, n)):
                steer_clear_rows(v, self.pos, self.eps, self.alive, n, m)

    def _steer_clear_reference(self, v: np.ndarray) -> None:
        """:meth:`_steer_clear` without the dense matrix's shortcut (the plain path)."""
        n, intruders = self.steer_from  # type: ignore[misc]
        for m in intruders:
            if self.alive[m]:
                steer_clear_rows(v, self.pos, self.eps, self.alive, n, m)

    def _clear_of(self, m: int, n: int) -> bool:
        """True if no dUAV ``< n`` can be nearer to UAV ``m`` than its threshold.

        One reason: most steps no dUAV is near an intruder, and one minimum of
        the dense row replaces the ten numpy calls of the exact test. The dense
        distances sum the squares as ``(x + z) + y``, the exact test as
        ``(x + y) + z``: both within a few ulps of the true distance (the terms
        are not negative), far inside the relative margin :data:`_CLEAR_MARGIN`
        above the largest threshold. Tiny thresholds (subnormal squares) and
        NaN never take the shortcut.
        """
        limit = self._clear_above
        if limit is None or n == 0:
            return False
        return bool(self._dense_d()[m, :n].min() > limit)

    def separation(self) -> np.ndarray:
        """Separation forces: ``(x_i - x_j)/d * (eps_i - d + c)`` for every ``d < eps_i``.

        Small swarms (:data:`DENSE_LIMIT`) take every directed pair of the dense
        matrix at once (:meth:`_separation_dense`); the result is
        :meth:`separation_reference`'s, bit for bit.
        """
        if self.m <= DENSE_LIMIT:
            return self._separation_dense()
        return self.separation_reference()

    def _separation_dense(self) -> np.ndarray:
        """:meth:`separation_reference` from the directed pairs of the dense matrix (same floats).

        The pairs within ``eps_max`` are a superset of the hits (``d < eps_i <=
        eps_max``), so the hits are taken from every directed pair directly,
        in the order the reference's concatenation has them.
        """
        pairs = self._directed
        if pairs is None:
            iu, ju = self._triu_indices()
            pairs = self._directed = DirectedPairs(iu, ju, self.eps)
        d = self._triu_dists()
        hit = (d < pairs.eps.reshape(2, -1)).ravel()  # == concatenate((d, d)) < pairs.eps
        alive = self.alive
        if not _all(alive):
            hit &= alive[pairs.rows]
            hit &= alive[pairs.cols]
        k = hit.nonzero()[0]  # one search for the hits instead of one per boolean index
        if not len(k):
            return np.zeros((self.m, 3))
        dd = d.take(k, mode="wrap")  # == concatenate((d, d))[k]: entry P + k is entry k
        ends = self.pos.take(pairs.ends.take(k, axis=1), axis=0)  # pos[ii], pos[jj]
        unit = ends[0]
        unit -= ends[1]  # == pos[ii] - pos[jj]
        unit /= np.maximum(dd, 1e-9)[:, None]
        mag = pairs.eps.take(k)
        mag -= dd
        mag += self.c  # == eps[ii] - dd + c
        unit *= mag[:, None]
        return np.bincount(pairs.bins.take(k, axis=0).ravel(), weights=unit.ravel(),
                           minlength=3 * self.m).reshape(self.m, 3)

    def separation_reference(self) -> np.ndarray:
        """:meth:`separation` from :meth:`pairs_within` (the plain path, and large swarms')."""
        i, j, d = self.pairs_within(self._eps_max)
        if len(i) == 0:
            return np.zeros((self.m, 3))
        # each unordered pair contributes to both ends, each at its own threshold
        ii = np.concatenate([i, j])
        jj = np.concatenate([j, i])
        dd = np.concatenate([d, d])
        hit = dd < self.eps[ii]
        ii, jj, dd = ii[hit], jj[hit], dd[hit]
        dd_safe = np.maximum(dd, 1e-9)
        unit = (self.pos[ii] - self.pos[jj]) / dd_safe[:, None]
        mag = self.eps[ii] - dd + self.c
        contrib = unit * mag[:, None]
        # == np.add.at(f, ii, contrib): bincount also sums each row's terms in order, and
        # bin 3 i + c of the flattened rows holds exactly the terms of f[i, c], in the same order
        m = self.m
        flat_i = (ii * 3)[:, None] + _XYZ
        return np.bincount(flat_i.ravel(), weights=contrib.ravel(),
                           minlength=3 * m).reshape(m, 3)

    def _count_collisions(self) -> None:
        r = 2.0 * self.body_radius
        if self.m <= DENSE_LIMIT and none_closer(self._triu_dists(), r):
            keys = NO_CONTACTS  # == the empty pairs_within(r, strict=True) below
        else:
            i, j = self._collision_pairs(r)
            keys = np.sort(i.astype(np.int64) * self.m + j) if len(i) else NO_CONTACTS
        self.collisions += new_contacts(keys, self._contacts)
        self._contacts = keys

    def _collision_pairs(self, r: float) -> tuple[np.ndarray, ...]:
        """``pairs_within(r, strict=True)`` (as a set: the keys are sorted after).

        A large swarm takes them from the query of the next step's separation
        (:meth:`TreePairs.closer`) when that is exact.
        """
        if self.m > DENSE_LIMIT:
            got = self._tree_pairs().closer(r, self._eps_max)
            if got is not None:
                i, j = got
                ok = self.alive[i] & self.alive[j]
                return i[ok], j[ok]
        return self.pairs_within(r, strict=True)[:2]

    def set_alive(self, i: int, value: bool) -> None:
        """Set UAV ``i``'s liveness and bump :attr:`alive_version` (the one writer of ``alive``).

        ``alive`` is read-only at any other time (numpy refuses a direct write, even
        through a view): one version is one liveness, an exact cache key.
        """
        self.alive.flags.writeable = True
        try:
            self.alive[i] = value
        finally:
            self.alive.flags.writeable = False
        self.alive_version += 1

    # ------------------------------------------------------------------ queries
    def moved(self) -> None:
        """Drop every cached distance, tree and neighbour row (after moving UAVs by hand).

        :meth:`step` does this itself; tests and tools that write ``pos``
        directly call it so that later queries see the new positions.
        """
        self._tree = None
        self._pairs = None
        self._dense = None
        self._geom = None
        self._ball_last = set(self._ball)
        self._ball = {}
        self._ball_calls = {}
        self._dense_cache = {}
        self._id_rows = {}
        self._pos_rows = None
        self._pos_lists = None
        self.version += 1

    def position_lists(self) -> list[list[float]]:
        """Every UAV's current position as Python floats (u), ``pos.tolist()`` once per step.

        One reason: a unicast's delivery-time range check of a large swarm
        (:meth:`~duavnet.network.Network._within_threshold`) needs one
        distance, which three float subtractions give faster than a numpy
        difference of two rows; :func:`~duavnet.vec3.distance3` of two rows
        equals ``norm3(pos[j] - pos[i])`` bit for bit. Valid until the next
        :meth:`moved` (every :meth:`step` calls it).
        """
        rows = self._pos_lists
        if rows is None:
            rows = self._pos_lists = self.pos.tolist()
        return rows

    def position_row(self, i: int) -> np.ndarray:
        """A read-only copy of UAV ``i``'s current position (u), shared until the next step.

        Equal to ``pos[i].copy()``; every call between two steps returns the
        same array (:class:`PositionRows`).
        """
        rows = self._pos_rows
        if rows is None:
            rows = self._pos_rows = PositionRows(self.pos)
        return rows.rows[i]

    def _dense_d(self) -> np.ndarray:
        if self._dense is None:
            self._dense = self.geometry().dense()
        return self._dense

    def geometry(self) -> PairGeometry:
        """The pairwise geometry of the current positions (until the next :meth:`moved`)."""
        g = self._geom
        if g is None:
            g = self._geom = PairGeometry(self.pos)
        return g

    def _tree_pairs(self) -> TreePairs:
        """The k-d tree's pairs of the current positions (until the next :meth:`moved`)."""
        pairs = self._pairs
        if pairs is None:
            pairs = self._pairs = TreePairs(self._kdtree(), self.pos)
        return pairs

    def _kdtree(self) -> cKDTree:
        if self._tree is None:
            # imported here: scipy.spatial costs 0.2-0.5 s, and small swarms never need it
            from scipy.spatial import cKDTree

            self._tree = cKDTree(self.pos)
        return self._tree

    def _ball_rows(self, r: float, limit: int | None) -> tuple[list[int], np.ndarray,
                                                                np.ndarray] | None:
        """Every UAV's neighbours within ``r`` in one k-d tree query, or None (not worth it yet).

        Row ``i`` holds, ascending, the ids ``j != i`` (``j < limit``) that
        ``query_ball_point(pos[i], r)`` returns, with their distances computed
        exactly as :meth:`within` computes them; it is what a single query
        gives as long as the positions are unchanged: the rows live until the
        next :meth:`step`; code that moves UAVs by hand must call :meth:`moved`.
        A radius made in bulk in the step before is made in bulk at its first call.

        The rows are made from the tree's pairs (:func:`ball_rows_from_pairs`):
        the same ids as a ``query_ball_point`` of every position, without its
        lists of Python ints (the tests compare the two).

        Returns:
            ``(row starts, ids, distances)``, or None.
        """
        key = (r, limit)
        ent = self._ball.get(key)
        if ent is not None:  # valid until step()/moved(); no O(N) compare of the positions
            return ent
        calls = self._ball_calls.get(key, 0) + 1
        self._ball_calls[key] = calls
        if calls < BULK_AFTER and key not in self._ball_last:  # asked in bulk before: at once
            return None
        m = self.m
        pairs = self._kdtree().query_pairs(r, output_type="ndarray")
        starts, rows, flat = ball_rows_from_pairs(pairs, m, limit)
        ent = (starts.tolist(), flat, pair_distances(self.pos, rows, flat))
        self._ball[key] = ent
        return ent

    def _dense_rows(self, r: float, limit: int | None) -> tuple[list[int], np.ndarray,
                                                                 np.ndarray] | None:
        """:meth:`_ball_rows` for small swarms: every row of the dense distance matrix at once.

        Row ``i`` is what :meth:`within` computes from row ``i`` of the same
        matrix (ids with ``d <= r``, ``j != i``, ``j < limit``, and ``d`` itself);
        the rows live as long as that matrix (until the next :meth:`step`).
        """
        key = (r, limit)
        dm = self._dense_d()
        ent = self._dense_cache.get(key)
        if ent is not None and ent[3] is dm:
            return ent[0], ent[1], ent[2]
        calls = self._ball_calls.get(key, 0) + 1
        self._ball_calls[key] = calls
        if calls < DENSE_BULK_AFTER:
            return None
        m = self.m
        mask = dm <= r
        mask &= self._others(limit)
        rows, ids = np.nonzero(mask)
        starts = np.zeros(m + 1, dtype=np.int64)
        np.cumsum(np.bincount(rows, minlength=m), out=starts[1:])
        ent = (starts.tolist(), ids, dm[rows, ids], dm)
        self._dense_cache[key] = ent
        return ent[0], ent[1], ent[2]

    def pairs_within(self, r: float, strict: bool = False) -> tuple[np.ndarray, ...]:
        """Unordered pairs ``i < j`` of live UAVs closer than ``r``.

        Args:
            r: Distance (u).
            strict: Use ``d < r`` instead of ``d <= r``.

        Returns:
            Arrays ``(i, j, d)``.
        """
        if self.m <= DENSE_LIMIT:
            iu, ju = self._triu_indices()
            d = self._triu_dists()
            ok = (d < r) if strict else (d <= r)
            if not _any(ok):
                return iu[:0], ju[:0], d[:0]
            alive = self.alive
            if not _all(alive):
                ok &= alive[iu] & alive[ju]
            return iu[ok], ju[ok], d[ok]
        i, j, d = self._tree_pairs().within(r)
        if len(i) == 0:
            return i, j, d
        ok = self.alive[i] & self.alive[j]
        if strict:
            ok &= d < r
        return i[ok], j[ok], d[ok]

    def _triu_indices(self) -> tuple[np.ndarray, np.ndarray]:
        """``np.triu_indices(m, 1)``, made once."""
        if self._triu is None:
            self._triu = iu, ju = np.triu_indices(self.m, 1)
            self._triu_flat = iu * self.m + ju  # their flat indices in an (m, m) matrix
        return self._triu

    def _triu_dists(self) -> np.ndarray:
        """The dense distances of the pairs ``i < j``, :meth:`_triu_indices` order (per matrix)."""
        dm = self._dense_d()
        td = self._triu_d
        if td is None or td[0] is not dm:
            self._triu_indices()
            td = self._triu_d = (dm, dm.take(self._triu_flat))  # == dm[iu, ju]
        return td[1]

    def within(self, i: int, r: float, limit: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Live UAVs other than ``i`` within ``r`` of UAV ``i``, with their distances.

        Args:
            i: UAV index.
            r: Radius (u).
            limit: Only indices below ``limit`` (e.g. dUAVs only).

        Returns:
            ``(indices, distances)``, indices ascending.
        """
        dense = self.m <= DENSE_LIMIT
        if 0 <= i < self.m:
            rows = self._dense_rows(r, limit) if dense else self._ball_rows(r, limit)
            if rows is not None:
                starts, ids, dists = rows
                a, b = starts[i], starts[i + 1]
                idx = ids[a:b]
                live = self.alive[idx]
                return idx[live], dists[a:b][live]
        if dense:
            d = self._dense_d()[i]
            if 0 <= i < self.m:  # == the filters below, as three masks of the row
                mask = d <= r
                mask &= self._others(limit)[i]
                mask &= self.alive
                idx = mask.nonzero()[0]  # == np.flatnonzero of the 1-D mask
                return idx, d.take(idx)
            idx = np.flatnonzero(d <= r)
        else:
            hits = self._kdtree().query_ball_point(self.pos[i], r)
            idx = np.asarray(sorted(hits), dtype=np.int64)
            d = None
        if limit is not None:
            idx = idx[idx < limit]
        idx = idx[(idx != i) & self.alive[idx]]
        if d is not None:
            return idx, self._dense_d()[i, idx]
        diff = self.pos[idx] - self.pos[i]
        # == np.linalg.norm(diff, axis=1), without its per-call overhead
        return idx, np.sqrt(np.add.reduce(diff * diff, axis=1))

    def within_ids(self, i: int, r: float, limit: int | None = None) -> list[int]:
        """The indices of :meth:`within` as a list, cheaper for small swarms.

        For ``M <= DENSE_LIMIT``, from the second query on, every row of the
        dense distance matrix is turned into an id list once per matrix
        (positions) and per liveness pattern; each call then only looks its
        row up (the first query of a matrix computes its own row).
        """
        if self.m > DENSE_LIMIT or not 0 <= i < self.m:
            return self.within(i, r, limit)[0].tolist()
        dm = self._dense_d()
        alive_key = self.alive_version
        key = (r, limit)
        ent = self._id_rows.get(key)
        if ent is None or ent[0] is not dm or ent[1] != alive_key:
            calls = self._ball_calls.get(key, 0) + 1  # reset with the matrix (moved())
            self._ball_calls[key] = calls
            if calls < DENSE_BULK_AFTER:  # a lone query: its own row only
                row = dm[i] <= r
                row &= self._others(limit)[i]
                row &= self.alive
                return row.nonzero()[0].tolist()
            m = self.m
            mask = dm <= r
            mask &= self._others(limit)
            mask &= self.alive[None, :]
            rows, ids = np.nonzero(mask)
            starts = np.zeros(m + 1, dtype=np.int64)
            np.cumsum(np.bincount(rows, minlength=m), out=starts[1:])
            ids_l = ids.tolist()
            st = starts.tolist()
            ent = (dm, alive_key, [ids_l[st[k]:st[k + 1]] for k in range(m)])
            self._id_rows[key] = ent
        return ent[2][i]

    def _others(self, limit: int | None) -> np.ndarray:
        """Mask ``[i, j]``: ``j != i`` and ``j < limit`` (cached per limit)."""
        mask = self._others_mask.get(limit)
        if mask is None:
            m = self.m
            mask = ~np.eye(m, dtype=bool)
            if limit is not None:
                mask &= np.arange(m) < limit
            self._others_mask[limit] = mask
        return mask

    def distance(self, i: int, j: int) -> float:
        """Current distance between UAVs ``i`` and ``j`` (u)."""
        return norm3(self.pos[i] - self.pos[j])  # the plain-order sum, not BLAS (duavnet.vec3)

    def distances_from(self, i: int, idx: np.ndarray | list[int]) -> np.ndarray:
        """Current distances from UAV ``i`` to UAVs ``idx`` (u).

        ``== np.linalg.norm(pos[idx] - pos[i], axis=1)`` bit for bit, in fewer temporaries.
        """
        pos = self.pos
        diff = pos.take(np.asarray(idx, dtype=np.int64), axis=0)
        diff -= pos[i]
        diff *= diff
        d = np.add.reduce(diff, axis=1)
        np.sqrt(d, out=d)
        return d
