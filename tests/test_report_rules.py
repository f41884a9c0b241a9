"""Report rules as pure functions: statistics against scipy, trend and verdict rules, escaping."""

from __future__ import annotations

import math
import re

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from duavnet.report import (
    anderson_normal,
    check_trend,
    comparison_sentence,
    mean_ci,
    resilience_verdict,
    slope_test,
    sweep_rows,
    wilson,
)


def test_mean_ci_and_wilson_reference_values():
    x = np.array([1.0, 2.0, 4.0, 7.0, np.nan])
    m, lo, hi, n = mean_ci(x)
    ref = stats.t.interval(0.95, 3, loc=np.mean(x[:4]), scale=stats.sem(x[:4]))
    assert n == 4 and m == pytest.approx(3.5)
    assert (lo, hi) == pytest.approx(ref)
    assert math.isnan(mean_ci([3.0])[1])
    # textbook Wilson intervals
    assert wilson(0, 10) == pytest.approx((0.0, 0.2775), abs=1e-4)
    assert wilson(5, 10) == pytest.approx((0.2366, 0.7634), abs=1e-4)


def test_slope_and_trend_rules():
    rng = np.random.default_rng(0)
    x = np.repeat([1.0, 2.0, 3.0, 4.0, 5.0], 20)
    s = slope_test(x, 10 * x + rng.normal(0, 1, x.size))
    ref = stats.linregress(x, 10 * x + rng.normal(0, 1, x.size))
    assert s.sign == 1 and s.low < 10 < s.high and abs(s.slope - ref.slope) < 0.5
    assert slope_test(x, rng.normal(0, 1, x.size)).sign == 0

    sweep = {"name": "s", "label": "L", "unit": "u", "xs": [1, 2, 3, 4, 5]}
    y = 100 + 30 * x + rng.normal(0, 5, x.size)
    rows = pd.DataFrame({"x": x, "status": "ok", "success": True, "mission_time": y})
    table = pd.DataFrame({"x": [1, 2, 3, 4, 5], "success_rate": [1.0, 1.0, 0.9, 0.2, 0.0]})
    assert check_trend({"metric": "mission_time", "expect": "increasing"}, sweep, table,
                       rows)[0] == "appears"
    out, text = check_trend({"metric": "mission_time", "expect": "decreasing"}, sweep, table,
                            rows)
    assert out == "reversed" and "against the stated direction" in text
    # not significant against the direction: does not appear (neither partly nor reversed)
    noise = rows.assign(mission_time=100 + rng.normal(0, 5, x.size))
    assert slope_test(x, noise["mission_time"]).sign == 0
    o = check_trend({"metric": "mission_time", "expect": "decreasing"}, sweep, table, noise)[0]
    assert o in ("does not appear", "partly")
    assert check_trend({"metric": "mission_time", "expect": "flat"}, sweep, table,
                       rows)[0] == "does not appear"
    assert check_trend({"metric": "success", "expect": "fails_above", "at": 3}, sweep, table,
                       rows)[0] == "appears"
    assert check_trend({"metric": "success", "expect": "fails_above", "at": 2}, sweep, table,
                       rows)[0] == "partly"
    assert check_trend({"metric": "success", "expect": "fails_below", "at": 2}, sweep, table,
                       rows)[0] == "partly"
    # saturating decrease: steep then flat
    ys = np.where(x <= 3, 500 - 100 * x, 200) + rng.normal(0, 5, x.size)
    rs = rows.assign(mission_time=ys)
    out, text = check_trend({"metric": "mission_time", "expect": "decreasing_saturating"},
                            sweep, table, rs)
    assert out == "appears" and "diminishing returns" in text
    # flat from x >= 3
    yf = np.where(x < 3, 900.0, 300.0) + rng.normal(0, 5, x.size)
    assert check_trend({"metric": "mission_time", "expect": "flat", "from": 3}, sweep, table,
                       rows.assign(mission_time=yf))[0] == "appears"


