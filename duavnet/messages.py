"""Messages: kinds, sizes and the message record carried by the network.

Sizes are nominal on-air sizes in bytes: a 16-byte header (type, source,
destination, sequence number) plus the payload fields at 4 bytes per number
(3 numbers for a position or vector). They feed the byte counters only.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, NamedTuple

import numpy as np

BROADCAST = -1
HEADER_BYTES = 16

#: Nominal size in bytes of each message kind.
MESSAGE_SIZES: dict[str, int] = {
    # id, position (3), w_K, role, cluster, w_B, accept
    "BEACON": HEADER_BYTES + 4 * 9,
    "JOIN_REQ": HEADER_BYTES + 4,
    "JOIN_ACK": HEADER_BYTES + 12,
    "JOIN_NACK": HEADER_BYTES + 4,
    "CM": HEADER_BYTES + 12,
    "BM_A": HEADER_BYTES + 4,
    "BM_D": HEADER_BYTES + 8,
    "LEAVE": HEADER_BYTES + 4,
    # beta/max, k (3), v_i (3), r_F, CH position (3), phase, time
    "ROTATION": HEADER_BYTES + 4 * 13,
}
DEFAULT_SIZE = HEADER_BYTES + 16
#: Extra bytes of a BEACON that carries a sighting (``monitor.source = "sensed"``):
#: sample time, position (3), previous sample time, previous position (3).
SIGHTING_BYTES = 4 * 8


def register_kind(kind: str, size: int) -> None:
    """Declare a message kind and its nominal size (bytes)."""
    MESSAGE_SIZES[kind] = size


def size_of(kind: str) -> int:
    """Nominal size of a message kind (bytes)."""
    return MESSAGE_SIZES.get(kind, DEFAULT_SIZE)


def beacon_data(w_k: int, role: str, cluster: int, w_b: int, accept: bool, pos: np.ndarray,
                sight: Any, relay: bool) -> dict[str, Any]:
    """The payload dict of a node's BEACON (``Node.beacon_payload``), by field."""
    data = {"w_k": w_k, "role": role, "cluster": cluster, "w_b": w_b, "accept": accept,
            "pos": pos}
    if relay:
        data["sight"] = sight
    return data


@dataclass(slots=True)
class Message:
    """One transmission.

    Attributes:
        kind: Message type, e.g. ``"BEACON"`` or ``"CM"``.
        src: Sender id.
        dst: Receiver id, or :data:`BROADCAST`.
        data: Payload fields.
        sent_at: Send time (tick).
        size: Nominal size (bytes).
    """

    kind: str
    src: int
    dst: int
    data: dict[str, Any] = field(default_factory=dict)
    sent_at: float = 0.0
    size: int = DEFAULT_SIZE


class Sighting(NamedTuple):
    """An mUAV position sample as a dUAV knows it (``monitor.source = "sensed"``).

    Attributes:
        t: Sample time (tick).
        pos: Sampled mUAV position (u); never written to.
        prev_t: Time of the sample before, as the first observer had it (tick),
            or NaN.
        prev_pos: That sample's position (u), or None.
    """

    t: float
    pos: np.ndarray
    prev_t: float
    prev_pos: np.ndarray | None

    def fresher_than(self, other: Sighting | None) -> bool:
        """Whether this sample is newer than ``other`` (or as new with a newer one before it)."""
        if other is None:
            return True
        if self.t != other.t:
            return self.t > other.t
        return self.prev_pos is not None and (other.prev_pos is None
                                              or self.prev_t > other.prev_t)


@dataclass(slots=True)
class Beacon:
    """What a neighbour table stores about a neighbour (the BEACON payload).

    A read-only record (nothing writes to one once made). A slotted class, not
    a named tuple: its fields are read several hundred times a tick (by the
    protocols' updates and the tables), and a slot is read faster than a
    named tuple's field; it was a named tuple before, and keeps ``_replace``.

    Attributes:
        id: Sender id.
        pos: Sender position at send time (u).
        w_k: KHOPCA weight.
        role: ``"UAV"``, ``"DUAV"`` or ``"CH"``.
        cluster: CH id of the sender's cluster, or -1.
        w_b: Balanced-clustering weight (depth on the branch).
        accept: Whether the sender accepts a child.
        heard_at: Reception time (tick).
        sight: The freshest mUAV sighting the sender knew (``monitor.source =
            "sensed"``), or None.
        raw: ``pos.tobytes()`` (its 24 bytes, as the large swarm's BEACONs carry
            them for the flock step's stacking,
            :class:`~duavnet.protocols.steering.BeaconPositions`), or None.
    """

    id: int
    pos: np.ndarray
    w_k: int
    role: str
    cluster: int
    w_b: int
    accept: bool
    heard_at: float
    sight: Sighting | None = None
    raw: bytes | None = None

    @classmethod
    def received(cls, msg: Message, heard_at: float) -> Beacon:
        """The record of the BEACON ``msg`` received at ``heard_at`` (tick)."""
        d = msg.data
        return cls(msg.src, d["pos"], d["w_k"], d["role"], d["cluster"], d["w_b"], d["accept"],
                   heard_at, d.get("sight"))

    def _replace(self, **changes: Any) -> Beacon:
        """A copy with ``changes`` (as a named tuple's ``_replace``); a new ``pos`` drops ``raw``.

        (``raw`` is ``pos``'s bytes: kept with another ``pos``, they would disagree.)
        """
        if "pos" in changes and "raw" not in changes:
            changes["raw"] = None
        return replace(self, **changes)


class BeaconPositions(Sequence):
    """The positions of some BEACONs, ``[b.pos for b in beacons]`` as a sequence of 3-vectors.

    A FLOCK plan's positions (:mod:`duavnet.protocols.steering`; the paper
    mission hands its neighbours' beacons over as they are). Every path reads
    it as the list of positions; ``steering.flock_means_rows`` also stacks them
    from the beacons' ``raw`` (``pos.tobytes()``, carried by a large swarm's
    BEACONs).

    One reason: a late flock step of a large swarm stacks some N x degree
    neighbour positions, and joining 24-byte ``bytes`` costs about 15 ns each,
    against 45-245 ns from the arrays (a dtype check and a buffer export per
    array; 44 ns measured inside a run); no list of positions is made per node
    either.

    Args:
        beacons: The beacons (objects with ``pos`` and ``raw``); not copied.
    """

    __slots__ = ("beacons",)

    def __init__(self, beacons: list[Any]) -> None:
        self.beacons = beacons

    def __len__(self) -> int:
        return len(self.beacons)

    def __getitem__(self, k: Any) -> Any:
        if isinstance(k, slice):
            return [b.pos for b in self.beacons[k]]
        return self.beacons[k].pos

    def __iter__(self) -> Iterator[np.ndarray]:
        return iter([b.pos for b in self.beacons])
