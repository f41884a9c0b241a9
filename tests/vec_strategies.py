"""Hypothesis strategies of 3-vectors shared by the tests of the mission's float paths."""

from __future__ import annotations

import math

from hypothesis import strategies as st

#: A coordinate (u): finite, and wide enough for a zone and a formation around it.
COORD = st.floats(min_value=-5e3, max_value=5e3, allow_nan=False, width=64)
#: A 3-vector of coordinates, as a tuple.
VEC = st.tuples(COORD, COORD, COORD)


def unit(v: tuple[float, float, float]) -> tuple[float, float, float]:
    """``v`` scaled to length 1, or ``(0, 0, 1)`` for a vector too short to have a direction."""
    n = math.sqrt(sum(x * x for x in v))
    return tuple(x / n for x in v) if n > 1e-9 else (0.0, 0.0, 1.0)
