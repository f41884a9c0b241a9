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
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np
import simpy
from simpy.core import NORMAL

from duavnet.ahead import AheadRowsCache, AheadRowsDense
from duavnet.counters import DROP_CAUSES, NetworkCounters, Tally
from duavnet.kinematics import DENSE_LIMIT
from duavnet.messages import (
    BROADCAST,
    DEFAULT_SIZE,
    MESSAGE_SIZES,
    SIGHTING_BYTES,
    Beacon,
    Message,
    beacon_data,
)
from duavnet.neighbors import NeighborTable, hear_all
from duavnet.network_ahead import AheadDelivery
from duavnet.vec3 import distance3

if TYPE_CHECKING:
    from duavnet.channels.base import Channel
    from duavnet.kinematics import Kinematics

#: Relative margin around a range threshold within which a reception's
#: distance is recomputed exactly (the cached and exact floats differ by ulps).
THRESHOLD_MARGIN = 1e-9

_any = np.logical_or.reduce

__all__ = ["DROP_CAUSES", "Blocker", "Network", "NetworkCounters", "Tally"]

class Blocker:
    """Interface of the fault schedule as the network sees it."""

    def blocked(self, src: int, dst: int, t: float, src_pos: np.ndarray,
                dst_pos: np.ndarray) -> str | None:
        """Return ``"cut"`` or ``"jammed"`` if the fault schedule drops this reception."""
        return None


