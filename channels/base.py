"""Channel model interfaces: range, latency and loss.

A channel is the composition of three independent, pluggable models, each
registered by name. Every method is vectorised over the receivers of one
transmission; randomness comes from the run's ``channel`` stream only.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from duavnet.plugins import Channel  # the composition the network uses (core)

if TYPE_CHECKING:
    from duavnet.config import ChannelConfig

__all__ = ["Channel", "LatencyModel", "LossModel", "RangeModel"]


class RangeModel(ABC):
    """Decides whether a receiver at distance ``d`` hears a transmission.

    Args:
        cfg: Channel configuration.
        rng: The run's channel stream.

    Attributes:
        max_range: Beyond this distance (u) nothing is ever received; the
            network uses it to find candidate receivers.
        deterministic: True if :meth:`received` depends on ``d`` only (no
            random draw); the network may then reuse its answers while the
            positions do not change.
        threshold: If not None, :meth:`received` is exactly ``d <= threshold``
            (implies ``deterministic``).
    """

    name: ClassVar[str] = ""
    max_range: float
    deterministic: bool = False
    threshold: float | None = None

    def __init__(self, cfg: ChannelConfig, rng: np.random.Generator) -> None:
        self.cfg = cfg
        self.rng = rng

    @abstractmethod
    def received(self, d: np.ndarray) -> np.ndarray:
        """Boolean mask: which receivers at distances ``d`` (u) hear the message."""

    def received_one(self, d: float) -> bool:
        """Whether one receiver at distance ``d`` (u) hears the message (as :meth:`received`)."""
        return bool(self.received(np.array([d]))[0])


class LatencyModel(ABC):
    """Per-message delay.

    Attributes:
        constant: True if the delay never depends on distance or chance; the
            network then delivers a broadcast to all receivers with one event.
    """

    name: ClassVar[str] = ""
    constant: bool = False

    def __init__(self, cfg: ChannelConfig, rng: np.random.Generator) -> None:
        self.cfg = cfg
        self.rng = rng

    @abstractmethod
    def delay(self, d: np.ndarray) -> np.ndarray:
        """Delays (tick) for receivers at distances ``d`` (u); all >= 0."""


class LossModel(ABC):
    """Random message loss per directed link.

    Attributes:
        never: True if :meth:`lost` always answers all-False without a random
            draw; the network then does not ask.
    """

    name: ClassVar[str] = ""
    never: bool = False

    def __init__(self, cfg: ChannelConfig, rng: np.random.Generator) -> None:
        self.cfg = cfg
        self.rng = rng

    @abstractmethod
    def lost(self, src: int, dst: np.ndarray, t: float) -> np.ndarray:
        """Boolean mask: which of the links ``src -> dst[i]`` lose this message at ``t``."""

