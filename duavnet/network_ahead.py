"""BEACONs received ahead: stored in the receivers' tables at send time, with no delivery event.

A BEACON sent under a constant latency, with no loss model, no fault
schedule and a deterministic range model, whose delivery falls strictly
before the next mobility step, reaches exactly the receivers its
delivery-time check would find with the positions and liveness of its send
time: nothing that decides the delivery changes before it is due. Such a
BEACON is classified and counted at send time and stored in its receivers'
neighbour tables as pending (one item of the network's
:class:`~duavnet.neighbors.PendingLog`, the same as
:meth:`~duavnet.neighbors.NeighborTable.expect` in each), shown from its
``heard_at`` on. :class:`AheadDelivery` is that part of the
network (a mixin of :class:`~duavnet.network.Network`); the rows it reads
live in :mod:`duavnet.ahead`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from duavnet.ahead import AheadRowsCache, AheadRowsDense, AheadRowsLarge, Rows
from duavnet.kinematics import DENSE_LIMIT
from duavnet.messages import DEFAULT_SIZE, MESSAGE_SIZES, SIGHTING_BYTES, Beacon, beacon_data
from duavnet.neighbors import NeighborTable, PendingLog

if TYPE_CHECKING:
    import simpy

    from duavnet.channels.base import Channel
    from duavnet.kinematics import Kinematics
    from duavnet.network import NetworkCounters
    from duavnet.pair_geometry import PositionRows

class AheadDelivery:
    """The network's BEACONs received ahead (a mixin of :class:`~duavnet.network.Network`).

    The attributes below are the network's (made by ``Network.__init__``).
    """

    env: simpy.Environment
    kin: Kinematics
    channel: Channel
    n: int
    alive: np.ndarray
    counters: NetworkCounters
    lazy_before: float
    _tables: list[NeighborTable | None]
    _const_delay: float | None
    _const_lat: Any
    _unblocked: bool
    _ahead: AheadRowsCache
    _ahead_dense: AheadRowsDense | None
    #: a large swarm's rows kept across steps (None until the first bulk rows)
    _ahead_large: AheadRowsLarge | None
    #: the kinematics' position rows of this step, and their bytes (a large swarm's only)
    _raws_of: PositionRows | None
    _raws: list[bytes] | list[None] | None
    #: the receptions stored ahead (None until the first), and the attach count its tables are of
    _log: PendingLog | None
    _log_attach: int
    _attach_count: int
    _reach_a: np.ndarray | None
    #: receive ahead, right after a mobility step, the BEACONs whose delivery event
    #: crosses it (:meth:`receive_crossing`); False: every one by its event (reference)
    cross_ahead: bool = True
    _crossing: list[list[Any]]
    _cross_distinct: int
    broadcast: Callable[[int, str, dict[str, Any]], None]
    _broadcast_events: Callable[[int, str, dict[str, Any], float, int], None]
    _beacon_events: Callable[[Beacon, bool, float, int], None]
    _distance_rows: Callable[[], Any]
    _receivers: Callable[[str, int, np.ndarray | None, list[int], np.ndarray | None], list[int]]

    def broadcast_beacon(self, src: int, pos: np.ndarray, w_k: int, role: str, cluster: int,
                         w_b: int, accept: bool, sight: Any, relay: bool) -> None:
        """``broadcast(src, "BEACON", payload)`` of a node's BEACON, given field by field.

        The payload is the one :meth:`duavnet.node.Node.beacon_payload` makes
        (the protocol's ``beacon_fields()``, then ``pos``, then ``sight`` if
        ``relay``). When it is received ahead it becomes the one
        :class:`~duavnet.messages.Beacon` every receiver's table keeps, built
        at once from the fields: no payload dict, no Message. Otherwise the
        dict is made and sent by delivery events, as :meth:`broadcast` sends
        it. Counted, dropped and stored as :meth:`broadcast` would
        (``tests/test_beacon_fast_paths.py``). In a large swarm the Beacon
        also carries ``pos``'s bytes (``raw``) when ``pos`` is the kinematics'
        row of this step, for the flock step's stacking.
        """
        if not self.alive[src]:
            return
        now = self.env._now
        size = MESSAGE_SIZES.get("BEACON", DEFAULT_SIZE)
        if sight is not None:  # relaying an mUAV sighting
            size += SIGHTING_BYTES
        c = self.counters
        c.sent["BEACON"] += 1
        c.bytes_sent["BEACON"] += size
        got = self._ahead_receivers(src, now)
        rows = self.kin._pos_rows  # a large swarm's Beacon carries its position's bytes (raw)
        if rows is not self._raws_of:  # the first BEACON of a step: its rows' bytes, once
            self._raws_of = rows
            self._raws = rows.raws() if rows is not None and self.kin.m > DENSE_LIMIT else None
        raws = self._raws
        raw = raws[src] if raws is not None and rows.rows[src] is pos else None  # type: ignore[union-attr]
        if got is None:  # by delivery events, as broadcast() sends it
            lat = self.channel.latency
            if lat.constant and self.channel.loss.never and self._const_lat is lat:
                self._beacon_events(Beacon(src, pos, w_k, role, cluster, w_b, accept,
                                           now + self._const_delay, sight, raw), relay, now,
                                    size)
            else:
                self._broadcast_events(src, "BEACON", beacon_data(w_k, role, cluster, w_b,
                                                                  accept, pos, sight, relay),
                                       now, size)
            return
        tabs, oor = got
        if oor:
            c.dropped[("BEACON", "out_of_range")] += oor
        if tabs:
            c.delivered["BEACON"] += len(tabs)
            log = self._log if self._log_attach == self._attach_count else self._linked_log()
            log.add(tabs, Beacon(src, pos, w_k, role, cluster, w_b, accept,
                                 now + self._const_delay, sight, raw))

    def _receive_ahead(self, src: int, data: dict[str, Any], sent_at: float) -> bool:
        """Deliver a BEACON now as of its delivery time, with no event; False if it can't be.

        The BEACON is the one ``src`` sends at ``sent_at`` with payload
        ``data``; False unless :meth:`_ahead_receivers` allows it. The
        receivers are then those :meth:`_deliver_many` would reach at delivery
        time (:meth:`_ahead_receivers`), counted the same, and the BEACON is stored
        ahead in their tables, which show it from its ``heard_at`` on. A
        receiver that dies meanwhile has it dropped as ``dead``
        (:meth:`cancel_receptions`).
        """
        got = self._ahead_receivers(src, sent_at)
        if got is None:
            return False
        tabs, oor = got
        c = self.counters
        if oor:
            c.dropped[("BEACON", "out_of_range")] += oor
        if tabs:
            c.delivered["BEACON"] += len(tabs)
            d = data  # == Beacon.received(msg, heard_at), without the Message
            self._linked_log().add(tabs, Beacon(src, d["pos"], d["w_k"], d["role"], d["cluster"],
                                                d["w_b"], d["accept"],
                                                sent_at + self._const_delay, d.get("sight")))
        return True

    def _linked_log(self) -> PendingLog:
        """The network's :class:`~duavnet.neighbors.PendingLog`, every attached table fed by it.

        Made at the first reception stored ahead; the tables are linked again
        after each attach (a table attached later, or replaced).
        """
        log = self._log
        if log is None:
            log = self._log = PendingLog()
        if self._log_attach != self._attach_count:
            for tab in self._tables:
                if tab is not None and tab._log is not log:
                    log.feed(tab)
            self._log_attach = self._attach_count
        return log

    def _ahead_receivers(self, src: int, now: float) -> tuple[list[NeighborTable], int] | None:
        """The tables a BEACON of ``src`` sent at ``now`` reaches ahead, and its out-of-range count.

        None if it cannot be received ahead. It can under a constant latency
        whose delay is known (:meth:`_constant_delay` was asked for this
        model), no loss, a delivery strictly before :attr:`lazy_before` (no
        mobility step, so the same positions), no fault schedule, a
        deterministic range model (a random one draws at delivery time) and
        a table for every receiver. The receivers are row ``src`` of
        :meth:`_ahead_rows`, or in a large swarm before bulk rows
        :meth:`_ahead_receivers_one`.
        """
        channel = self.channel
        lat = channel.latency
        rng_model = channel.range
        if not (lat.constant and channel.loss.never and self._const_lat is lat
                and now + self._const_delay < self.lazy_before and self._unblocked
                and getattr(rng_model, "deterministic", False)):
            return None
        rows = self._ahead.now(self.kin.version, self.kin.alive_version, rng_model,
                               self._attach_count)  # the rows of this step, once made
        if rows is False:
            rows = self._ahead_rows()
        if rows is None:
            return self._ahead_receivers_one(src)
        tabs = rows[0][src]
        if tabs is None:
            return None
        return tabs, rows[1][src]

    def _ahead_receivers_one(self, src: int) -> tuple[list[NeighborTable], int] | None:
        """``src``'s receivers as ``_deliver_many`` finds them (no rows yet)."""
        rng_model = self.channel.range
        ids = self.kin.within_ids(src, rng_model.max_range, self.n)
        tables = self._tables
        tabs = [tables[j] for j in ids]
        if None in tabs:
            return None
        oor = 0
        if ids:
            keep = rng_model.received(self.kin.distances_from(src, ids)).tolist()
            if not all(keep):
                oor = len(keep) - sum(keep)
                tabs = [t for t, k in zip(tabs, keep, strict=True) if k]
        return tabs, oor  # type: ignore[return-value]

    def _ahead_rows(self) -> Rows | None:
        """Per sender: the tables a BEACON reaches, and how many candidates are out of range.

        Row ``s`` is what a BEACON of ``s`` sent now meets at delivery with the
        same positions and liveness: the candidates of the send
        (:meth:`~duavnet.kinematics.Kinematics.within_ids`: live dUAVs other
        than ``s`` within ``max_range`` by the kinematics' distances) that the
        delivery-time check of :meth:`_deliver_many` (the reach of
        :meth:`_distance_rows`) keeps, in id order, as their tables; the others
        are ``out_of_range`` drops; none is dead (the candidates are live). A
        row is None if a receiver has no table. None for a random range model,
        and in a large swarm until the kinematics answers in bulk (then each
        BEACON is handled on its own). Cached per positions, liveness, range
        model and attached tables (:class:`~duavnet.ahead.AheadRowsCache`).
        """
        kin = self.kin
        rng_model = self.channel.range
        cache = self._ahead
        large = kin.m > DENSE_LIMIT
        if large:  # the kinematics' bulk ball rows, once it answers in bulk
            key = kin._ball_rows(rng_model.max_range, self.n)
            if key is None:
                return None
        else:
            key = kin._dense
            if key is None:
                key = kin._dense_d()
        alive_key = kin.alive_version
        out = cache.get(key, alive_key, rng_model, self._attach_count)
        if out is False:
            if large:
                got = np.asarray(rng_model.received(key[2]), dtype=bool)
                big = self._ahead_large
                if big is None or big.attach_count != self._attach_count:
                    big = self._ahead_large = AheadRowsLarge(self._tables, self._attach_count)
                out = big.rows(key, self.alive, got, self.n)  # == large_rows(...)
            else:
                out = self._ahead_rows_dense(key, alive_key)
            cache.put(key, alive_key, rng_model, self._attach_count, out, kin.version)
        return out

    def _ahead_rows_dense(self, dm: np.ndarray, alive_key: int) -> Rows | None:
        """:meth:`_ahead_rows` of a small swarm, from the dense distance matrix ``dm``.

        ``alive_key`` is the kinematics' ``alive_version``.

        Each sender's row is rebuilt only if its receivers or out-of-range
        candidates differ from those of the rows before (:class:`AheadRowsDense`).
        """
        kin = self.kin
        rng_model = self.channel.range
        rows = self._distance_rows()
        if rows is None or self._reach_a is None:
            return None
        n = self.n
        prev = self._ahead_dense
        if prev is None or prev.attach_count != self._attach_count:
            prev = self._ahead_dense = AheadRowsDense(self._tables, self._attach_count, n)
        cand = dm[:n] <= rng_model.max_range  # == within_ids' mask, rows of the dUAVs
        cand &= prev.live_others(kin._others(n)[:n], self.alive, alive_key)
        ok = self._reach_a[:n] & cand
        code = cand.view(np.uint8) + ok.view(np.uint8)  # 0 no candidate, 1 out of range, 2 ok
        return prev.update(code)

    def _candidates_ahead(self, src: int) -> list[int] | None:
        """``kin.within_ids(src, range.max_range, n)`` from the step's ahead rows, if they are made.

        A small swarm's :meth:`_ahead_rows` keep every sender's candidates (the
        mask of :meth:`~duavnet.kinematics.Kinematics.within_ids`) for the
        positions, liveness, range model and tables they belong to; None if the
        rows stored are not those of now (then ask the kinematics).
        """
        dense = self._ahead_dense
        key = self.kin._dense
        if dense is None or key is None:
            return None
        rows = self._ahead.get(key, self.kin.alive_version, self.channel.range, self._attach_count)
        if rows is not dense.out:  # not made now, or not by the dense rows (None, large swarm)
            return None
        return dense.candidates(src)

    def receive_crossing(self) -> None:
        """Receive ahead the BEACONs sent before this mobility step and due before the next.

        Called by the simulation right after a step (and after its end test).
        Each is a large swarm's BEACON whose delivery event
        (:meth:`_deliver_beacon`, kept in :attr:`_crossing` by
        :meth:`_beacon_events`) falls strictly after now and strictly before
        :attr:`lazy_before`: the positions it meets are those of now, and a
        receiver dying meanwhile is a ``dead`` drop (:meth:`cancel_receptions`).
        Under the conditions of :meth:`_ahead_receivers`, its candidates are
        classified now as the event's :meth:`_receivers` would (``dead``, else
        ``out_of_range`` at ``distance3`` against the range threshold), counted,
        and stored in the log; the event then does nothing. The step's rows
        (:meth:`_ahead_rows`) tell who is alive and in range; when a sender's row
        is not its candidates, :meth:`_receivers` decides them, as the event would.

        One reason: in a late large swarm about one BEACON in sixteen crosses a
        step, and its event costs some 4.7k bytecodes (a ``distance3`` per
        candidate) against some 600 received ahead.
        """
        todo = self._crossing
        if not todo:
            return
        self._crossing = []
        reach = self._crossing_rows()
        if reach is None:
            return
        now = self.env._now
        before = self.lazy_before
        tables = self._tables
        c = self.counters
        log = None
        for arg in todo:
            beacon, ids = arg[0], arg[1]
            if not now < beacon.heard_at < before:
                continue
            tabs = [tables[j] for j in ids]
            row = reach[beacon.id]
            if row is None or None in tabs:
                continue
            if row == tabs:  # (the usual case) the same receivers, all alive and in range
                got = tabs
            else:  # decided and its drops counted as the event's _receivers does, now
                got = [tables[j] for j in self._receivers("BEACON", beacon.id, None, ids, None)]
            if got:
                c.delivered["BEACON"] += len(got)
                if log is None:
                    log = self._linked_log()
                log.add(got, beacon)
            arg[1] = None  # its event does nothing

    def _crossing_rows(self) -> list[list[NeighborTable] | None] | None:
        """The step's reach rows, if BEACONs may be received ahead now.

        Under :meth:`_ahead_receivers`' conditions but the delivery time (no
        loss, the constant latency, no fault schedule, a deterministic range
        model with a threshold), the rows made (:meth:`_ahead_rows`), and no
        table shared by two dUAVs; else None.
        """
        channel = self.channel
        rng_model = channel.range
        if not (self._unblocked and channel.loss.never and channel.latency is self._const_lat
                and getattr(rng_model, "deterministic", False)):
            return None
        if rng_model.threshold is None:
            return None
        rows = self._ahead_rows()
        if rows is None or not self._tables_distinct():
            return None
        return rows[0]

    def _tables_distinct(self) -> bool:
        """Whether no two dUAVs share a table (once per attach count), so a table tells its id."""
        if self._cross_distinct != self._attach_count:
            tabs = [id(t) for t in self._tables if t is not None]
            if len(set(tabs)) != len(tabs):
                return False
            self._cross_distinct = self._attach_count
        return True

    def cancel_receptions(self, node_id: int) -> None:
        """A node died: its receptions stored ahead and not yet due count as dropped ``dead``."""
        table = self._tables[node_id]
        if table is not None:
            n = table.cancel_pending(self.env._now)
            if n:
                self.counters.delivered["BEACON"] -= n
                self.counters.dropped[("BEACON", "dead")] += n

