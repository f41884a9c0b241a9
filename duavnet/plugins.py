"""The plugin registries, and where their plugins live.

The core never imports the plugin packages :mod:`duavnet.protocols` and
:mod:`duavnet.channels`: it looks plugins up by name in the registries below,
which import their plugin modules (named here as data, in the manner of entry
points) the first time they are asked (:class:`duavnet.registry.Registry`). The
plugin packages re-export these registries (``duavnet.protocols.PROTOCOLS`` is
:data:`PROTOCOLS`) and their modules register into them on import. A plugin
module that fails to import is an error at the first lookup, never a silently
missing plugin.

The run's observers are named the same way (:data:`OBSERVERS`, ``module:class``
references in record-field order) and loaded by :func:`observer_classes`.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from duavnet.registry import Registry, load_object

if TYPE_CHECKING:
    from duavnet.channels.base import LatencyModel, LossModel, RangeModel
    from duavnet.config import ChannelConfig, Config
    from duavnet.observers import Observer
    from duavnet.protocols.base import ClusteringProtocol, MissionBehaviour

PROTOCOLS: Registry[type[ClusteringProtocol]] = Registry(
    "protocol", "protocol.name",
    plugins=("duavnet.protocols.khopca", "duavnet.protocols.balanced"))
MISSIONS: Registry[type[MissionBehaviour]] = Registry(
    "mission behaviour", "mission.name", plugins=("duavnet.protocols.mission",))
RANGE_MODELS: Registry[type[RangeModel]] = Registry(
    "range model", "channel.range_model", plugins=("duavnet.channels.range",))
LATENCY_MODELS: Registry[type[LatencyModel]] = Registry(
    "latency model", "channel.latency_model", plugins=("duavnet.channels.latency",))
LOSS_MODELS: Registry[type[LossModel]] = Registry(
    "loss model", "channel.loss", plugins=("duavnet.channels.loss",))

#: The observers of every run, ``module:class``, in the order their record fields appear.
OBSERVERS: tuple[str, ...] = (
    "duavnet.observers:PhysicsObserver",
    "duavnet.clusters:ClusterObserver",
    "duavnet.protocols.mission_observer:MissionObserver",
    "duavnet.invariants:InvariantMonitor",  # sim.check_invariants; records NaN when off
)


def observer_classes() -> tuple[type[Observer], ...]:
    """The classes :data:`OBSERVERS` names, imported once.

    Returns:
        The classes, in the order of :data:`OBSERVERS`.

    Raises:
        ImportError: A module cannot be imported (a broken plugin is an error).
        AttributeError: The module has no such class.
    """
    return _load_all(OBSERVERS)


@functools.cache
def _load_all(refs: tuple[str, ...]) -> tuple[Any, ...]:
    return tuple(load_object(r) for r in refs)


@dataclass
class Channel:
    """A range, a latency and a loss model, used together by the network."""

    range: RangeModel
    latency: LatencyModel
    loss: LossModel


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


def check_plugin_names(cfg: Config) -> None:
    """Check a configuration's plugin names against their registries.

    Raises:
        UnknownNameError: A name no registry holds (with a did-you-mean).
    """
    from duavnet.muav import BEHAVIOURS

    PROTOCOLS.get(cfg.protocol.name)
    MISSIONS.get(cfg.mission.name)
    BEHAVIOURS.get(cfg.muav.behaviour)
    RANGE_MODELS.get(cfg.channel.range_model)
    LATENCY_MODELS.get(cfg.channel.latency_model)
    LOSS_MODELS.get(cfg.channel.loss)
