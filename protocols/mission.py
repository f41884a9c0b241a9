"""Mission behaviour (formation, chase, escort) — minimal version.

Parent-less UAVs flock to the mean of N (Algorithm 1), CHs move to the mUAV,
members follow their parent at eps_d.
"""

from __future__ import annotations

import numpy as np

from duavnet.protocols import MISSIONS
from duavnet.protocols.base import MissionBehaviour


def move_to(x: np.ndarray, target: np.ndarray, vmax: float) -> np.ndarray:
    """Steering ``unit(t - x) * min(vmax, |t - x|)`` (u/tick)."""
    d = target - x
    n = float(np.linalg.norm(d))
    if n < 1e-12:
        return np.zeros(3)
    return d / n * min(vmax, n)


@MISSIONS.register("paper")
class PaperMission(MissionBehaviour):
    """Minimal behaviour until formation/chase/escort land."""

    name = "paper"

    def force(self, now: float) -> np.ndarray:
        """Flock, chase or follow depending on the role."""
        node = self.node
        proto = self.protocol
        x = node.position
        vmax = node.cfg.swarm.speed
        if proto.role == "CH":
            m, _, _ = node.muav_estimate()
            self.phase = "chase"
            return move_to(x, m, vmax)
        nbrs = node.neighbors()
        if proto.role == "DUAV" and proto.parent in nbrs:
            p = nbrs[proto.parent].pos
            d = x - p
            n = float(np.linalg.norm(d)) or 1.0
            return move_to(x, p + d / n * node.cfg.swarm.eps_d, vmax)
        if not nbrs:
            return np.zeros(3)
        mean = np.mean([b.pos for b in nbrs.values()], axis=0)
        return move_to(x, mean, vmax)
