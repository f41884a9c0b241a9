"""Channel models, chosen by name in ``[channel]``: range, latency and loss.

Registries:
    RANGE_MODELS: key ``channel.range_model``.
    LATENCY_MODELS: key ``channel.latency_model``.
    LOSS_MODELS: key ``channel.loss``.

The registries and :func:`make_channel` live in the core (:mod:`duavnet.plugins`),
which names this package's modules and imports them at the first lookup; each
registers its models.
"""

from __future__ import annotations

from duavnet.channels.base import Channel, LatencyModel, LossModel, RangeModel
from duavnet.plugins import LATENCY_MODELS, LOSS_MODELS, RANGE_MODELS, make_channel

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