class Network(AheadDelivery):
    """Unicast and broadcast between the dUAVs ``0..n_nodes-1``.

    Args:
        env: The SimPy environment.
        kin: Kinematics (positions and liveness).
        channel: Range, latency and loss models.
        n_nodes: Number of network nodes (the dUAVs).
        blocker: Fault schedule hook (link cuts, jamming).
    """

    # the most read in slots: the rest (<= 29; the __dict__ is the mixin's) keep
    # CPython's shared keys
    __slots__ = ("env", "kin", "alive", "handlers", "_tables", "counters", "_later",
                 "_attach_count", "_log", "_log_attach", "_ahead", "lazy_before", "_lane_w",
                 "_crossing", "_cross_distinct")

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
            def later(delay: float, fn: Callable[[Any], None], arg: Any = None) -> None:
                env.timeout(delay).callbacks.append(fn if arg is None else lambda _e: fn(arg))
        #: ``later(delay, fn[, arg])``: call ``fn(arg)`` (or ``fn(event)``) after ``delay``.
        self._later = later
        self._const_delay: float | None = None
        self._const_lat: Any = None  # the latency model _const_delay belongs to
        #: The environment's lane delay once it is _const_delay (env.call_in_lane), else NaN.
        self._lane_delay = math.nan
        # per-position cache of the delivery-time distances (small swarms only)
        self._dist_key: np.ndarray | None = None  # the kinematics' dense matrix they belong to
        self._dist: np.ndarray | None = None
        self._dist_range: Any = None  # the range model _reach_a belongs to
        #: BEACONs due strictly before this time may be received ahead, with no
        #: delivery event (:meth:`_receive_ahead`); the simulation sets it to its
        #: next mobility step. -inf: never.
        self.lazy_before = -math.inf
        self._ahead = AheadRowsCache()
        self._ahead_dense: AheadRowsDense | None = None
        self._attach_count = 0  # bumped by attach(): the tables may have changed
        self._reach_a: np.ndarray | None = None
        self._thr: float | None = None
        self._thr_model: Any = None  # the range model _thr belongs to
        self._thr_lo = self._thr_hi = math.nan  # _thr less and plus THRESHOLD_MARGIN
        # AheadDelivery's rows, their bytes and its log (None until the first use), made
        # here so that the instance keys are complete before the first message
        self._raws_of = self._raws = None
        self._lane_w: Any = None  # the lane's writer, once the lane is the latency's
        self._ahead_large = None
        self._log, self._log_attach = None, -1
        #: a large swarm's BEACON delivery events that cross the next mobility step
        #: (AheadDelivery.receive_crossing), and the attach count whose tables are distinct
        self._crossing: list[list[Any]] = []
        self._cross_distinct = -1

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
            use_lane = getattr(self.env, "use_lane", None)
            if use_lane is not None:  # the deliveries after it: a FIFO, not the heap
                use_lane(self._const_delay)
                if self.env.lane_delay == self._const_delay:
                    self._lane_delay = self._const_delay
                    self._lane_w = self.env.lane_writer()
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
        if delay == self._lane_delay:  # == env.call_in_lane(fn, msg), its entry made here
            put, ids = self._lane_w
            put((now + delay, NORMAL, next(ids), self._arrive_lost if lost else self._deliver, msg))
        else:
            self._later(delay, self._arrive_lost if lost else self._deliver, msg)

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
        if kind == "BEACON" and self._receive_ahead(src, data, now):
            return  # no Message: the receivers' tables got its Beacon
        self._broadcast_events(src, kind, data, now, size)

    def _broadcast_events(self, src: int, kind: str, data: dict[str, Any], now: float,
                          size: int) -> None:
        """The delivery events of :meth:`broadcast` (sent at ``now``, counted already)."""
        channel = self.channel
        lat = channel.latency
        loss = channel.loss
        msg = Message(kind, src, BROADCAST, data, now, size)
        if lat.constant and loss.never and self._const_lat is lat:
            ids = self._candidates(src)
            if ids:
                deliver = self._deliver_many
                self._later(self._const_delay, lambda _e: deliver(msg, None, ids, None))
            return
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

    def _candidates(self, src: int) -> list[int]:
        """The candidate receivers of a broadcast of ``src`` now (live dUAVs within range)."""
        ids = self._candidates_ahead(src)
        if ids is None:
            ids = self.kin.within_ids(src, self.channel.range.max_range, self.n)
        return ids

    def _beacon_events(self, beacon: Beacon, relay: bool, now: float, size: int) -> None:
        """:meth:`_broadcast_events` of a BEACON under a constant, known latency and no loss.

        The BEACON is given as the :class:`~duavnet.messages.Beacon` its
        receivers' tables keep (``heard_at`` its delivery time, ``now`` plus
        the latency, the float the delivery event's time is): the one event
        carries it to :meth:`_deliver_beacon`, with no payload dict and no
        Message unless a receiver has no table. ``relay``: the payload has a
        ``sight`` field.
        """
        ids = self._candidates(beacon.id)
        if ids:
            arg = [beacon, ids, relay, now, size]
            if (now + self._const_delay >= self.lazy_before and self.kin.m > DENSE_LIMIT
                    and self.cross_ahead):  # it may be received ahead after the step
                self._crossing.append(arg)
            self._later(self._const_delay, self._deliver_beacon, arg)

    def _deliver_beacon(self, arg: list[Any]) -> None:
        """:meth:`_deliver_many` of the BEACON of :meth:`_beacon_events` to its candidates.

        The receivers are classified and counted as :meth:`_deliver_many`
        does (:meth:`_receivers`); when each has a table they all store the
        one Beacon, else (and under a fault schedule) the Message is made and
        delivered as :meth:`_deliver_many` delivers it. ``arg`` is ``[beacon,
        ids, relay, sent_at, size]``; ``ids`` is None if the BEACON was received
        ahead after a mobility step (:meth:`receive_crossing`): then nothing.
        """
        beacon, ids, relay, sent_at, size = arg
        if ids is None:
            return
        if self._unblocked:
            ok = self._receivers("BEACON", beacon.id, None, ids, None)
            if not ok:
                return
            tables = self._tables
            todo = [tables[j] for j in ok]
            if None not in todo:  # == _hand_out(msg, ok), without the Message
                self.counters.delivered["BEACON"] += len(ok)
                hear_all(todo, beacon)
                return
        b = beacon
        msg = Message("BEACON", b.id, BROADCAST, beacon_data(b.w_k, b.role, b.cluster, b.w_b,
                      b.accept, b.pos, b.sight, relay), sent_at, size)
        if self._unblocked:
            self._hand_out(msg, ok)
        else:
            self._deliver_many(msg, None, ids, None)

    # ------------------------------------------------------------------ delivery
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
            self._dist_key = key
            self._dist_range = rng_model
        return self._dist, self._reach_a

    def _cause(self, msg: Message, dst: int, lost: bool) -> str | None:
        """Why the reception of unicast ``msg`` by ``dst`` fails now, or None if it succeeds."""
        if not self.alive[dst]:
            return "dead"
        kin = self.kin
        src = msg.src
        if not self._unblocked:
            pos = kin.pos
            block = self.blocker.blocked(src, dst, self.env.now, pos[src], pos[dst])
            if block is not None:
                return block
        range_model = self.channel.range
        if range_model is not self._thr_model:
            self._set_threshold(range_model)
        thr = self._thr
        if thr is None:
            # distance3: norm3 of the difference, the plain-order sum, not BLAS (duavnet.vec3)
            pos = kin.position_lists()
            reached = range_model.received_one(distance3(pos[dst], pos[src]))
        elif kin.m > DENSE_LIMIT:  # == _within_threshold(None, ...): no cached distances
            pos = kin.position_lists()
            reached = distance3(pos[dst], pos[src]) <= thr
        else:
            dm = kin._dense
            if dm is not None and dm is self._dist_key and self._dist_range is range_model:
                # == _within_threshold(self._dist, ...), with the margins computed once
                ds = self._dist.item(src, dst)
                if ds <= self._thr_lo:
                    reached = True
                elif ds > self._thr_hi:
                    reached = False
                else:
                    pos = kin.position_lists()
                    reached = distance3(pos[dst], pos[src]) <= thr
            else:
                rows = self._distance_rows()
                reached = self._within_threshold(None if rows is None else rows[0], src, dst,
                                                 thr)
        if not reached:
            return "out_of_range"
        if lost:
            return "lost"
        return None

    def _set_threshold(self, range_model: Any) -> None:
        """Take the threshold of ``range_model`` (None for a random one) and its margins."""
        thr = self._thr = range_model.threshold
        self._thr_model = range_model
        if thr is not None:
            self._thr_lo = thr * (1.0 - THRESHOLD_MARGIN)
            self._thr_hi = thr * (1.0 + THRESHOLD_MARGIN)

    def _within_threshold(self, dist: np.ndarray | None, src: int, dst: int,
                          thr: float) -> bool:
        """Whether ``dst`` is within the range threshold ``thr`` (u) of ``src`` now.

        The cached distance (``dist``, summed in axis order) and the exact one
        (numpy's dot in :func:`~duavnet.vec3.norm3`) differ by a few ulps at
        most, so away from the threshold the cached one decides, and near it
        the exact one does; without a cache the exact one decides.
        """
        if dist is not None:
            ds = dist.item(src, dst)
            if ds <= thr * (1.0 - THRESHOLD_MARGIN):
                return True
            if ds > thr * (1.0 + THRESHOLD_MARGIN):
                return False
        pos = self.kin.position_lists()  # == norm3(pos[dst] - pos[src]), without arrays
        return distance3(pos[dst], pos[src]) <= thr

    def _deliver(self, msg: Message, dst: int = -1, lost: bool = False) -> None:
        """``msg`` comes up at ``dst`` (-1: ``msg.dst``, a unicast the loss draw kept).

        Counted and handed to ``dst``'s handler, or counted as dropped
        (:meth:`_cause`); ``lost``: the loss draw lost it. The plain reference
        path asks :meth:`_cause` for every unicast (``tests/test_delivery_paths.py``).
        """
        if dst < 0:
            dst = msg.dst
        # == _cause(...) is None where it is sure without the call: a kept, unblocked
        # unicast to a live dUAV well inside a deterministic threshold of the cached
        # delivery-time distances (the first branch that _cause's dense case takes)
        dm = self.kin._dense
        if (not lost and self._unblocked and dm is not None
                and dm is self._dist_key
                and self._dist_range is self._thr_model is self.channel.range
                and self._thr is not None and self.alive[dst]
                and self._dist.item(msg.src, dst) <= self._thr_lo):
            cause = None
        else:
            cause = self._cause(msg, dst, lost)
        if cause is not None:
            self.counters.dropped[(msg.kind, cause)] += 1
            return
        self.counters.delivered[msg.kind] += 1
        handler = self.handlers[dst]
        if handler is not None:
            handler(msg)

    def _arrive_lost(self, msg: Message) -> None:
        """A unicast the loss draw lost comes up: ``_deliver(msg, msg.dst, True)``."""
        self._deliver(msg, msg.dst, True)

    def _reach_row(self, src: int) -> list[bool] | None:
        """Row ``src`` of :meth:`_distance_rows`' reach matrix as a list, or None."""
        rows = self._distance_rows()
        if rows is None or self._reach_a is None:
            return None
        return self._reach_a[src].tolist()

    def _deliver_many(self, msg: Message, idx: np.ndarray | None, ids: list[int],
                      lost: np.ndarray | None) -> None:
        """Deliver broadcast ``msg`` to its candidates ``ids`` (``idx`` as an array, if made).

        No blocker: the outcome of every receiver is known before any handler
        runs, so they are classified first, counting the drops in receiver
        order (:meth:`_receivers`), then the handlers of the receivers that
        get the message run.
        """
        if not self._unblocked:
            if idx is None:
                idx = np.array(ids, dtype=np.int64)
            in_range = self._in_range(msg.src, idx, ids, self._reach_row(msg.src))
            if lost is None:
                lost = np.zeros(len(idx), dtype=bool)
            self._deliver_many_blocked(msg, idx, lost, self.alive[idx], in_range)
            return
        ok = self._receivers(msg.kind, msg.src, idx, ids, lost)
        if ok:
            self._hand_out(msg, ok)

    def _receivers(self, kind: str, src: int, idx: np.ndarray | None, ids: list[int],
                   lost: np.ndarray | None) -> list[int]:
        """The candidates ``ids`` of a broadcast of ``src`` that get it now; the others counted.

        No fault schedule. ``idx`` is ``ids`` as an array, if made; ``lost``
        the loss draws by position in ``ids``, or None.
        """
        row = self._reach_row(src)
        if row is not None:  # small swarm: liveness and reach by id
            alive_l = self.alive.tolist()
            if lost is None:
                ok = [j for j in ids if alive_l[j] and row[j]]
                if len(ok) < len(ids):
                    ok = self._classify(kind, ids, alive_l, row, None, True)
                return ok
            return self._classify(kind, ids, alive_l, row, lost.tolist(), True)
        in_range = self._in_range(src, idx, ids, None)
        alive_b = self.alive.tobytes()  # liveness by id (1 alive, 0 dead)
        # liveness and reach of the receivers only, by position in ids
        return self._classify(kind, ids, [alive_b[j] for j in ids], in_range,
                              None if lost is None else lost.tolist(), False)

    def _in_range(self, src: int, idx: np.ndarray | None, ids: list[int],
                  row: list[bool] | None) -> list[bool]:
        """Whether each candidate ``ids`` (``idx`` as an array, if made) is in range of ``src`` now.

        ``row``: :meth:`_reach_row` of ``src``. A large swarm under a range
        threshold checks each candidate in floats, as a unicast's
        :meth:`_cause` does (``_within_threshold(None, src, j, thr)``: the
        float :meth:`~duavnet.kinematics.Kinematics.distances_from` computes);
        a random range model draws for all of them at once.
        """
        if row is not None:
            return [row[j] for j in ids]
        rows = self._distance_rows()
        range_model = self.channel.range
        if rows is None:
            if range_model is not self._thr_model:
                self._set_threshold(range_model)
            thr = self._thr
            if thr is not None:
                pos = self.kin.position_lists()
                p = pos[src]
                return [distance3(pos[j], p) <= thr for j in ids]
        if idx is None:
            idx = np.array(ids, dtype=np.int64)
        d = self.kin.distances_from(src, idx) if rows is None else rows[0][src].take(idx)
        return range_model.received(d).tolist()

    def _classify(self, kind: str, ids: list[int], alive: list[bool], in_range: list[bool],
                  lost: list[bool] | None, by_id: bool) -> list[int]:
        """The receivers among ``ids`` that get the message; the others counted as drops.

        Checked in receiver order: ``dead``, then ``out_of_range``, then ``lost``.
        ``alive`` and ``in_range`` are indexed by receiver id if ``by_id``, else
        by position in ``ids``; ``lost`` by position.
        """
        ok = []
        dropped = self.counters.dropped
        for k, dst in enumerate(ids):
            x = dst if by_id else k
            if not alive[x]:
                cause = "dead"
            elif not in_range[x]:
                cause = "out_of_range"
            elif lost is not None and lost[k]:
                cause = "lost"
            else:
                ok.append(dst)
                continue
            dropped[(kind, cause)] += 1
        return ok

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
                              alive: np.ndarray, in_range: list[bool]) -> None:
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


_BROADCAST = Network.broadcast


def broadcast_unwrapped(net: Network) -> bool:
    """Whether ``net.broadcast`` is :meth:`Network.broadcast` itself, wrapped by nobody.

    A node's BEACON may then go by :meth:`Network.broadcast_beacon`; a wrapper
    (a test's spy, a tool's log, on the instance or the class) sees every
    BEACON, so with one the node calls ``broadcast``.
    """
    return getattr(net.broadcast, "__func__", None) is _BROADCAST
