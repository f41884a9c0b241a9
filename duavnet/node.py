"""A dUAV as a network node: beacons, neighbour table, protocol and mission.

The node is the glue the protocols see (:class:`duavnet.protocols.base.NodeAPI`).
Its beacon process runs every ``protocol.beacon_interval`` ticks with a random
phase: it runs the protocol update, then broadcasts its BEACON.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np
from simpy.core import NORMAL

from duavnet.messages import Beacon, Message, Sighting
from duavnet.neighbors import NeighborTable
from duavnet.network import broadcast_unwrapped
from duavnet.plugins import MISSIONS, PROTOCOLS

if TYPE_CHECKING:
    from duavnet.protocols.base import ClusteringProtocol, MissionBehaviour
    from duavnet.simulation import Simulation


class Node:
    """One dUAV.

    Args:
        sim: The simulation it belongs to.
        node_id: Its id (``0..n_duavs-1``).
    """

    #: Whether a BEACON with the plain fields goes to the network field by field
    #: (:meth:`~duavnet.network.Network.broadcast_beacon`); False: always as the
    #: :meth:`beacon_payload` dict through ``broadcast``, the reference path the
    #: tests compare it with.
    direct_beacons = True

    def __init__(self, sim: Simulation, node_id: int) -> None:
        self.sim = sim
        self.id = node_id
        self.env = sim.env
        self.cfg = sim.cfg
        self.rng = sim.random.protocol
        self.alive = True
        pc = sim.cfg.protocol
        self.table = NeighborTable(pc.neighbor_timeout * pc.beacon_interval)
        self.protocol: ClusteringProtocol = PROTOCOLS.get(pc.name)(self)
        self.mission: MissionBehaviour = MISSIONS.get(sim.cfg.mission.name)(self, self.protocol)
        self._proto_kinds = self.protocol.kinds
        self._plain_fields = _plain_fields(self.protocol)
        self._known: Sighting | None = None  # see sighting()
        self._relay = sim.monitor.sensed  # BEACONs carry the sighting
        self._mission_kinds = self.mission.kinds
        # set by _beacon_start; made here, with the node, so that its instance keys stay shared
        self._interval: float = pc.beacon_interval
        self._beacon_in_lane = False
        self._lane2_w: Any = None  # the second lane's writer (_beacon_start)
        # BEACONs go straight to the table while alive (kill() detaches it)
        sim.network.attach(node_id, self.receive, table=self.table)

    # ------------------------------------------------------------------ NodeAPI
    @property
    def now(self) -> float:
        """Current time (tick)."""
        return self.env.now

    @property
    def position(self) -> np.ndarray:
        """Own current position (u)."""
        return self.sim.kin.pos[self.id]

    def neighbors(self) -> Mapping[int, Beacon]:
        """Neighbours heard within the timeout (the table's own map: read it, never write to it)."""
        return self.table.view(self.env.now)

    def send(self, dst: int, kind: str, **data: Any) -> None:
        """Unicast through the channel."""
        if self.alive:
            self.sim.network.unicast(self.id, dst, kind, data)

    def send_data(self, dst: int, kind: str, data: dict[str, Any]) -> None:
        """:meth:`send` with the payload given as a dict (it is sent as it is, not copied).

        One reason: a sender of many fields per message (the CH's ROTATIONs)
        builds its payload once, without packing and unpacking keywords.
        """
        if self.alive:
            self.sim.network.unicast(self.id, dst, kind, data)

    def forward(self, dst: int, msg: Message) -> None:
        """Unicast a received message's kind and payload on to ``dst``.

        The payload dict is passed on as it is, not copied: every hop of a
        forwarded message shares it, and no receiver writes to it.
        """
        if self.alive:
            self.sim.network.unicast(self.id, dst, msg.kind, msg.data)

    def broadcast(self, kind: str, **data: Any) -> None:
        """Broadcast through the channel."""
        if self.alive:
            self.sim.network.broadcast(self.id, kind, data)

    def event(self, kind: str, **detail: Any) -> None:
        """Record a protocol event."""
        self.sim.record_event(kind, {"node": self.id, **detail})

    def muav_estimate(self) -> tuple[np.ndarray, np.ndarray | None, float] | None:
        """Monitored mUAV position, the previous sample and their gap (tick).

        With ``monitor.source = "sensed"`` this is the node's freshest
        :meth:`sighting`, and None while it knows none.
        """
        monitor = self.sim.monitor
        if not monitor.sensed:
            return monitor.estimate()
        s = self.sighting()
        if s is None:
            return None
        if s.prev_pos is None:
            return s.pos, None, 0.0
        return s.pos, s.prev_pos, s.t - s.prev_t

    # ------------------------------------------------------------------ replacing parts
    def set_protocol(self, protocol: ClusteringProtocol) -> None:
        """Use ``protocol`` for clustering from now on (a plugin under study, a test stub).

        The mission follows it, and received messages of ``protocol.kinds``
        go to it.
        """
        self.protocol = protocol
        self.mission.protocol = protocol
        self._proto_kinds = protocol.kinds
        self._plain_fields = _plain_fields(protocol)

    def set_mission(self, mission: MissionBehaviour) -> None:
        """Use ``mission`` from now on; received messages of ``mission.kinds`` go to it."""
        self.mission = mission
        self._mission_kinds = mission.kinds

    def forget_sighting(self) -> None:
        """Drop the sighting this node remembers (:meth:`sighting` then looks afresh)."""
        self._known = None

    @property
    def relay_sightings(self) -> bool:
        """Whether its BEACONs carry its freshest sighting (``monitor.source = "sensed"``)."""
        return self._relay

    @relay_sightings.setter
    def relay_sightings(self, on: bool) -> None:
        self._relay = bool(on)

    def sighting(self) -> Sighting | None:
        """The freshest mUAV sighting this node knows now (``monitor.source = "sensed"``).

        The freshest of what it knew before, what it observed itself
        (:attr:`~duavnet.monitor.Monitor.direct`) and what its current
        neighbours' BEACONs carried; remembered until a fresher one is known.
        """
        self._known = best = self.peek_sighting()
        return best

    def peek_sighting(self) -> Sighting | None:
        """:meth:`sighting` without remembering it (for observers: no effect on the run)."""
        best = self._known
        own = self.sim.monitor.direct[self.id]
        if own is not None and own.fresher_than(best):
            best = own
        for b in self.table.view(self.env.now).values():
            s = b.sight
            if s is not None and s.fresher_than(best):
                best = s
        return best

    # ------------------------------------------------------------------ internals
    def receive(self, msg: Message) -> None:
        """Network delivery callback."""
        if not self.alive:
            return
        kind = msg.kind
        if kind == "BEACON":
            self.table.heard(Beacon.received(msg, self.env.now))
        elif kind in self._proto_kinds:
            self.protocol.on_message(msg)
        elif kind in self._mission_kinds:
            self.mission.on_message(msg)

    def start(self) -> None:
        """Start the beacon loop and the mission's loop, as two SimPy processes would be.

        Each loop is a chain of plain timed callbacks (no generator process):
        the start callbacks run at the current time with process-start
        priority, so the loops draw their random phases and schedule their
        events in the same order as ``env.process(beacon_process())`` followed
        by ``env.process(mission.process())``.
        """
        env = self.env
        call_soon = getattr(env, "call_soon", None)
        if call_soon is None:  # a plain simpy.Environment
            env.process(self.beacon_process())
            proc = self.mission.process()
            if proc is not None:
                env.process(proc)
            return
        call_soon(self._beacon_start)
        starter = getattr(self.mission, "start_callbacks", None)
        if starter is not None:
            call_soon(lambda _e: starter())
        else:
            proc = self.mission.process()
            if proc is not None:
                env.process(proc)

    def _beacon_start(self, _event: object) -> None:
        interval = self.cfg.protocol.beacon_interval
        self._interval = interval
        #: The environment's lane of this delay takes the next wake-ups (call_in_second_lane).
        self._beacon_in_lane = getattr(self.env, "second_lane_delay", None) == interval
        if self._beacon_in_lane:  # its append and ids: call_in_second_lane's entry made here
            self._lane2_w = self.env.second_lane_writer()
        self.env.call_later(float(self.rng.uniform(0.0, interval)), self._beacon_tick)

    def _beacon_once(self) -> bool:
        """Update the protocol, then beacon; False if the node died in the update.

        The BEACON is :meth:`beacon_payload` through ``network.broadcast``, or,
        when its payload is the plain one and nobody wraps ``broadcast``, the
        same fields through :meth:`~duavnet.network.Network.broadcast_beacon`
        (no payload dict when it is received ahead).
        """
        now = self.env._now  # == env.now, without the property
        protocol = self.protocol
        protocol.on_update(now, self.table.view(now))  # read only: no copy
        if not self.alive:
            return False
        net = self.sim.network
        if self._plain_fields and self.direct_beacons and broadcast_unwrapped(net):
            relay = self._relay
            p = protocol
            net.broadcast_beacon(self.id, self.sim.kin.position_row(self.id), p.w_k, p.role,
                                 p.cluster, p.w_b, p.accept,
                                 self.sighting() if relay else None, relay)
        else:
            net.broadcast(self.id, "BEACON", self.beacon_payload())
        return True

    def beacon_payload(self) -> dict[str, Any]:
        """The payload of this node's BEACON now (the plain reference path of its fields).

        The protocol's ``beacon_fields()``, then ``pos`` (a read-only copy of
        the position, shared until the next step), then, when it relays
        sightings, ``sight`` (:meth:`sighting`).
        """
        fields = self.protocol.beacon_fields()
        fields["pos"] = self.sim.kin.position_row(self.id)  # == pos[id].copy(), read-only
        if self._relay:
            fields["sight"] = self.sighting()
        return fields

    def _beacon_tick(self, _event: object) -> None:
        """One wake-up of the beacon loop (see :meth:`beacon_process`)."""
        if self.alive and self._beacon_once():
            if self._beacon_in_lane:  # == env.call_in_second_lane(self._beacon_tick, None)
                put, ids = self._lane2_w
                put((self.env._now + self._interval, NORMAL, next(ids), self._beacon_tick, None))
            else:
                self.env.call_later(self._interval, self._beacon_tick)

    def beacon_process(self):  # noqa: ANN201 - SimPy generator
        """Update the protocol and beacon, every beacon interval (SimPy process)."""
        interval = self.cfg.protocol.beacon_interval
        yield self.env.timeout(float(self.rng.uniform(0.0, interval)))
        while self.alive and self._beacon_once():
            yield self.env.timeout(interval)

    def kill(self) -> None:
        """Stop sending, receiving and moving."""
        if not self.alive:
            return
        self.alive = False
        self.sim.network.cancel_receptions(self.id)  # BEACONs stored ahead, not yet due
        self.sim.network.attach(self.id, self.receive)  # BEACONs via receive(), which ignores them
        self.protocol.on_kill()


def _plain_fields(protocol: ClusteringProtocol) -> bool:
    """Whether ``protocol``'s BEACON fields are the base class's (``beacon_fields`` not overridden).

    Its node then hands them to the network one by one
    (:meth:`~duavnet.network.Network.broadcast_beacon`) instead of as a dict.
    """
    return (getattr(protocol, "plain_beacon_fields", False)
            and not _instance_attribute(protocol, "beacon_fields"))


def _instance_attribute(obj: object, name: str) -> bool:
    """Whether ``obj`` has its own attribute ``name`` (in its instance dict).

    Without asking for ``obj.__dict__``: that makes CPython 3.11 give the
    instance a dict of its own, the slower path of its every attribute read.
    """
    cls_attr = getattr(type(obj), name, _MISSING)
    got = getattr(obj, name, _MISSING)
    if cls_attr is _MISSING:
        return got is not _MISSING
    bound = getattr(cls_attr, "__get__", None)
    own = cls_attr if bound is None else bound(obj, type(obj))
    return not (got is own or got == own)


_MISSING = object()
