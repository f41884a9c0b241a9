"""Coherent 1-D gradient (Perlin) noise, vectorised over many streams.

Each UAV has three independent streams (one per axis). A stream is a table of
random gradients at integer lattice points; the value at ``x`` blends the two
neighbouring gradients with Perlin's quintic fade. The raw range of 1-D Perlin
noise is [-0.5, 0.5]; it is scaled by 2 and clipped to [-1, 1].
"""

from __future__ import annotations

import numpy as np


def _fade(f: np.ndarray) -> np.ndarray:
    return f * f * f * (f * (f * 6.0 - 15.0) + 10.0)


class PerlinField:
    """Many independent 1-D Perlin noise streams.

    Args:
        n_streams: Number of streams.
        frequency: Lattice cells per tick for each stream (shape ``(n_streams,)`` or scalar).
        horizon: Largest time that will be sampled (tick); sets the table length.
        rng: Generator for gradients and per-stream offsets.
    """

    def __init__(
        self,
        n_streams: int,
        frequency: np.ndarray | float,
        horizon: float,
        rng: np.random.Generator,
    ) -> None:
        self.frequency = np.broadcast_to(np.asarray(frequency, dtype=float), (n_streams,)).copy()
        self.offset = rng.uniform(0.0, 1.0, n_streams)
        n_cells = int(np.ceil(horizon * float(self.frequency.max()) + 2)) + 2
        # Drawn lattice point by lattice point (all streams' gradients at cell 0,
        # then at cell 1, ...), so the gradient of a stream at a cell does not
        # depend on the horizon: a run with a shorter sim.max_time is a prefix
        # of a longer one.
        self.gradients = np.ascontiguousarray(rng.uniform(-1.0, 1.0, (n_cells, n_streams)).T)
        self._rows = np.arange(n_streams)
        self._row_base = self._rows * n_cells

    def __call__(self, t: float) -> np.ndarray:
        """Noise values in [-1, 1] of every stream at time ``t`` (tick)."""
        x = t * self.frequency + self.offset
        n_cells = self.gradients.shape[1]
        x = np.mod(x, n_cells - 1)
        i0 = np.floor(x).astype(np.int64)
        f = x - i0
        # == gradients[rows, i0] and [rows, i0 + 1], by flat index (cheaper)
        flat_i = self._row_base + i0
        flat = self.gradients.reshape(-1)
        g0 = flat.take(flat_i)
        flat_i += 1
        g1 = flat.take(flat_i)
        u = _fade(f)
        v = (1.0 - u) * (g0 * f) + u * (g1 * (f - 1.0))
        v *= 2.0
        # == np.clip(2 v, -1, 1) (min of max, NaN kept), without its wrapper
        np.maximum(v, -1.0, out=v)
        return np.minimum(v, 1.0, out=v)
