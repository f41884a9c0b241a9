"""Interfaces between a dUAV node, its clustering protocol and its mission behaviour.

A :class:`Node` (``duavnet.node``) owns one clustering protocol instance and one
mission behaviour instance. The node delivers each received message to whichever
of them declares the message kind in ``kinds``; it calls
``protocol.on_update`` once per beacon interval (just before sending its own
BEACON) and ``mission.force`` once per mobility step.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any, ClassVar, Literal
from typing import Protocol as TypingProtocol

import numpy as np

if TYPE_CHECKING:
    import simpy

    from duavnet.config import Config
    from duavnet.messages import Beacon, Message

Role = Literal["UAV", "DUAV", "CH"]


class NodeAPI(TypingProtocol):
    """What a protocol or mission behaviour may use of its node."""

    id: int
    env: simpy.Environment
    cfg: Config
    rng: np.random.Generator  # the run's "protocol" stream (shared by all nodes)
    alive: bool

    @property
    def now(self) -> float:
        """Current simulation time (tick)."""
        ...

    @property
    def position(self) -> np.ndarray:
        """Own current position (u), shape (3,)."""
        ...

    def neighbors(self) -> Mapping[int, Beacon]:
        """Current neighbour set N: id -> last beacon heard within the timeout."""
        ...

    def send(self, dst: int, kind: str, **data: Any) -> None:
        """Unicast a message through the channel."""
        ...

    def forward(self, dst: int, msg: Message) -> None:
        """Unicast a received message's kind and payload (shared, not copied) on to ``dst``."""
        ...

    def broadcast(self, kind: str, **data: Any) -> None:
        """Broadcast a message to everyone in range through the channel."""
        ...

    def event(self, kind: str, **detail: Any) -> None:
        """Record a protocol event in the trace (e.g. ``"join"``, ``"ch_elected"``)."""
        ...

    def muav_estimate(self) -> tuple[np.ndarray, np.ndarray | None, float] | None:
        """Latest monitored mUAV position, the one before (or None), and their time gap.

        None while the node knows no sighting (only with ``monitor.source = "sensed"``).
        """
        ...


class ClusteringProtocol(ABC):
    """Base of clustering protocols (registered in ``PROTOCOLS``).

    Subclasses keep the public state below up to date; the mission behaviour,
    the metrics and the trace only read it.

    Attributes:
        role: ``"UAV"`` (no parent, not CH), ``"DUAV"`` (has a parent) or ``"CH"``.
        parent: Parent id, or None.
        child: A dUAV's child id, or None.
        branches: CH only: branch root id -> recorded branch length.
        w_k: KHOPCA weight.
        w_b: Depth on the branch (CH 0, root 1, ...).
        accept: Whether the node accepts a child now.
        cluster: Id of the node's CH (own id for a CH), or -1.
    """

    name: ClassVar[str] = ""
    kinds: ClassVar[frozenset[str]] = frozenset()
    #: Whether :meth:`beacon_fields` is this base class's (told for every
    #: subclass): the node then hands those fields to the network one by one
    #: (``Network.broadcast_beacon``) instead of as a dict.
    plain_beacon_fields: ClassVar[bool] = True

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        cls.plain_beacon_fields = cls.beacon_fields is ClusteringProtocol.beacon_fields

    def __init__(self, node: NodeAPI) -> None:
        self.node = node
        self.role: Role = "UAV"
        self.parent: int | None = None
        self.child: int | None = None
        self.branches: dict[int, int] = {}
        self.w_k = 0
        self.w_b = 0
        self.accept = False
        self.cluster = -1

    def beacon_fields(self) -> dict[str, Any]:
        """Fields this node puts in its BEACON."""
        return {
            "w_k": self.w_k,
            "role": self.role,
            "cluster": self.cluster,
            "w_b": self.w_b,
            "accept": self.accept,
        }

    @abstractmethod
    def on_update(self, now: float, neighbors: Mapping[int, Beacon]) -> None:
        """Periodic update (every beacon interval): KHOPCA, joins, repair, re-balancing."""

    @abstractmethod
    def on_message(self, msg: Message) -> None:
        """Handle a received message whose kind is in ``kinds``."""

    def on_kill(self) -> None:  # noqa: B027 - optional hook
        """The node has been killed; it will send and receive nothing more."""


class MissionBehaviour(ABC):
    """Base of mission behaviours (formation, chase, escort), one per dUAV.

    Attributes:
        phase: The node's mission phase as it knows it (``"cluster"``,
            ``"chase"``, ``"escort"``); a CH decides it for its cluster.
    """

    name: ClassVar[str] = ""
    kinds: ClassVar[frozenset[str]] = frozenset()

    def __init__(self, node: NodeAPI, protocol: ClusteringProtocol) -> None:
        self.node = node
        self.protocol = protocol
        self.phase = "cluster"

    @abstractmethod
    def force(self, now: float) -> np.ndarray:
        """Weighted sum of this dUAV's behaviour forces for the next step (u/tick)."""

    @classmethod
    def forces(cls, missions: list[MissionBehaviour], now: float, out: np.ndarray) -> None:
        """Write ``m.force(now)`` into ``out[m.node.id]`` for every mission, in list order.

        The mobility step calls this once per step for the live nodes whose
        behaviour is of this class. Override it to batch the work across nodes;
        the result and the order of every side effect must be those of the loop.
        """
        for m in missions:
            out[m.node.id] = m.force(now)

    def on_message(self, msg: Message) -> None:  # noqa: B027 - optional hook
        """Handle a received message whose kind is in ``kinds``."""

    def process(self) -> Any:
        """Optional SimPy generator started once per node (e.g. the CH's ROTATION loop)."""
        return None
