"""Channel models, chosen by name in ``[channel]``: range, latency and loss.

Registries:
    RANGE_MODELS: key ``channel.range_model``.
    LATENCY_MODELS: key ``channel.latency_model``.
    LOSS_MODELS: key ``channel.loss``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from duavnet.channels.base import Channel, LatencyModel, LossModel, RangeModel
from duavnet.registry import Registry

if TYPE_CHECKING:
    from duavnet.config import ChannelConfig

RANGE_MODELS: Registry[type[RangeModel]] = Registry("range model", "channel.range_model")
LATENCY_MODELS: Registry[type[LatencyModel]] = Registry("latency model", "channel.latency_model")
LOSS_MODELS: Registry[type[LossModel]] = Registry("loss model", "channel.loss")

from duavnet.channels import latency as _latency  # noqa: E402,F401  (registers models)
from duavnet.channels import loss as _loss  # noqa: E402,F401
from duavnet.channels import range as _range  # noqa: E402,F401


def make_channel(cfg: ChannelConfig, rng: np.random.Generator) -> Channel:
    """Instantiate the channel named by ``cfg``.

    Args:
        cfg: Channel configuration (already validated).
        rng: The run's ``channel`` stream, shared by the three models.

    Returns:
        The composed channel.
    """
    return Channel(
        range=RANGE_MODELS.get(cfg.range_model)(cfg, rng),
        latency=LATENCY_MODELS.get(cfg.latency_model)(cfg, rng),
        loss=LOSS_MODELS.get(cfg.loss)(cfg, rng),
    )


__all__ = [
    "Channel",
    "LATENCY_MODELS",
    "LOSS_MODELS",
    "LatencyModel",
    "LossModel",
    "RANGE_MODELS",
    "RangeModel",
    "make_channel",
]
