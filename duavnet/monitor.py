"""The monitoring system: it gives the dUAVs the mUAV's position (SPEC 5).

Every ``monitor.interval`` ticks it samples the mUAV position, adds Gaussian
noise (``monitor.noise``, per axis) and publishes the sample ``monitor.delay``
ticks later. It is out of band: not a radio message, not counted, never lost.

With ``monitor.source = "global"`` (the paper's assumption) every dUAV gets
every sample. With ``"sensed"`` (an extension) a sample reaches only the live
dUAVs within ``monitor.sense_range`` of the mUAV at sampling time, as a
:class:`~duavnet.messages.Sighting` in :attr:`Monitor.direct`; the others learn
sightings from their neighbours' BEACONs (:meth:`duavnet.node.Node.sighting`).
"""

from __future__ import annotations

import math
from functools import partial
from typing import TYPE_CHECKING

import numpy as np
import simpy

from duavnet.messages import Sighting

if TYPE_CHECKING:
    from duavnet.config import MonitorConfig
    from duavnet.kinematics import Kinematics
    from duavnet.node import Node


class Monitor:
    """Publishes mUAV position samples shared by every dUAV.

    Args:
        env: SimPy environment.
        cfg: Monitor configuration.
        kin: Kinematics (reads the mUAV position).
        muav: Index of the mUAV (the intruder this monitor follows) in the kinematics.
        rng: The run's ``monitor`` stream (an intruder's own, :meth:`RunRandom.intruder`).
        n_duavs: Number of dUAVs (kinematics indices below it); None: ``muav``.
    """

    def __init__(self, env: simpy.Environment, cfg: MonitorConfig, kin: Kinematics,
                 muav: int, rng: np.random.Generator, n_duavs: int | None = None) -> None:
        self.env = env
        self.n_duavs = muav if n_duavs is None else n_duavs
        #: The intruder has left the zone and is out of the mission (several intruders).
        self.gone = False
        self.cfg = cfg
        self.kin = kin
        self.muav = muav
        self.rng = rng
        first = kin.pos[muav].copy()
        self.latest: tuple[float, np.ndarray] = (0.0, first)
        self.previous: tuple[float, np.ndarray] | None = None
        #: Whether samples reach only the dUAVs within ``sense_range`` (``source = "sensed"``).
        self.sensed = cfg.source == "sensed"
        #: ``sensed``: the latest sample each dUAV observed itself (by id), or None.
        self.direct: list[Sighting | None] = [None] * self.n_duavs
        #: When a dUAV first got a sample (tick): 0 with ``global``, NaN while nobody has.
        self.first_seen = math.nan if self.sensed else 0.0
        if self.sensed:
            who = self._in_sight()
            self._observe(0.0, [first] * len(who), who)

    def _samples(self, k: int) -> list[np.ndarray]:
        """``k`` samples of the mUAV position now, each with its own noise.

        One for the shared feed (``global``); one per observing dUAV (``sensed``:
        its own sensor).
        """
        p = self.kin.pos[self.muav].copy()
        if self.cfg.noise > 0 and k:
            return list(p + self.rng.normal(0.0, self.cfg.noise, (k, 3)))
        return [p] * k

    def _in_sight(self) -> list[int]:
        """Ids of the live dUAVs within ``sense_range`` of the mUAV now (the kinematics' query)."""
        return self.kin.within_ids(self.muav, self.cfg.sense_range, self.n_duavs)

    def _observe(self, t: float, ps: list[np.ndarray], who: list[int]) -> None:
        """The dUAVs ``who`` observed their samples ``ps`` of time ``t`` (if still alive)."""
        alive = self.kin.alive
        got = [(i, p) for i, p in zip(who, ps, strict=True) if alive[i]]  # killed meanwhile
        if got and math.isnan(self.first_seen):
            self.first_seen = float(self.env.now)
        direct = self.direct
        for i, p in got:
            old = direct[i]
            direct[i] = (Sighting(t, p, math.nan, None) if old is None
                         else Sighting(t, p, old.t, old.pos))

    def _publish(self, t: float, p: np.ndarray) -> None:
        """The shared feed (``global``) gets sample ``p`` of time ``t``."""
        self.previous = self.latest
        self.latest = (t, p)

    def process(self):  # noqa: ANN201 - SimPy generator
        """Sampling loop (SimPy process)."""
        while True:
            yield self.env.timeout(self.cfg.interval)
            t = self.env.now
            if self.sensed:  # who sees it, and what each sees, when it is taken
                who = self._in_sight()
                publish = partial(self._observe, t, self._samples(len(who)), who)
            else:
                publish = partial(self._publish, t, self._samples(1)[0])
            if self.cfg.delay > 0:
                ev = self.env.timeout(self.cfg.delay)
                ev.callbacks.append(lambda _e, publish=publish: publish())
            else:
                publish()

    def age(self, now: float, node: Node) -> float:
        """Age (tick) of the mUAV sample ``node`` would act on now; NaN if it knows none."""
        if not self.sensed:
            return now - self.latest[0]
        s = node.peek_sighting()
        return math.nan if s is None else now - s.t

    def estimate(self) -> tuple[np.ndarray, np.ndarray | None, float]:
        """Latest sample, the previous one (or None) and their time gap (tick) (``global``)."""
        t1, p1 = self.latest
        if self.previous is None:
            return p1, None, 0.0
        t0, p0 = self.previous
        return p1, p0, t1 - t0
