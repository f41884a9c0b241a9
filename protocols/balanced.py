"""Placeholder: every dUAV is its own cluster head (replaced by the balanced protocol)."""

from __future__ import annotations

from collections.abc import Mapping

from duavnet.messages import Beacon, Message
from duavnet.protocols import PROTOCOLS
from duavnet.protocols.base import ClusteringProtocol


@PROTOCOLS.register("balanced")
class Balanced(ClusteringProtocol):
    """Stand-in until the balanced clustering lands: isolated CHs."""

    name = "balanced"

    def on_update(self, now: float, neighbors: Mapping[int, Beacon]) -> None:
        """Elect self."""
        self.role = "CH"
        self.cluster = self.node.id
        self.w_k = self.node.cfg.khopca_max

    def on_message(self, msg: Message) -> None:
        """No messages."""
