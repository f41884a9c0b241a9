"""Balanced clustering (SPEC 7, paper "Clustering Phase", Algorithms 2-5) on top of KHOPCA.

KHOPCA (:mod:`duavnet.protocols.khopca`) elects the cluster heads: a
parent-less dUAV whose weight reaches MAX becomes a CH. Around each CH this
protocol grows at most ``n_B`` branches, each a chain, kept balanced:

- a parent-less UAV asks the nearest neighbour that beacons ``accept`` to
  take it (JOIN_REQ); the parent answers JOIN_ACK (child gets
  ``w_B = parent.w_B + 1``, parent stops accepting, a CM with the new branch
  length goes up to the CH) or JOIN_NACK; an unanswered request times out
  after ``protocol.join_timeout`` and the UAV asks again;
- the CH accepts roots until it has ``n_B``; then, and on every CM, it sends
  BM_A down every branch of minimal length, whose leaf starts accepting. BM_A
  carries that length and a leaf accepts only if it is no deeper, so a
  branch that grew while the BM_A travelled stays closed, and the CH closes a
  leaf it opened (a BM_A with a smaller length) when its branch is no longer
  minimal or the CH has dropped below ``n_B`` branches (then it takes new
  roots itself, as Algorithm 3 does before it is full);
- BM_D(k) removes a branch from depth ``k`` down; the node at ``k - 1``
  becomes the leaf and reports its length with a CM;
- connection loss: a dUAV whose parent left N (or whose parent's beacon no
  longer matches its own cluster and depth) becomes a UAV and sends BM_D down
  its chain; a node whose child left N (or no longer beacons as its child)
  becomes the leaf, sends a CM with the new length and a BM_D to the lost
  child in case it still thinks it is attached;
- merge: a CH that loses MAX (rule 4) sends BM_D to all its branches; it and
  its former members become UAVs and join the surviving cluster;
- re-balancing (Algorithm 5) at every CH update: with ``min`` the shortest
  branch, every branch longer than ``min + 1`` is cut at depth ``min + 2``;
- branch repair (``protocol.repair_branches``): a CH with fewer than ``n_B``
  branches moves the deepest member it hears (two or more hops down) to a new
  branch with a re-root BM_D; that member leaves its parent and joins the CH.

Every control message goes through the channel. JOIN_ACK, CM, BM_A, BM_D and
LEAVE are protected by hop-by-hop ARQ (``protocol.retransmit_interval``);
every message carries the time ``t`` of the decision it reports, so that a
late copy never overrides a newer decision. See ``docs/model.md`` ("KHOPCA and
balanced clustering") for the reasons.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

from duavnet.messages import Beacon, Message
from duavnet.protocols import PROTOCOLS
from duavnet.protocols.balanced_join import REFUSED_CAP, BalancedJoin
from duavnet.protocols.balanced_state import BalancedStateHooks
from duavnet.protocols.khopca import ARQ_ACK, MIN_WEIGHT, KhopcaProtocol, khopca_weight

if TYPE_CHECKING:
    from duavnet.protocols.base import NodeAPI

CONTROL_KINDS = frozenset({"JOIN_REQ", "JOIN_ACK", "JOIN_NACK", "CM", "BM_A", "BM_D", "LEAVE"})


@PROTOCOLS.register("balanced")
class Balanced(BalancedJoin, BalancedStateHooks, KhopcaProtocol):
    """The paper's balanced clustering (see the module docstring).

    The bookkeeping that its public fields do not show is read and placed through
    :class:`~duavnet.protocols.balanced_state.BalancedStateHooks`.
    """

    name = "balanced"
    kinds = CONTROL_KINDS | {ARQ_ACK}
    #: The most-read attributes as slots. One reason: with all of them in its
    #: dict an instance has over 30 attributes, past what CPython 3.11 keeps in
    #: a class's shared keys, so every attribute read took the slower path of a
    #: dict of its own (the instance keeps a ``__dict__`` for the rest, from
    #: its bases). Default mission, seed 1: about 1 % fewer instructions.
    __slots__ = ("role", "parent", "child", "branches", "w_k", "w_b", "accept", "cluster",
                 "max_w", "state_version", "changed_at", "_pending", "node", "_table",
                 "_plain_khopca")
    reliable = frozenset({"JOIN_ACK", "CM", "BM_A", "BM_D", "LEAVE"})

    def __init__(self, node: NodeAPI) -> None:
        super().__init__(node)
        cfg = node.cfg
        pc = cfg.protocol
        self.n_b = cfg.swarm.n_branches
        self.do_rebalance = pc.rebalance
        self.do_repair = pc.repair_branches
        self.join_timeout = pc.join_timeout
        self.max_hops = cfg.swarm.n_duavs + 1
        bi = pc.beacon_interval
        #: A parent's cluster and depth never change while it is a member, so
        #: any of its beacons heard a little after the link formed is decisive.
        self._grace_parent = 0.5 * bi
        #: A new child's beacons say UAV until its JOIN_ACK (maybe re-sent)
        #: arrives, so they are judged only after the ARQ budget.
        self._grace_child = self.arq.budget + bi
        #: How long beacons of the old cluster deeper than the old depth are
        #: distrusted after leaving (they may be our own, dissolving, chain).
        self._exclude_window = 2.0 * bi
        self._token = 0
        self._pending: tuple[int, int, float] | None = None  # target, token, deadline
        self._refused: dict[int, float] = {}
        self._refused_cap = REFUSED_CAP  # its size at the next _forget_refusals
        self._link_t = -math.inf  # when the parent accepted us (its clock)
        self._linked_at = -math.inf  # when we received that acceptance
        self._child_t: dict[int, float] = {}  # child/root id -> when we accepted it
        self._branch_t: dict[int, float] = {}  # CH: root -> time of its length info
        self._open: set[int] = set()  # CH: roots sent an opening BM_A since their last CM
        self._refresh_t = -math.inf  # CH: last time it (re)opened its minimal branches
        #: A full CH that sees a UAV waiting re-opens its minimal branches at most this often.
        self._refresh_every = 4.0 * self.arq.budget
        #: A CH short of n_B branches moves at most one member per this time (the
        #: ARQ budget plus a beacon interval: the previous move has settled by then).
        self._repair_every = self.arq.budget + bi
        self._repair_t = -math.inf
        self._bma_t = -math.inf  # decision time of the last BM_A applied
        self._early: list[Message] = []  # UAV: BM_A/BM_D that overtook their JOIN_ACK
        self._left: tuple[int, int, float] | None = None  # cluster, depth, time
        #: Children (CH: roots) this node dropped with a BM_D: id -> (drop time, last BM_D).
        self._former: dict[int, tuple[float, float]] = {}
        #: How long a dropped child is watched for still beaconing as ours.
        self._former_window = 4.0 * self.arq.budget
        #: the node's neighbour table, if it has one (its view is what _try_join reads)
        self._table = getattr(node, "table", None)
        self._plain_khopca = type(self).khopca is KhopcaProtocol.khopca

    # ================================================================ update
    def _update(self, now: float, neighbors: Mapping[int, Beacon]) -> None:
        # (the role read once per stretch in which it cannot change)
        role = self.role
        if role != "UAV":  # (a UAV has no tree link to check: _check_links does nothing)
            self._check_links(now, neighbors)
            role = self.role
        max_w = self.max_w
        # == self.khopca(neighbors), without its frame unless a subclass overrides it
        w = (khopca_weight(self.w_k, neighbors, self.node.id, max_w) if self._plain_khopca
             else self.khopca(neighbors))
        if role == "DUAV" and w >= max_w:
            w = max_w - 1  # a member never reaches MAX (SPEC 6 hazard)
        self.w_k = w
        if role == "CH" and w < max_w:
            self._resign(now, neighbors)
        elif role == "UAV" and w == max_w:
            self._become_ch(now)
        if self.role == "CH":
            cut = self.do_rebalance and self._rebalance(now)
            if self.do_repair and not cut:
                self._repair(now, neighbors)
            if (len(self.branches) >= self.n_b and now - self._refresh_t >= self._refresh_every
                    and any(b.role == "UAV" for b in neighbors.values())):
                self._steer_accepts(now)  # safety net: an opening BM_A may have been lost
        elif self.role == "UAV":
            self._try_join(now, neighbors)

    def _check_links(self, now: float, neighbors: Mapping[int, Beacon]) -> None:
        """Connection-loss repair (SPEC 7) from N and the tree neighbours' beacons."""
        if self.role == "DUAV":
            p = neighbors.get(self.parent)  # type: ignore[arg-type]
            if p is None:
                self._lose_parent(now, "parent_lost")
            elif not (  # the match first: it holds in a steady tree, and the time is not read
                p.role != "UAV" and p.cluster == self.cluster and p.w_b == self.w_b - 1
            ) and p.heard_at > self._linked_at + self._grace_parent:
                self._lose_parent(now, "parent_mismatch")
        if self.role == "DUAV" and self.child is not None:
            reason = self._child_gone(self.child, neighbors)
            if reason:
                self._lose_child(now, reason)
        elif self.role == "CH":
            for r in list(self.branches):
                reason = self._child_gone(r, neighbors)
                if reason:
                    self._lose_root(now, r, reason)
        if self._former and self.role != "UAV":
            self._remind_former(now, neighbors)

    def _gave_up(self, dst: int, kind: str, data: dict[str, Any]) -> None:
        """ARQ gave up on a message: re-send it if its tree link still exists.

        All re-sends of a message can be lost while the link is up (its
        beacons get through, the neighbour timeout does not fire): a CM lost
        for good leaves the CH with a wrong length, a BM_D or BM_A lost for
        good leaves a branch uncut or unopened, and nothing else would
        correct them. So a CM to the current parent, and a BM_A or BM_D to the
        current child or root, start a new ARQ round with the same content
        (its decision time ``t`` makes a copy that arrives after newer news
        harmless). A message to a node that is no tree neighbour any more is
        dropped (the link loss is handled by the beacon checks).
        """
        super()._gave_up(dst, kind, data)
        if not self.node.alive:
            return
        if (kind == "CM" and self.role == "DUAV" and dst == self.parent) or (
                kind in ("BM_A", "BM_D") and not data.get("reroot")
                and (dst == self.child or (self.role == "CH" and dst in self.branches))):
            self.arq.send(dst, kind, **data)

    def _remind_former(self, now: float, neighbors: Mapping[int, Beacon]) -> None:
        """Tell a dropped child again that it is dropped, if it still beacons as ours.

        The BM_D sent when a child is dropped can be lost for good (its ARQ
        gives up after the budget) while the child still hears our beacons,
        which look as before; the child would then never notice (the invariant
        monitor's ``detached``). Once the first BM_D's ARQ is over, a beacon of
        the dropped child heard since that still shows a member of our
        cluster one level down gets it a new BM_D (at most once per ARQ
        budget, for ``_former_window``). A node that has joined someone else
        at that depth ignores a BM_D that is not from its parent.
        """
        budget = self.arq.budget
        for c, (since, sent) in list(self._former.items()):
            if now - since > self._former_window or c == self.child or c in self.branches:
                del self._former[c]
                continue
            b = neighbors.get(c)
            if b is None or b.heard_at <= sent + budget:
                continue
            if b.role == "DUAV" and b.cluster == self.cluster and b.w_b == self.w_b + 1:
                self.arq.send(c, "BM_D", depth=self.w_b + 1, t=now)
                self._former[c] = (since, now)
                self.node.event("remind", child=c, w_b=self.w_b)
            else:
                del self._former[c]  # it has let go

    def _child_gone(self, c: int, neighbors: Mapping[int, Beacon]) -> str:
        b = neighbors.get(c)
        if b is None:
            return "child_lost"
        if not (  # the match first, as for the parent in _check_links
            b.role == "DUAV" and b.cluster == self.cluster and b.w_b == self.w_b + 1
        ) and b.heard_at > self._child_t.get(c, -math.inf) + self._grace_child:
            return "child_mismatch"
        return ""

    # ================================================================ transitions
    def _reset(self) -> None:
        self.role = "UAV"
        self.parent = None
        self.child = None
        self.branches = {}
        self.accept = False
        self.cluster = -1
        self.w_b = 0
        self._pending = None
        self._child_t.clear()
        self._branch_t.clear()
        self._open.clear()
        self._early.clear()
        self._bma_t = -math.inf
        self._link_t = self._linked_at = -math.inf
        self._former.clear()

    def _become_ch(self, now: float) -> None:
        self._reset()
        self.role = "CH"
        self.cluster = self.node.id
        self.accept = self.n_b > 0
        self.node.event("ch_elected", w_k=self.w_k)

    def _resign(self, now: float, neighbors: Mapping[int, Beacon]) -> None:
        """Merge: the CH lost MAX (rule 4); it dissolves its cluster (SPEC 6)."""
        winner = min((j for j, b in neighbors.items() if b.w_k == self.max_w), default=-1)
        for r in self.branches:
            self.arq.send(r, "BM_D", depth=1, t=now)
        self.node.event("merge", winner=winner, branches=dict(self.branches))
        self._left = (self.node.id, 0, now)
        self._reset()

    def _lose_parent(self, now: float, reason: str) -> None:
        old = self.parent
        if self.child is not None:
            self.arq.send(self.child, "BM_D", depth=self.w_b + 1, t=now)
        if old is not None:
            self.arq.send(old, "LEAVE", t=now)
        self.node.event("leave", reason=reason, parent=old, w_b=self.w_b, ch=self.cluster)
        self._left = (self.cluster, self.w_b, now)
        self._reset()

    def _lose_child(self, now: float, reason: str) -> None:
        old = self.child
        assert old is not None
        self.arq.send(old, "BM_D", depth=self.w_b + 1, t=now)
        self._former[old] = (now, now)
        self.child = None
        self.accept = False
        self._child_t.pop(old, None)
        self.node.event("child_lost", reason=reason, child=old, w_b=self.w_b)
        self._send_cm(now, self.w_b)

    def _lose_root(self, now: float, r: int, reason: str) -> None:
        self.arq.send(r, "BM_D", depth=1, t=now)
        self._former[r] = (now, now)
        self._drop_root(r)
        self.node.event("child_lost", reason=reason, child=r, w_b=0)

    def _drop_root(self, r: int) -> None:
        del self.branches[r]
        self._branch_t.pop(r, None)
        self._child_t.pop(r, None)
        self._open.discard(r)
        self.accept = len(self.branches) < self.n_b
        self._steer_accepts(self.node.now)

    def _send_cm(self, now: float, length: int) -> None:
        """Report the branch length as this node sees it (SPEC 7 [choice])."""
        if self.parent is not None:
            self.arq.send(self.parent, "CM", length=length, t=now, hops=1)

    # ================================================================ CH
    def _steer_accepts(self, now: float, skip: int | None = None) -> None:
        """Algorithms 3 and 4, plus closing the leaves that no longer should accept.

        With ``n_B`` branches, BM_A(min) goes down every branch of minimal
        length (``skip``: a new root told by its JOIN_ACK). A branch opened
        earlier that is now longer than the minimum, or every opened branch
        once the CH has fewer than ``n_B`` (it takes new roots itself again),
        gets a closing BM_A whose length is below its leaf's depth.
        """
        if not self.branches:
            self._open.clear()
            return
        full = len(self.branches) >= self.n_b
        m = min(self.branches.values())
        if full:
            self._refresh_t = now
        for r, length in self.branches.items():
            if full and length == m:
                if r != skip:
                    self.arq.send(r, "BM_A", length=m, t=now)
                self._open.add(r)
            elif r in self._open:
                self.arq.send(r, "BM_A", length=m if full else 0, t=now)
                self._open.discard(r)

    def _rebalance(self, now: float) -> bool:
        """Algorithm 5: cut every branch longer than ``min + 1`` at depth ``min + 2``.

        Returns:
            Whether some branch was cut.
        """
        if not self.branches:
            return False
        m = min(self.branches.values())
        cut = {}
        for r, length in self.branches.items():
            if length > m + 1:
                self.arq.send(r, "BM_D", depth=m + 2, t=now)
                cut[r] = length
                self.branches[r] = m + 1
                self._branch_t[r] = now
        if cut:
            self.node.event("rebalance", min=m, cut=cut)
        return bool(cut)

    def _repair(self, now: float, neighbors: Mapping[int, Beacon]) -> None:
        """Give a CH short of ``n_B`` branches a new one from its own members.

        A CH with ``1 <= k < n_B`` branches, one of them recorded as two or
        more long, and no UAV in N (a UAV would take the free slot itself)
        sends a re-root BM_D to the deepest member of its cluster in N (ties:
        lower id): that member leaves its parent (LEAVE up, BM_D down its chain,
        as on a lost parent) and asks the CH, which it hears, to take it as a
        new root; its former chain rejoins as UAVs do. At most one move per
        ``_repair_every``; re-balancing then evens the lengths.
        """
        k = len(self.branches)
        if not 0 < k < self.n_b or now - self._repair_t < self._repair_every:
            return
        if max(self.branches.values()) < 2:
            return
        me = self.node.id
        best: Beacon | None = None
        for b in neighbors.values():
            if b.role == "UAV":
                return
            if b.role == "DUAV" and b.cluster == me and b.w_b >= 2 and (
                    best is None or (b.w_b, -b.id) > (best.w_b, -best.id)):
                best = b
        if best is None:
            return
        self._repair_t = now
        self.arq.send(best.id, "BM_D", depth=best.w_b, reroot=True, t=now)
        self.node.event("repair", member=best.id, w_b=best.w_b, branches=dict(self.branches))

    # ================================================================ messages
    def _handle(self, msg: Message) -> None:
        kind = msg.kind
        if kind == "JOIN_REQ":
            self._on_join_req(msg)
        elif kind == "JOIN_ACK":
            self._on_join_ack(msg)
        elif kind == "JOIN_NACK":
            self._on_join_nack(msg)
        elif kind == "CM":
            self._on_cm(msg)
        elif kind == "BM_D" and msg.data.get("reroot"):
            self._on_reroot(msg)
        elif kind in ("BM_A", "BM_D"):
            if self._from_parent(msg):
                self._on_bm(msg)
            elif self.role == "UAV":
                self._early.append(msg)  # maybe our JOIN_ACK from its sender is late
                del self._early[:-8]
        elif kind == "LEAVE":
            self._on_leave(msg)

    def _from_parent(self, msg: Message) -> bool:
        """A message from the current parent, decided after it accepted us."""
        return (self.role == "DUAV" and msg.src == self.parent
                and float(msg.data["t"]) >= self._link_t)

    def _on_join_req(self, msg: Message) -> None:
        c, now, token = msg.src, self.node.now, msg.data["token"]
        ok = False
        open_root = False  # the new root must accept at once (it would miss a BM_A)
        if c == self.parent:
            pass  # our own parent, dissolving: taking it as a child would close a cycle
        elif self.role == "CH":
            if c in self.branches:
                # its JOIN_ACK was lost, or it left (LEAVE lost) and asks afresh: either
                # way it is a childless UAV now, so the branch is 1 long from now on
                ok = True
                self.branches[c] = 1
                self._branch_t[c] = now
            elif len(self.branches) < self.n_b:
                ok = True
                self.branches[c] = 1
                self._branch_t[c] = now
                self.accept = len(self.branches) < self.n_b
                self.node.event("accept_child", child=c, w_b=0)
                open_root = not self.accept  # full now; a length-1 branch is minimal
                if open_root:
                    self._open.add(c)
        elif self.role == "DUAV":
            if self.child == c:
                ok = True  # as for a CH's root: the branch ends at c again; tell the CH
                self._send_cm(now, self.w_b + 1)
            elif self.accept and self.child is None:
                ok = True
                self.child = c
                self.accept = False
                self.node.event("accept_child", child=c, w_b=self.w_b)
                self._send_cm(now, self.w_b + 1)
        if ok:
            self._child_t[c] = now  # later than any LEAVE c sent before asking
            self.arq.send(c, "JOIN_ACK", token=token, w_b=self.w_b + 1,
                          cluster=self.cluster, accept=open_root, t=now)
            if open_root:
                self._steer_accepts(now, skip=c)
        else:
            self.node.send(c, "JOIN_NACK", token=token)

    def _on_cm(self, msg: Message) -> None:
        s, d, now = msg.src, msg.data, self.node.now
        if self.role == "DUAV" and s == self.child:
            if d["hops"] < self.max_hops and self.parent is not None:
                self.arq.send(self.parent, "CM", length=d["length"], t=d["t"],
                              hops=d["hops"] + 1)
        elif self.role == "CH" and s in self.branches:
            t = float(d["t"])
            if t >= self._branch_t.get(s, -math.inf):
                self._branch_t[s] = t
                self.branches[s] = int(d["length"])
            self._open.discard(s)  # a CM means the branch's leaf does not accept now
            self._steer_accepts(now)

    def _on_bm(self, msg: Message) -> None:
        if msg.kind == "BM_D":
            self._on_bm_d(int(msg.data["depth"]))
            return
        t, length = float(msg.data["t"]), int(msg.data["length"])
        if self.child is not None:
            self.accept = False
            self.arq.send(self.child, "BM_A", length=length, t=t)  # the CH's decision time
        elif t >= self._bma_t:
            # Only the leaf of the branch the CH saw as minimal: if the branch
            # grew meanwhile (its CM is on the way), it stays closed. A re-sent
            # older BM_A never overrides a newer one.
            self._bma_t = t
            self.accept = self.w_b <= length

    def _on_bm_d(self, k: int) -> None:
        now = self.node.now
        if self.w_b >= k:
            if self.child is not None:
                self.arq.send(self.child, "BM_D", depth=k, t=now)
            self.node.event("bm_d", depth=k, w_b=self.w_b, ch=self.cluster)
            self._left = (self.cluster, self.w_b, now)
            self._reset()
            self.w_k = MIN_WEIGHT
            return
        if self.child is not None:
            self.arq.send(self.child, "BM_D", depth=k, t=now)
            if self.w_b == k - 1:
                self._former[self.child] = (now, now)
                self._child_t.pop(self.child, None)
                self.child = None
                self.accept = False
                self._send_cm(now, self.w_b)
        else:
            self._send_cm(now, self.w_b)  # shorter than the CH thought: correct it

    def _on_reroot(self, msg: Message) -> None:
        """A re-root BM_D from our CH (:meth:`_repair`): leave the parent, ask the CH."""
        d, now = msg.data, self.node.now
        ch = msg.src
        if not (self.role == "DUAV" and self.cluster == ch and self.w_b == int(d["depth"])
                and float(d["t"]) >= self._link_t):
            return  # no longer the member the CH saw
        self._lose_parent(now, "reroot")
        self._token += 1
        self._pending = (ch, self._token, now + self.join_timeout)
        self.node.send(ch, "JOIN_REQ", token=self._token, t=now)

    def _on_leave(self, msg: Message) -> None:
        s, t = msg.src, float(msg.data["t"])
        if t < self._child_t.get(s, math.inf):
            return  # sent before we (re)accepted s, or s is no child of ours
        now = self.node.now
        if self.role == "DUAV" and s == self.child:
            self.child = None
            self.accept = False
            self._child_t.pop(s, None)
            self.node.event("child_lost", reason="leave", child=s, w_b=self.w_b)
            self._send_cm(now, self.w_b)
        elif self.role == "CH" and s in self.branches:
            self._drop_root(s)
            self.node.event("child_lost", reason="leave", child=s, w_b=0)
