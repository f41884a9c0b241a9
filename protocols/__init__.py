"""Clustering protocols and mission behaviours, chosen by name.

Registries:
    PROTOCOLS: key ``protocol.name`` (``balanced``; ``khopca`` baseline).
    MISSIONS: key ``mission.name`` (``paper``).
"""

from __future__ import annotations

from duavnet.protocols.base import ClusteringProtocol, MissionBehaviour, NodeAPI
from duavnet.registry import Registry

PROTOCOLS: Registry[type[ClusteringProtocol]] = Registry("protocol", "protocol.name")
MISSIONS: Registry[type[MissionBehaviour]] = Registry("mission behaviour", "mission.name")

from duavnet.protocols import balanced as _balanced  # noqa: E402,F401  (registers)
from duavnet.protocols import mission as _mission  # noqa: E402,F401

__all__ = ["ClusteringProtocol", "MISSIONS", "MissionBehaviour", "NodeAPI", "PROTOCOLS"]
