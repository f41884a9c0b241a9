"""Clustering protocols and mission behaviours, chosen by name.

Registries:
    PROTOCOLS: key ``protocol.name`` (``balanced``; ``khopca`` baseline).
    MISSIONS: key ``mission.name`` (``paper``).

The registries live in the core (:mod:`duavnet.plugins`), which names this
package's modules and imports them at the first lookup; each registers itself.
"""

from __future__ import annotations

from duavnet.plugins import MISSIONS, PROTOCOLS
from duavnet.protocols.base import ClusteringProtocol, MissionBehaviour, NodeAPI

__all__ = ["ClusteringProtocol", "MISSIONS", "MissionBehaviour", "NodeAPI", "PROTOCOLS"]
