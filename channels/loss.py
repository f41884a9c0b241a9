"""Loss models: which transmissions are lost on a link."""

from __future__ import annotations

import numpy as np

from duavnet.channels import LOSS_MODELS
from duavnet.channels.base import LossModel


@LOSS_MODELS.register("none")
class NoLoss(LossModel):
    """A reliable channel (the paper's assumption)."""

    name = "none"

    def lost(self, src: int, dst: np.ndarray, t: float) -> np.ndarray:
        """Nothing is lost."""
        return np.zeros(len(dst), dtype=bool)


@LOSS_MODELS.register("bernoulli")
class BernoulliLoss(LossModel):
    """Each message on each link is lost independently with ``channel.loss_p``."""

    name = "bernoulli"

    def lost(self, src: int, dst: np.ndarray, t: float) -> np.ndarray:
        """Independent Bernoulli(p) draws, one per receiver."""
        p = self.cfg.loss_p
        if p <= 0.0:
            return np.zeros(len(dst), dtype=bool)
        return self.rng.random(len(dst)) < p
