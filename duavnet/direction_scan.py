"""Exact shortcuts of the scans over a fixed grid of candidate directions.

The resister's escape (:meth:`duavnet.muav.Resister.escape_full`) and the
enclosure gap (:func:`duavnet.formation.largest_gap`) both take, for every
candidate direction ``e`` of a grid of 400, the largest dot ``c_e`` of ``e``
with the sensed bearings (:func:`~duavnet.formation.bearing_dots`, then a
maximum), and keep the direction whose angle ``arccos(clip(c_e))`` is largest.
Only the few directions whose ``c_e`` is near the smallest can win, so the
functions here find them from an *approximate* table of dots, one matrix
product, and compute only theirs exactly, with the elementwise float
operations of :func:`~duavnet.formation.bearing_dots` (an elementwise
operation on a subset gives the floats it gives on the whole array).

Why it is exact. The bearings are unit vectors (or shorter: a dUAV within
1e-9 of the mUAV), the directions too, so each dot lies in ``[-1 - 1e-15,
1 + 1e-15]``; the product computes each within a few ulps (1e-15) of the
elementwise one, whatever its order of operations. :data:`MARGIN` (1e-9) is
a million times that:

- a direction whose approximate max-dot is above the smallest approximate
  max-dot of an *open* direction by more than ``2 MARGIN`` has an exact
  cosine above that open direction's, so a strictly smaller angle (``arccos``
  falls with slope at least 1, and its rounding error is below 1e-15): it
  cannot be the best, nor tie with it;
- a direction whose approximate max-dot with the close dUAVs is above
  ``MARGIN`` is blocked (an exact dot is positive), below ``-MARGIN`` open.

Everything else (the candidates, and any direction of uncertain blocking) is
decided by the exact floats. Where the shortcut could not decide by these
bounds alone (a non-finite bearing, many candidates, two candidates of the
escape closer than :data:`TIE` but not equal) the functions return None and
the caller runs the full scan. ``tests/test_direction_scan.py`` compares both
paths bit for bit.
"""

from __future__ import annotations

import numpy as np

from duavnet.formation import GAP_DIRECTIONS, DirectionColumns, KeptPerArray, largest_gap

#: Bound on the difference between an approximate and an exact dot (far above
#: the few-ulp error of a 3-term dot of unit vectors).
MARGIN = 1e-9
#: Two exact cosines closer than this (and not equal) are a near tie whose
#: ``arccos`` order the escape does not decide without ``arccos``: full scan.
TIE = 1e-12
#: More exact candidates than this: the full scan is cheaper.
MAX_CANDIDATES = 24


class ExactRows(KeptPerArray):
    """The rows of a read-only direction grid as tuples of floats, made once per grid.

    One reason: the exact dots of a few candidates are computed in plain
    floats from their coordinates, and the grids are module constants.
    ``of(dirs)`` is ``dirs`` as a list of ``(x, y, z)``.
    """

    _kept: dict[int, tuple[np.ndarray, list[tuple[float, float, float]]]] = {}

    @classmethod
    def _make(cls, arr: np.ndarray) -> list[tuple[float, float, float]]:
        return [tuple(r) for r in np.asarray(arr, dtype=float).tolist()]


class WallRows(KeptPerArray):
    """``np.where(walls, inf, 0.0)`` of a read-only mask of wall directions, made once per mask.

    One reason: the escape shuts the wall directions of its close maxima
    ``cmc`` (``np.where(walls, inf, cmc)``), and the masks are a few kept
    constants (:func:`~duavnet.muav.closed_by_walls`): adding a kept row of 0
    and inf costs less. The same decisions: ``cmc`` of finite close bearings
    is finite, so ``cmc + inf`` is inf and ``cmc + 0.0`` is ``cmc`` (a -0.0
    becomes +0.0, equal in every comparison after it); a NaN stays NaN, which
    the escape hands to the full scan in either form.
    """

    _kept: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    freeze = True

    @classmethod
    def _make(cls, arr: np.ndarray) -> np.ndarray:
        return np.where(arr, np.inf, 0.0)


