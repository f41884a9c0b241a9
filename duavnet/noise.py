"""Coherent 1-D gradient (Perlin) noise, vectorised over many streams.

Each UAV has three independent streams (one per axis). A stream is a table of
random gradients at integer lattice points; the value at ``x`` blends the two
neighbouring gradients with Perlin's quintic fade. The raw range of 1-D Perlin
noise is [-0.5, 0.5]; it is scaled by 2 and clipped to [-1, 1].
"""

from __future__ import annotations

import math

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
        return self._values(t * self.frequency + self.offset)

    def block(self, times: np.ndarray) -> np.ndarray:
        """The values at several times at once, shape ``(len(times), n_streams)``.

        Row ``k`` is ``self(times[k])`` bit for bit: every operation is
        elementwise, the same IEEE operations on a longer array.
        """
        return self._values(np.asarray(times, dtype=float)[:, None] * self.frequency
                            + self.offset)

    def _values(self, x: np.ndarray) -> np.ndarray:
        """The values at the lattice coordinates ``x = t * frequency + offset`` (any shape)."""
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


#: :class:`NoiseAhead` computes about this many values per block (few streams: many steps).
AHEAD_VALUES = 16384
#: At most this many steps per block.
AHEAD_STEPS = 64


class NoiseAhead:
    """``scale * field(t)`` of the coming steps, computed for many steps at once.

    One reason: a small swarm's wobble is some 60 streams, and one evaluation
    of the field costs about twenty numpy calls whatever its length; the
    mobility step asks for the times ``t, t + dt, (t + dt) + dt, ...`` (each
    the float SimPy's clock reaches), so a block of them is computed by one
    :meth:`PerlinField.block` and served row by row. A time off that sequence
    is computed alone (:meth:`PerlinField.__call__`), and a block starts at the
    second time of a regular sequence. Rows are read-only views of their block.

    Args:
        field: The noise field.
        scale: Per-stream factor, shape ``(n_streams,)``.
    """

    __slots__ = ("_field", "_scale", "_times", "_rows", "_k", "_next", "_steps")

    def __init__(self, field: PerlinField, scale: np.ndarray) -> None:
        self._field = field
        self._scale = np.asarray(scale, dtype=float)
        self._times: list[float] = []
        self._rows: np.ndarray | None = None
        self._k = 0
        self._next = math.nan
        self._steps = max(2, min(AHEAD_STEPS, AHEAD_VALUES // max(1, len(self._scale))))

    def at(self, t: float, dt: float) -> np.ndarray:
        """``scale * field(t)`` (bit for bit), for a step of length ``dt`` ending at ``t``."""
        k = self._k
        times = self._times
        if k < len(times) and times[k] == t:
            self._k = k + 1
            return self._rows[k]  # type: ignore[index]
        if t != self._next:  # off the sequence: this time alone
            self._next = t + dt
            return self._scale * self._field(t)
        times = [t]
        for _ in range(self._steps - 1):
            times.append(times[-1] + dt)
        rows = self._scale * self._field.block(np.array(times))
        rows.flags.writeable = False
        self._times, self._rows, self._k = times, rows, 1
        self._next = times[-1] + dt
        return rows[0]
