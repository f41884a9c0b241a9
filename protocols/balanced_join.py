"""The join handshake of balanced clustering, a UAV's side (SPEC 7, paper Algorithm 2).

A parent-less UAV asks the nearest neighbour that beacons ``accept`` (and is
in a cluster) to take it: JOIN_REQ, answered by JOIN_ACK or JOIN_NACK, or
unanswered until ``protocol.join_timeout``. A candidate that refused or timed
out is skipped until a beacon of it heard after that. The parent's side
(``_on_join_req``) and everything after the link are in
:mod:`duavnet.protocols.balanced`; :class:`BalancedJoin` is a mixin of its
``Balanced``, whose attributes it reads.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

from duavnet.messages import Beacon, Message
from duavnet.vec3 import norm3

if TYPE_CHECKING:
    from duavnet.neighbors import NeighborTable

#: The fewest refusals a UAV keeps before it drops those that can no longer matter. A UAV
#: asks at most once per join timeout, so only a few refusals are ever within the neighbour
#: timeout. At 10 000 dUAVs, 40 ticks after t = 3000, a floor of 8 left 19 187 refusals
#: (1.9 MB), one of 32 left 138 259 (9.3 MB); never forgetting, t = 3000 held 257 832 (16.5 MB).
REFUSED_CAP = 8


class BalancedJoin:
    """A UAV's side of the join handshake (a mixin of ``Balanced``).

    Times are in tick. The attributes are those ``Balanced.__init__`` creates.
    """

    _pending: tuple[int, int, float] | None
    _refused: dict[int, float]
    _refused_cap: int
    _table: NeighborTable | None
    _left: tuple[int, int, float] | None
    _exclude_window: float
    _token: int
    join_timeout: float
    node: Any
    arq: Any
    role: str
    parent: int | None
    w_b: int
    cluster: int
    accept: bool
    _link_t: float
    _bma_t: float
    _linked_at: float
    _early: list[Message]

    if TYPE_CHECKING:  # Balanced's
        def _from_parent(self, msg: Message) -> bool: ...
        def _on_bm(self, msg: Message) -> None: ...

    def _try_join(self, now: float, neighbors: Mapping[int, Beacon]) -> None:
        """Algorithm 2: ask the nearest accepting neighbour to be our parent."""
        if self._pending is not None:
            target, _, deadline = self._pending
            if now < deadline:
                return
            self._refused[target] = now
            self._pending = None
        table = self._table  # N is its view: it may know that no entry accepts, without a walk
        if table is not None:
            if len(self._refused) > self._refused_cap:
                self._forget_refusals(table, neighbors, now)
            if table.none_accepts(neighbors, now):
                return
        left = self._left
        best: tuple[float, int] | None = None
        x = None  # the own position, read at the first candidate (none: not read at all)
        # over the beacons, not the items: N's keys are the senders' ids (b.id), and a
        # loop over values() costs about 40 % of one over items() (no pair per entry)
        for b in neighbors.values():
            if not b.accept or b.role == "UAV" or b.cluster < 0:
                continue
            j = b.id
            r = self._refused.get(j)
            if r is not None and b.heard_at <= r:
                continue
            if (left is not None and b.cluster == left[0] and b.w_b > left[1]
                    and b.heard_at <= left[2] + self._exclude_window):
                continue
            if x is None:
                x = self.node.position
            d = norm3(b.pos - x)
            if best is None or (d, j) < best:
                best = (d, j)
        if best is None:
            return
        self._token += 1
        j = best[1]
        self._pending = (j, self._token, now + self.join_timeout)
        self.node.send(j, "JOIN_REQ", token=self._token, t=now)

    def _forget_refusals(self, table: NeighborTable, neighbors: Mapping[int, Beacon],
                         now: float) -> None:
        """Drop the refusals older than the table's timeout, if N is its view (docs/developer.md).

        Every beacon of the view at ``now`` and later was heard at ``now -
        timeout`` or later (``NeighborTable.view_floor``), so an older refusal
        skips nothing again.
        """
        limit = table.view_floor(neighbors, now)
        if limit is not None:
            self._refused = kept = {j: r for j, r in self._refused.items() if not r < limit}
            self._refused_cap = max(REFUSED_CAP, 2 * len(kept))

    def _on_join_nack(self, msg: Message) -> None:
        p = self._pending
        if p is not None and p[0] == msg.src and p[1] == msg.data["token"]:
            self._refused[msg.src] = self.node.now
            self._pending = None

    def _on_join_ack(self, msg: Message) -> None:
        p, now, d = msg.src, self.node.now, msg.data
        if self.role == "DUAV" and self.parent == p:
            self._link_t = max(self._link_t, float(d["t"]))
            return
        left = self._left
        stale = (left is not None and d["cluster"] == left[0] and d["w_b"] > left[1] + 1
                 and now <= left[2] + self._exclude_window)
        if self.role != "UAV" or stale:
            self.arq.send(p, "LEAVE", t=now)  # the slot is not wanted (any more)
            return
        if self._pending is not None and self._pending[0] != p:
            # An older request was answered after we asked someone else; take
            # this slot; the other answer will be declined with a LEAVE.
            pass
        self._pending = None
        self.role = "DUAV"
        self.parent = p
        self.w_b = int(d["w_b"])
        self.cluster = int(d["cluster"])
        self.accept = bool(d["accept"])
        self._link_t = self._bma_t = float(d["t"])
        self._linked_at = now
        self.node.event("join", parent=p, w_b=self.w_b, ch=self.cluster)
        early, self._early = self._early, []
        for m in sorted((m for m in early if m.src == p), key=lambda m: float(m.data["t"])):
            if self._from_parent(m):
                self._on_bm(m)