def escape_choice(bear: np.ndarray, close: np.ndarray | None, dirs: np.ndarray,
                  faces: list[np.ndarray], walls: np.ndarray | None,
                  close_list: list[bool] | None = None,
                  table: np.ndarray | None = None) -> tuple[int, bool] | None:
    """The escape's best open direction, as the full scan chooses it, or None: undecided.

    The full scan (:meth:`~duavnet.muav.Resister.escape_full`) scores direction
    ``e`` by ``arccos(clip(c_e))``, ``c_e`` the largest of its dots with the
    bearings and the face rows; it is blocked by a close bearing with a
    positive dot, or by ``walls``; the first direction of the largest score
    among the open ones wins.

    Args:
        bear: Bearings, shape ``(K, 3)``, ``K >= 1``.
        close: Which bearings are close (bool, shape ``(K,)``, some true), or
            None: none is, no direction is blocked.
        dirs: The candidate grid, shape ``(D, 3)``.
        faces: The rows of dots of the near faces (exact constants, shape ``(D,)``).
        walls: Directions closed by the faces (bool, shape ``(D,)``), or None.
        close_list: ``close.tolist()`` if the caller has it; None: made here.
        table: ``bear @ DirectionColumns.of(dirs)`` (or within ulps of it), or None.

    Returns:
        ``(-1, False)`` when every direction is blocked, ``(best, positive)``
        otherwise (``positive``: its score is above 0), None when the bounds
        cannot decide (run the full scan).
    """
    if table is None:
        table = bear @ DirectionColumns.of(dirs)
    if close is None:
        closes = None
        key = np.maximum.reduce(table, axis=0)
        for row in faces:
            np.maximum(key, row, out=key)
    else:
        closes = close.tolist() if close_list is None else close_list
        every = all(closes)
        cmc = np.maximum.reduce(table if every else table[close], axis=0)
        shut = cmc if walls is None else cmc + WallRows.of(walls)  # ~ np.where(walls, inf, cmc)
        j = int(shut.argmin())
        low = shut.item(j)
        if not low <= MARGIN:
            return None if low != low else (-1, False)  # NaN bearing; or every one blocked
        cmax = cmc if every else np.maximum.reduce(table, axis=0)
        for row in faces:
            cmax = np.maximum(cmax, row)
        key = np.where(shut <= MARGIN, cmax, np.inf)  # inf: surely blocked
    i = int(key.argmin())
    low = key.item(i)
    if low != low:  # NaN bearing
        return None
    cand = (key <= low + 2.0 * MARGIN).nonzero()[0]
    if len(cand) > MAX_CANDIDATES:
        return None
    got = _exact_choice(bear.tolist(), closes, ExactRows.of(dirs), faces, cand.tolist())
    if got is None or not got[1] <= low + MARGIN:
        return None  # near tie, or the smallest key was an uncertain, blocked direction
    best, c = got
    # arccos(1) is 0, arccos of any float below 1 at least 1.49e-8
    return best, c < 1.0


def _exact_choice(bears: list[list[float]], closes: list[bool] | None,
                  rows: list[tuple[float, float, float]], faces: list[np.ndarray],
                  cand: list[int]) -> tuple[int, float] | None:
    """The first open direction of ``cand`` with the smallest clipped cosine, and that cosine.

    Exact floats. None: no candidate is open, or two open ones have clipped
    cosines closer than :data:`TIE` but not equal (their order of scores
    would need ``arccos``).
    """
    found: list[tuple[float, int]] = []
    for e in cand:
        e0, e1, e2 = rows[e]
        c = -np.inf
        if closes is None:
            for b0, b1, b2 in bears:
                t = b0 * e0 + b1 * e1 + b2 * e2  # == bearing_dots: (b0 d0 + b1 d1) + b2 d2
                if t > c:
                    c = t
        else:
            blocked = False
            for (b0, b1, b2), near in zip(bears, closes, strict=True):
                t = b0 * e0 + b1 * e1 + b2 * e2
                if near and t > 0.0:
                    blocked = True
                    break
                if t > c:
                    c = t
            if blocked:
                continue
        for row in faces:
            f = row.item(e)
            if f > c:
                c = f
        found.append((min(max(c, -1.0), 1.0), e))  # == np.clip
    if not found:
        return None
    low = min(c for c, _ in found)
    if any(low < c <= low + TIE for c, _ in found):
        return None
    return next(e for c, e in found if c == low), low  # equal cosines, equal scores: the first


