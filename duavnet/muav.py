"""Behaviours of the malicious UAV, chosen by ``muav.behaviour``.

A behaviour returns the mUAV's own force for the next step. Separation from
dUAVs and wobble are added by the kinematics for every behaviour. The mUAV never
crosses the zone border of its own will: outward components of its own force
are removed within ``eps_m`` of a face (separation and wobble can still push it
out; that is how it is escorted).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, ClassVar

import numpy as np

from duavnet.registry import Registry

if TYPE_CHECKING:
    from duavnet.config import Config
    from duavnet.kinematics import Kinematics


class MuavBehaviour:
    """Base class: a drifter (no own force).

    Args:
        cfg: Run configuration.
        rng: The run's ``muav`` stream.
    """

    name: ClassVar[str] = ""

    def __init__(self, cfg: Config, rng: np.random.Generator) -> None:
        self.cfg = cfg
        self.rng = rng
        self.zone = np.asarray(cfg.zone.size, dtype=float)
        self.vmax = cfg.muav.speed

    def own_force(self, t: float, kin: Kinematics, me: int) -> np.ndarray:
        """The behaviour's force before the border rule (u/tick)."""
        return np.zeros(3)

    def force(self, t: float, kin: Kinematics, me: int) -> np.ndarray:
        """The behaviour's force with outward components removed near the border."""
        f = self.own_force(t, kin, me)
        if not f.any():
            return f
        x = kin.pos[me]
        margin = self.cfg.muav.eps_m
        low = (x < margin) & (f < 0)
        high = (x > self.zone - margin) & (f > 0)
        f = f.copy()
        f[low | high] = 0.0
        return f


BEHAVIOURS: Registry[type[MuavBehaviour]] = Registry("mUAV behaviour", "muav.behaviour")


@BEHAVIOURS.register("drifter")
class Drifter(MuavBehaviour):
    """The paper's mUAV: moved only by separation from dUAVs and by its wobble."""

    name = "drifter"


@BEHAVIOURS.register("evader")
class Evader(MuavBehaviour):
    """Flees at top speed from the dUAVs within ``muav.sense_range``.

    The flight direction is the sum of unit vectors away from each sensed dUAV,
    weighted by ``1 - d / sense_range`` so that near dUAVs dominate.
    """

    name = "evader"

    def own_force(self, t: float, kin: Kinematics, me: int) -> np.ndarray:
        """Top-speed flight away from the weighted sensed dUAVs."""
        r = self.cfg.muav.sense_range
        idx, d = kin.within(me, r, limit=me)
        if len(idx) == 0:
            return np.zeros(3)
        away = kin.pos[me] - kin.pos[idx]
        w = (1.0 - d / r) / np.maximum(d, 1e-9)
        v = (away * w[:, None]).sum(axis=0)
        n = float(np.linalg.norm(v))
        return v / n * self.vmax if n > 1e-12 else np.zeros(3)


@BEHAVIOURS.register("goal_seeker")
class GoalSeeker(Evader):
    """An evader that is also pulled back toward ``muav.goal`` (default: zone centre)."""

    name = "goal_seeker"

    def own_force(self, t: float, kin: Kinematics, me: int) -> np.ndarray:
        """Evasion plus ``goal_weight`` times move-to(goal)."""
        goal = np.asarray(self.cfg.muav.goal or tuple(self.zone / 2), dtype=float)
        d = goal - kin.pos[me]
        n = float(np.linalg.norm(d))
        pull = d / n * min(self.vmax, n) if n > 1e-12 else np.zeros(3)
        return super().own_force(t, kin, me) + self.cfg.muav.goal_weight * pull
