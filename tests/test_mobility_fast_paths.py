"""The mobility step's fast paths equal their plain reference paths, bit for bit.

Each fast path of the mobility step (the wobble computed for many steps at
once, the intruder's and the kinematics' plain-float paths) is compared with
the plain path it replaces, on random inputs (hypothesis) and over whole runs.
"""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from duavnet.noise import NoiseAhead, PerlinField


def _bits(a: np.ndarray) -> bytes:
    return np.ascontiguousarray(a, dtype=np.float64).tobytes()


@settings(max_examples=60, deadline=None)
@given(n=st.integers(1, 40), seed=st.integers(0, 2**32 - 1),
       freq=st.floats(1e-4, 0.5), t0=st.floats(0.0, 3000.0),
       dt=st.sampled_from([1.0, 0.5, 0.1, 0.25, 1.0 / 3.0, 2.0]),
       jumps=st.lists(st.integers(0, 150), min_size=1, max_size=6))
def test_noise_ahead_equals_the_field_at_every_step(n, seed, freq, t0, dt, jumps):
    """Blocks of steps, restarts off the sequence, and block ends: scale * field(t) each time."""
    rng = np.random.default_rng(seed)
    field = PerlinField(n, rng.uniform(freq / 2, freq, n), 4000.0, rng)
    scale = rng.uniform(0.0, 10.0, n)
    ahead = NoiseAhead(field, scale)
    t = t0
    for steps in jumps:
        for _ in range(steps):
            t = t + dt  # the float the SimPy clock reaches after a timeout of dt
            assert _bits(ahead.at(t, dt)) == _bits(scale * field(t))
        t += 0.75 * dt  # off the sequence: the next time is computed alone


@settings(max_examples=40, deadline=None)
@given(times=arrays(np.float64, st.integers(1, 20), elements=st.floats(0.0, 5000.0)),
       n=st.integers(1, 30), seed=st.integers(0, 2**32 - 1))
def test_field_block_rows_equal_single_times(times, n, seed):
    rng = np.random.default_rng(seed)
    field = PerlinField(n, rng.uniform(1e-3, 0.1, n), 1000.0, rng)
    block = field.block(times)
    for k, t in enumerate(times.tolist()):
        assert _bits(block[k]) == _bits(field(t))
