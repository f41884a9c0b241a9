"""KHOPCA (SPEC 6): the weight rules, shared protocol machinery and the plain-KHOPCA baseline.

Three things live here:

- :func:`khopca_update`, the four KHOPCA rules as a pure function of a node's
  weight and its neighbours' weights (testable without a simulation);
- :class:`KhopcaProtocol`, the base of both clustering protocols: it runs the
  rules every update, keeps a state version for the observers, and offers
  hop-by-hop ARQ (:class:`Arq`) for control messages;
- :class:`PlainKhopca`, registered as ``"khopca"``: the baseline without the
  balanced tree (see its docstring for exactly what it is).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from operator import attrgetter
from typing import TYPE_CHECKING, Any

from duavnet.messages import HEADER_BYTES, Beacon, Message, register_kind
from duavnet.protocols import PROTOCOLS
from duavnet.protocols.base import ClusteringProtocol

if TYPE_CHECKING:
    from duavnet.protocols.base import NodeAPI

#: KHOPCA's MIN weight (SPEC 6).
MIN_WEIGHT = 0

#: Acknowledgement of one ARQ-protected message (carries its sequence number).
ARQ_ACK = "ARQ_ACK"
register_kind(ARQ_ACK, HEADER_BYTES + 4)

#: A beacon's KHOPCA weight, read in C by ``max(map(...))`` (no Python loop per neighbour).
_W_K = attrgetter("w_k")


def khopca_update(
    w: int,
    neighbors: Mapping[int, int],
    own_id: int,
    max_w: int,
    min_w: int = MIN_WEIGHT,
) -> int:
    """Apply KHOPCA rules 1-4, in this order, once (SPEC 6).

    With ``W`` the neighbours' weights and ``max(W) = MIN`` when there are none:

    1. ``max(W) > w`` -> ``w = max(W) - 1``;
    2. ``max(W) == MIN and w == MIN`` -> ``w = MAX``;
    3. ``max(W) <= w and w != MAX`` -> ``w = w - 1``;
    4. ``max(W) == MAX and w == MAX`` and a neighbour with weight MAX has a
       lower id -> ``w = w - 1`` (the lower id keeps MAX).

    Each rule sees the weight left by the rules before it.

    Args:
        w: The node's current weight.
        neighbors: Neighbour id -> its weight (as last heard).
        own_id: The node's id (rule 4's criterion).
        max_w: MAX.
        min_w: MIN.

    Returns:
        The new weight.
    """
    top = max(neighbors.values(), default=min_w)
    w = _rules_1_to_3(w, top, max_w, min_w)
    if top == max_w and w == max_w and any(
            j < own_id for j, v in neighbors.items() if v == max_w):
        w -= 1
    return w


def _rules_1_to_3(w: int, top: int, max_w: int, min_w: int) -> int:
    """KHOPCA rules 1-3 of :func:`khopca_update`, given ``top = max(W)``."""
    if top > w:
        w = top - 1
    if top == min_w and w == min_w:
        w = max_w
    if top <= w and w != max_w:
        w -= 1
    return w


def khopca_update_beacons(
    w: int,
    neighbors: Mapping[int, Beacon],
    own_id: int,
    max_w: int,
    min_w: int = MIN_WEIGHT,
) -> int:
    """:func:`khopca_update` over the neighbours' beacons, without the id -> weight map.

    Equal to ``khopca_update(w, {j: b.w_k for j, b in neighbors.items()},
    own_id, max_w, min_w)`` (the hypothesis tests compare the two); the
    protocols call it at every update.

    Args:
        w: The node's current weight.
        neighbors: Neighbour id -> its last beacon (``w_k`` its weight).
        own_id: The node's id (rule 4's criterion).
        max_w: MAX.
        min_w: MIN.

    Returns:
        The new weight.
    """
    top = max(map(_W_K, neighbors.values()), default=min_w)
    w = _rules_1_to_3(w, top, max_w, min_w)
    if top == max_w and w == max_w and any(
            j < own_id for j, b in neighbors.items() if b.w_k == max_w):
        w -= 1
    return w


def khopca_weight(
    w: int,
    neighbors: Mapping[int, Beacon],
    own_id: int,
    max_w: int,
    min_w: int = MIN_WEIGHT,
) -> int:
    """:func:`khopca_update_beacons` in plain loops: the protocols' update.

    One reason: a dUAV has a handful of neighbours, and for so few the
    builtin ``max(map(...), default=...)`` costs more (about 1 us) than a
    loop; the result is the same, ``max(W)`` being the first greatest weight
    (``tests/test_beacon_fast_paths.py`` compares the two).

    Args:
        w: The node's current weight.
        neighbors: Neighbour id -> its last beacon (``w_k`` its weight).
        own_id: The node's id (rule 4's criterion).
        max_w: MAX.
        min_w: MIN.

    Returns:
        The new weight.
    """
    top = min_w  # max(W) = MIN when there are none
    beacons = iter(neighbors.values())
    for first in beacons:  # the first weight, then the greater ones
        top = first.w_k
        for b in beacons:
            if b.w_k > top:
                top = b.w_k
    if top > w:
        w = top - 1
    if top == min_w and w == min_w:
        w = max_w
    if top <= w and w != max_w:
        w -= 1
    if top == max_w and w == max_w:
        for j, b in neighbors.items():
            if b.w_k == max_w and j < own_id:
                return w - 1
    return w


class Arq:
    """Hop-by-hop ARQ: stop-and-wait per message, duplicates dropped at the receiver.

    A protected message carries a per-sender sequence number ``seq``; the
    receiver answers every copy with an ``ARQ_ACK`` and hands only the first
    copy to the protocol. The sender re-sends every ``interval`` ticks until the
    ACK arrives or ``budget`` ticks have passed (then it gives up: by then the
    neighbour timeout has declared a dead link anyway). With ``interval = 0``
    messages are sent once, without sequence numbers or ACKs.

    Args:
        node: The sending node.
        interval: Retransmission interval (tick); 0 disables ARQ.
        budget: Time after the first send at which the sender gives up (tick).
        on_give_up: Called with ``(dst, kind, data)`` when a message is
            abandoned (``data`` without its ``seq``).
    """

    def __init__(self, node: NodeAPI, interval: float, budget: float,
                 on_give_up: Callable[[int, str, dict[str, Any]], None] | None = None
                 ) -> None:
        self.node = node
        self.interval = interval
        self.budget = budget
        self.on_give_up = on_give_up
        self.seq = 0
        self.pending: dict[int, tuple[int, str, dict[str, Any], float]] = {}
        #: sender -> {seq: time its first copy was accepted}, forgotten after :attr:`memory`
        self._seen: dict[int, dict[int, float]] = {}
        #: How long a first copy is remembered (tick): every copy is sent within
        #: ``budget`` of the first, so a later one needs a latency spread over ``budget + 1``.
        self.memory = 2 * budget + 1.0
        self._sweep_at = self.memory  # the next forgetting of every sender's old entries

    @property
    def enabled(self) -> bool:
        """Whether messages are protected."""
        return self.interval > 0

    def send(self, dst: int, kind: str, **data: Any) -> None:
        """Send ``kind`` to ``dst``, protected if ARQ is enabled."""
        node = self.node
        if not self.enabled:
            node.send(dst, kind, **data)
            return
        self.seq += 1
        seq = self.seq
        data["seq"] = seq
        self.pending[seq] = (dst, kind, data, node.now + self.budget)
        node.send(dst, kind, **data)
        self._arm(seq)

    def _arm(self, seq: int) -> None:
        ev = self.node.env.timeout(self.interval)
        ev.callbacks.append(lambda _e: self._retry(seq))

    def _retry(self, seq: int) -> None:
        entry = self.pending.get(seq)
        if entry is None:
            return
        node = self.node
        if not node.alive:
            self.pending.clear()
            return
        dst, kind, data, give_up_at = entry
        if node.now >= give_up_at - 1e-9:
            del self.pending[seq]
            if self.on_give_up is not None:
                self.on_give_up(dst, kind, {k: v for k, v in data.items() if k != "seq"})
            return
        node.send(dst, kind, **data)
        self._arm(seq)

    def acked(self, msg: Message) -> None:
        """Handle an ``ARQ_ACK``: stop re-sending the message it names."""
        entry = self.pending.get(msg.data["seq"])
        if entry is not None and entry[0] == msg.src:
            del self.pending[msg.data["seq"]]

    def accept(self, msg: Message) -> bool:
        """Acknowledge a received message; return False if it is a duplicate.

        Messages without ``seq`` (sent with ARQ off) are always new.
        """
        seq = msg.data.get("seq")
        if seq is None:
            return True
        node = self.node
        node.send(msg.src, ARQ_ACK, seq=seq)
        now = node.now
        if now >= self._sweep_at:
            self._forget(now)
        seen = self._seen.setdefault(msg.src, {})
        if seq in seen:
            return False
        seen[seq] = now
        return True

    def _forget(self, now: float) -> None:
        """Forget first copies accepted over :attr:`memory` ago, and senders left with none.

        Swept once per ``budget``: the filter then holds a node's last ``memory +
        budget`` ticks of messages, whatever the number of senders it ever heard.
        """
        horizon = now - self.memory
        seen = self._seen
        for src in list(seen):
            entries = seen[src]
            for s in [s for s, t in entries.items() if t < horizon]:
                del entries[s]
            if not entries:
                del seen[src]
        self._sweep_at = now + max(self.budget, 1.0)


class KhopcaProtocol(ClusteringProtocol):
    """Base of the clustering protocols: KHOPCA weights, ARQ, state version.

    Subclasses implement :meth:`_update` and :meth:`_handle`; the public
    ``on_update`` / ``on_message`` wrap them and bump :attr:`state_version`
    whenever the public state changed, so that observers can skip unchanged
    ticks.

    Attributes:
        max_w: KHOPCA MAX (``cfg.khopca_max``).
        state_version: Incremented on every change of the public state.
        changed_at: Time of the last change of the public state (tick).
        arq: The node's ARQ sender/receiver.
    """

    #: Kinds protected by ARQ (subclasses extend).
    reliable: frozenset[str] = frozenset()

    def __init__(self, node: NodeAPI) -> None:
        super().__init__(node)
        cfg = node.cfg
        pc = cfg.protocol
        self.max_w = cfg.khopca_max
        self.state_version = 0
        self.changed_at = 0.0
        #: Called with this protocol after every change of its public state
        #: (the invariant monitor, ``sim.check_invariants``); None: nobody watches.
        self.watch: Callable[[KhopcaProtocol], None] | None = None
        self._fp: tuple[Any, ...] = self._fingerprint()
        budget = (pc.neighbor_timeout + 1.0) * pc.beacon_interval
        self.arq = Arq(node, pc.retransmit_interval, budget, self._gave_up)

    # ------------------------------------------------------------------ public
    def on_update(self, now: float, neighbors: Mapping[int, Beacon]) -> None:
        """Periodic update, then bump the version if the public state changed."""
        self._update(now, neighbors)
        self._sync()

    def on_message(self, msg: Message) -> None:
        """ARQ bookkeeping, the subclass handler, then the version bump."""
        if msg.kind == ARQ_ACK:
            self.arq.acked(msg)
            return
        if msg.kind in self.reliable and not self.arq.accept(msg):
            return
        self._handle(msg)
        self._sync()

    def on_kill(self) -> None:
        """A dead node sends nothing more; its state is frozen as it was."""
        self.arq.pending.clear()
        self.state_version += 1
        self.changed_at = self.node.now
        if self.watch is not None:
            self.watch(self)

    def publish(self) -> None:
        """Bump :attr:`state_version` and tell :attr:`watch` if the public state changed.

        ``on_update`` and ``on_message`` do it after every step; call it after
        changing the public state from outside (a test injecting a fault).
        """
        self._sync()

    @property
    def children(self) -> tuple[int, ...]:
        """Ids this node regards as its children (CH: its branch roots)."""
        if self.role == "CH":
            return tuple(self.branches)
        return () if self.child is None else (self.child,)

    # ------------------------------------------------------------------ helpers
    def khopca(self, neighbors: Mapping[int, Beacon]) -> int:
        """KHOPCA rules over the current neighbour set (does not store the result)."""
        return khopca_weight(self.w_k, neighbors, self.node.id, self.max_w)

    def _fingerprint(self) -> tuple[Any, ...]:
        """The public state, to tell a change (``branches`` as a copy: equal dicts, equal maps)."""
        return (self.role, self.parent, self.child, self.w_b, self.cluster, self.accept,
                self.w_k, dict(self.branches))

    def _same_as(self, fp: tuple[Any, ...]) -> bool:
        """``self._fingerprint() == fp``, with ``branches`` itself instead of its copy.

        One tuple compared in C costs less than the fields compared one by one in
        Python; the result is the same (plain ints, strings, None and a dict of ints).
        """
        return (self.role, self.parent, self.child, self.w_b, self.cluster, self.accept,
                self.w_k, self.branches) == fp

    def _sync(self) -> None:
        if not self._same_as(self._fp):
            self._fp = self._fingerprint()
            self.state_version += 1
            self.changed_at = self.node.now
            if self.watch is not None:
                self.watch(self)

    def _gave_up(self, dst: int, kind: str, data: dict[str, Any]) -> None:
        self.node.event("arq_give_up", dst=dst, msg=kind)

    def _update(self, now: float, neighbors: Mapping[int, Beacon]) -> None:
        raise NotImplementedError

    def _handle(self, msg: Message) -> None:
        raise NotImplementedError


@PROTOCOLS.register("khopca")
class PlainKhopca(KhopcaProtocol):
    """The baseline: plain KHOPCA clusters, no balanced tree (ablation of the paper).

    - Weights: KHOPCA rules 1-4 every update, nothing clamped; a node whose
      weight is MAX is a CH (``cluster`` = own id, ``w_b`` = 0).
    - Every other node takes as ``parent`` its neighbour of highest weight
      (ties: lower id) among those whose weight exceeds its own and that are
      in a cluster; it copies that neighbour's ``cluster`` and takes
      ``w_b = parent.w_b + 1`` from its beacon. With no such neighbour it is a
      parent-less ``UAV`` (cluster -1).
    - The clusters are therefore trees: no limit on children (no n_B), no
      chain shape, no balancing, no join handshake. A node tells its parent it
      is a child with a CM carrying its subtree height (nodes on its longest
      downward path, itself included), again whenever that height changes,
      and a LEAVE when it switches parent; both ARQ-protected.
    - ``children`` holds every child; ``child`` is the child of greatest
      subtree height (ties: lower id), so a message forwarded "to the child"
      follows the longest path. A CH's ``branches`` maps each child to its
      reported subtree height. ``accept`` is True for every clustered node.
    """

    name = "khopca"
    kinds = frozenset({"CM", "LEAVE", ARQ_ACK})
    reliable = frozenset({"CM", "LEAVE"})

    def __init__(self, node: NodeAPI) -> None:
        self._kids: dict[int, int] = {}
        super().__init__(node)
        self._kid_t: dict[int, float] = {}
        self._reported: tuple[int | None, int] = (None, 0)

    @property
    def children(self) -> tuple[int, ...]:
        """Every node that announced itself as a child and has not left."""
        return tuple(sorted(self._kids))

    @property
    def child_heights(self) -> dict[int, int]:
        """Subtree height (number of nodes) each child last reported in its CM, by id (a copy).

        Part of the public state: a change bumps :attr:`state_version`.
        """
        return dict(self._kids)

    def _fingerprint(self) -> tuple[Any, ...]:
        return super()._fingerprint() + (dict(self._kids),)

    def _same_as(self, fp: tuple[Any, ...]) -> bool:
        return self._kids == fp[8] and super()._same_as(fp[:8])

    def _height(self) -> int:
        return 1 + max(self._kids.values(), default=0)

    def _update(self, now: float, neighbors: Mapping[int, Beacon]) -> None:
        node = self.node
        for k in list(self._kids):
            b = neighbors.get(k)
            if b is None or b.role != "DUAV":
                self._drop_kid(k)
        self.w_k = self.khopca(neighbors)
        old_parent = self.parent
        if self.w_k == self.max_w:
            if self.role != "CH":
                node.event("ch_elected", w_k=self.w_k)
            self.role, self.parent, self.cluster, self.w_b = "CH", None, node.id, 0
        else:
            best: Beacon | None = None
            for b in neighbors.values():
                if b.w_k > self.w_k and b.cluster >= 0 and b.role != "UAV" and (
                    best is None or (b.w_k, -b.id) > (best.w_k, -best.id)
                ):
                    best = b
            if best is None:
                self.role, self.parent, self.cluster, self.w_b = "UAV", None, -1, 0
            else:
                self.role, self.parent = "DUAV", best.id
                self.cluster, self.w_b = best.cluster, best.w_b + 1
        if self.parent in self._kids:  # a child became my parent: it is no child now
            self._drop_kid(self.parent)
        if old_parent is not None and old_parent != self.parent:
            self.arq.send(old_parent, "LEAVE", t=now)
        self._refresh(now)

    def _refresh(self, now: float) -> None:
        kids = self._kids
        self.child = min(kids, key=lambda k: (-kids[k], k)) if kids else None
        self.branches = dict(kids) if self.role == "CH" else {}
        self.accept = self.role != "UAV"
        h = self._height()
        if self.parent is not None and self._reported != (self.parent, h):
            self._reported = (self.parent, h)
            self.arq.send(self.parent, "CM", height=h, t=now)
        elif self.parent is None:
            self._reported = (None, 0)

    def _drop_kid(self, k: int) -> None:
        self._kids.pop(k, None)

    def _handle(self, msg: Message) -> None:
        src, t = msg.src, float(msg.data.get("t", -math.inf))
        if t < self._kid_t.get(src, -math.inf):
            return  # overtaken by a later message of the same node
        self._kid_t[src] = t
        if msg.kind == "CM":
            if src != self.parent:
                self._kids[src] = int(msg.data["height"])
        elif msg.kind == "LEAVE":
            self._drop_kid(src)
        self._refresh(self.node.now)
