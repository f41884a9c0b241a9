"""The replay payload's pure parts: which frames are kept, and the position quantisation."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from duavnet.replay import frame_selection, quantise_positions


@given(st.integers(1, 5000), st.integers(2, 600))
def test_frame_selection_is_evenly_spaced_bounded_and_keeps_the_last(n_frames, max_frames):
    sel = frame_selection(n_frames, max_frames)
    assert sel[0] == 0 and sel[-1] == n_frames - 1
    assert len(sel) <= max_frames and len(sel) == len(set(sel.tolist()))
    assert (np.diff(sel) > 0).all()
    if n_frames <= max_frames:
        assert sel.tolist() == list(range(n_frames))  # nothing dropped
    stride = -(-n_frames // max_frames)
    assert (np.diff(sel)[:-1] == stride).all()  # even spacing up to the last frame


def test_frame_selection_needs_two_frames():
    with pytest.raises(ValueError, match="max_frames must be >= 2"):
        frame_selection(10, 1)


def test_quantised_positions_decode_within_half_a_step_and_mark_the_absent():
    rng = np.random.default_rng(5)
    pos = rng.uniform(-40.0, 520.0, size=(6, 4, 3))
    pos[2, 1] = np.nan  # absent in one frame
    zone = np.array([500.0, 400.0, 300.0])
    q, lo, scale = quantise_positions(pos, zone)
    assert q.dtype == np.uint16 and q[2, 1].tolist() == [65535] * 3
    np.testing.assert_array_equal(lo, np.minimum(np.nanmin(pos, axis=(0, 1)), 0.0))
    hi = np.maximum(np.nanmax(pos, axis=(0, 1)), zone)
    np.testing.assert_allclose(scale, (hi - lo) / 65534)
    ok = np.isfinite(pos).all(axis=2)
    err = np.abs(lo + q * scale - pos)[ok]
    assert (err <= scale / 2 + 1e-9).all()
    assert (q[ok] < 65535).all()
