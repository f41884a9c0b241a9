"""duavnet: a discrete-event network simulator for UAV defense swarms.

Quick use::

    from duavnet import load_config, run
    record = run(load_config(overrides=["swarm.n_duavs=30"], seed=1))
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from duavnet.errors import ConfigError, DuavnetError

if TYPE_CHECKING:
    from duavnet.config import Config, build_config, load_config
    from duavnet.simulation import Simulation, run

__version__ = "0.1.0"

#: The names imported on first use (PEP 562), so that ``import duavnet.cli``
#: does not import numpy: the command sets numpy's BLAS threads first (:mod:`duavnet.cli`).
_LAZY = {"Config": "duavnet.config", "build_config": "duavnet.config",
         "load_config": "duavnet.config", "Simulation": "duavnet.simulation",
         "run": "duavnet.simulation"}


def __getattr__(name: str) -> Any:
    """The names of :data:`_LAZY` (configuration, simulation), imported on first use."""
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'duavnet' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value

__all__ = [
    "Config",
    "ConfigError",
    "DuavnetError",
    "Simulation",
    "build_config",
    "load_config",
    "run",
]
