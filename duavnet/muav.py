"""Behaviours of the malicious UAV, chosen by ``muav.behaviour``.

A behaviour returns the mUAV's own force for the next step. Separation from
dUAVs and wobble are added by the kinematics for every behaviour (SPEC 11).

Border rule: the mUAV never crosses the zone border of its own will. Along
each axis, the outward component of its own force is removed when its
position *or* its anchor is within ``muav.eps_m`` of that face (or beyond it).
Checking the anchor too matters because the position is ``anchor + wobble``:
with the position alone, wind can carry the position inward while the mUAV's
own force walks the anchor out, and the next gust would then carry it across
"by its own will". A step is at most ``muav.speed`` (0.75 u) long, far less
than the margin, so the own force alone can never take the anchor or the
position across a face. Only separation from dUAVs (being escorted) and wobble
(the environment) can push it out.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, ClassVar

import numpy as np

from duavnet.registry import Registry
from duavnet.vec3 import norm3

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
        return border_rule(f, kin.pos[me], kin.anchor[me], self.zone, self.cfg.muav.eps_m)


def border_rule(f: np.ndarray, pos: np.ndarray, anchor: np.ndarray, zone: np.ndarray,
                margin: float) -> np.ndarray:
    """Remove the outward components of the mUAV's own force near the border.

    Args:
        f: Own force (u/tick).
        pos: Current position (u).
        anchor: Current anchor (u).
        zone: Zone edge lengths (u).
        margin: Distance from a face within which outward motion is refused (u).

    Returns:
        The force with every component pointing out through a near face zeroed.
    """
    near_low = (pos < margin) | (anchor < margin)
    near_high = (pos > zone - margin) | (anchor > zone - margin)
    out = (near_low & (f < 0)) | (near_high & (f > 0))
    if not out.any():
        return f
    f = f.copy()
    f[out] = 0.0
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
        n = norm3(v)
        return v / n * self.vmax if n > 1e-12 else np.zeros(3)


@BEHAVIOURS.register("goal_seeker")
class GoalSeeker(Evader):
    """An evader that is also pulled back toward ``muav.goal`` (default: zone centre)."""

    name = "goal_seeker"

    def __init__(self, cfg: Config, rng: np.random.Generator) -> None:
        super().__init__(cfg, rng)
        self.goal = np.asarray(cfg.zone.point_or_centre(cfg.muav.goal), dtype=float)

    def own_force(self, t: float, kin: Kinematics, me: int) -> np.ndarray:
        """Evasion plus ``goal_weight`` times move-to(goal)."""
        d = self.goal - kin.pos[me]
        n = norm3(d)
        pull = d / n * min(self.vmax, n) if n > 1e-12 else np.zeros(3)
        return super().own_force(t, kin, me) + self.cfg.muav.goal_weight * pull
