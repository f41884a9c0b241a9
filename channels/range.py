"""Range models: who can hear a transmission."""

from __future__ import annotations

import numpy as np

from duavnet.channels import RANGE_MODELS
from duavnet.channels.base import RangeModel


@RANGE_MODELS.register("unit_disk")
class UnitDisk(RangeModel):
    """Unit disk: received iff ``d <= channel.range``."""

    name = "unit_disk"

    def __init__(self, cfg, rng) -> None:  # noqa: D417
        super().__init__(cfg, rng)
        self.max_range = cfg.range

    def received(self, d: np.ndarray) -> np.ndarray:
        """Mask ``d <= range``."""
        return np.asarray(d) <= self.max_range
