"""Neighbour tables fed by lossy beacons (SPEC 5).

The neighbour set N of a dUAV is every UAV whose BEACON it heard within the
last ``neighbor_timeout`` ticks. This is the paper's "periodic scanning", and it
is as lossy as every other message.
"""

from __future__ import annotations

import functools
import math
import sys
from collections import deque

from duavnet.messages import Beacon


def oldest_heard(entries: dict[int, Beacon]) -> float:
    """``min(b.heard_at for b in entries.values())``, or ``inf`` if there is none (tick).

    One reason: a table looks for its oldest reception about once a tick in a
    late large swarm, and a plain loop reading the slot costs a third of
    ``min(map(attrgetter("heard_at"), ...), default=inf)`` (the same float:
    the first smallest; reception times are never NaN).
    """
    oldest = math.inf
    for b in entries.values():
        if b.heard_at < oldest:  # (no local: two bytecodes fewer an entry)
            oldest = b.heard_at
    return oldest


def prune_stale(entries: dict[int, Beacon], limit: float) -> float:
    """Delete the entries heard before ``limit`` (tick); the oldest reception of the rest.

    Equal to deleting ``[k for k, b in entries.items() if b.heard_at < limit]``
    and then :func:`oldest_heard` of what is left (the same float: the first
    smallest of the rest, in their order). One reason: one pass over the
    entries instead of two; in a late large swarm a table drops a neighbour
    that left about once a tick, and each pass reads every entry's beacon
    from memory.
    """
    oldest = math.inf
    stale = []
    for k, b in entries.items():
        t = b.heard_at
        if t < limit:
            stale.append(k)
        elif t < oldest:
            oldest = t
    for k in stale:
        del entries[k]
    return oldest


@functools.cache
def fresh_size(n: int) -> int:
    """``sys.getsizeof`` of a new dict updated from one of ``n`` entries (bytes).

    One reason: CPython never shrinks a dict's block of keys. A table whose
    neighbours come and go leaves holes in it, and an insertion into a full
    block resizes it to three times the entries it holds: late in a
    10 000-dUAV mission a table of some 29 neighbours had a block for 85
    (2.3 KB) or 170 (4.7 KB), 21.5 MB in all where 11.7 MB hold the same
    entries, and every store and read of a table walks the larger block
    (:meth:`NeighborTable.view` copies such a dict into a fresh one,
    :func:`compacted`). The size is measured on the running interpreter, once
    per ``n``, so it holds for any CPython version.
    """
    fresh: dict[int, None] = {}
    fresh.update(dict.fromkeys(range(n)))
    return sys.getsizeof(fresh)


def compacted(entries: dict[int, Beacon]) -> dict[int, Beacon]:
    """``entries`` itself, or a copy of its items in their order into a compact new dict.

    A copy only when ``entries`` is not empty and its block is larger than a
    fresh copy's (:func:`fresh_size`); the items and their order are the
    same either way.
    """
    if entries and sys.getsizeof(entries) > fresh_size(len(entries)):
        fresh: dict[int, Beacon] = {}
        fresh.update(entries)  # (one resize to the size of its entries, then the items in order)
        return fresh
    return entries


