"""The cluster summary kept up to date from the nodes whose shape changed (issue 17).

:class:`ClusterTally` gives, after each :meth:`ClusterTally.update`, the fields
of the very :class:`~duavnet.clusters.Summary` that :func:`~duavnet.clusters.summarize`
computes from all states (the plain reference path, compared by
``tests/test_cluster_tally.py`` over whole runs and hypothesis sequences of
state changes). One reason: between two mobility steps a few nodes change
their tree pointers, and only the CHs above them (before and after the change)
can have other members or branch lengths; rebuilding the structure of all N
nodes (links, heads, members, heights, ``1 << id`` masks) every step is
O(N^2/64).

What a change of node ``x`` can touch: the tree link ``c -> parent(c)`` needs
``c``'s state and its parent's, so only the links of ``x`` and of the ids it
lists as children (before or after) can appear or vanish. A CH's members and
true branch lengths depend only on the links below it, so only the CHs on the
chains of links above those nodes (through the old links and through the new
ones) and ``x`` itself (if it is or was a CH) are recomputed.
"""

from __future__ import annotations

from collections.abc import Collection, Mapping, Sequence
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from duavnet.clusters import NodeState

#: One CH's part of the summary: members (CH included; 0 unless it tops its tree),
#: their bit mask, shortest and longest true branch (None without a linked root).
Entry = tuple[int, int, int | None, int | None]



def linked_heights(kids: Mapping[int, Collection[int]],
                   roots: Collection[int]) -> tuple[list[int], dict[int, int]]:
    """The nodes linked below ``roots`` in breadth-first order, and their true heights.

    A node's true height is 1 + the highest linked child (1 without one). The
    linked subtree is a tree (a node has one parent link), so its nodes in
    breadth-first order, reversed, come after all their children.
    """
    order = list(roots)
    k = 0
    while k < len(order):
        below = kids.get(order[k])
        if below is not None:
            order.extend(below)
        k += 1
    height: dict[int, int] = {}
    for u in reversed(order):
        below = kids.get(u)
        height[u] = 1 if below is None else 1 + max([height[c] for c in below])
    return order, height

class ClusterTally:
    """Tree links and each alive CH's cluster, updated where states changed.

    Args:
        states: The node states indexed by id; the list is read, never
            modified, and may be updated in place between calls (as
            :class:`~duavnet.clusters.StateCache` does).
    """

    __slots__ = ("states", "links", "kids", "heads", "alive_mask", "n_alive")

    def __init__(self, states: Sequence[NodeState]) -> None:
        self.states = states
        #: child -> parent over the tree links; parent -> its linked children.
        self.links: dict[int, int] = {}
        self.kids: dict[int, set[int]] = {}
        #: alive CH -> its :data:`Entry`.
        self.heads: dict[int, Entry] = {}
        self.alive_mask = 0
        self.n_alive = 0
        for s in states:
            self._relink(s.id)
            if s.alive:
                self.alive_mask |= 1 << s.id
                self.n_alive += 1
        for s in states:
            if s.alive and s.role == "CH":
                self._redo(s.id)

    # ------------------------------------------------------------------ update
    def update(self, replaced: Sequence[NodeState]) -> None:
        """Bring the tally up to date after the states in ``replaced`` were replaced.

        Args:
            replaced: The old states of the nodes that changed (any order;
                ``self.states`` already holds their new states).
        """
        states = self.states
        n = len(states)
        cands: set[int] = set()
        dirty: set[int] = set()
        for old in replaced:
            x = old.id
            new = states[x]
            cands.add(x)
            cands.update(c for c in old.children if 0 <= c < n)
            cands.update(c for c in new.children if 0 <= c < n)
            if old.role == "CH" or new.role == "CH":
                dirty.add(x)
            if old.alive != new.alive:
                self.alive_mask ^= 1 << x
                self.n_alive += 1 if new.alive else -1
        for c in cands:
            self._heads_above(c, dirty)
        for c in cands:
            self._relink(c)
        for c in cands:
            self._heads_above(c, dirty)
        for h in dirty:
            self._redo(h)

    def fields(self) -> tuple[int, int, int, bool, int, int, int, int, int]:
        """The fields of ``summarize(states)`` now, in :class:`~duavnet.clusters.Summary` order."""
        n_big = in_big = largest = longest = 0
        cluster_mask = 0
        violated = False
        for size, mask, lo, hi in self.heads.values():
            if size >= 2:
                n_big += 1
                in_big += size
                cluster_mask |= mask
            if size > largest:
                largest = size
            if hi is not None:
                if hi > longest:
                    longest = hi
                if hi - lo > 1:  # type: ignore[operator]
                    violated = True
        if largest == 0 and self.n_alive:
            largest = 1
        return (n_big, self.n_alive - in_big, largest, violated, longest, cluster_mask,
                cluster_mask if n_big == 1 else 0, self.alive_mask, len(self.heads))

    # ------------------------------------------------------------------ helpers
    def _relink(self, c: int) -> None:
        """Set ``c``'s tree link from the states (as :func:`~duavnet.clusters._find_links`)."""
        states = self.states
        s = states[c]
        p = s.parent
        up = None
        if p is not None and s.alive and 0 <= p < len(states):
            ps = states[p]
            if ps.alive and c in ps.children:
                up = p
        was = self.links.get(c)
        if was == up:
            return
        if was is not None:
            del self.links[c]
            below = self.kids[was]
            below.discard(c)
            if not below:
                del self.kids[was]
        if up is not None:
            self.links[c] = up
            self.kids.setdefault(up, set()).add(c)

    def _heads_above(self, x: int, out: set[int]) -> None:
        """Add to ``out`` every CH on the chain of links from ``x`` up (``x`` included)."""
        states = self.states
        links = self.links
        seen = {x}
        while True:
            if states[x].role == "CH":
                out.add(x)
            x = links.get(x, -1)
            if x < 0 or x in seen:
                return
            seen.add(x)

    def _redo(self, h: int) -> None:
        """Recompute CH ``h``'s entry (or drop it if ``h`` is no alive CH)."""
        s = self.states[h]
        if not (s.alive and s.role == "CH"):
            self.heads.pop(h, None)
            return
        roots = self.kids.get(h, ())
        order, height = linked_heights(self.kids, roots)
        lo = hi = None
        if roots:
            lengths = [height[r] for r in roots]
            lo, hi = min(lengths), max(lengths)
        if s.parent is not None:  # not the top of its tree: its nodes are in no cluster of its
            self.heads[h] = (0, 0, lo, hi)
            return
        mask = 1 << h
        for u in order:
            mask |= 1 << u
        self.heads[h] = (1 + len(order), mask, lo, hi)
