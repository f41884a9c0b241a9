"""The network: every message is a timed SimPy event through the channel (SPEC 4).

A transmission is decided at send time (candidate receivers within the range
model's ``max_range``, the loss draw per directed link, the latency) and
checked again at delivery time (receiver alive, not cut or jammed, within range
at the delivery-time positions). One SimPy event is scheduled per unicast; a
broadcast under a constant-latency model is delivered to all its receivers by a
single event. Every transmission is counted by kind, and every intended
reception that fails is counted by kind and cause.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np
import simpy

from duavnet.kinematics import DENSE_LIMIT
from duavnet.messages import (
    BROADCAST,
    DEFAULT_SIZE,
    MESSAGE_SIZES,
    SIGHTING_BYTES,
    Beacon,
    Message,
)
from duavnet.neighbors import NeighborTable, expect_all, hear_all
from duavnet.vec3 import norm3

if TYPE_CHECKING:
    from duavnet.channels.base import Channel
    from duavnet.kinematics import Kinematics

#: Relative margin around a range threshold within which a reception's
#: distance is recomputed exactly (the cached and exact floats differ by ulps).
THRESHOLD_MARGIN = 1e-9

_any = np.logical_or.reduce

#: Drop causes, in the order they are checked at delivery.
DROP_CAUSES = ("dead", "cut", "jammed", "out_of_range", "lost")


class Blocker:
    """Interface of the fault schedule as the network sees it."""

    def blocked(self, src: int, dst: int, t: float, src_pos: np.ndarray,
                dst_pos: np.ndarray) -> str | None:
        """Return ``"cut"`` or ``"jammed"`` if the fault schedule drops this reception."""
        return None


class NetworkCounters:
    """Message counters of one run.

    Attributes:
        sent: Transmissions by kind (a broadcast counts once).
        bytes_sent: Bytes transmitted by kind.
        delivered: Successful receptions by kind.
        dropped: Failed intended receptions by ``(kind, cause)``.
    """

    def __init__(self) -> None:
        self.sent: Counter[str] = Counter()
        self.bytes_sent: Counter[str] = Counter()
        self.delivered: Counter[str] = Counter()
        self.dropped: Counter[tuple[str, str]] = Counter()

    def dropped_by_cause(self) -> Counter[str]:
        """Drops summed over kinds."""
        out: Counter[str] = Counter()
        for (_, cause), n in self.dropped.items():
            out[cause] += n
        return out


class AheadRowsDense:
    """Per sender of a small swarm: the neighbour tables its BEACON reaches, kept across steps.

    One reason: positions change at every step, but who reaches whom rarely
    does; a sender's row (:meth:`Network._ahead_rows`) is rebuilt only when its
    row of the reception code changed. The code ``[s, j]`` is 0 (``j`` no
    candidate of ``s``), 1 (a candidate out of range at delivery) or 2 (a
    receiver). Valid for one set of attached tables.

    Args:
        tables: The network's neighbour tables by id (not copied: read at rebuilds).
        attach_count: The network's attach count they belong to.
        n: Number of dUAVs (senders).
    """

    __slots__ = ("tables", "attach_count", "code", "out")

    def __init__(self, tables: list[NeighborTable | None], attach_count: int, n: int) -> None:
        self.tables = tables
        self.attach_count = attach_count
        self.code: np.ndarray | None = None
        self.out: tuple[list[list[NeighborTable] | None], list[int]] = ([None] * n, [0] * n)

    def update(self, code: np.ndarray) -> tuple[list[list[NeighborTable] | None], list[int]]:
        """The rows for reception code ``code`` (shape ``(n, M)``, uint8)."""
        old = self.code
        if old is None:
            changed = range(code.shape[0])
        else:
            changed = np.flatnonzero(_any(code != old, axis=1)).tolist()
            if not changed:
                return self.out
        self.code = code
        tabs, oor = list(self.out[0]), list(self.out[1])  # a new pair: the old one may be held
        tables = self.tables
        for k in changed:
            row = code[k]
            got = [tables[j] for j in np.flatnonzero(row == 2).tolist()]
            tabs[k] = None if None in got else got
            oor[k] = int(np.count_nonzero(row == 1))
        self.out = (tabs, oor)
        return self.out


class Network:
    """Unicast and broadcast between the dUAVs ``0..n_nodes-1``.

    Args:
        env: The SimPy environment.
        kin: Kinematics (positions and liveness).
        channel: Range, latency and loss models.
        n_nodes: Number of network nodes (the dUAVs).
        blocker: Fault schedule hook (link cuts, jamming).
    """

    def __init__(
        self,
        env: simpy.Environment,
        kin: Kinematics,
        channel: Channel,
        n_nodes: int,
        blocker: Blocker | None = None,
    ) -> None:
        self.env = env
        self.kin = kin
        self.channel = channel
        self.n = n_nodes
        self.blocker = blocker or Blocker()
        self.handlers: list[Callable[[Message], None] | None] = [None] * n_nodes
        self._tables: list[NeighborTable | None] = [None] * n_nodes
        self.counters = NetworkCounters()
        self.alive = kin.alive  # shared view: index < n_nodes are dUAVs
        later = getattr(env, "call_later", None)
        if later is None:  # a plain simpy.Environment
            def later(delay: float, fn: Callable[[Any], None]) -> None:
                env.timeout(delay).callbacks.append(fn)
        self._later = later
        self._const_delay: float | None = None
        self._const_lat: Any = None  # the latency model _const_delay belongs to
        # per-position cache of the delivery-time distances (small swarms only)
        self._dist_key: np.ndarray | None = None  # the kinematics' dense matrix they belong to
        self._dist: np.ndarray | None = None
        self._reach: list[list[bool]] | None = None
        self._dist_range: Any = None  # the range model _reach belongs to
        #: BEACONs due strictly before this time may be received ahead, with no
        #: delivery event (:meth:`_receive_ahead`); the simulation sets it to its
        #: next mobility step. -inf: never.
        self.lazy_before = -math.inf
        self._ahead: Any = None  # the _ahead_rows cache and what it belongs to
        self._ahead_dense: AheadRowsDense | None = None
        self._attach_count = 0  # bumped by attach(): the tables may have changed
        self._reach_a: np.ndarray | None = None
        self._thr: float | None = None
        self._thr_model: Any = None  # the range model _thr belongs to

    @property
    def blocker(self) -> Blocker:
        """The fault schedule hook (settable)."""
        return self._blocker

    @blocker.setter
    def blocker(self, value: Blocker) -> None:
        self._blocker = value
        self._unblocked = type(value) is Blocker  # the base class never blocks

    def attach(self, node_id: int, handler: Callable[[Message], None],
               table: NeighborTable | None = None) -> None:
        """Register the receive callback of a node.

        Args:
            node_id: The node.
            handler: Called with every message the node receives.
            table: The node's neighbour table, if BEACONs go straight into it:
                each is then stored as a :class:`~duavnet.messages.Beacon`
                (payload and reception time) with
                :meth:`~duavnet.neighbors.NeighborTable.heard` instead of
                being passed to ``handler``, which must do the same.
        """
        self.handlers[node_id] = handler
        self._tables[node_id] = table
        self._attach_count += 1

    # ------------------------------------------------------------------ sending
    def _constant_delay(self, dist: np.ndarray) -> float:
        """The delay of a constant latency model (asked once per model, it never changes)."""
        lat = self.channel.latency
        if self._const_delay is None or self._const_lat is not lat:
            self._const_delay = float(lat.delay(dist[:1])[0])
            self._const_lat = lat
        return self._const_delay

    def unicast(self, src: int, dst: int, kind: str, data: dict[str, Any]) -> None:
        """Send ``kind`` from ``src`` to ``dst``; delivered after the latency, or dropped."""
        if not self.alive[src]:
            return
        now = self.env._now
        size = MESSAGE_SIZES.get(kind, DEFAULT_SIZE)
        msg = Message(kind, src, dst, data, now, size)
        c = self.counters
        c.sent[kind] += 1
        c.bytes_sent[kind] += size
        channel = self.channel
        loss = channel.loss
        lost = False if loss.never else bool(loss.lost(src, np.array([dst]), now)[0])
        lat = channel.latency
        if lat.constant and self._const_lat is lat:
            delay = self._const_delay
        else:
            d = np.array([self.kin.distance(src, dst)])
            delay = self._constant_delay(d) if lat.constant else float(lat.delay(d)[0])
        self._later(delay, lambda _e: self._deliver(msg, dst, lost))

    def broadcast(self, src: int, kind: str, data: dict[str, Any]) -> None:
        """Send ``kind`` from ``src`` to every node within range."""
        if not self.alive[src]:
            return
        now = self.env._now
        size = MESSAGE_SIZES.get(kind, DEFAULT_SIZE)
        if data.get("sight") is not None:  # a BEACON relaying an mUAV sighting
            size += SIGHTING_BYTES
        c = self.counters
        c.sent[kind] += 1
        c.bytes_sent[kind] += size
        channel = self.channel
        lat = channel.latency
        loss = channel.loss
        if lat.constant and loss.never and self._const_lat is lat:
            if (kind == "BEACON" and now + self._const_delay < self.lazy_before
                    and self._unblocked and self._receive_ahead(src, data, now)):
                return  # no Message: the receivers' tables got its Beacon
            msg = Message(kind, src, BROADCAST, data, now, size)
            ids = self.kin.within_ids(src, channel.range.max_range, self.n)
            if ids:
                deliver = self._deliver_many
                self._later(self._const_delay, lambda _e: deliver(msg, None, ids, None))
            return
        msg = Message(kind, src, BROADCAST, data, now, size)
        idx, dist = self.kin.within(src, channel.range.max_range, limit=self.n)
        if len(idx) == 0:
            return
        lost = None if loss.never else loss.lost(src, idx, now)
        if lat.constant:
            ids = idx.tolist()
            self._later(self._constant_delay(dist),
                        lambda _e: self._deliver_many(msg, idx, ids, lost))
        else:
            if lost is None:
                lost = np.zeros(len(idx), dtype=bool)
            delays = lat.delay(dist)
            for dst, lk, delay in zip(idx.tolist(), lost.tolist(), delays.tolist(), strict=True):
                self._later(delay, lambda _e, dst=dst, lk=lk: self._deliver(msg, dst, lk))

    # ------------------------------------------------------------------ delivery
    def _receive_ahead(self, src: int, data: dict[str, Any], sent_at: float) -> bool:
        """Deliver a BEACON now as of its delivery time, with no event; False if it can't be.

        The BEACON is the one ``src`` sends at ``sent_at`` with payload ``data``.

        Exact when nothing that decides the delivery can change before it is
        due: the caller checked that the constant-latency delivery falls before
        :attr:`lazy_before` (no mobility step, so the same positions) and that
        no fault schedule blocks links; here the range model must be
        deterministic and every receiver must have a neighbour table. The
        receivers are then those :meth:`_deliver_many` would reach at delivery
        time (:meth:`_ahead_rows`, or the same per BEACON in a large swarm),
        counted the same, and the BEACON is stored ahead in their tables
        (:meth:`~duavnet.neighbors.NeighborTable.expect`), which show it from
        its ``heard_at`` on. A receiver that dies meanwhile
        has it dropped as ``dead`` (:meth:`cancel_receptions`).
        """
        rng_model = self.channel.range
        if not getattr(rng_model, "deterministic", False):
            return False  # its draws belong to the delivery time
        rows = self._ahead_rows()
        if rows is not None:
            tabs = rows[0][src]
            if tabs is None:
                return False
            oor = rows[1][src]
        else:  # a large swarm before bulk rows: its receivers as _deliver_many finds them
            ids = self.kin.within_ids(src, rng_model.max_range, self.n)
            tables = self._tables
            tabs = [tables[j] for j in ids]
            if None in tabs:
                return False
            oor = 0
            if ids:
                keep = rng_model.received(self.kin.distances_from(src, ids)).tolist()
                if not all(keep):
                    oor = len(keep) - sum(keep)
                    tabs = [t for t, k in zip(tabs, keep, strict=True) if k]
        c = self.counters
        if oor:
            c.dropped[("BEACON", "out_of_range")] += oor
        if tabs:
            c.delivered["BEACON"] += len(tabs)
            d = data  # == Beacon.received(msg, heard_at), without the Message
            expect_all(tabs, Beacon(src, d["pos"], d["w_k"], d["role"], d["cluster"], d["w_b"],
                                    d["accept"], sent_at + self._const_delay, d.get("sight")))
        return True

    def _ahead_rows(self) -> tuple[list[list[NeighborTable] | None], list[int]] | None:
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
        model and attached tables.
        """
        kin = self.kin
        rng_model = self.channel.range
        large = kin.m > DENSE_LIMIT
        if large:  # the kinematics' bulk ball rows, once it answers in bulk
            key = kin._ball_rows(rng_model.max_range, self.n)
            if key is None:
                return None
        else:
            key = kin._dense_d()
        alive_key = self.alive.tobytes()
        ent = self._ahead
        if (ent is not None and ent[0] is key and ent[1] == alive_key and ent[2] is rng_model
                and ent[3] == self._attach_count):
            return ent[4]
        out = self._ahead_rows_large(key) if large else self._ahead_rows_dense(key)
        self._ahead = (key, alive_key, rng_model, self._attach_count, out)
        return out

    def _ahead_rows_dense(self, dm: np.ndarray
                          ) -> tuple[list[list[NeighborTable] | None], list[int]] | None:
        """:meth:`_ahead_rows` of a small swarm, from the dense distance matrix ``dm``.

        Each sender's row is rebuilt only if its receivers or out-of-range
        candidates differ from those of the rows before (:class:`AheadRowsDense`).
        """
        kin = self.kin
        rng_model = self.channel.range
        rows = self._distance_rows()
        if rows is None or self._reach_a is None:
            return None
        n = self.n
        cand = dm[:n] <= rng_model.max_range  # == within_ids' mask, rows of the dUAVs
        cand &= kin._others(n)[:n]
        cand &= self.alive[None, :]
        ok = self._reach_a[:n] & cand
        code = cand.view(np.uint8) + ok.view(np.uint8)  # 0 no candidate, 1 out of range, 2 ok
        prev = self._ahead_dense
        if prev is None or prev.attach_count != self._attach_count:
            prev = self._ahead_dense = AheadRowsDense(self._tables, self._attach_count, n)
        return prev.update(code)

    def _ahead_rows_large(self, ball: tuple[list[int], np.ndarray, np.ndarray]
                          ) -> tuple[list[list[NeighborTable] | None], list[int]]:
        """:meth:`_ahead_rows` of a large swarm, from the kinematics' bulk ball rows.

        The rows of :meth:`~duavnet.kinematics.Kinematics._ball_rows` are the
        candidates of :meth:`~duavnet.kinematics.Kinematics.within_ids` (before
        the liveness filter), and their distances are the floats the
        delivery-time check of :meth:`_deliver_many` computes (``pos[j] -
        pos[s]``, squared, summed in axis order).
        """
        rng_model = self.channel.range
        starts, ids, dists = ball
        n = self.n
        live = self.alive[ids]
        got = np.asarray(rng_model.received(dists), dtype=bool)
        oor_mask = live & ~got
        ok_mask = live & got
        counts = np.diff(np.asarray(starts, dtype=np.int64))
        row_of = np.repeat(np.arange(len(counts)), counts)
        oor = np.bincount(row_of[oor_mask], minlength=n)[:n].tolist()
        ok_starts = np.zeros(len(counts) + 1, dtype=np.int64)
        np.cumsum(np.bincount(row_of[ok_mask], minlength=len(counts)), out=ok_starts[1:])
        st = ok_starts.tolist()
        tables = self._tables
        flat = [tables[j] for j in ids[ok_mask].tolist()]
        tabs: list[list[NeighborTable] | None] = []
        for k in range(n):
            row = flat[st[k]:st[k + 1]]
            tabs.append(None if None in row else row)  # type: ignore[arg-type]
        return tabs, oor

    def cancel_receptions(self, node_id: int) -> None:
        """A node died: its receptions stored ahead and not yet due count as dropped ``dead``."""
        table = self._tables[node_id]
        if table is not None:
            n = table.cancel_pending(self.env._now)
            if n:
                self.counters.delivered["BEACON"] -= n
                self.counters.dropped[("BEACON", "dead")] += n

    def _distance_rows(self) -> tuple[np.ndarray, np.ndarray | None] | None:
        """Delivery-time distances between all UAVs, and who reaches whom, or None.

        Only for small swarms (:data:`~duavnet.kinematics.DENSE_LIMIT`). Entry
        ``[s, j]`` is ``sqrt(sum((pos[j] - pos[s])**2))`` summed in axis order,
        the same float as a per-message computation; the reach matrix is
        ``range.received`` of them when the range model is deterministic (else
        None). Recomputed whenever the positions changed, which the kinematics
        tells by a new dense distance matrix (it drops its own at every step
        and :meth:`~duavnet.kinematics.Kinematics.moved`).
        """
        kin = self.kin
        if kin.m > DENSE_LIMIT:
            return None
        key = kin._dense_d()
        if key is not self._dist_key or self._dist_range is not self.channel.range:
            dist = kin.geometry().axis_order()
            self._dist = dist
            rng_model = self.channel.range
            self._reach_a = (np.asarray(rng_model.received(dist), dtype=bool)
                             if getattr(rng_model, "deterministic", False) else None)
            self._reach = None  # _reach_a as lists, made by _deliver_many when needed
            self._dist_key = key
            self._dist_range = rng_model
        return self._dist, self._reach_a

    def _cause(self, msg: Message, dst: int, lost: bool) -> str | None:
        if not self.alive[dst]:
            return "dead"
        pos = self.kin.pos
        src = msg.src
        if not self._unblocked:
            block = self.blocker.blocked(src, dst, self.env.now, pos[src], pos[dst])
            if block is not None:
                return block
        range_model = self.channel.range
        if range_model is self._thr_model:
            thr = self._thr
        else:
            thr = self._thr = range_model.threshold
            self._thr_model = range_model
        rows = self._distance_rows() if thr is not None else None
        if rows is not None:
            # The cached distance is summed in axis order, the exact one below by
            # numpy's dot: they differ by a few ulps at most, so away from the
            # threshold the cached one decides, and near it the exact one does.
            ds = rows[0].item(src, dst)
            if ds <= thr * (1.0 - THRESHOLD_MARGIN):
                reached = True
            elif ds > thr * (1.0 + THRESHOLD_MARGIN):
                reached = False
            else:
                diff = pos[dst] - pos[src]
                reached = norm3(diff) <= thr
        else:
            diff = pos[dst] - pos[src]
            # norm3: the plain-order sum, not BLAS (see duavnet.vec3)
            reached = range_model.received_one(norm3(diff))
        if not reached:
            return "out_of_range"
        if lost:
            return "lost"
        return None

    def _deliver(self, msg: Message, dst: int, lost: bool) -> None:
        cause = self._cause(msg, dst, lost)
        if cause is not None:
            self.counters.dropped[(msg.kind, cause)] += 1
            return
        self.counters.delivered[msg.kind] += 1
        handler = self.handlers[dst]
        if handler is not None:
            handler(msg)

    def _deliver_many(self, msg: Message, idx: np.ndarray | None, ids: list[int],
                      lost: np.ndarray | None) -> None:
        src = msg.src
        rows = self._distance_rows()
        reach = None
        if rows is not None and self._reach_a is not None:
            reach = self._reach
            if reach is None:  # listed once per positions, when a delivery needs it
                reach = self._reach = self._reach_a.tolist()
        if reach is None or not self._unblocked:
            if idx is None:
                idx = np.array(ids, dtype=np.int64)
            if rows is None:
                d = self.kin.distances_from(src, idx)
            else:
                d = rows[0][src].take(idx)
            if reach is None:
                in_range = self.channel.range.received(d)
            else:
                row = reach[src]
                in_range = np.array([row[j] for j in ids], dtype=bool)
            if not self._unblocked:
                if lost is None:
                    lost = np.zeros(len(idx), dtype=bool)
                self._deliver_many_blocked(msg, idx, lost, self.alive[idx], in_range)
                return
            range_l = in_range.tolist()
        else:
            range_l = None
        # No blocker: the outcome of every receiver is known before any handler
        # runs, so classify them first, counting the drops in receiver order,
        # then run the handlers of the receivers that get the message.
        kind = msg.kind
        if range_l is None:  # small swarm: liveness by id
            alive_l = self.alive.tolist()
            alive_k = None
        else:  # liveness of the receivers only, by position in ids
            alive_l = None
            alive_k = self.alive[idx].tolist()
        if range_l is None and lost is None:
            row = reach[src]
            ok = [j for j in ids if alive_l[j] and row[j]]
        else:
            ok = None
        if ok is None or len(ok) < len(ids):
            lost_l = None if lost is None else lost.tolist()
            ok = []
            dropped = self.counters.dropped
            row = reach[src] if reach is not None else None
            for k, dst in enumerate(ids):
                if not (alive_l[dst] if alive_k is None else alive_k[k]):
                    cause = "dead"
                elif not (row[dst] if row is not None else range_l[k]):
                    cause = "out_of_range"
                elif lost_l is not None and lost_l[k]:
                    cause = "lost"
                else:
                    ok.append(dst)
                    continue
                dropped[(kind, cause)] += 1
        if not ok:
            return
        self._hand_out(msg, ok)

    def _hand_out(self, msg: Message, ok: list[int]) -> None:
        """Count and run the receptions of ``msg`` by ``ok`` (non-empty), in order."""
        kind = msg.kind
        self.counters.delivered[kind] += len(ok)
        handlers = self.handlers
        if kind == "BEACON":
            tables = self._tables
            todo = [tables[j] for j in ok]
            if None not in todo:  # every receiver stores it in its table
                hear_all(todo, Beacon.received(msg, self.env._now))
                return
            beacon = None
            for dst, tab in zip(ok, todo, strict=True):
                if tab is not None:
                    if beacon is None:  # built once, shared by every table
                        beacon = Beacon.received(msg, self.env._now)
                    tab.heard(beacon)
                else:
                    handler = handlers[dst]
                    if handler is not None:
                        handler(msg)
            return
        for dst in ok:
            handler = handlers[dst]
            if handler is not None:
                handler(msg)

    def _deliver_many_blocked(self, msg: Message, idx: np.ndarray, lost: np.ndarray,
                              alive: np.ndarray, in_range: np.ndarray) -> None:
        """Per-receiver delivery that asks the fault schedule about every link."""
        pos = self.kin.pos
        now = self.env.now
        c = self.counters
        kind = msg.kind
        blocker = self.blocker
        for k in range(len(idx)):
            dst = int(idx[k])
            if not alive[k]:
                c.dropped[(kind, "dead")] += 1
                continue
            block = blocker.blocked(msg.src, dst, now, pos[msg.src], pos[dst])
            if block is not None:
                c.dropped[(kind, block)] += 1
                continue
            if not in_range[k]:
                c.dropped[(kind, "out_of_range")] += 1
                continue
            if lost[k]:
                c.dropped[(kind, "lost")] += 1
                continue
            c.delivered[kind] += 1
            handler = self.handlers[dst]
            if handler is not None:
                handler(msg)
