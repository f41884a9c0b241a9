"""The vectorised round benchmark's table merge against a plain dict of links."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from benchmarks.round_floor import merge_links, round_floor

rounds = st.lists(st.sets(st.integers(0, 60), max_size=25), min_size=1, max_size=12)


@settings(max_examples=200, deadline=None)
@given(rounds, st.sampled_from([0.0, 1.0, 2.5, 6.0]))
def test_merge_equals_a_dict_of_last_heard_times(heard_per_round, timeout):
    keys, heard = np.empty(0, np.int64), np.empty(0, np.float64)
    plain: dict[int, float] = {}
    for t, links in enumerate(heard_per_round):
        keys, heard = merge_links(keys, heard, np.array(sorted(links)[::-1], np.int64),
                                  float(t), timeout)
        plain.update({k: float(t) for k in links})
        plain = {k: h for k, h in plain.items() if t - h <= timeout}
        assert keys.tolist() == sorted(plain)
        assert heard.tolist() == [plain[k] for k in sorted(plain)]


def test_round_floor_measures_the_degree_asked_for():
    _, _, degree = round_floor(300, 12.0, rounds=1)
    assert 6.0 < degree < 13.0
