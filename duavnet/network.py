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

from duavnet.messages import BROADCAST, Message, size_of

if TYPE_CHECKING:
    from duavnet.channels.base import Channel
    from duavnet.kinematics import Kinematics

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
        self.counters = NetworkCounters()
        self.alive = kin.alive  # shared view: index < n_nodes are dUAVs

    def attach(self, node_id: int, handler: Callable[[Message], None]) -> None:
        """Register the receive callback of a node."""
        self.handlers[node_id] = handler

    # ------------------------------------------------------------------ sending
    def unicast(self, src: int, dst: int, kind: str, data: dict[str, Any]) -> None:
        """Send ``kind`` from ``src`` to ``dst``; delivered after the latency, or dropped."""
        if not self.alive[src]:
            return
        now = self.env.now
        msg = Message(kind, src, dst, data, now, size_of(kind))
        c = self.counters
        c.sent[kind] += 1
        c.bytes_sent[kind] += msg.size
        d = np.array([self.kin.distance(src, dst)])
        lost = bool(self.channel.loss.lost(src, np.array([dst]), now)[0])
        delay = float(self.channel.latency.delay(d)[0])
        ev = self.env.timeout(delay)
        ev.callbacks.append(lambda _e: self._deliver(msg, dst, lost))

    def broadcast(self, src: int, kind: str, data: dict[str, Any]) -> None:
        """Send ``kind`` from ``src`` to every node within range."""
        if not self.alive[src]:
            return
        now = self.env.now
        msg = Message(kind, src, BROADCAST, data, now, size_of(kind))
        c = self.counters
        c.sent[kind] += 1
        c.bytes_sent[kind] += msg.size
        idx, dist = self.kin.within(src, self.channel.range.max_range, limit=self.n)
        if len(idx) == 0:
            return
        lost = self.channel.loss.lost(src, idx, now)
        lat = self.channel.latency
        if lat.constant:
            delay = float(lat.delay(dist[:1])[0])
            ev = self.env.timeout(delay)
            ev.callbacks.append(lambda _e: self._deliver_many(msg, idx, lost))
        else:
            delays = lat.delay(dist)
            for k in range(len(idx)):
                dst = int(idx[k])
                lk = bool(lost[k])
                ev = self.env.timeout(float(delays[k]))
                ev.callbacks.append(lambda _e, dst=dst, lk=lk: self._deliver(msg, dst, lk))

    # ------------------------------------------------------------------ delivery
    def _cause(self, msg: Message, dst: int, lost: bool) -> str | None:
        if not self.alive[dst]:
            return "dead"
        pos = self.kin.pos
        block = self.blocker.blocked(msg.src, dst, self.env.now, pos[msg.src], pos[dst])
        if block is not None:
            return block
        diff = pos[dst] - pos[msg.src]
        # == np.linalg.norm(diff) bit for bit (sqrt(diff.dot(diff)) for a 1-D vector)
        d = np.array([math.sqrt(float(diff.dot(diff)))])
        if not self.channel.range.received(d)[0]:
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

    def _deliver_many(self, msg: Message, idx: np.ndarray, lost: np.ndarray) -> None:
        pos = self.kin.pos
        alive = self.alive[idx]
        # d == np.linalg.norm(pos[idx] - pos[src], axis=1) bit for bit, in fewer temporaries
        diff = pos.take(idx, axis=0)
        diff -= pos[msg.src]
        diff *= diff
        d = np.add.reduce(diff, axis=1)
        np.sqrt(d, out=d)
        in_range = self.channel.range.received(d)
        if type(self.blocker) is not Blocker:
            self._deliver_many_blocked(msg, idx, lost, alive, in_range)
            return
        # No blocker: the outcome of every receiver is known before any handler
        # runs, so classify them with array operations and loop only over the
        # drops (counted in receiver order, as a per-receiver loop would) and
        # over the handlers of the receivers that get the message.
        ok = alive & in_range
        ok &= ~np.asarray(lost, dtype=bool)
        c = self.counters
        kind = msg.kind
        ok_list = ok.tolist()
        n_ok = ok_list.count(True)
        if n_ok < len(ok_list):
            alive_l = alive.tolist()
            range_l = in_range.tolist()
            dropped = c.dropped
            for k, good in enumerate(ok_list):
                if good:
                    continue
                if not alive_l[k]:
                    dropped[(kind, "dead")] += 1
                elif not range_l[k]:
                    dropped[(kind, "out_of_range")] += 1
                else:
                    dropped[(kind, "lost")] += 1
        if n_ok == 0:
            return
        c.delivered[kind] += n_ok
        handlers = self.handlers
        for dst in (idx[ok] if n_ok < len(ok_list) else idx).tolist():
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