def largest_free_angle(bear: np.ndarray, dirs: np.ndarray) -> float | None:
    """``free_angles(bear, dirs).max()``, bit for bit, or None: undecided.

    Args:
        bear: Bearings, shape ``(K, 3)``, ``K >= 1``.
        dirs: The candidate grid, shape ``(D, 3)``.

    Returns:
        The largest angle from a direction to its nearest bearing (rad), as
        :func:`~duavnet.formation.free_angles` computes it, or None (run the full
        scan).
    """
    cmax = np.maximum.reduce(bear @ DirectionColumns.of(dirs), axis=0)
    low = cmax.item(int(cmax.argmin()))
    if low != low:  # NaN bearing
        return None
    cand = (cmax <= low + 2.0 * MARGIN).nonzero()[0].tolist()
    if len(cand) > MAX_CANDIDATES:
        return None
    rows = ExactRows.of(dirs)
    bears = bear.tolist()
    cos = []
    for e in cand:
        e0, e1, e2 = rows[e]
        c = -np.inf
        for b0, b1, b2 in bears:
            t = b0 * e0 + b1 * e1 + b2 * e2  # == bearing_dots: (b0 d0 + b1 d1) + b2 d2
            if t > c:
                c = t
        cos.append(min(max(c, -1.0), 1.0))  # == np.clip
    # == angles_of_cosines of those: arccos is elementwise, the floats of the whole array
    return max(np.arccos(np.array(cos)).tolist())


def largest_gap_scan(bearings: np.ndarray, dirs: np.ndarray = GAP_DIRECTIONS) -> float:
    """:func:`~duavnet.formation.largest_gap`, bit for bit: by :func:`largest_free_angle`.

    The full scan where the shortcut cannot decide (and for fewer than two bearings).
    """
    if len(bearings) > 1:
        half = largest_free_angle(bearings, dirs)
        if half is not None:
            return 2.0 * half
    return largest_gap(bearings, dirs)


def closed_all_round(bear: np.ndarray, dirs: np.ndarray = GAP_DIRECTIONS) -> bool | None:
    """``largest_gap(bear, dirs) < pi`` from the approximate table alone, or None: undecided.

    The gap is below pi exactly when every direction's largest dot ``c_e`` with
    a bearing has ``arccos(clip(c_e)) < pi / 2`` (the gap is twice the largest
    such angle, and doubling is exact). The smallest approximate ``c_e`` is
    within a few ulps of the smallest exact one (see the module docstring):
    above :data:`MARGIN` every exact ``c_e`` is positive by far more than
    arccos's rounding (its angle is below pi / 2 by about ``MARGIN``): closed;
    below ``-MARGIN`` some angle is above pi / 2: open. Otherwise (and for a NaN
    bearing) None: compute the gap. Needs ``K >= 2`` bearings, as
    :func:`largest_gap_scan`'s shortcut.
    """
    return closed_by_table(bear @ DirectionColumns.of(dirs))


def closed_by_table(table: np.ndarray) -> bool | None:
    """:func:`closed_all_round` from a table of approximate dots, shape ``(K, D)``, ``K >= 2``.

    Any table within a few ulps of the exact dots of the bearings with the
    grid's directions decides as the exact one would (see the module
    docstring), e.g. rows of a table made for more bearings.
    """
    cmax = np.maximum.reduce(table, axis=0)
    low = cmax.item(int(cmax.argmin()))  # argmin finds a NaN first
    if low > MARGIN:
        return True
    if low < -MARGIN:
        return False
    return None
