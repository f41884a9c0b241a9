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