class NeighborTable:
    """Last beacon heard from each neighbour, with expiry.

    A reception can also be stored ahead of its time (:meth:`expect`, the
    network's lazy BEACON delivery): it stays pending, invisible, until a read
    or a later reception at a time strictly after its ``heard_at``, and then
    counts exactly as if :meth:`heard` had been called at ``heard_at``. It is
    kept as the pair ``(sender id, beacon)``, the item it becomes in the
    table, so that the due ones go in by one ``dict.update`` (which stores
    pairs in order, as a ``heard`` each would).

    Args:
        timeout: Age (tick) after which an entry no longer counts.
    """

    __slots__ = ("timeout", "_entries", "_oldest", "_pending", "_accept_at", "_log")

    def __init__(self, timeout: float) -> None:
        self.timeout = timeout
        self._entries: dict[int, Beacon] = {}
        # a lower bound of the entries' heard_at: no entry can be stale while it is >= the limit
        self._oldest = math.inf
        #: receptions stored ahead of their time, in delivery order (heard_at ascending),
        #: as ``(beacon.id, beacon)``
        self._pending: list[tuple[int, Beacon]] = []
        #: an upper bound of the heard_at of every beacon with ``accept`` stored or
        #: pending (-inf: none ever was), for :meth:`none_accepts`
        self._accept_at = -math.inf
        #: the network's receptions stored ahead for many tables at once, or None
        #: (:class:`PendingLog`, :meth:`PendingLog.feed`; then not :meth:`expect`)
        self._log: PendingLog | None = None

    def heard(self, beacon: Beacon) -> None:
        """Store a received beacon (replaces the sender's previous one)."""
        log = self._log
        if log is not None and log.next_at < beacon.heard_at:
            log.settle(beacon.heard_at)
        if self._pending:
            self._settle(beacon.heard_at)
        self._entries[beacon.id] = beacon
        if beacon.heard_at < self._oldest:
            self._oldest = beacon.heard_at
        if beacon.accept and beacon.heard_at > self._accept_at:
            self._accept_at = beacon.heard_at

    def expect(self, beacon: Beacon) -> None:
        """Store a reception due at ``beacon.heard_at`` (later than every pending one)."""
        self._pending.append((beacon.id, beacon))
        if beacon.accept and beacon.heard_at > self._accept_at:
            self._accept_at = beacon.heard_at

    def none_accepts(self, view: object, now: float) -> bool:
        """True if ``view`` is this table's :meth:`view` at ``now`` and no entry in it accepts.

        Equal to ``view is self.view(now) and not any(b.accept for b in view.values())``
        when it is True (False says nothing). One reason: in a late large swarm
        almost every neighbour is a UAV that accepts no child, and a UAV's join
        step (``Balanced._try_join``) would walk its ~35 entries each tick to
        find none; the table knows it from the latest accepting reception, kept
        at every store (an entry older than the timeout is not in the view).

        Args:
            view: A mapping read by the caller (the table's own dict, or any other).
            now: The time of that read (tick).
        """
        return view is self._entries and self._accept_at < now - self.timeout

    def view_floor(self, view: object, now: float) -> float | None:
        """``now - timeout`` if ``view`` is this table's :meth:`view` at ``now``, else None.

        Every entry of that view, and of every later one, was heard at that
        time or later (the premise :meth:`none_accepts` also takes), so a
        caller may forget what only concerned older receptions
        (``BalancedJoin._forget_refusals``).

        Args:
            view: A mapping read by the caller (the table's own dict, or any other).
            now: The time of that read (tick).
        """
        return now - self.timeout if view is self._entries else None

    def _settle(self, now: float) -> None:
        """Store, in order, the pending receptions due strictly before ``now``."""
        pending = self._pending
        first = pending[0][1].heard_at
        if not first < now:
            return
        if pending[-1][1].heard_at < now:  # all due (the usual case)
            self._entries.update(pending)
            pending.clear()
        else:  # the due ones are a prefix; the others (a few at most) are found from the end
            k = len(pending) - 1
            while not pending[k - 1][1].heard_at < now:
                k -= 1
            rest = pending[k:]  # (set aside: no copy of the due prefix)
            del pending[k:]
            self._entries.update(pending)
            pending[:] = rest  # the same list object: the pending list is never replaced
        if first < self._oldest:  # the earliest, as heard_at ascends
            self._oldest = first

    def cancel_pending(self, now: float) -> int:
        """Settle what is due before ``now``, drop the rest (the node died); how many dropped."""
        n = 0 if self._log is None else self._log.cancel(self, now)
        if not self._pending:
            return n
        self._settle(now)
        n += len(self._pending)
        self._pending.clear()
        return n

    def current(self, now: float) -> dict[int, Beacon]:
        """Neighbours heard within the timeout, by id (expired entries are pruned); a copy."""
        return dict(self.view(now))

    def view(self, now: float) -> dict[int, Beacon]:
        """:meth:`current` without the copy: the table's own dict, for a caller that only reads.

        It is the table's state at ``now``: the next reception, read at a later
        time or :meth:`forget` changes it, so read it at once and never write to it.
        A read that drops stale entries may also replace the dict by a compact
        copy of the same items in the same order (:func:`compacted`).
        """
        log = self._log
        if log is not None and log.next_at < now:
            log.settle(now)
        if self._pending:
            self._settle(now)
        limit = now - self.timeout
        if not self._oldest >= limit:  # maybe stale: the bound first, the search if need be
            entries = self._entries
            oldest = oldest_heard(entries)
            if not oldest >= limit:  # (most often nothing is: the bound was only old)
                oldest = prune_stale(entries, limit)
                # (after a drop, a block that grew past its entries is replaced: fresh_size)
                self._entries = compacted(entries)
            # (an empty table fed by a PendingLog keeps -inf: the log does not lower it)
            self._oldest = oldest if oldest < math.inf or self._log is None else -math.inf
        return self._entries

    def in_flight(self, now: float) -> int:
        """How many receptions stored ahead are not yet due at ``now`` (``heard_at >= now``, tick).

        A read only: nothing is settled or dropped.
        """
        n = sum(not b.heard_at < now for _, b in self._pending)
        return n if self._log is None else n + self._log.in_flight(self, now)

    def forget(self, node_id: int) -> None:
        """Drop a neighbour at once (e.g. a link known to be broken); pending receptions stay."""
        self._entries.pop(node_id, None)

    def __len__(self) -> int:
        return len(self._entries)


