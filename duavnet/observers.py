"""Observers: god's-eye measurement processes that read, never change, the run.

The simulation calls every observer's ``observe(now)`` after each mobility step
and merges their ``record()`` dicts into the run record. Every observer must
return the same keys on every run (NaN when undefined), so that study results
have a stable schema.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from duavnet.kinematics import DENSE_LIMIT
from duavnet.pair_geometry import sum_xyz

_all = np.logical_and.reduce
_any = np.logical_or.reduce
_min = np.minimum.reduce

if TYPE_CHECKING:
    from duavnet.simulation import Simulation


class Observer:
    """Base observer.

    Args:
        sim: The simulation observed.
    """

    #: True: it reads the event log ``sim.events``, which a run then keeps even
    #: without a trace (:class:`~duavnet.simulation.Simulation`, ``keep_events``).
    reads_events: ClassVar[bool] = False

    def __init__(self, sim: Simulation) -> None:
        self.sim = sim

    def observe(self, now: float) -> None:  # noqa: B027 - optional hook
        """Called after each mobility step."""

    def record(self) -> dict[str, Any]:
        """Fields contributed to the run record."""
        return {}


class PhysicsObserver(Observer):
    """Minimum dUAV-mUAV distance over the run (u)."""

    def __init__(self, sim: Simulation) -> None:
        super().__init__(sim)
        self.min_distance = math.inf

    def observe(self, now: float) -> None:
        """Track the closest live dUAV to the mUAV."""
        kin = self.sim.kin
        n = self.sim.n
        alive = kin.alive[:n]
        if kin.m <= DENSE_LIMIT:  # the step's shared pass has them: row n, the same floats
            d = kin.geometry().axis_order()[n, :n]
        else:
            diff = kin.pos[:n] - kin.pos[n]
            diff *= diff
            # == np.linalg.norm(pos[:n] - pos[n], axis=1) (sqrt of add.reduce of the squares)
            d = sum_xyz(diff)
            np.sqrt(d, out=d)
        if not _all(alive):
            if not _any(alive):
                return
            d = d[alive]
        self.min_distance = min(self.min_distance, float(_min(d)))

    def record(self) -> dict[str, Any]:
        """``collisions`` and ``min_distance_muav``."""
        return {
            "collisions": int(self.sim.kin.collisions),
            "min_distance_muav": (
                self.min_distance if math.isfinite(self.min_distance) else math.nan
            ),
        }
