"""Initial dUAV positions (SPEC 1): ``side`` (default), ``uniform``, ``ring``, ``file``."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from duavnet.config import Config
from duavnet.errors import ConfigError


def deploy(cfg: Config, rng: np.random.Generator) -> np.ndarray:
    """Initial dUAV positions, shape ``(n_duavs, 3)`` (u).

    ``side``: uniform in the slab ``y in [0, side_fraction * Ly]``. ``uniform``:
    uniform in the zone. ``ring``: evenly on a horizontal circle of radius
    ``0.4 * min(Lx, Ly)`` around the zone centre. ``file``: rows ``x,y,z`` from a
    CSV or ``.npy`` file.

    Args:
        cfg: Run configuration.
        rng: The run's ``deployment`` stream.

    Returns:
        Positions array.
    """
    n = cfg.swarm.n_duavs
    size = np.asarray(cfg.zone.size, dtype=float)
    kind = cfg.swarm.deployment
    if kind == "side":
        hi = size.copy()
        hi[1] = cfg.swarm.side_fraction * size[1]
        return rng.uniform(0.0, 1.0, (n, 3)) * hi
    if kind == "uniform":
        return rng.uniform(0.0, 1.0, (n, 3)) * size
    if kind == "ring":
        a = 2 * np.pi * np.arange(n) / n
        r = 0.4 * min(size[0], size[1])
        c = size / 2
        return np.stack([c[0] + r * np.cos(a), c[1] + r * np.sin(a), np.full(n, c[2])], axis=1)
    path = Path(cfg.swarm.deployment_file)
    try:
        pts = np.load(path) if path.suffix == ".npy" else np.loadtxt(path, delimiter=",", ndmin=2)
    except (OSError, ValueError) as e:
        raise ConfigError("swarm.deployment_file", str(path), "a readable CSV/NPY of x,y,z rows",
                          str(e)) from None
    if pts.shape != (n, 3):
        raise ConfigError("swarm.deployment_file", str(path),
                          f"{n} rows of 3 coordinates (swarm.n_duavs = {n})",
                          f"file has shape {pts.shape}")
    return pts.astype(float)
