"""Which neighbour tables a BEACON reaches when it is received ahead of its delivery time.

A BEACON sent under a constant latency, with no loss model and no fault
schedule, and due before the next mobility step, reaches exactly the
receivers its delivery-time check would find with the positions and liveness
of its send time (:meth:`duavnet.network.Network._receive_ahead`). The rows
here say, per sender, which neighbour tables those are and how many of its
candidates are out of range: every BEACON of a step asks, and the answer
changes only when the positions, the liveness, the range model or the
attached tables do.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from duavnet.neighbors import NeighborTable

_any = np.logical_or.reduce

#: Per sender: the tables its BEACON reaches (None if a receiver has no
#: table), and how many of its candidates are out of range.
Rows = tuple[list[list[NeighborTable] | None], list[int]]


class AheadRowsDense:
    """Per sender of a small swarm: the neighbour tables its BEACON reaches, kept across steps.

    One reason: positions change at every step, but who reaches whom rarely
    does; a sender's row (:meth:`duavnet.network.Network._ahead_rows`) is
    rebuilt only when its row of the reception code changed. The code
    ``[s, j]`` is 0 (``j`` no candidate of ``s``), 1 (a candidate out of range
    at delivery) or 2 (a receiver). Valid for one set of attached tables.
    Beside the rows it keeps each sender's candidates (code 1 or 2, in id
    order: :meth:`candidates`).

    Args:
        tables: The network's neighbour tables by id (not copied: read at rebuilds).
        attach_count: The network's attach count they belong to.
        n: Number of dUAVs (senders).
    """

    __slots__ = ("tables", "attach_count", "code", "code_bytes", "out", "cands", "others")

    def __init__(self, tables: list[NeighborTable | None], attach_count: int, n: int) -> None:
        self.tables = tables
        self.attach_count = attach_count
        self.code: np.ndarray | None = None
        self.code_bytes = b""
        self.out: Rows = ([None] * n, [0] * n)
        self.cands: list[list[int]] = [[] for _ in range(n)]
        #: ``(liveness version, mask)``: the candidate mask but for the range,
        #: ``j != s`` and ``j`` alive, of the liveness it was made for
        self.others: tuple[int, np.ndarray] | None = None

    def live_others(self, others: np.ndarray, alive: np.ndarray, alive_key: int) -> np.ndarray:
        """``others & alive[None, :]`` (``others``: the ``j != s`` mask), made once per liveness.

        ``alive_key`` is the kinematics' ``alive_version`` of ``alive``.
        """
        got = self.others
        if got is None or got[0] != alive_key:
            got = self.others = (alive_key, others & alive[None, :])
        return got[1]

    def update(self, code: np.ndarray) -> Rows:
        """The rows for reception code ``code`` (shape ``(n, M)``, uint8)."""
        old = self.code
        code_bytes = code.tobytes()
        if old is None:
            changed = range(code.shape[0])
        else:
            if code_bytes == self.code_bytes:  # the usual step: nobody's reach changed
                return self.out
            changed = np.flatnonzero(_any(code != old, axis=1)).tolist()
        self.code = code
        self.code_bytes = code_bytes
        tabs, oor = list(self.out[0]), list(self.out[1])  # a new pair: the old one may be held
        cands = list(self.cands)
        tables = self.tables
        for k in changed:
            row = code[k]
            nz = np.flatnonzero(row)
            ids = nz.tolist()
            kinds = row[nz].tolist()
            got = [tables[j] for j, c in zip(ids, kinds, strict=True) if c == 2]
            tabs[k] = None if None in got else got
            oor[k] = kinds.count(1)
            cands[k] = ids
        self.out = (tabs, oor)
        self.cands = cands
        return self.out

    def candidates(self, src: int) -> list[int]:
        """The candidates of ``src`` in the last code (code 1 or 2, ascending ids); not a copy."""
        return self.cands[src]


class AheadRowsCache:
    """The rows of the current positions, liveness, range model and tables.

    One reason: every BEACON of a step asks for the rows (one per BEACON, N
    per tick), and they are built once for all of them. The positions are
    told by the identity of the kinematics' distance matrix or bulk ball
    rows (both are dropped at every step), the liveness by the kinematics'
    ``alive_version`` (not its bytes, a copy of N bytes per BEACON). That is
    exact: ``alive`` is read-only but in
    :meth:`~duavnet.kinematics.Kinematics.set_alive`, which bumps the version.
    """

    __slots__ = ("key", "alive", "model", "attach", "rows", "version", "radius")

    def __init__(self) -> None:
        self.key: Any = None
        self.alive = -1  #: the liveness version the rows were made for
        self.model: Any = None
        self.attach = -1
        self.rows: Rows | None = None
        #: the kinematics' positions version and the model's range the key was made for
        self.version = -1
        self.radius = math.nan

    def get(self, key: Any, alive: int, model: Any, attach: int) -> Rows | None | bool:
        """The rows stored for these arguments, or False if they are not the stored ones."""
        if key is self.key and alive == self.alive and model is self.model \
                and attach == self.attach:
            return self.rows
        return False

    def put(self, key: Any, alive: int, model: Any, attach: int, rows: Rows | None,
            version: int = -1) -> None:
        """Store ``rows`` for these arguments (``version``: the positions' version of ``key``)."""
        self.key, self.alive, self.model, self.attach, self.rows = key, alive, model, attach, rows
        self.version = version
        self.radius = model.max_range

    def now(self, version: int, alive: int, model: Any, attach: int) -> Rows | None | bool:
        """:meth:`get` without the key: the rows stored for the positions of ``version``.

        The key (the kinematics' distance matrix or bulk ball rows, which it
        drops at every :meth:`~duavnet.kinematics.Kinematics.moved`) is the
        same object as long as the positions' version and the range are, so
        this is ``get(key, alive, model, attach)`` without asking the
        kinematics for the key; False if they are not the stored ones.
        """
        if version == self.version and alive == self.alive and model is self.model \
                and attach == self.attach and model.max_range == self.radius:
            return self.rows
        return False


def large_rows(ball: tuple[list[int], np.ndarray, np.ndarray], alive: np.ndarray,
               received: np.ndarray, tables: list[NeighborTable | None], n: int) -> Rows:
    """The rows of a large swarm, from the kinematics' bulk ball rows.

    The rows of :meth:`~duavnet.kinematics.Kinematics._ball_rows` are the
    candidates of :meth:`~duavnet.kinematics.Kinematics.within_ids` (before
    the liveness filter), and their distances are the floats the
    delivery-time check of :meth:`~duavnet.network.Network._deliver_many`
    computes (``pos[j] - pos[s]``, squared, summed in axis order).

    Args:
        ball: ``(row starts, ids, distances)`` of the bulk rows.
        alive: Liveness of every UAV.
        received: The range model's verdict on each of those distances.
        tables: The attached neighbour tables by id.
        n: Number of dUAVs (senders).

    Returns:
        The rows.
    """
    return AheadRowsLarge(tables, -1).rows(ball, alive, received, n)


class AheadRowsLarge:
    """A large swarm's ahead rows, with the tables as an object array made once per attach count.

    One reason: the bulk ball rows are made afresh at every step (who reaches
    whom changes somewhere in a large swarm at nearly every step), but the
    tables do not; the network keeps one of these per attach count, where
    :func:`large_rows` makes the object array and the "no table" mask afresh
    (``tests/test_beacon_layers.py`` compares the two over sequences of steps).

    Args:
        tables: The attached neighbour tables by id (read here, not kept).
        attach_count: The network's attach count they belong to.
    """

    __slots__ = ("attach_count", "objects", "missing")

    def __init__(self, tables: list[NeighborTable | None], attach_count: int) -> None:
        self.attach_count = attach_count
        self.objects = np.fromiter(tables, dtype=object, count=len(tables))
        missing = np.fromiter((t is None for t in tables), dtype=bool, count=len(tables))
        #: which ids have no table, or None if every id has one
        self.missing: np.ndarray | None = missing if missing.any() else None

    def rows(self, ball: tuple[list[int], np.ndarray, np.ndarray], alive: np.ndarray,
             received: np.ndarray, n: int) -> Rows:
        """The rows (see :func:`large_rows`) of the tables given at creation."""
        starts, ids, _ = ball
        live = alive[ids]
        if live.all() and received.all():  # (the usual case) every candidate receives
            # the masked rows below are then the ball rows, and no count is out of range
            row_of = None
            oor = [0] * n
            st = starts[:n + 1]
            ok_ids = ids
        else:
            oor_mask = live & ~received
            ok_mask = live & received
            row_of = _row_of(starts)
            oor = np.bincount(row_of[oor_mask], minlength=n)[:n].tolist()
            ok_starts = np.zeros(len(starts), dtype=np.int64)
            np.cumsum(np.bincount(row_of[ok_mask], minlength=len(starts) - 1), out=ok_starts[1:])
            st = ok_starts[:n + 1].tolist()
            ok_ids = ids[ok_mask]
        flat = self.objects[ok_ids].tolist()
        # == [flat[a:b] for a, b in zip(st[:-1], st[1:])], without a bytecode per sender
        tabs: list[list[NeighborTable] | None] = list(
            map(flat.__getitem__, map(slice, st[:-1], st[1:])))
        missing = self.missing
        if missing is not None:  # a row with a receiver that has no table is None
            row_ok = _row_of(starts) if row_of is None else row_of[ok_mask]
            bad = np.bincount(row_ok[missing[ok_ids]], minlength=n)[:n].tolist()
            tabs = [None if b else row for b, row in zip(bad, tabs, strict=True)]
        return tabs, oor


def _row_of(starts: list[int]) -> np.ndarray:
    """Each entry's row, from the rows' starts."""
    counts = np.diff(np.asarray(starts, dtype=np.int64))
    return np.repeat(np.arange(len(counts)), counts)