def test_resilience_verdict_rule():
    sweep = {"name": "b", "label": "loss", "unit": "", "xs": [0, 0.1, 0.2, 0.3]}
    t = pd.DataFrame({"x": [0.0, 0.1, 0.2, 0.3], "runs": 20,
                      "success_rate": [1.0, 0.95, 0.85, 0.5],
                      "mt_mean": [400.0, 450.0, 500.0, 700.0],
                      "messages_per_duav": [100.0, 100.0, 100.0, 100.0]})
    status, text = resilience_verdict(sweep, t)
    assert status == "breaks" and "holds up to 0.1" in text and "breaks at 0.2" in text
    t2 = t.assign(success_rate=[1.0, 1.0, 1.0, 1.0], mt_mean=[400.0, 450.0, 610.0, 650.0])
    status, text = resilience_verdict(sweep, t2)
    assert status == "breaks" and "breaks at 0.2" in text and "+50 %" in text
    t3 = t.assign(success_rate=[1.0, 1.0, 0.95, 0.9], mt_mean=[400.0, 410.0, 420.0, 590.0])
    assert resilience_verdict(sweep, t3)[0] == "holds"
    assert "no message was delivered" not in resilience_verdict(sweep, t3)[1]


def test_comparison_sentence_matches_x_values_and_tests_success():
    guard = {"name": "guard", "label": "guarding", "unit": "u"}
    hover = {"name": "sense_range", "label": "hovering", "unit": "u"}
    g = pd.DataFrame({"x": [50.0, 100.0, 300.0], "runs": 20, "successes": [20, 12, 20],
                      "mt_mean": [900.0, 1000.0, 800.0]})
    h = pd.DataFrame({"x": [200.0, 50.0, 100.0], "runs": 20, "successes": [20, 2, 12],
                      "mt_mean": [1300.0, 2000.0, math.nan]})
    text = comparison_sentence(guard, g, hover, h)
    m = re.search(r"at 50 u success 20/20 vs 2/20 \(Fisher p = ([0-9.e+-]+)\)", text)
    assert m and float(m.group(1)) == pytest.approx(
        stats.fisher_exact([[20, 0], [2, 18]]).pvalue, rel=0.02)
    assert "mean mission time 900 vs 2000 ticks" in text
    assert "at 100 u success 12/20 vs 12/20 (Fisher p = 1.000), no mission times" in text
    assert "300 u" not in text and "200 u" not in text  # values only one sweep has
    assert "higher at 1, lower at 0 and the same at 1 of the 2 values" in text
    none = comparison_sentence(guard, g.assign(x=[1.0, 2.0, 3.0]), hover, h)
    assert "no x value in common" in none


def test_resilience_verdict_names_a_point_without_any_delivery():
    sweep = {"name": "b", "label": "loss", "unit": "", "xs": [0, 0.5, 1.0]}
    t = pd.DataFrame({"x": [0.0, 0.5, 1.0], "runs": 20, "success_rate": [1.0, 1.0, 0.95],
                      "mt_mean": [400.0, 420.0, 430.0],
                      "delivered_per_duav": [900.0, 300.0, 0.0]})
    text = resilience_verdict(sweep, t)[1]
    assert "At 1 no message was delivered" in text and "succeeds without the network" in text
    assert "out-of-band monitoring feed" in text
    text = resilience_verdict(sweep, t.assign(success_rate=[1.0, 1.0, 0.2]))[1]
    assert "the mission needs the network" in text and "without the network" not in text
    # the dUAVs sensed the mUAV themselves: the reason named is their own sensing
    ts = t.assign(point=["p0", "p1", "p2"])
    text = resilience_verdict(sweep, ts, frozenset({"p2"}))[1]
    assert "what it senses of the mUAV itself" in text and "out-of-band" not in text
    assert "out-of-band" in resilience_verdict(sweep, ts, frozenset({"p0"}))[1]


def test_no_network_sentence_needs_a_baseline_with_a_network():
    """A sweep that has no network at any point (its baseline included) says nothing of it."""
    sweep = {"name": "alone", "label": "range", "unit": "u", "xs": [50, 100, 400]}
    t = pd.DataFrame({"x": [50.0, 100.0, 400.0], "runs": 20, "point": ["a", "b", "c"],
                      "success_rate": [0.0, 0.3, 1.0], "mt_mean": [math.nan, 2156.0, 957.0],
                      "delivered_per_duav": [0.0, 0.0, 0.0]})
    text = resilience_verdict(sweep, t, frozenset({"a", "b", "c"}))[1]
    assert "no message was delivered" not in text
    # with a network at the baseline, the same rows do make the point
    t2 = t.assign(delivered_per_duav=[5.0, 0.0, 0.0], success_rate=[0.3, 0.3, 1.0])
    assert "At 100 u no message was delivered" in resilience_verdict(sweep, t2)[1]