def hear_all(tables: list[NeighborTable], beacon: Beacon) -> None:
    """``table.heard(beacon)`` for every table, in one call (the network's BEACON fast path).

    :meth:`NeighborTable.heard` written out in the loop (no method call per table).
    The tables of a network are fed by its :class:`PendingLog`: that log is
    settled once, before the loop, and a table it feeds with nothing pending of
    its own only stores the beacon (its expiry bound needs no lowering: see
    :class:`PendingLog`); any other table takes :meth:`~NeighborTable.heard`.
    """
    at = beacon.heard_at
    key = beacon.id
    log = tables[0]._log if tables else None
    if log is None:
        for tab in tables:  # == tab.heard(beacon)
            if tab._log is not None or tab._pending:
                tab.heard(beacon)
                continue
            tab._entries[key] = beacon
            if at < tab._oldest:
                tab._oldest = at
    else:
        if log.next_at < at:
            log.settle(at)
        for tab in tables:  # == tab.heard(beacon)
            if tab._log is log and not tab._pending:
                tab._entries[key] = beacon
            else:
                tab.heard(beacon)
    if beacon.accept:
        _accepting(tables, at)


def expect_all(tables: list[NeighborTable], beacon: Beacon) -> None:
    """``table.expect(beacon)`` for every table, in one call (no method call per table)."""
    item = (beacon.id, beacon)  # one pair, shared by every table
    for tab in tables:
        tab._pending.append(item)  # == tab.expect(beacon)
    if beacon.accept:
        _accepting(tables, beacon.heard_at)


def _accepting(tables: list[NeighborTable], at: float) -> None:
    """Raise every table's latest accepting reception to ``at`` (tick), as ``expect`` does."""
    for tab in tables:
        if at > tab._accept_at:
            tab._accept_at = at


class PendingLog:
    """Receptions stored ahead for many tables at once: one item per BEACON, not per receiver.

    Equal, for every table it feeds, to :func:`expect_all` of each BEACON
    (``tests/test_s16_late_log.py`` compares the two): a table shows a BEACON
    from its ``heard_at`` on, strictly after, in the order of the BEACONs.
    Any read or reception of a table fed by the log (:meth:`NeighborTable.view`,
    :meth:`~NeighborTable.heard`, :func:`hear_all`) first settles the log up
    to its time, for all its tables: every item due strictly before then is
    stored in every table it reaches, in order, exactly as each table's own
    settle would have stored it at that read (a table's state between its
    reads is never seen, and simulation time only grows).

    One reason: in a late large swarm a BEACON reaches some 35 tables; kept
    per table, each reception is a list append and later a pair taken apart
    by ``dict.update``, and each read of each table a settle call. Here a
    BEACON is one item, stored in its tables by one loop when it is due, and
    that loop does not lower the tables' expiry bound ``_oldest``: a table
    fed by a log keeps ``-inf`` there while it is empty (:meth:`feed`,
    :meth:`NeighborTable.view`), and a table with entries has a bound at
    most its oldest entry's time, which is at most the time of any item
    still in the log (the read that computed the bound settled everything
    before it). So the bound stays a lower bound of the entries' ``heard_at``
    and the expiry is the same; only the bound's value differs.
    """

    __slots__ = ("_items", "next_at")

    def __init__(self) -> None:
        #: ``(heard_at, sender id, beacon, tables)``, heard_at ascending
        self._items: deque[tuple[float, int, Beacon, list[NeighborTable]]] = deque()
        #: the heard_at of the first item (tick), inf when there is none
        self.next_at = math.inf

    def feed(self, table: NeighborTable) -> None:
        """Feed ``table`` by this log (its stores ahead go through :meth:`add` from now on)."""
        table._log = self
        if not table._oldest < math.inf:  # empty: see the class docstring
            table._oldest = -math.inf

    def add(self, tables: list[NeighborTable], beacon: Beacon) -> None:
        """``expect_all(tables, beacon)`` through the log (due later than every item in it).

        The tables must be fed by this log (:meth:`feed`); ``tables`` is kept, not copied.
        """
        at = beacon.heard_at
        if not self._items:
            self.next_at = at
        self._items.append((at, beacon.id, beacon, tables))
        if beacon.accept:
            _accepting(tables, at)

    def settle(self, now: float) -> None:
        """Store every item due strictly before ``now`` (tick) in its tables, in order."""
        items = self._items
        while items:
            at = items[0][0]
            if not at < now:
                self.next_at = at
                return
            _, key, beacon, tables = items.popleft()
            for tab in tables:  # == tab._settle(...) of each table's pending pair
                tab._entries[key] = beacon  # (the bound: see the class docstring)
        self.next_at = math.inf

    def cancel(self, table: NeighborTable, now: float) -> int:
        """Settle what is due before ``now``, take ``table`` out of the rest; how many it was in."""
        if self.next_at < now:
            self.settle(now)
        n = 0
        items = self._items
        for k, (at, key, beacon, tables) in enumerate(items):
            if any(t is table for t in tables):
                n += 1
                items[k] = (at, key, beacon, [t for t in tables if t is not table])
        return n

    def in_flight(self, table: NeighborTable, now: float) -> int:
        """How many items not yet due at ``now`` (``heard_at >= now``, tick) reach ``table``."""
        return sum(1 for at, _, _, tables in self._items
                   if not at < now and any(t is table for t in tables))
