"""The monitoring system: it gives every dUAV the mUAV's position (SPEC 5).

Every ``monitor.interval`` ticks it samples the mUAV position, adds Gaussian
noise (``monitor.noise``, per axis) and publishes the sample ``monitor.delay``
ticks later. It is out of band: not a radio message, not counted, never lost.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import simpy

if TYPE_CHECKING:
    from duavnet.config import MonitorConfig
    from duavnet.kinematics import Kinematics


class Monitor:
    """Publishes mUAV position samples shared by every dUAV.

    Args:
        env: SimPy environment.
        cfg: Monitor configuration.
        kin: Kinematics (reads the mUAV position).
        muav: Index of the mUAV in the kinematics.
        rng: The run's ``monitor`` stream.
    """

    def __init__(self, env: simpy.Environment, cfg: MonitorConfig, kin: Kinematics,
                 muav: int, rng: np.random.Generator) -> None:
        self.env = env
        self.cfg = cfg
        self.kin = kin
        self.muav = muav
        self.rng = rng
        first = kin.pos[muav].copy()
        self.latest: tuple[float, np.ndarray] = (0.0, first)
        self.previous: tuple[float, np.ndarray] | None = None

    def _sample(self) -> np.ndarray:
        p = self.kin.pos[self.muav].copy()
        if self.cfg.noise > 0:
            p += self.rng.normal(0.0, self.cfg.noise, 3)
        return p

    def _publish(self, t: float, p: np.ndarray) -> None:
        self.previous = self.latest
        self.latest = (t, p)

    def process(self):  # noqa: ANN201 - SimPy generator
        """Sampling loop (SimPy process)."""
        while True:
            yield self.env.timeout(self.cfg.interval)
            t = self.env.now
            p = self._sample()
            if self.cfg.delay > 0:
                ev = self.env.timeout(self.cfg.delay)
                ev.callbacks.append(lambda _e, t=t, p=p: self._publish(t, p))
            else:
                self._publish(t, p)

    def estimate(self) -> tuple[np.ndarray, np.ndarray | None, float]:
        """Latest sample, the previous one (or None) and their time gap (tick)."""
        t1, p1 = self.latest
        if self.previous is None:
            return p1, None, 0.0
        t0, p0 = self.previous
        return p1, p0, t1 - t0
