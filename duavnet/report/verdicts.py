"""The generated sentences: trend checks, claims, resilience, ablation and comparisons."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pandas as pd

from duavnet.errors import StudyError
from duavnet.report.constants import (
    _METRIC_LABELS,
    FAIL_RATE,
    FLAT_FRACTION,
    VERDICT_SUCCESS_POINTS,
    VERDICT_TIME_FACTOR,
)
from duavnet.report.statistics import slope_test
from duavnet.report.tables import _numeric, field_values


# --------------------------------------------------------------------------- text rules
def _f(v: Any, digits: int = 1) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    if isinstance(v, (bool, np.bool_)):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        v = float(v)
        if digits > 0 and v != 0 and abs(v) < 10 ** -digits:
            return f"{v:.2g}"
        return f"{v:.{digits}f}"
    return str(v)


def _x(v: Any, unit: str = "") -> str:
    if isinstance(v, float) and v.is_integer():
        v = int(v)
    s = _f(v, 3) if isinstance(v, float) else str(v).lower() if isinstance(v, bool) else str(v)
    if isinstance(v, float):
        s = s.rstrip("0").rstrip(".") if "." in s else s
    return f"{s} {unit}".strip() if unit else s


def _pct(v: float) -> str:
    return "-" if not math.isfinite(v) else f"{100 * v:.0f} %"


def check_trend(check: dict[str, Any], sweep: dict[str, Any], table: pd.DataFrame,
                rows: pd.DataFrame) -> tuple[str, str]:
    """Compare one of the paper's stated trends with the measured numbers.

    Rules (``expect``):
        * ``increasing`` / ``decreasing``: the OLS slope's 95 % CI is above / below 0;
        * ``flat``: the slope's CI contains 0, or the fitted change across the x
          range is below ``FLAT_FRACTION`` (20 %) of the mean;
        * ``decreasing_saturating``: decreasing, and the slope over the upper half
          of the x values is shallower than over the lower half;
        * ``fails_above`` / ``fails_below`` (``at = X``): every point beyond X has
          a success rate below 50 % and every other point at least 50 %.
        ``from = X`` restricts the test to points with x >= X.

    Args:
        check: ``{metric, expect, [at], [from]}`` from the study definition.
        sweep: The sweep (manifest form).
        table: Its :func:`sweep_table`.
        rows: Its :func:`sweep_rows`.

    Returns:
        ``(outcome, sentence)`` with outcome ``appears``, ``partly``, ``reversed`` (a
        significant change against the stated direction) or ``does not appear`` (or
        ``not measurable``).
    """
    from duavnet.registry import suggest
    from duavnet.study.constants import EXPECTATIONS, FAIL_EXPECTATIONS

    metric, expect = check["metric"], check["expect"]
    if expect not in EXPECTATIONS:  # a manifest written before definitions were checked
        hint = suggest(str(expect), EXPECTATIONS)
        raise StudyError(f"sweep {sweep['name']!r} paper checks expect: got {expect!r}, expected "
                         f"one of {list(EXPECTATIONS)}" + (f" ({hint})" if hint else ""))
    unit = sweep.get("unit", "")
    name, munit = _METRIC_LABELS.get(metric, (metric, ""))
    start = check.get("from")
    if start is not None:
        table = table[table["x"] >= start]
        rows = rows[rows["x"] >= start]
    scope = f" for {sweep['label']} >= {_x(start, unit)}" if start is not None else ""

    if expect in FAIL_EXPECTATIONS:
        at = check["at"]
        rates = list(zip(table["x"], table["success_rate"], strict=True))
        beyond = [(x, r) for x, r in rates if (x > at if expect == "fails_above" else x < at)]
        inside = [(x, r) for x, r in rates if not (x > at if expect == "fails_above" else x < at)]
        side = "above" if expect == "fails_above" else "below"
        fail_beyond = [x for x, r in beyond if r < FAIL_RATE]
        fail_inside = [x for x, r in inside if r < FAIL_RATE]
        desc = ", ".join(f"{_x(x, unit)}: {_pct(r)}" for x, r in rates)
        measured = f"success rate by {sweep['label']}: {desc}"
        if not beyond:
            return "not measurable", f"{measured}; no point {side} {_x(at, unit)} was run."
        if len(fail_beyond) == len(beyond) and not fail_inside:
            return "appears", f"{measured}; every point {side} {_x(at, unit)} fails " \
                              f"(< {_pct(FAIL_RATE)}) and none of the others does."
        if fail_beyond or fail_inside:
            parts = []
            if len(fail_beyond) < len(beyond):
                ok = [_x(x, unit) for x, r in beyond if r >= FAIL_RATE]
                parts.append(f"{side} {_x(at, unit)} the mission still succeeds at "
                             f"{', '.join(ok)}")
            if fail_inside:
                parts.append(f"it also fails at {', '.join(_x(x, unit) for x in fail_inside)}")
            return "partly", f"{measured}; {'; '.join(parts)}."
        return "does not appear", f"{measured}; no point fails (< {_pct(FAIL_RATE)})."

    if metric == "mission_time":
        data = rows[(rows["status"] == "ok") & rows["success"].astype(bool)]
    else:
        data = rows[rows["status"] == "ok"]
    values = field_values(data, metric)
    if values is None:
        return "not measurable", f"{name} is not in the records of this version."
    if not _numeric(list(table["x"])):
        return "not measurable", (f"the x values of {sweep['label']} are not numbers, so no "
                                  f"trend of {name} can be fitted.")
    s = slope_test(data["x"].astype(float), values)
    if not math.isfinite(s.slope):
        return "not measurable", f"too few runs with a {name}{scope} to fit a trend."
    per = f"{munit} per {unit}" if unit else f"{munit} per unit of {sweep['label']}"
    desc = (f"{name}{scope}: slope {_f(s.slope, 3)} {per} (95 % CI {_f(s.low, 3)} to "
            f"{_f(s.high, 3)}, {s.n} runs), a change of {_f(100 * s.relative_change, 0)} % of "
            f"the mean ({_f(s.mean)} {munit}) across the range")
    if expect == "flat":
        small = abs(s.relative_change) < FLAT_FRACTION
        if s.sign == 0 or small:
            why = " and ".join(w for w, c in (("the CI contains 0", s.sign == 0),
                                              (f"the change is below {_f(100 * FLAT_FRACTION, 0)}"
                                               " %", small)) if c)
            return "appears", f"{desc} - flat by the rule ({why})."
        return "does not appear", (f"{desc} - not flat (significant, and the change exceeds "
                                   f"{_f(100 * FLAT_FRACTION, 0)} %).")
    if expect in ("increasing", "decreasing", "decreasing_saturating"):
        want = 1 if expect == "increasing" else -1
        if s.sign == want:
            outcome, tail = "appears", f" - significantly {'in' if want > 0 else 'de'}creasing"
        elif s.sign == 0 and np.sign(s.slope) == want:
            outcome, tail = "partly", " - in the stated direction but not significant"
        elif s.sign == -want:
            outcome, tail = "reversed", (f" - significantly {'de' if want > 0 else 'in'}"
                                         "creasing, against the stated direction")
        else:
            outcome, tail = "does not appear", " - not in the stated direction"
        if expect == "decreasing_saturating" and outcome == "appears":
            xs = sorted(set(data["x"].astype(float)))
            mid = float(np.median(xs))
            lo = slope_test(*_xy(data[data["x"].astype(float) <= mid], metric))
            hi = slope_test(*_xy(data[data["x"].astype(float) >= mid], metric))
            if math.isfinite(lo.slope) and math.isfinite(hi.slope):
                sat = abs(hi.slope) < abs(lo.slope)
                tail += (f"; slope {_f(lo.slope, 3)} up to {_x(mid, unit)} and "
                         f"{_f(hi.slope, 3)} above: "
                         f"{'diminishing returns' if sat else 'no diminishing returns'}")
                if not sat:
                    outcome = "partly"
        return outcome, desc + tail + "."
    raise AssertionError(expect)  # pragma: no cover - every expectation is handled above


def _xy(d: pd.DataFrame, metric: str) -> tuple[Any, Any]:
    return d["x"].astype(float), field_values(d, metric)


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


def resilience_verdict(sweep: dict[str, Any], table: pd.DataFrame,
                       sensed: frozenset[str] = frozenset()) -> tuple[str, str]:
    """One generated paragraph: does the resilience claim hold along this sweep?

    The first point of the sweep is the loss-free baseline. The claim holds at a
    point if its success rate is at most ``VERDICT_SUCCESS_POINTS`` (10)
    percentage points below the baseline's and its mean mission time at most
    ``VERDICT_TIME_FACTOR`` (+50 %) above the baseline mean. The claim "breaks
    at" the first point, in sweep order, that violates either.

    Args:
        sweep: The sweep (manifest form).
        table: Its :func:`sweep_table`.
        sensed: Ids of the points with ``monitor.source = "sensed"``.

    Returns:
        ``(status, paragraph)`` with status ``holds``, ``breaks`` or ``no data``.
    """
    unit = sweep.get("unit", "")
    label = sweep["label"]
    if len(table) < 2 or not table["runs"].iloc[0]:
        return "no data", f"{label}: not enough runs for a verdict."
    b = table.iloc[0]
    bs, bt = float(b["success_rate"]), float(b["mt_mean"])

    def describe(r: pd.Series, base: bool = False) -> str:
        dt = r["mt_mean"] / bt - 1 if math.isfinite(bt) and bt else math.nan
        if not math.isfinite(r["mt_mean"]):
            t = "no successful run"
        elif base or not math.isfinite(dt):
            t = f"mean mission time {_f(r['mt_mean'], 0)} ticks"
        else:
            t = (f"mean mission time {_f(r['mt_mean'], 0)} ticks "
                 f"({'+' if dt >= 0 else ''}{_f(100 * dt, 0)} %)")
        return f"success {_pct(r['success_rate'])}, {t}"

    broken = None
    last_ok = None
    for i in range(1, len(table)):
        r = table.iloc[i]
        sr_ok = r["success_rate"] >= bs - VERDICT_SUCCESS_POINTS / 100
        tt = r["mt_mean"]
        t_ok = math.isfinite(tt) and (not math.isfinite(bt) or tt <= bt * (1 + VERDICT_TIME_FACTOR))
        if sr_ok and t_ok:
            last_ok = r
        else:
            broken = r
            break
    head = (f"{label}: baseline ({_x(b['x'], unit)}) {describe(b, base=True)}, over "
            f"{int(b['runs'])} runs.")
    if broken is None:
        worst = table.iloc[-1]
        text = (f"{head} The claim holds over the whole range tested, up to "
                f"{_x(worst['x'], unit)} ({describe(worst)}).")
        status = "holds"
    else:
        why = []
        if broken["success_rate"] < bs - VERDICT_SUCCESS_POINTS / 100:
            why.append(f"success {_f(100 * (broken['success_rate'] - bs), 0)} points")
        if not math.isfinite(broken["mt_mean"]):
            why.append("no successful run")
        elif math.isfinite(bt) and broken["mt_mean"] > bt * (1 + VERDICT_TIME_FACTOR):
            why.append(f"mission time more than +{_f(100 * VERDICT_TIME_FACTOR, 0)} %")
        held = (f"It holds up to {_x(last_ok['x'], unit)} ({describe(last_ok)}) and "
                if last_ok is not None else "It ")
        text = (f"{head} {held}breaks at {_x(broken['x'], unit)}: {describe(broken)} "
                f"({'; '.join(why)}).")
        status = "breaks"
    if "restore_mean" in table and table["restore_mean"].notna().any():
        rs = ", ".join(f"{_x(x, unit)}: {_f(v, 1)}" for x, v in
                       zip(table["x"], table["restore_mean"], strict=True))
        text += f" Mean time to restore balance (ticks): {rs}."
    elif "restore_mean" in table:
        text += " " + _no_restore_sentence(table)
    else:
        text += " Time to restore balance is not in the records of this version."
    if "clusterless_mean" in table and table["clusterless_mean"].notna().any():
        c0, c1 = table["clusterless_mean"].iloc[0], table["clusterless_mean"].iloc[-1]
        text += (f" Clusterless dUAVs at the end: {_f(c0, 1)} at the baseline, {_f(c1, 1)} at "
                 f"{_x(table['x'].iloc[-1], unit)}.")
    if "messages_per_duav" in table:
        m0, m1 = table["messages_per_duav"].iloc[0], table["messages_per_duav"].iloc[-1]
        if m0:
            text += (f" Messages sent per dUAV: {_f(m0, 0)} at the baseline, {_f(m1, 0)} at "
                     f"{_x(table['x'].iloc[-1], unit)} ({'+' if m1 >= m0 else ''}"
                     f"{_f(100 * (m1 / m0 - 1), 0)} %).")
    text += _no_network_sentence(table, unit, sensed)
    return status, text


def _no_restore_sentence(table: pd.DataFrame) -> str:
    """Why no point has a time to restore balance (``restore_time_mean`` NaN in every run).

    The time to restore is that of the balance violations that ended before
    their run did; with ``violations`` (violations that began) the sentence
    says whether there was none or none ended.
    """
    began = (int(pd.to_numeric(table["violations"], errors="coerce").fillna(0).sum())
             if "violations" in table else None)
    if began == 0:
        return ("No run had a balance violation at any point, so there is no time to restore "
                "balance.")
    if began:
        return (f"No balance violation ended before the end of its run at any point ({began} "
                f"began, all still open when their run ended), so there is no time to restore "
                "balance.")
    return ("No balance violation ended before the end of its run at any point, so there is no "
            "time to restore balance.")


def _no_network_sentence(table: pd.DataFrame, unit: str, sensed: frozenset[str]) -> str:
    """A control point where no message was delivered at all, and what it shows.

    Where the runs of a point delivered nothing (``messages_delivered == 0``),
    whatever succeeded there did not need the network; if that success rate
    is as high as the baseline's, success alone cannot test the claim. The
    reason named depends on where the dUAVs got the mUAV position: the
    out-of-band feed, or, for the points in ``sensed`` (``monitor.source =
    "sensed"``), their own sensing. Nothing is said when the baseline itself
    delivered nothing (a sweep without a network throughout has no network to
    compare with).
    """
    if "delivered_per_duav" not in table or len(table) < 2:
        return ""
    if not table["delivered_per_duav"].iloc[0] > 0:
        return ""
    rest = table.iloc[1:]
    dead = rest[(rest["delivered_per_duav"] == 0) & (rest["runs"] > 0)]
    if dead.empty:
        return ""
    r = dead.iloc[0]
    bs = float(table["success_rate"].iloc[0])
    text = (f" At {_x(r['x'], unit)} no message was delivered in any run, and the success rate "
            f"was {_pct(r['success_rate'])}")
    if r["success_rate"] >= bs - VERDICT_SUCCESS_POINTS / 100:
        why = ("each dUAV acts on what it senses of the mUAV itself, monitor.source = "
               "\"sensed\"" if r.get("point") in sensed else
               "the mUAV position comes from the out-of-band monitoring feed")
        text += (" - within the rule's margin of the baseline: in this model the mission "
                 f"succeeds without the network ({why}), so the success rate alone does not "
                 "test the claim; the network shows in the clustering figures (clusterless "
                 "dUAVs, restore time).")
    else:
        text += f", against {_pct(bs)} at the baseline: the mission needs the network."
    return text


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
