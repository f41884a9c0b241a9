"""Generated sentences: claims in words, ablation comparisons, comparisons of two sweeps.

The paper-trend checks live in :mod:`duavnet.report.trends`, the resilience
verdict in :mod:`duavnet.report.resilience`; their names stay importable here.
"""

from __future__ import annotations

import math
from typing import Any

import pandas as pd

from duavnet.report.constants import _METRIC_LABELS
from duavnet.report.resilience import resilience_verdict
from duavnet.report.text import _f, _pct, _x
from duavnet.report.trends import check_trend

__all__ = ["_f", "_pct", "_x", "ablation_sentences", "check_claim", "check_trend",
           "comparison_sentence", "resilience_verdict"]


_EXPECT_WORDS = {"increasing": "increases", "decreasing": "decreases", "flat": "is flat",
                 "decreasing_saturating": "decreases with diminishing returns"}


def check_claim(paper: dict[str, Any]) -> str:
    """The claim a sweep's checks test: its ``claim``, or, without one, the checks in words.

    ``{metric = "mission_time", expect = "increasing", from = 2}`` reads
    "mission time increases from 2 on"; ``fails_above`` with ``at = 60`` reads
    "the mission fails above 60".
    """
    from duavnet.study.constants import FAIL_EXPECTATIONS

    if paper.get("claim"):
        return str(paper["claim"])
    parts = []
    for c in paper.get("checks", []):
        expect = c.get("expect", "")
        if expect in FAIL_EXPECTATIONS:
            words = f"the mission fails {expect[6:]} {_x(c.get('at'))}"
        else:
            name = _METRIC_LABELS.get(c.get("metric", ""), (c.get("metric", ""), ""))[0]
            words = f"{name} {_EXPECT_WORDS.get(expect, expect)}"
        if c.get("from") is not None:
            words += f" from {_x(c['from'])} on"
        parts.append(words)
    return "; ".join(parts)


def ablation_sentences(sweep: dict[str, Any], table: pd.DataFrame,
                       rows: pd.DataFrame) -> list[str]:
    """Generated comparison of every value of a switch with the first (default) one.

    Mission times are compared with Welch's t-test over successful runs.
    """
    from scipy import stats

    out = []
    if len(table) < 2:
        return out
    ref = table.iloc[0]
    ref_t = rows[(rows["x_pos"] == 0) & (rows["status"] == "ok") & rows["success"].astype(bool)]
    for i in range(1, len(table)):
        r = table.iloc[i]
        t = rows[(rows["x_pos"] == i) & (rows["status"] == "ok") & rows["success"].astype(bool)]
        if len(ref_t) > 1 and len(t) > 1:
            w = stats.ttest_ind(t["mission_time"], ref_t["mission_time"], equal_var=False)
            d = r["mt_mean"] / ref["mt_mean"] - 1
            tp = (f"mean mission time {_f(r['mt_mean'], 0)} vs {_f(ref['mt_mean'], 0)} ticks "
                  f"({'+' if d >= 0 else ''}{_f(100 * d, 0)} %, Welch p = {_f(w.pvalue, 3)})")
        else:
            tp = "too few successful runs to compare mission times"
        ds = 100 * (r["success_rate"] - ref["success_rate"])
        out.append(f"{sweep['label']} = {_x(r['x'])} instead of {_x(ref['x'])}: success "
                   f"{_pct(r['success_rate'])} vs {_pct(ref['success_rate'])} "
                   f"({'+' if ds >= 0 else ''}{_f(ds, 0)} points), {tp}.")
    return out


def comparison_sentence(sweep: dict[str, Any], table: pd.DataFrame, other: dict[str, Any],
                        other_table: pd.DataFrame) -> str:
    """Generated comparison of a sweep with another one (``compare``), x value by x value.

    At every x value both sweeps have: the success counts of both with the
    two-sided p-value of Fisher's exact test of their difference, and the mean
    mission times of the successful runs. Then how many values have the higher
    success rate in this sweep.
    """
    from scipy import stats

    from duavnet.study.parse import label_value

    unit = sweep.get("unit", "")
    theirs = {label_value(x): other_table.iloc[i] for i, x in enumerate(other_table["x"])}
    parts = []
    higher = lower = same = shared = 0
    for i, x in enumerate(table["x"]):
        o = theirs.get(label_value(x))
        r = table.iloc[i]
        if o is None:
            continue
        shared += 1
        if not r["runs"] or not o["runs"]:
            continue
        k1, n1, k2, n2 = int(r["successes"]), int(r["runs"]), int(o["successes"]), int(o["runs"])
        fp = stats.fisher_exact([[k1, n1 - k1], [k2, n2 - k2]]).pvalue
        mt = (f"mean mission time {_f(r['mt_mean'], 0)} vs {_f(o['mt_mean'], 0)} ticks"
              if math.isfinite(r["mt_mean"]) and math.isfinite(o["mt_mean"]) else
              "no mission times to compare")
        parts.append(f"at {_x(x, unit)} success {k1}/{n1} vs {k2}/{n2} (Fisher p = "
                     f"{_f(fp, 3)}), {mt}")
        d = k1 / n1 - k2 / n2
        higher += d > 0
        lower += d < 0
        same += d == 0
    if not parts:
        if shared:
            return (f"{sweep['label']}: no x value it shares with {other['label']} has "
                    "completed runs in both, nothing to compare yet.")
        return f"{sweep['label']}: no x value in common with {other['label']} to compare."
    return (f"{sweep['label']} against {other['label']} (sweep {other['name']!r}), value by "
            f"value: " + "; ".join(parts) + f". Success is higher at {higher}, lower at "
            f"{lower} and the same at {same} of the {len(parts)} values.")
