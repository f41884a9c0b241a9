"""Link-break detection: the closed forms against the real NeighborTable, and their shape."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from duavnet.linkbreaks import (
    detection_delay,
    detection_delay_expected,
    false_breaks,
    false_breaks_expected,
)


def test_closed_forms_reference_values():
    # 1000 (1 - p) p^k and k - p / (1 - p), by hand
    assert false_breaks_expected(3, 0.2) == pytest.approx(1000 * 0.8 * 0.008)  # 6.4
    assert false_breaks_expected(6, 0.2) == pytest.approx(1000 * 0.8 * 0.2 ** 6)  # 0.0512
    assert false_breaks_expected(6, 0.0) == 0.0
    assert detection_delay_expected(6, 0.2) == pytest.approx(5.75)
    assert detection_delay_expected(3, 0.5) == pytest.approx(2.0)
    assert detection_delay_expected(4, 1.0) == math.inf
    # half-way between whole timeouts: the mean of the two rates
    assert false_breaks_expected(3.5, 0.3) == pytest.approx(
        (false_breaks_expected(3, 0.3) + false_breaks_expected(4, 0.3)) / 2)


@pytest.mark.parametrize("k,p", [(3, 0.2), (2, 0.5)])
def test_measured_false_breaks_match_the_closed_form(k, p):
    """The real NeighborTable, 40 000 ticks: within 4 Poisson standard deviations."""
    ticks = 40_000
    got = false_breaks(k, p, ticks, np.random.default_rng(7))
    want = false_breaks_expected(k, p)
    sd = 1000 * math.sqrt(want * ticks / 1000) / ticks
    assert abs(got - want) < 4 * sd, (got, want)


def test_measured_delay_matches_the_closed_form():
    got = detection_delay(4, 0.3, 1500, np.random.default_rng(8))
    # s.d. of one delay is below 1.5 ticks here: 4 s.e. of 1500 trials < 0.16
    assert got == pytest.approx(detection_delay_expected(4, 0.3), abs=0.16)


@given(k=st.integers(1, 20), p=st.floats(0.0, 0.95))
def test_a_longer_timeout_breaks_less_and_detects_later(k, p):
    assert false_breaks_expected(k + 1, p) <= false_breaks_expected(k, p)
    assert detection_delay_expected(k + 1, p) == pytest.approx(detection_delay_expected(k, p) + 1)
    assert 0.0 <= false_breaks_expected(k, p) <= 1000.0
