"""Latency models: when a transmission arrives."""

from __future__ import annotations

import numpy as np

from duavnet.channels import LATENCY_MODELS
from duavnet.channels.base import LatencyModel


@LATENCY_MODELS.register("fixed")
class FixedLatency(LatencyModel):
    """Every message takes ``channel.latency`` ticks."""

    name = "fixed"
    constant = True

    def delay(self, d: np.ndarray) -> np.ndarray:
        """Constant delay for every receiver."""
        return np.full(np.shape(d), self.cfg.latency)


@LATENCY_MODELS.register("distance")
class DistanceLatency(LatencyModel):
    """``base + d / speed + jitter``, drawn per message and receiver.

    Terms:
        base: ``channel.latency`` (tick).
        propagation: ``d / channel.propagation_speed``; left out when the speed is 0.
        jitter: ``channel.jitter`` with scale ``s`` = ``channel.jitter_scale``:
            ``none`` (0); ``uniform`` on ``[0, s]``; ``exponential`` with mean
            ``s``; ``normal`` ``N(0, s^2)`` conditioned on a total delay
            ``>= 0`` (truncated, by inverse-CDF sampling, one uniform per
            receiver), so no message arrives before it was sent.

    ``constant`` is True only without propagation term and without jitter; the
    model then equals ``fixed``.
    """

    name = "distance"

    def __init__(self, cfg, rng) -> None:  # noqa: D417
        super().__init__(cfg, rng)
        self.base = cfg.latency
        self.speed = cfg.propagation_speed
        self.jitter = cfg.jitter if cfg.jitter_scale > 0 else "none"
        self.scale = cfg.jitter_scale
        self.constant = self.speed <= 0 and self.jitter == "none"

    def delay(self, d: np.ndarray) -> np.ndarray:
        """Delays (tick) for receivers at distances ``d`` (u); all >= 0."""
        d = np.asarray(d, dtype=float)
        out = np.full(d.shape, self.base)
        if self.speed > 0:
            out = out + d / self.speed
        j, s = self.jitter, self.scale
        if j == "uniform":
            out = out + self.rng.uniform(0.0, s, d.shape)
        elif j == "exponential":
            out = out + self.rng.exponential(s, d.shape)
        elif j == "normal":
            from scipy.special import ndtr, ndtri  # here: 0.3 s to import

            lo = ndtr(-out / s)  # P(jitter < -deterministic part)
            u = lo + (1.0 - lo) * self.rng.random(d.shape)
            out = np.maximum(out + s * ndtri(u), 0.0)
        return out
