"""The resister's small fast paths equal their plain reference paths, bit for bit.

``Resister._near_faces`` tests its six comparisons before building the list
(``_near_faces_full``), and ``escape_choice`` takes the caller's
``close.tolist()``; compared with hypothesis on points near and across the
faces (NaN and infinities too) and on whole escapes.
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from duavnet.config import load_config
from duavnet.direction_scan import escape_choice
from duavnet.muav import BEHAVIOURS, ESCAPE_DIRECTIONS, closed_by_walls, face_dots

_ZONE = "zone.size=[1000.0, 1000.0, 1000.0]"
_coord = st.one_of(
    st.floats(-100.0, 1100.0),
    st.sampled_from([0.0, -0.0, 30.0, 60.0, 940.0, 970.0, 1000.0, 59.999999999999,
                     60.000000000001, 940.0000000000001, math.nan, math.inf, -math.inf]))


def _resister(margin: str):
    cfg = load_config(overrides=[_ZONE, f"muav.border_margin={margin}"])
    return BEHAVIOURS.get("resister")(cfg, np.random.default_rng(0))


@settings(max_examples=400, deadline=None)
@given(a=st.tuples(_coord, _coord, _coord), margin=st.sampled_from(["wind", "threshold"]))
def test_near_faces_equals_the_full_list(a, margin):
    beh = _resister(margin)
    assert beh._near_faces(list(a)) == beh._near_faces_full(list(a))


def test_near_faces_full_is_the_comprehension():
    beh = _resister("wind")
    m = beh.margin
    for a in ([500.0, 500.0, 500.0], [m - 1.0, 500.0, 1000.0 - m + 1.0], [0.0, 0.0, 0.0]):
        want = [(axis, high) for axis, ai in enumerate(a)
                for high, dist in ((0, ai), (1, 1000.0 - ai)) if dist < m]
        assert beh._near_faces(a) == want


_unit = st.tuples(st.floats(-1.0, 1.0), st.floats(-1.0, 1.0), st.floats(-1.0, 1.0)).filter(
    lambda v: 0.1 < math.hypot(*v))


@settings(max_examples=200, deadline=None)
@given(bear=st.lists(_unit, min_size=1, max_size=20), bits=st.integers(1, 2**20 - 1),
       walled=st.booleans())
def test_escape_choice_with_the_callers_list(bear, bits, walled):
    b = np.array(bear)
    b /= np.sqrt(np.add.reduce(b * b, axis=1))[:, None]
    close = np.array([bool(bits >> j & 1) for j in range(len(b))])
    if not close.any():
        close[0] = True
    faces = ((0, 0), (2, 1))
    rows = [face_dots(axis, high) for axis, high in faces]
    walls = closed_by_walls(faces) if walled else None
    assert escape_choice(b, close, ESCAPE_DIRECTIONS, rows, walls, close.tolist()) == \
        escape_choice(b, close, ESCAPE_DIRECTIONS, rows, walls)