def test_sensed_points_follow_the_base_and_the_overrides():
    from duavnet.report import sensed_points

    points = [{"id": "a", "overrides": []},
              {"id": "b", "overrides": [["channel.loss_p", 1.0]]},
              {"id": "c", "overrides": [["monitor.source", "global"]]},
              {"id": "d", "overrides": [["monitor.source", "sensed"]]}]
    sensed = {"base_config": {"monitor": {"source": "sensed"}}, "points": points}
    assert sensed_points(sensed) == {"a", "b", "d"}
    assert sensed_points({"base_config": {"monitor": {"source": "global"}},
                           "points": points}) == {"d"}
    assert sensed_points({"points": points}) == {"d"}  # a manifest of an older version


def test_anderson_darling_against_scipy():
    rng = np.random.default_rng(3)
    x = rng.normal(500, 50, 100)
    ad = anderson_normal(x)
    assert ad["statistic"] == pytest.approx(stats.anderson(x, dist="norm",
                                                           method="interpolate").statistic)
    assert 0.05 < ad["pvalue"] <= 1.0
    assert anderson_normal(rng.exponential(100, 200))["pvalue"] < 0.01
    assert math.isnan(anderson_normal([1.0, 2.0])["pvalue"])


def test_sweep_rows_repeat_shared_points():
    df = pd.DataFrame({"point": ["a", "a", "b"], "run_index": [0, 1, 0], "status": "ok"})
    sw = {"xs": [1, 2, 3], "point_ids": ["a", "b", "a"]}
    r = sweep_rows(df, sw)
    assert list(r["x"]) == [1, 1, 2, 3, 3]


def test_resilience_verdict_when_no_balance_violation_ended():
    """Audit: 'Time to restore balance is not in the records' although the records have it
    (NaN at every point: no violation ended)."""
    sweep = {"name": "b", "label": "loss", "unit": "", "xs": [0, 0.5]}
    t = pd.DataFrame({"x": [0.0, 0.5], "runs": 20, "success_rate": [1.0, 1.0],
                      "mt_mean": [400.0, 420.0], "restore_mean": [math.nan, math.nan]})
    text = resilience_verdict(sweep, t)[1]
    assert "not in the records" not in text
    assert "No balance violation ended before the end of its run at any point" in text
    text = resilience_verdict(sweep, t.assign(violations=[0, 0]))[1]
    assert "No run had a balance violation at any point" in text
    text = resilience_verdict(sweep, t.assign(violations=[0, 3]))[1]
    assert "(3 began, all still open when their run ended)" in text
    assert "not in the records of this version" in resilience_verdict(
        sweep, t.drop(columns="restore_mean"))[1]
    # point_stats counts the violations that began
    from duavnet.report import point_stats

    rows = pd.DataFrame({"status": "ok", "success": [True, False], "mission_time": [5.0, None],
                         "balance_violations": [2, 1], "restore_time_mean": [math.nan] * 2})
    st = point_stats(rows)
    assert st["violations"] == 3 and math.isnan(st["restore_mean"])


def test_md_escape_reference_cases():
    from duavnet.report import md_escape

    assert md_escape("swarm.n_duavs=10") == "swarm.n_duavs=10"
    assert md_escape("_a_ *b*") == "\\_a\\_ \\*b\\*"
    assert md_escape("<b>&amp;") == "&lt;b&gt;&amp;amp;"
    assert md_escape("1. x\n# y\n  - z") == "1\\. x\n\\# y\n  \\- z"
    assert md_escape("10.5 ± 2.0 (n = 3)") == "10.5 ± 2.0 (n = 3)"
    assert md_escape("[a](b) | c [1, 2]") == "\\[a\\](b) \\| c [1, 2]"
    assert md_escape("x [a]: y") == "x [a\\]: y"
