"""The report's pure decisions on small hand-built numbers, against independent expectations."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats

from duavnet.report.build import overall_outcome
from duavnet.report.collapse import (
    decide_collapse,
    decide_success_trend,
    render_collapse,
    render_success_trend,
)
from duavnet.report.network_sections import Outcome, aside_met, classify, lone_met
from duavnet.report.paper_sections import ad_agrees, near_fail, spread
from duavnet.report.provenance import source_path
from duavnet.report.resilience import decide_breaks
from duavnet.report.statistics import fisher_less, mean_difference
from duavnet.report.timeouts import TimeoutRow, decide_timeout, render_timeout
from duavnet.report.trends import (
    check_trend,
    check_values,
    decide_fail,
    decide_slope,
    derived_checks,
)


# --------------------------------------------------------------------------- collapse
def test_collapse_is_the_first_low_and_significant_level_in_increasing_x():
    # the sweep lists 0.9 before 0.7; the collapse is at 0.7, the first in increasing x
    c = decide_collapse([0.0, 0.9, 0.5, 0.7], [30, 0, 28, 10], [30, 30, 30, 30])
    assert c.status == "collapses" and c.levels[c.at][0] == 0.7
    # one-sided Fisher = hypergeometric lower tail: 10 of the 40 successes fall in 30 draws
    assert c.p_value == pytest.approx(stats.hypergeom.cdf(10, 60, 40, 30))
    text = render_collapse(c, "")
    assert text.startswith("collapses at 0.7 (success 10/30 = 33 %, against 30/30 at 0")


def test_a_low_level_that_is_not_significant_does_not_collapse():
    # 2/6 against 3/6: below 50 % but p = 0.5 (hypergeometric), so no collapse
    assert stats.hypergeom.cdf(2, 12, 5, 6) > 0.05
    c = decide_collapse([0, 1, 2], [3, 4, 2], [6, 6, 6])
    assert c.status == "does not collapse" and c.at is None
    assert render_collapse(c, "u").startswith("does not collapse up to 2 u (success 2/6 = 33 %)")


def test_collapse_names_a_recovery_and_needs_a_baseline():
    c = decide_collapse([0, 0.3, 0.5], [20, 5, 15], [20, 20, 20])
    assert c.levels[c.at][0] == 0.3 and c.recovers == (0.5,)
    assert "back at 50 % or more at 0.5" in render_collapse(c, "")
    assert decide_collapse([0, 1], [0, 0], [0, 10]).status == "no data"


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 20), st.lists(st.tuples(st.integers(0, 20), st.integers(1, 20)),
                                    min_size=1, max_size=6))
def test_collapse_rule_against_a_direct_reading(base_n, levels):
    """Property: the verdict equals the rule read directly over the levels."""
    levels = [(min(k, n), n) for k, n in levels]
    xs = [0.0] + [float(i + 1) for i in range(len(levels))]
    c = decide_collapse(xs, [base_n] + [k for k, _ in levels], [base_n] + [n for _, n in levels])
    first = next((i for i, (k, n) in enumerate(levels) if k / n < 0.5
                  and stats.hypergeom.cdf(k, n + base_n, k + base_n, n) < 0.05), None)
    assert c.at == first
    assert c.status == ("does not collapse" if first is None else "collapses")


# --------------------------------------------------------------------------- success trend
def test_success_trend_falls_rises_or_shows_none():
    x = np.repeat([0.0, 0.5, 1.0], 20)
    falling = np.concatenate([np.ones(20), np.r_[np.ones(10), np.zeros(10)], np.zeros(20)])
    t = decide_success_trend(x, falling.astype(bool))
    ref = stats.linregress(x, falling)
    assert t.outcome == "falls" and t.slope.slope == pytest.approx(ref.slope)  # -1 per unit
    assert "falls significantly from 0 to 1 (slope -100" in render_success_trend(t, 0, 1, "")
    t = decide_success_trend(x, falling[::-1].astype(bool))
    assert t.outcome == "rises" and "(reversed)" in render_success_trend(t, 0, 1, "")
    assert decide_success_trend(x, np.ones(60, bool)).outcome == "no significant trend"
    assert decide_success_trend([0.0, 1.0], [True, False]).outcome == "not measurable"


# --------------------------------------------------------------------------- breaks at
def test_breaks_at_the_first_violation_in_sweep_order():
    v = decide_breaks([20, 20, 20, 20], [1.0, 0.95, 0.85, 1.0], [400, 420, 430, 410])
    assert (v.status, v.broken, v.last_ok, v.success_low) == ("breaks", 2, 1, True)
    v = decide_breaks([20, 20], [1.0, 1.0], [400, math.nan])
    assert v.no_success and v.broken == 1 and v.last_ok is None
    v = decide_breaks([20, 20], [1.0, 1.0], [400, 601])  # +50.25 %
    assert v.too_slow and not v.success_low
    assert decide_breaks([20, 20], [1.0, 0.9], [400, 600]).status == "holds"  # on the bounds


# --------------------------------------------------------------------------- trends
def _rows(x, y):
    return pd.DataFrame({"x": x, "status": "ok", "success": True, "mission_time": y})


XS = [50, 75, 100, 150, 200, 300]


def test_diminishing_returns_steep_then_flat():
    rng = np.random.default_rng(1)
    x = np.repeat(np.array(XS, float), 12)
    means = {50: 2400, 75: 1900, 100: 1500, 150: 1300, 200: 1280, 300: 1250}
    y = np.array([means[int(v)] for v in x]) + rng.normal(0, 60, x.size)
    v = decide_slope("decreasing_saturating", x, y)
    sat = v.saturation
    assert (sat.lo, sat.mid, sat.hi) == (50, 150, 300)  # the middle is the 4th of 6 values
    # the Welch interval, independently from scipy
    ref = stats.ttest_ind(y[x == 150], y[x == 50], equal_var=False).confidence_interval(0.95)
    assert (sat.first.low, sat.first.high) == pytest.approx((ref.low, ref.high))
    assert sat.first.diff == pytest.approx(y[x == 150].mean() - y[x == 50].mean())
    assert v.outcome == "appears" and sat.diminishing


def test_a_straight_decline_has_no_diminishing_returns_and_a_rise_is_reversed():
    rng = np.random.default_rng(2)
    x = np.repeat(np.array(XS, float), 12)
    line = 3000 - 5 * x + rng.normal(0, 40, x.size)  # -500 then -750: not smaller
    v = decide_slope("decreasing_saturating", x, line)
    assert v.outcome == "partly" and not v.saturation.diminishing
    v = decide_slope("decreasing_saturating", x, 1000 + 3 * x + rng.normal(0, 40, x.size))
    assert v.outcome == "reversed"
    sweep = {"name": "r", "label": "range", "unit": "u"}
    table = pd.DataFrame({"x": XS})
    out, text = check_trend({"metric": "mission_time", "expect": "decreasing_saturating"},
                            sweep, table, _rows(x, line))
    assert out == "partly" and "from 50 u to 150 u -" in text and "then from 150 u to 300 u" in text
    assert "no diminishing returns (the second change is not smaller than the first)" in text


def test_time_to_success_counts_failures_at_the_limit_and_reverses_survivorship_bias():
    # short range: few successes, and those few are fast; long range: all succeed, slower
    rng = np.random.default_rng(3)
    x = np.repeat(np.array(XS, float), 20)
    won = np.ones(x.size, bool)
    won[x == 50] = rng.random(20) < 0.3
    won[x == 75] = rng.random(20) < 0.6
    t = 1200 + 2 * x + rng.normal(0, 50, x.size)
    rows = pd.DataFrame({"x": x, "status": "ok", "success": won,
                         "mission_time": np.where(won, t, np.nan),
                         "end_time": np.where(won, t, 4000.0)})
    table = pd.DataFrame({"x": XS, "success_rate": [won[x == v].mean() for v in XS]})
    sweep = {"name": "r", "label": "range", "unit": "u"}
    checks = derived_checks([{"metric": "mission_time", "expect": "decreasing_saturating"},
                             {"metric": "success", "expect": "fails_below", "at": 40}], table)
    assert [c["metric"] for c in checks] == ["mission_time", "time_to_success", "success"]
    assert checks[1]["derived"] and checks[1]["expect"] == "decreasing_saturating"
    data, y = check_values("time_to_success", rows)
    expect = np.where(won, t, 4000.0)
    assert len(data) == x.size and np.array_equal(y.to_numpy(), expect)
    assert check_trend(checks[0], sweep, table, rows)[0] != "appears"  # successes only rise
    out, text = check_trend(checks[1], sweep, table, rows)
    ref = expect[x == 150].mean() - expect[x == 50].mean()
    assert out == "appears" and f"{ref:.1f}" in text


def test_a_success_slope_is_in_percentage_points():
    # success falls from every run to none across x = 0..1: about -100 points per unit
    x = np.repeat(np.linspace(0.0, 1.0, 5), 10)
    won = np.concatenate([np.arange(10) < k for k in (10, 8, 5, 2, 0)])
    rows = pd.DataFrame({"x": x, "status": "ok", "success": won})
    data, y = check_values("success", rows)
    assert np.array_equal(y.to_numpy(), np.where(won, 100.0, 0.0))
    slope = np.polyfit(x, np.where(won, 100.0, 0.0), 1)[0]
    table = pd.DataFrame({"x": np.linspace(0.0, 1.0, 5)})
    sweep = {"name": "l", "label": "loss", "unit": ""}
    out, text = check_trend({"metric": "success", "expect": "decreasing"}, sweep, table, rows)
    assert out == "appears" and f"slope {slope:.3f} percentage points per unit" in text


def test_no_censored_twin_when_every_run_succeeds():
    table = pd.DataFrame({"x": XS, "success_rate": 1.0})
    checks = [{"metric": "mission_time", "expect": "increasing"}]
    assert derived_checks(checks, table) == checks


def test_mean_difference_without_enough_values():
    d = mean_difference([1.0], [3.0, 5.0])
    assert d.diff == 3.0 and math.isnan(d.low) and d.sign == 0
    assert math.isnan(mean_difference([], [1.0]).diff)


def test_fails_above_and_the_first_point_beyond():
    xs = [20, 30, 40, 50, 60, 70, 80]
    v = decide_fail("fails_above", 60, xs, [1, 1, 1, 1, 0.9, 0.1, 0.0])
    assert v.outcome == "appears"
    nf = near_fail("fails_above", 60, xs, [30, 30, 30, 30, 27, 3, 0], [30] * 7)
    assert (nf.x, nf.successes, nf.met) == (70, 3, True)
    nf = near_fail("fails_below", 40, [20, 30, 40, 50], [0, 12, 30, 30], [30] * 4)
    assert (nf.x, nf.met) == (30, False)  # 40 % > 30 %
    assert near_fail("fails_below", 40, [40, 50], [1, 1], [1, 1]) is None
    v = decide_fail("fails_below", 40, [20, 30, 40, 50], [0.0, 0.6, 0.2, 1.0])
    assert v.outcome == "partly" and v.still_ok == (30,) and v.fail_inside == (40,)


def test_spread_and_normality_against_the_paper():
    sp = spread([2, 2, 3, 3, 4], [100.0, 120.0, 130.0, 130.0, 90.0])
    assert (sp.low, sp.high) == (90.0, 130.0) and sp.fraction == pytest.approx(40 / 110)
    assert ad_agrees(0.0002) is False and ad_agrees(0.3) is True
    assert ad_agrees(math.nan) is None


def test_overall_outcome():
    assert overall_outcome(["appears", "reversed"]) == "is reversed"
    assert overall_outcome(["appears", "appears"]) == "appears"
    assert overall_outcome(["not measurable", "not measurable"]) == "cannot be measured"
    assert overall_outcome(["does not appear", "not measurable"]) == "appears partly"


# --------------------------------------------------------------------------- timeouts
def _timeouts(succ, conv):
    return [TimeoutRow(float(k), 0.2, 30, s, c, 1300.0) for k, s, c in
            zip([3, 4, 6, 8, 12], succ, conv, strict=True)]


def test_the_shortest_timeout_that_breaks_rarely_and_loses_nothing():
    # false breaks at p = 0.2: 6.4, 1.28, 0.051, 0.002, ~0 per 1000 ticks
    rows = _timeouts([10, 25, 28, 28, 27], [0, 20, 29, 30, 30])
    v = decide_timeout(rows, 6.0)
    assert v.worse == (3.0, 4.0) and v.favoured == 6.0 and v.by_rule
    text = " ".join(render_timeout(v, "beacons"))
    assert "favour a neighbour timeout of 6 beacons" in text and "this is the default" in text
    assert "converged (stable for sim.stable_window) in 29 of 30 runs (97 %" in text
    assert "target at least 90 %: met" in text
    v = decide_timeout(rows, 8.0)
    assert "this is not the default, 8 beacons" in " ".join(render_timeout(v, "beacons"))
    assert "in 30 of 30 runs" in " ".join(render_timeout(v, "beacons"))


def test_a_timeout_that_loses_success_is_passed_over():
    # k = 6 converges in 18/30 only (p = 0.0001 against 30/30): 8 is favoured
    assert fisher_less(18, 30, 30, 30) < 0.05
    v = decide_timeout(_timeouts([10, 25, 27, 28, 28], [0, 20, 18, 30, 30]), 6.0)
    assert v.favoured == 8.0 and 6.0 in v.worse
    assert "not met" in " ".join(render_timeout(v, "beacons"))  # 18/30 at the default
    assert decide_timeout([], 6.0).favoured is None


# --------------------------------------------------------------------------- network decides
STUDY = {"base_config": {"swarm": {"n_duavs": 20}, "channel": {"loss": "none", "loss_p": 0.0},
                         "mission": {"clusterless_chase": False}},
         "points": [
             {"id": "lone", "overrides": [["swarm.n_duavs", 1],
                                          ["mission.clusterless_chase", True]]},
             {"id": "aside", "overrides": [["channel.loss", "bernoulli"], ["channel.loss_p", 1.0]]},
             {"id": "mob", "overrides": [["channel.loss", "bernoulli"], ["channel.loss_p", 1.0],
                                         ["mission.clusterless_chase", True]]},
             {"id": "half", "overrides": [["channel.loss", "bernoulli"], ["channel.loss_p", 0.5]]},
             {"id": "lit", "overrides": [["muav.behaviour", "drifter"],
                                         ["mission.clusterless_chase", True],
                                         ["mission.escort_formation", "cap"],
                                         ["mission.standoff", 0.0],
                                         ["protocol.neighbor_timeout", 3.0],
                                         ["protocol.repair_branches", False]]}]}


def test_points_are_recognised_by_their_settings():
    got = {p["id"]: classify(STUDY, p["id"]) for p in STUDY["points"]}
    assert got == {"lone": "lone", "aside": "aside", "mob": "mob", "half": None, "lit": "literal"}


def test_network_decides_targets():
    base = Outcome(29, 30, 1300.0, 1350.0)
    assert lone_met(Outcome(3, 30, 2000.0, 2000.0)) and not lone_met(Outcome(4, 30, 1.0, 1.0))
    assert aside_met(Outcome(0, 30, math.nan, math.nan), base) == (True, False)
    assert aside_met(Outcome(12, 30, 2700.0, 2700.0), base) == (False, True)  # 2.08 x
    assert aside_met(Outcome(12, 30, 2000.0, 2000.0), base) == (False, False)


def test_provenance_path_is_relative_or_a_name(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "results" / "paper").mkdir(parents=True)
    assert source_path(str(tmp_path / "results" / "paper")) == "results/paper"
    assert source_path("/elsewhere/regen/paper") == "paper"
    assert source_path("") == ""
