"""Neighbour tables fed by lossy beacons (SPEC 5).

The neighbour set N of a dUAV is every UAV whose BEACON it heard within the
last ``neighbor_timeout`` ticks. This is the paper's "periodic scanning", and it
is as lossy as every other message.
"""

from __future__ import annotations

import math

from duavnet.messages import Beacon


class NeighborTable:
    """Last beacon heard from each neighbour, with expiry.

    Args:
        timeout: Age (tick) after which an entry no longer counts.
    """

    __slots__ = ("timeout", "_entries", "_oldest")

    def __init__(self, timeout: float) -> None:
        self.timeout = timeout
        self._entries: dict[int, Beacon] = {}
        # a lower bound of the entries' heard_at: no entry can be stale while it is >= the limit
        self._oldest = math.inf

    def heard(self, beacon: Beacon) -> None:
        """Store a received beacon (replaces the sender's previous one)."""
        self._entries[beacon.id] = beacon
        if beacon.heard_at < self._oldest:
            self._oldest = beacon.heard_at

    def current(self, now: float) -> dict[int, Beacon]:
        """Neighbours heard within the timeout, by id (expired entries are pruned)."""
        limit = now - self.timeout
        if not self._oldest >= limit:
            entries = self._entries
            stale = [k for k, b in entries.items() if b.heard_at < limit]
            for k in stale:
                del entries[k]
            self._oldest = min((b.heard_at for b in entries.values()), default=math.inf)
        return dict(self._entries)

    def forget(self, node_id: int) -> None:
        """Drop a neighbour at once (e.g. a link known to be broken)."""
        self._entries.pop(node_id, None)

    def __len__(self) -> int:
        return len(self._entries)


def hear_all(tables: list[NeighborTable], beacon: Beacon) -> None:
    """``table.heard(beacon)`` for every table, in one call (the network's BEACON fast path)."""
    src, t = beacon.id, beacon.heard_at
    for tab in tables:
        tab._entries[src] = beacon
        if t < tab._oldest:
            tab._oldest = t
