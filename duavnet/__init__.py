"""duavnet: a discrete-event network simulator for UAV defense swarms.

Quick use::

    from duavnet import load_config, run
    record = run(load_config(overrides=["swarm.n_duavs=30"], seed=1))
"""

from duavnet.config import Config, build_config, load_config
from duavnet.errors import ConfigError, DuavnetError
from duavnet.simulation import Simulation, run

__version__ = "0.1.0"

__all__ = [
    "Config",
    "ConfigError",
    "DuavnetError",
    "Simulation",
    "build_config",
    "load_config",
    "run",
]
