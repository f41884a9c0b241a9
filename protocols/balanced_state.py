"""Public hooks onto the private bookkeeping of balanced clustering.

:class:`~duavnet.protocols.balanced.Balanced` keeps, beside its public fields
(``role``, ``parent``, ``child``, ``branches``, ``accept``, ...), the times and
requests its decisions depend on: the JOIN_REQ it awaits, when its parent
accepted it, when it accepted each child, when each branch length was decided,
which leaves it opened. :class:`BalancedStateHooks` reads them and places them,
so that a unit test (or a tool) can start a protocol in a given state without
touching private attributes. Nothing here changes how the protocol behaves.
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType


class BalancedStateHooks:
    """Read and place the bookkeeping of balanced clustering (a mixin of ``Balanced``).

    Times are in tick. The attributes are those ``Balanced.__init__`` creates.
    """

    _pending: tuple[int, int, float] | None
    _link_t: float
    _linked_at: float
    _child_t: dict[int, float]
    _branch_t: dict[int, float]
    _open: set[int]
    branches: dict[int, int]

    @property
    def pending_join(self) -> tuple[int, int, float] | None:
        """The JOIN_REQ awaiting an answer: ``(target, token, deadline)``, or None."""
        return self._pending

    def await_join(self, target: int, token: int, deadline: float) -> None:
        """Await the answer to JOIN_REQ ``token`` sent to ``target`` until ``deadline``.

        As after sending that request: its JOIN_ACK or JOIN_NACK is taken, and
        after ``deadline`` the UAV asks another neighbour.
        """
        self._pending = (target, token, deadline)

    def mark_linked(self, decided: float, received: float | None = None) -> None:
        """The parent accepted this node at ``decided`` (the parent's clock).

        Messages of the parent decided earlier are ignored; its beacons are
        judged from ``received`` (when the acceptance arrived; default
        ``decided``) plus the grace time on.
        """
        self._link_t = decided
        self._linked_at = decided if received is None else received

    @property
    def accepted(self) -> Mapping[int, float]:
        """Child (CH: root) id -> when this node accepted it; a read-only view."""
        return MappingProxyType(self._child_t)

    def mark_accepted(self, child: int, t: float) -> None:
        """``child`` (CH: a root) was (re)accepted at ``t``.

        A LEAVE it sent before ``t`` is ignored, and its beacons are judged only
        after the grace time that follows ``t``.
        """
        self._child_t[child] = t

    @property
    def branch_times(self) -> Mapping[int, float]:
        """CH: root id -> decision time of its branch's latest length; a read-only view."""
        return MappingProxyType(self._branch_t)

    def set_branch(self, root: int, length: int, t: float) -> None:
        """CH: a branch of ``length`` below ``root``, as decided at ``t``.

        A CM about that branch decided before ``t`` no longer changes its length.
        """
        self.branches[root] = length
        self._branch_t[root] = t

    @property
    def open_roots(self) -> frozenset[int]:
        """CH: the roots sent an opening BM_A since their last CM."""
        return frozenset(self._open)

    def drop_child(self, now: float, reason: str) -> None:
        """Drop the child as on a lost link at ``now``: BM_D to it, a CM up; then publish.

        Args:
            now: The time of the loss (tick).
            reason: The ``child_lost`` event's reason.

        Raises:
            AssertionError: The node has no child.
        """
        self._lose_child(now, reason)  # type: ignore[attr-defined]
        self.publish()  # type: ignore[attr-defined]
