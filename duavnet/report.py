"""Reports: statistics, figures and generated text from a study's stored runs.

``duavnet report RESULTS_DIR`` reads the runs of a study (see
:mod:`duavnet.study`) with pandas and writes ``report.md``, a self-contained
``report.html`` (figures embedded as base64 PNG), ``figures/*.png`` and
``summary.csv``. Every sentence that states a result is generated from the
numbers by the rules in this module (documented in ``docs/model.md``,
"Studies and reports"); nothing is hand-written.

Statistics:
    * mission time: over the successful runs of a point (a failed run has no
      mission time); mean with a two-sided 95 % confidence interval from the
      t distribution (``mean +- t(0.975, n-1) * s / sqrt(n)``) and the median;
    * success rate: successes over completed runs (runs that raised are
      counted apart as "failed runs"), with a 95 % Wilson score interval;
    * trend of a metric along a sweep: ordinary least squares over the runs,
      slope with a 95 % t confidence interval;
    * normality of mission time at the default point: Anderson-Darling
      statistic and a Monte Carlo p-value (fixed seed, 9999 samples).
"""

from __future__ import annotations

import base64
import html
import json
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from duavnet.atomic import atomic_write_bytes
from duavnet.errors import StudyError

CONFIDENCE = 0.95
#: Verdict rule of the resilience study: success within this many points of the baseline.
VERDICT_SUCCESS_POINTS = 10.0
#: Verdict rule of the resilience study: mean mission time within this factor above baseline.
VERDICT_TIME_FACTOR = 0.5
#: A point "fails" (paper's collision-threshold claims) below this success rate.
FAIL_RATE = 0.5
#: A sweep is "flat" if the fitted change over its range is below this fraction of the mean.
FLAT_FRACTION = 0.2
#: Monte Carlo samples of the Anderson-Darling p-value.
AD_SAMPLES = 9999
AD_SEED = 20170

_METRIC_LABELS = {
    "mission_time": ("mission time", "ticks"),
    "success": ("success rate", "%"),
    "clusterless_end": ("clusterless dUAVs at the end", "dUAVs"),
    "restore_time_mean": ("mean time to restore balance", "ticks"),
    "messages_per_duav": ("messages sent per dUAV", "messages"),
}


# --------------------------------------------------------------------------- statistics
def mean_ci(values: Any, level: float = CONFIDENCE) -> tuple[float, float, float, int]:
    """Mean and t-distribution confidence interval of the finite values.

    Args:
        values: Numbers; NaN entries are ignored.
        level: Confidence level.

    Returns:
        ``(mean, low, high, n)``; the interval is NaN for fewer than 2 values.
    """
    from scipy import stats

    x = np.asarray(values, dtype=float)
    x = x[np.isfinite(x)]
    n = int(x.size)
    if n == 0:
        return math.nan, math.nan, math.nan, 0
    m = float(x.mean())
    if n < 2:
        return m, math.nan, math.nan, n
    half = float(stats.t.ppf(0.5 + level / 2, n - 1) * x.std(ddof=1) / math.sqrt(n))
    return m, m - half, m + half, n


def wilson(k: int, n: int, level: float = CONFIDENCE) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion ``k / n``."""
    from scipy import stats

    if n == 0:
        return math.nan, math.nan
    z = float(stats.norm.ppf(0.5 + level / 2))
    p = k / n
    den = 1 + z * z / n
    c = (p + z * z / (2 * n)) / den
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return max(0.0, c - h), min(1.0, c + h)


@dataclass(frozen=True)
class Slope:
    """An OLS slope with its confidence interval.

    Attributes:
        slope: Fitted slope (metric unit per x unit).
        low: Lower CI bound.
        high: Upper CI bound.
        n: Number of (x, y) pairs.
        mean: Mean of y.
        span: ``max(x) - min(x)``.
    """

    slope: float
    low: float
    high: float
    n: int
    mean: float
    span: float

    @property
    def sign(self) -> int:
        """+1 / -1 if the CI excludes 0 on that side, else 0."""
        if not math.isfinite(self.low):
            return 0
        return 1 if self.low > 0 else -1 if self.high < 0 else 0

    @property
    def relative_change(self) -> float:
        """Fitted change over the x range as a fraction of the mean of y."""
        if not self.mean:
            return math.nan
        return self.slope * self.span / abs(self.mean)


def slope_test(x: Any, y: Any, level: float = CONFIDENCE) -> Slope:
    """OLS of ``y`` on ``x`` over the finite pairs, slope CI from the t distribution."""
    from scipy import stats

    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    ok = np.isfinite(x) & np.isfinite(y)
    x, y = x[ok], y[ok]
    n = int(x.size)
    if n < 3 or np.ptp(x) == 0:
        return Slope(math.nan, math.nan, math.nan, n, float(y.mean()) if n else math.nan,
                     float(np.ptp(x)) if n else math.nan)
    r = stats.linregress(x, y)
    half = float(stats.t.ppf(0.5 + level / 2, n - 2) * r.stderr)
    return Slope(float(r.slope), float(r.slope) - half, float(r.slope) + half, n,
                 float(y.mean()), float(np.ptp(x)))


def anderson_normal(values: Any) -> dict[str, float | str | int]:
    """Anderson-Darling normality test with a Monte Carlo p-value.

    Uses ``scipy.stats.anderson(x, "norm", method=MonteCarloMethod(...))``
    (SciPy >= 1.17) or ``scipy.stats.goodness_of_fit(norm, x, statistic="ad")``
    (older SciPy); both estimate mean and standard deviation from the sample and
    simulate the null distribution of the statistic with a fixed seed.

    Args:
        values: The sample (finite values are used).

    Returns:
        ``statistic``, ``pvalue``, ``n``, ``method``.
    """
    from scipy import stats

    x = np.asarray(values, dtype=float)
    x = x[np.isfinite(x)]
    if x.size < 8 or np.ptp(x) == 0:
        return {"statistic": math.nan, "pvalue": math.nan, "n": int(x.size),
                "method": "not computed (fewer than 8 distinct successful runs)"}
    rng = np.random.default_rng(AD_SEED)
    if hasattr(stats, "MonteCarloMethod"):
        try:
            res = stats.anderson(x, dist="norm",
                                 method=stats.MonteCarloMethod(n_resamples=AD_SAMPLES, rng=rng))
            return {"statistic": float(res.statistic), "pvalue": float(res.pvalue),
                    "n": int(x.size),
                    "method": f"scipy.stats.anderson, Monte Carlo p-value ({AD_SAMPLES} samples)"}
        except TypeError:
            pass
    res = stats.goodness_of_fit(stats.norm, x, statistic="ad", n_mc_samples=AD_SAMPLES,
                                random_state=rng)
    return {"statistic": float(res.statistic), "pvalue": float(res.pvalue), "n": int(x.size),
            "method": f"scipy.stats.goodness_of_fit, Monte Carlo p-value ({AD_SAMPLES} samples)"}


# --------------------------------------------------------------------------- tables
def message_kinds(df: pd.DataFrame) -> list[str]:
    """Message kinds with a ``sent_<KIND>`` column that is non-zero somewhere."""
    kinds = []
    for c in df.columns:
        if c.startswith("sent_") and pd.api.types.is_numeric_dtype(df[c]):
            if float(df[c].fillna(0).sum()) > 0:
                kinds.append(c[5:])
    return sorted(kinds)


def drop_causes(df: pd.DataFrame) -> list[str]:
    """Drop causes with a non-zero ``dropped_<cause>`` total."""
    try:
        from duavnet.network import DROP_CAUSES
    except ImportError:  # pragma: no cover
        DROP_CAUSES = ("dead", "cut", "jammed", "out_of_range", "lost")
    return [c for c in DROP_CAUSES
            if f"dropped_{c}" in df and float(df[f"dropped_{c}"].fillna(0).sum()) > 0]


def field_values(rows: pd.DataFrame, name: str) -> pd.Series | None:
    """A record field of the runs as floats, or None if no run recorded it.

    ``<field>_per_duav`` is the field divided by ``n_duavs`` run by run (unless
    the records have a column of that name). A column that is not numeric
    gives NaN.

    Args:
        rows: Runs (a frame of records).
        name: Field name.
    """
    from duavnet.study.constants import PER_DUAV

    if name in rows:
        col = rows[name]
    elif (name.endswith(PER_DUAV) and name[:-len(PER_DUAV)] in rows
          and "n_duavs" in rows):
        base = field_values(rows, name[:-len(PER_DUAV)])
        return None if base is None else base / rows["n_duavs"].astype(float)
    else:
        return None
    try:
        return col.astype(float)
    except (TypeError, ValueError):
        return pd.to_numeric(col, errors="coerce").astype(float)


def point_stats(rows: pd.DataFrame, kinds: Sequence[str] = (),
                causes: Sequence[str] = ()) -> dict[str, Any]:
    """Summary numbers of the runs of one point.

    Args:
        rows: The runs of the point (all statuses).
        kinds: Message kinds for per-dUAV overhead columns.
        causes: Drop causes for per-dUAV drop columns.

    Returns:
        Flat mapping: ``runs``, ``failed_runs``, ``successes``, ``success_rate``,
        ``success_lo``, ``success_hi``, ``mt_mean``, ``mt_lo``, ``mt_hi``,
        ``mt_median``, ``mt_std``, ``mt_n``, and, where recorded,
        ``clusterless_mean`` (+ ``_lo``/``_hi``), ``restore_mean`` (+ CI),
        ``violations`` (balance violations that began, over the completed runs),
        ``messages_per_duav``, ``sent_<KIND>_per_duav``, ``dropped_<cause>_per_duav``.
    """
    ok = rows[rows["status"] == "ok"] if "status" in rows else rows
    n = int(len(ok))
    succ = ok["success"].astype(bool) if n else pd.Series([], dtype=bool)
    k = int(succ.sum())
    lo, hi = wilson(k, n)
    out: dict[str, Any] = {
        "runs": n, "failed_runs": int(len(rows) - n), "successes": k,
        "success_rate": k / n if n else math.nan, "success_lo": lo, "success_hi": hi,
    }
    mt = ok.loc[succ.values, "mission_time"] if n else pd.Series([], dtype=float)
    m, mlo, mhi, mn = mean_ci(mt)
    out.update(mt_mean=m, mt_lo=mlo, mt_hi=mhi, mt_n=mn,
               mt_median=float(np.median(mt.dropna())) if mn else math.nan,
               mt_std=float(mt.std(ddof=1)) if mn > 1 else math.nan)
    for col, name in (("clusterless_end", "clusterless"), ("restore_time_mean", "restore")):
        if col in ok:
            c, clo, chi, cn = mean_ci(ok[col])
            out.update({f"{name}_mean": c, f"{name}_lo": clo, f"{name}_hi": chi,
                        f"{name}_n": cn})
    if "balance_violations" in ok:
        out["violations"] = int(pd.to_numeric(ok["balance_violations"], errors="coerce")
                                .fillna(0).sum())
    if "n_duavs" in ok:
        # NaN where no run of the point completed (or none recorded the column), so that
        # every point of a sweep has the same columns
        nd = ok["n_duavs"].astype(float)

        def per(col: str, fill: bool = False) -> float:
            if not n or col not in ok:
                return math.nan
            v = ok[col].fillna(0) if fill else ok[col]
            return float((v / nd).mean())

        if "messages" in ok:
            out["messages_per_duav"] = per("messages")
        if "messages_delivered" in ok:
            out["delivered_per_duav"] = per("messages_delivered")
        for kind in kinds:
            out[f"sent_{kind}_per_duav"] = per(f"sent_{kind}", fill=True)
        for cause in causes:
            out[f"dropped_{cause}_per_duav"] = per(f"dropped_{cause}", fill=True)
    return out


def sweep_rows(df: pd.DataFrame, sweep: dict[str, Any]) -> pd.DataFrame:
    """The runs of one sweep with its x value in column ``x`` (a run can be in many sweeps)."""
    parts = []
    for i, (x, pid) in enumerate(zip(sweep["xs"], sweep["point_ids"], strict=True)):
        part = df[df["point"] == pid].copy()
        part["x"] = x if not isinstance(x, bool) else str(x).lower()
        part["x_pos"] = i
        parts.append(part)
    return pd.concat(parts, ignore_index=True) if parts else df.iloc[:0]


def sweep_table(df: pd.DataFrame, sweep: dict[str, Any], kinds: Sequence[str] | None = None,
                causes: Sequence[str] | None = None) -> pd.DataFrame:
    """One row of :func:`point_stats` per point of the sweep, in sweep order.

    Args:
        df: The runs (all points).
        sweep: The sweep (manifest form).
        kinds: Message kinds of the per-dUAV columns (default: :func:`message_kinds` of ``df``).
        causes: Drop causes of the per-dUAV columns (default: :func:`drop_causes` of ``df``).
    """
    kinds = message_kinds(df) if kinds is None else kinds
    causes = drop_causes(df) if causes is None else causes
    recs = []
    for x, pid in zip(sweep["xs"], sweep["point_ids"], strict=True):
        st = point_stats(df[df["point"] == pid], kinds, causes)
        recs.append({"x": x, "point": pid, **st})
    return pd.DataFrame(recs)


def _numeric(xs: Sequence[Any]) -> bool:
    return all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in xs)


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


# --------------------------------------------------------------------------- figures
# drawn by duavnet.figures, imported where used (it uses this module's text helpers)


# --------------------------------------------------------------------------- document
#: Markdown syntax anywhere in a line, backslash-escaped: emphasis, code, table cells,
#: strike-through, and the "]" that would close a link or image (``](``, ``][``, ``]:``);
#: a bare ``[62 %, 98 %]`` is no link, as no reference definition can exist (see below).
_MD_INLINE = re.compile(r"([\\`*|~]|\](?=[(\[:]))")
#: ``_`` is emphasis only at a word boundary (CommonMark); inside a word it stays as it is.
_MD_UNDERSCORE = re.compile(r"(?<![A-Za-z0-9])_|_(?![A-Za-z0-9])")
#: What starts a block at the beginning of a line: heading, quote, list item, rule, setext.
_MD_LINE_START = re.compile(r"^(\s*)([#>+=\[-]|\d+(?=[.)](?:\s|$)))")


def md_escape(text: str, *, block: bool = True) -> str:
    """Text as Markdown that shows exactly this text: no markup, no HTML, no links.

    ``&``, ``<`` and ``>`` become HTML entities (a Markdown renderer passes
    raw HTML through); Markdown punctuation is backslash-escaped, and so is
    a block marker (or a ``[`` that could start a link reference definition)
    at the start of a line. Words such as ``swarm.n_duavs`` keep their
    ``_``, and an interval such as ``[62 %, 98 %]`` its brackets.

    Args:
        text: Text from a study definition or computed from one.
        block: The text starts lines of a paragraph or list item (False for
            a table cell, a heading or a caption, where no block can start).

    Returns:
        The escaped text.
    """
    text = text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")
    text = _MD_UNDERSCORE.sub(r"\\_", _MD_INLINE.sub(r"\\\1", text))
    if not block:
        return text
    return "\n".join(_MD_LINE_START.sub(_escape_line_start, line) for line in text.split("\n"))


def _escape_line_start(m: re.Match[str]) -> str:
    r"""``# x`` -> ``\# x``; ``1. x`` -> ``1\. x`` (the escape goes before the punctuation)."""
    indent, mark = m.groups()
    return indent + (mark + "\\" if mark[0].isdigit() else "\\" + mark)


@dataclass
class Doc:
    """A report as blocks, rendered to Markdown and to self-contained HTML."""

    blocks: list[tuple[str, Any]] = field(default_factory=list)

    def h(self, level: int, text: str) -> None:
        """A heading."""
        self.blocks.append(("h", (level, text)))

    def p(self, text: str) -> None:
        """A paragraph."""
        self.blocks.append(("p", text))

    def items(self, items: Sequence[str]) -> None:
        """A bullet list."""
        self.blocks.append(("ul", list(items)))

    def table(self, frame: pd.DataFrame) -> None:
        """A table (cells formatted already)."""
        self.blocks.append(("table", frame))

    def figure(self, path: Path, caption: str) -> None:
        """A figure (PNG path relative to the report directory)."""
        self.blocks.append(("fig", (path, caption)))

    def markdown(self) -> str:
        """Render as Markdown (figures by relative path); every text is :func:`md_escape` d."""
        m = md_escape

        def cell(text: str) -> str:
            return md_escape(text, block=False).replace("\n", " ")

        out: list[str] = []
        for kind, v in self.blocks:
            if kind == "h":
                out.append("#" * v[0] + " " + cell(v[1]))
            elif kind == "p":
                out.append(m(v))
            elif kind == "ul":
                out.append("\n".join(f"- {m(i)}".replace("\n", " ") for i in v))
            elif kind == "table":
                cols = [cell(str(c)) for c in v.columns]
                lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
                for row in v.itertuples(index=False):
                    lines.append("| " + " | ".join(cell(str(c)) for c in row) + " |")
                out.append("\n".join(lines))
            elif kind == "fig":
                path, cap = v
                cap = cell(cap)
                out.append(f"![{cap}]({path.as_posix()})\n\n*{cap}*")
        return "\n\n".join(out) + "\n"

    def html(self, root: Path, title: str) -> str:
        """Render as one HTML page with every figure embedded as base64 PNG."""
        e = html.escape
        body: list[str] = []
        for kind, v in self.blocks:
            if kind == "h":
                body.append(f"<h{v[0]}>{e(v[1])}</h{v[0]}>")
            elif kind == "p":
                body.append(f"<p>{e(v)}</p>")
            elif kind == "ul":
                body.append("<ul>" + "".join(f"<li>{e(i)}</li>" for i in v) + "</ul>")
            elif kind == "table":
                head = "".join(f"<th>{e(str(c))}</th>" for c in v.columns)
                rows = "".join("<tr>" + "".join(f"<td>{e(str(c))}</td>" for c in r) + "</tr>"
                               for r in v.itertuples(index=False))
                body.append(f"<table><thead><tr>{head}</tr></thead><tbody>{rows}</tbody></table>")
            elif kind == "fig":
                path, cap = v
                data = base64.b64encode((root / path).read_bytes()).decode("ascii")
                body.append(f'<figure><img alt="{e(cap)}" src="data:image/png;base64,{data}">'
                            f"<figcaption>{e(cap)}</figcaption></figure>")
        css = ("body{font-family:sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;"
               "line-height:1.45}table{border-collapse:collapse;margin:1em 0;font-size:0.85em;"
               "display:block;overflow-x:auto;max-width:100%}"
               "td,th{border:1px solid #bbb;padding:2px 6px;text-align:right}"
               "th{background:#eee}img{max-width:100%}figcaption{font-size:0.85em;color:#444}"
               "figure{margin:1em 0}")
        return (f"<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
                f"<title>{e(title)}</title><style>{css}</style></head><body>\n"
                + "\n".join(body) + "\n</body></html>\n")


def _config_table(cfg: dict[str, Any]) -> pd.DataFrame:
    rows = []
    for section, content in cfg.items():
        if section == "faults":
            for i, f in enumerate(content):
                items = {k: v for k, v in f.items() if v not in (None, [], (), -1, 0.0)
                         or k in ("kind", "at")}
                rows.append({"key": f"faults[{i}]", "value": json.dumps(items)})
            continue
        for k, v in content.items():
            rows.append({"key": f"{section}.{k}", "value": _cell(v)})
    return pd.DataFrame(rows)


def _cell(v: Any) -> str:
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_cell(x) for x in v) + "]"
    if isinstance(v, float):
        return _x(v)
    return _x(v) if isinstance(v, bool) else str(v)


def _overrides_text(overrides: list[list[Any]]) -> str:
    parts = []
    for k, v in overrides:
        if k == "faults":
            parts.append("faults: " + "; ".join(
                " ".join(f"{a}={_cell(b)}" for a, b in f.items()) for f in v))
        else:
            parts.append(f"{k} = {_cell(v)}")
    return ", ".join(parts) or "(base)"


def _format_table(t: pd.DataFrame, unit: str, has: dict[str, bool]) -> pd.DataFrame:
    out = pd.DataFrame()
    out["x" + (f" ({unit})" if unit else "")] = [_x(x) for x in t["x"]]
    out["runs"] = t["runs"]
    out["errors"] = t["failed_runs"]  # runs that raised; a failed mission is a run too
    out["success"] = [f"{_pct(r)} [{_pct(lo)}, {_pct(hi)}]" for r, lo, hi in
                      zip(t["success_rate"], t["success_lo"], t["success_hi"], strict=True)]
    out["mission time mean (ticks)"] = [_f(v) for v in t["mt_mean"]]
    out["95 % CI"] = [f"[{_f(a)}, {_f(b)}]" for a, b in zip(t["mt_lo"], t["mt_hi"], strict=True)]
    out["median"] = [_f(v) for v in t["mt_median"]]
    out["s.d."] = [_f(v) for v in t["mt_std"]]
    if has.get("clusterless"):
        out["clusterless at end"] = [_f(v, 2) for v in t["clusterless_mean"]]
    if has.get("restore"):
        out["restore time (ticks)"] = [_f(v) for v in t["restore_mean"]]
    if "messages_per_duav" in t:
        out["messages / dUAV"] = [_f(v, 0) for v in t["messages_per_duav"]]
    return out


def build_report(manifest: dict[str, Any], df: pd.DataFrame, root: Path) -> Doc:
    """Compute every table, figure and generated sentence of a report.

    Args:
        manifest: The results directory's manifest.
        df: :func:`duavnet.study.load_results` of the directory.
        root: Report directory; figures go to ``root / "figures"``.

    Returns:
        The document.
    """
    from duavnet.figures import distribution_figure, sweep_figure, verdict_figure

    study = manifest["study"]
    name, kind = study["name"], study.get("kind", "generic")
    base_hash = study.get("base_config_hash", "")
    doc = Doc()
    if "status" not in df:
        df = df.assign(status="ok")
    ok = df[df["status"] == "ok"]
    # Sweeps use the first `runs` runs of every point, so all points weigh alike; the
    # default point's section uses all its runs (`base_runs`).
    bp = study.get("base_point")
    per_point = int(study["runs"])
    sdf = df[df["run_index"] < per_point]
    runs_per_point = sdf.groupby("point").size() if len(sdf) else pd.Series(dtype=int)
    n_min = int(runs_per_point.min()) if len(runs_per_point) else 0
    n_max = int(runs_per_point.max()) if len(runs_per_point) else 0
    n_str = str(n_min) if n_min == n_max else f"{n_min}-{n_max}"
    n_base = int((df["point"] == bp).sum()) if bp else 0
    base_note = f" (default point: {n_base})" if bp and n_base > n_max else ""
    sessions = manifest.get("sessions", [])
    wall = sum(float(s.get("wall_s", 0)) for s in sessions)
    workers = sorted({s.get("scheduler") or f"{s.get('workers')} local workers"
                      for s in sessions})

    doc.h(1, f"Study report: {name}")
    if study.get("description"):
        doc.p(study["description"])
    doc.items([
        f"Runs per point: {n_str}{base_note} (study definition: {study['runs']}"
        f"{', base point ' + str(study.get('base_runs')) if base_note else ''}); "
        f"{len(df)} runs stored over {len(study['points'])} points, "
        f"{int((df['status'] != 'ok').sum())} errors (runs that raised an exception, not "
        "missions that failed).",
        f"Per-run time limit sim.max_time = {_x(study.get('max_time') or '-')} ticks: a run "
        "still inside the zone then is a mission failure (\"mission failed\").",
        f"Study seed {study['seed']}; run seeds = SeedSequence([study seed, point hash, run "
        "index]), independent of worker count and order.",
        f"Wall time of the study: {_f(wall, 1)} s over {len(sessions)} session(s) on "
        f"{', '.join(workers) or '-'} ({manifest.get('cpu_count')} CPUs, "
        f"mean load {_f(_mean_load(sessions), 1)}, "
        f"{manifest.get('platform', '')}); run wall times summed "
        f"{_f(df['wall_time_s'].sum(), 1)} s."
        if "wall_time_s" in df else f"Wall time of the study: {_f(wall, 1)} s.",
        f"duavnet {manifest.get('duavnet_version', '?')}, commit "
        f"{manifest.get('git_commit') or 'unknown'}, base configuration hash {base_hash}; "
        f"generated from {_rel(study.get('source', ''))}.",
        "Mission time statistics use the successful runs of a point; success rates use every "
        "run that completed. Every sentence below is generated from the numbers.",
    ])
    if study.get("note"):
        doc.p(study["note"])

    figdir = Path("figures")
    kinds, causes = message_kinds(ok), drop_causes(ok)
    # the sweeps' columns: kinds and causes of the runs the sweeps use (a kind sent only in
    # the default point's extra runs is no column of theirs)
    sok = sdf[sdf["status"] == "ok"]
    skinds, scauses = message_kinds(sok), drop_causes(sok)
    summaries = []
    n_fig = 0

    # ---------------------------------------------------------------- default point
    if bp and len(df):
        rows = df[df["point"] == bp]
        st = point_stats(rows, kinds, causes)
        okb = rows[rows["status"] == "ok"]
        mt = okb.loc[okb["success"].astype(bool), "mission_time"]
        ad = anderson_normal(mt)
        doc.h(2, "Default point")
        doc.p(f"The base configuration (hash {bp}), {st['runs']} runs: success "
              f"{_pct(st['success_rate'])}, mission time mean {_f(st['mt_mean'])} ticks "
              f"(95 % CI {_f(st['mt_lo'])} to {_f(st['mt_hi'])}), median "
              f"{_f(st['mt_median'])}, s.d. {_f(st['mt_std'])}.")
        if math.isfinite(ad["pvalue"]):
            verdict = ("is not rejected" if ad["pvalue"] >= 0.05 else "is rejected")
            doc.p(f"Anderson-Darling normality test of the mission time ({ad['n']} successful "
                  f"runs, {ad['method']}): A\u00b2 = {_f(ad['statistic'], 3)}, p = "
                  f"{_f(ad['pvalue'], 3)}; normality {verdict} at the 5 % level. "
                  f"The paper reports p = 0.247 over 100 runs.")
        else:
            doc.p(f"Anderson-Darling normality test: {ad['method']}.")
        if len(mt.dropna()):
            path = distribution_figure(
                mt, ad, f"{name}: mission time at the default point - {len(mt.dropna())} "
                f"successful of {st['runs']} runs - config {bp}", root / figdir / "default.png")
            n_fig += 1
            doc.figure(path.relative_to(root),
                       f"Distribution of mission time (ticks) at the default point, "
                       f"{len(mt.dropna())} successful runs, config hash {bp}.")

    # ---------------------------------------------------------------- sweeps
    verdicts: list[tuple[str, str, str]] = []
    trends: list[tuple[str, str, str, str]] = []
    verdict_inputs: list[tuple[dict[str, Any], pd.DataFrame]] = []
    for sw in study["sweeps"]:
        table = sweep_table(sdf, sw, skinds, scauses)
        rows = sweep_rows(sdf, sw)
        summaries.append(table.assign(sweep=sw["name"]))
        unit = sw.get("unit", "")
        has = {k: f"{k}_mean" in table and table[f"{k}_mean"].notna().any()
               for k in ("clusterless", "restore")}
        doc.h(2, f"Sweep: {sw['label']}")
        what = f"key {sw['key']}" if sw.get("key") else "explicit override sets"
        doc.p(f"{len(table)} points ({what}); runs per point: "
              f"{', '.join(str(int(r) + int(f)) for r, f in zip(table['runs'], table['failed_runs'], strict=True))}.")  # noqa: E501
        if sw.get("note"):
            doc.p(sw["note"])
        title = (f"{name}: {sw['label']} - n = {n_str} runs per point - base config {base_hash} "
                 f"(per-point hashes in the table)")
        path = sweep_figure(sw, table, skinds, scauses, title,
                            root / figdir / f"{sw['name']}.png")
        n_fig += 1
        doc.figure(path.relative_to(root),
                   f"{sw['label']}: mission time (ticks, mean with 95 % t CI and median), "
                   f"success rate (%), clusterless dUAVs, time to restore balance (ticks), "
                   f"messages per dUAV by type and drops per dUAV by cause; {n_str} runs per "
                   f"point, base config hash {base_hash}.")
        doc.table(_format_table(table, unit, has))
        if skinds:
            mt_ = pd.DataFrame({"x" + (f" ({unit})" if unit else ""): [_x(x) for x in table["x"]]})
            for k in skinds:
                col = f"sent_{k}_per_duav"
                vals = table[col] if col in table else [math.nan] * len(table)
                mt_[k] = [_f(v, 1) for v in vals]
            doc.p("Messages sent per dUAV by type (mean over completed runs):")
            doc.table(mt_)
        pts = pd.DataFrame({"x": [_x(x, unit) for x in table["x"]],
                            "config hash": table["point"],
                            "overrides": [_overrides_text(_point(study, p)["overrides"])
                                          for p in table["point"]]})
        doc.table(pts)

        paper = sw.get("paper") or {}
        if paper.get("checks"):
            results = [check_trend(c, sw, table, rows) for c in paper["checks"]]
            outcomes = [o for o, _ in results]
            overall = ("appears" if all(o == "appears" for o in outcomes) else
                       "is reversed" if "reversed" in outcomes else
                       "does not appear" if all(o == "does not appear" for o in outcomes)
                       else "appears partly")
            if all(o == "not measurable" for o in outcomes):
                overall = "cannot be measured"
            claim = check_claim(paper)
            head = (f"Paper (figure \u201c{paper['figure']}\u201d)" if paper.get("figure") else
                    "Paper" if paper.get("claim") else "Checks")
            text = (f"{head}: {claim}. "
                    f"Measured: " + " ".join(f"({i + 1}) {s}" for i, (_, s) in enumerate(results))
                    + f" Verdict: the stated trend {overall}.")
            doc.p(text)
            trends.append((sw["label"], overall, text, claim))
        if sw.get("verdict"):
            status, text = resilience_verdict(sw, table, _sensed_points(study))
            doc.p(text)
            verdict_inputs.append((sw, table))
            verdicts.append((sw["label"], status, text))
        if kind == "ablation":
            for s in ablation_sentences(sw, table, rows):
                doc.p(s)
        other = next((o for o in study.get("sweeps", []) if sw.get("compare")
                      and o["name"] == sw["compare"]), None)
        if other is not None:
            doc.p(comparison_sentence(sw, table, other, sweep_table(sdf, other, skinds, scauses)))

    if trends:
        doc.h(2, "Paper trends: summary")
        doc.table(pd.DataFrame({"sweep": [t[0] for t in trends],
                                "paper's claim (paraphrase)": [t[3] for t in trends],
                                "stated trend": [t[1] for t in trends]}))
    if verdicts:
        doc.h(2, "Resilience verdicts: summary")
        doc.p(f"Rule: the claim holds at a point while its success rate is within "
              f"{_f(VERDICT_SUCCESS_POINTS, 0)} percentage points of the loss-free baseline and "
              f"its mean mission time within +{_f(100 * VERDICT_TIME_FACTOR, 0)} % of the "
              f"baseline mean; it breaks at the first point that violates either.")
        doc.table(pd.DataFrame({"condition": [v[0] for v in verdicts],
                                "verdict": [v[1] for v in verdicts]}))
        path = verdict_figure([v[0] for v in verdict_inputs], [v[1] for v in verdict_inputs],
                              f"{name}: every condition against its baseline - n = {n_str} runs "
                              f"per point - base config {base_hash}",
                              root / figdir / "verdicts.png")
        n_fig += 1
        doc.figure(path.relative_to(root),
                   "Success rate (%) and mean mission time relative to the loss-free baseline "
                   "(%) per condition, with the verdict rule's thresholds (dashed); "
                   f"{n_str} runs per point, base config hash {base_hash}.")

    # ---------------------------------------------------------------- fields, errors, config
    columns = {f: field_values(ok, f) for f in study.get("fields", [])}
    fields_ = [f for f, v in columns.items() if v is not None]
    missing = [f for f, v in columns.items() if v is None]
    if fields_ and len(ok):
        doc.h(2, "Fields of interest (mean over completed runs per point)")
        g = ok.groupby("point", sort=False)
        ft = pd.DataFrame({"point": [_point(study, p)["label"] for p in g.groups],
                           "hash": list(g.groups)})
        for f in fields_:
            col = columns[f]
            ft[f] = [_f(col[(ok["point"] == p).to_numpy()].mean(), 2) for p in g.groups]
        doc.table(ft)
    if missing:
        doc.p(f"Fields of interest not in the records of this version: {', '.join(missing)}.")
    errs = df[df["status"] != "ok"]
    if len(errs):
        doc.h(2, "Runs with errors")
        c = errs.groupby("error").size().sort_values(ascending=False).head(10)
        doc.table(pd.DataFrame({"error": c.index, "runs": c.values}))

    doc.h(2, "Configuration")
    doc.p(f"Base configuration (hash {base_hash}); each point applies its overrides "
          f"(tables above) on top of it, and sim.seed is set per run.")
    doc.table(_config_table(study.get("base_config", {})))

    doc.blocks.append(("meta", {"figures": n_fig, "summaries": summaries, "trends": trends,
                                "verdicts": verdicts}))
    return doc


def _rel(path: str) -> str:
    import os

    try:
        r = os.path.relpath(path)
    except ValueError:
        return path
    return path if r.startswith("..") else r


def _mean_load(sessions: Sequence[dict[str, Any]]) -> float:
    loads = [s["load_avg"] for s in sessions if isinstance(s.get("load_avg"), (int, float))]
    return float(np.mean(loads)) if loads else math.nan


def _sensed_points(study: dict[str, Any]) -> frozenset[str]:
    """Ids of the points whose dUAVs sense the mUAV themselves (``monitor.source = "sensed"``)."""
    base = (study.get("base_config") or {}).get("monitor", {}).get("source", "global")
    return frozenset(p["id"] for p in study["points"]
                     if dict(map(tuple, p["overrides"])).get("monitor.source", base) == "sensed")


def _point(study: dict[str, Any], pid: str) -> dict[str, Any]:
    for p in study["points"]:
        if p["id"] == pid:
            return p
    return {"id": pid, "label": pid, "overrides": []}


def _report_figures(md: Path) -> set[str]:
    """Names of the ``figures/*.png`` an existing ``report.md`` refers to."""
    try:
        text = md.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError):
        return set()
    return set(re.findall(r"\(figures/([^)/]+\.png)\)", text))


#: First line of a ``report.md``: which results it was written from (see :func:`report_source`).
_SOURCE_LINE = "<!-- duavnet report of {} -->"
_SOURCE_RE = re.compile(r"<!-- duavnet report of (\{.*\}) -->")


def report_source(manifest: dict[str, Any], results: str | Path) -> dict[str, Any]:
    """What identifies the results a report is written from.

    The study name, its seed and the time its results directory was created
    (``manifest.json``: ``created``, kept by every ``--resume``) tell one study
    run from another even at the same path; ``results`` is the path, for
    messages.
    """
    study = manifest.get("study", {})
    return {"study": study.get("name", ""), "seed": study.get("seed"),
            "created": manifest.get("created", ""), "results": _rel(str(results))}


def written_from(md: Path) -> dict[str, Any] | None:
    """The :func:`report_source` recorded in an existing ``report.md``, or None."""
    try:
        with md.open(encoding="utf-8") as f:
            first = f.readline().strip()
    except (OSError, UnicodeDecodeError):
        return None
    m = _SOURCE_RE.fullmatch(first)
    if not m:
        return None
    try:
        src = json.loads(m.group(1))
    except json.JSONDecodeError:
        return None
    return src if isinstance(src, dict) else None


def check_default_out(manifest: dict[str, Any], results: str | Path, out: str | Path) -> None:
    """Refuse to replace, in the default ``reports/NAME``, a report of other results.

    ``duavnet report RESULTS`` without ``--out`` writes to ``reports/NAME``,
    where a repository keeps its committed reports; a report there is replaced
    only if it was written from the same results (same study, seed and
    creation time, see :func:`report_source`).

    Args:
        manifest: The manifest of ``results``.
        results: The results directory.
        out: The default report directory.

    Raises:
        StudyError: ``out`` holds a ``report.md`` of other results, or one that
            does not say where it came from.
    """
    out = Path(out)
    md = out / "report.md"
    if not md.is_file():
        return
    then = written_from(md)
    now = report_source(manifest, results)
    if then is not None and all(then.get(k) == now[k] for k in ("study", "seed", "created")):
        return
    if then is None:
        what = "a report that does not say which results it was written from (e.g. a committed one)"
    else:
        what = (f"a report of other results ({then.get('results')!r}, study "
                f"{then.get('study')!r} created {then.get('created') or '?'})")
    raise StudyError(f"--out: not given, so the report would replace {str(out)!r}, which holds "
                     f"{what}; give --out DIR for another directory, or --force to replace it")


#: The files a report consists of, beside ``figures/*.png``.
REPORT_FILES = ("report.md", "report.html", "summary.csv")


def check_own_out(out: str | Path) -> None:
    """Refuse a report directory whose report files duavnet did not write.

    A ``report.md`` that duavnet wrote starts with its source line (see
    :func:`report_source`); it vouches for the ``report.html``,
    ``summary.csv`` and ``figures/*.png`` beside it. Without one, the
    directory may hold none of these files (nor a non-empty ``figures``),
    since they would be replaced or removed.

    Args:
        out: The report directory.

    Raises:
        StudyError: ``out`` holds report files, or figures, but no ``report.md``
            written by duavnet.
    """
    out = Path(out)
    if written_from(out / "report.md") is not None:
        return
    theirs = [n for n in REPORT_FILES if (out / n).exists()]
    figs = out / "figures"
    if figs.is_dir() and any(figs.iterdir()):
        theirs.append("figures/")
    if theirs:
        raise StudyError(f"--out: got {str(out)!r}, which holds {', '.join(theirs)} not written "
                         "by duavnet (report.md has no duavnet source line); refusing to replace "
                         "them: choose another --out, or --force to replace them")


def write_report(results: str | Path, out: str | Path, *, force: bool = False) -> dict[str, Any]:
    """Write ``report.md``, ``report.html``, ``figures/*.png`` and ``summary.csv``.

    Args:
        results: A study results directory.
        out: The report directory (created).
        force: Replace report files there even if duavnet did not write them
            (:func:`check_own_out`); the figures such a ``report.md`` refers to
            are still never removed.

    Returns:
        ``md``, ``html``, ``csv`` paths, ``figures`` count, ``trends``, ``verdicts``.

    Raises:
        StudyError: ``results`` is not a results directory or holds no runs;
            ``out`` holds report files duavnet did not write and ``force`` is false.
    """
    try:
        import matplotlib
    except ImportError:
        from duavnet.extras import missing_message

        raise StudyError(missing_message("matplotlib", "duavnet report")) from None
    matplotlib.use("Agg")
    from duavnet.study.storage import load_results, read_manifest

    manifest = read_manifest(results)
    df = load_results(results)
    if not len(df):
        raise StudyError(f"{str(results)!r} holds no stored runs yet")
    root = Path(out)
    if root.exists() and not root.is_dir():
        raise StudyError(f"--out: got {str(root)!r}, expected a report directory (it is a file)")
    if not force:
        check_own_out(root)
    try:
        (root / "figures").mkdir(parents=True, exist_ok=True)
        # only a report duavnet wrote has figures duavnet may remove
        ours = written_from(root / "report.md") is not None
        stale = _report_figures(root / "report.md") if ours else set()
        try:
            # labels come from the study: "$" there is a dollar sign, not matplotlib mathtext
            with matplotlib.rc_context({"text.parse_math": False}):
                doc = build_report(manifest, df, root)
        except (KeyError, TypeError, AttributeError, IndexError) as e:  # a hand-made manifest
            raise StudyError(f"cannot report on {str(Path(results) / 'manifest.json')!r}: the "
                             f"manifest lacks or mistypes an entry ({type(e).__name__}: {e})"
                             ) from None
        meta = next(v for k, v in doc.blocks if k == "meta")
        doc.blocks = [b for b in doc.blocks if b[0] != "meta"]
        md = root / "report.md"
        source = _SOURCE_LINE.format(json.dumps(report_source(manifest, results)))
        atomic_write_bytes(md, (source + "\n\n" + doc.markdown()).encode("utf-8"))
        page = root / "report.html"
        title = f"duavnet study report: {manifest['study']['name']}"
        atomic_write_bytes(page, doc.html(root, title).encode("utf-8"))
        csv = root / "summary.csv"
        if meta["summaries"]:
            summary = pd.concat(meta["summaries"], ignore_index=True).to_csv(index=False)
            atomic_write_bytes(csv, summary.encode("utf-8"))
    except OSError as e:
        raise StudyError(f"--out: got {str(root)!r}, expected a writable directory "
                         f"({e.strerror or e})") from None
    # Only now, with the new report complete, drop the figures an older report
    # in this directory referred to and this one no longer has; no other file.
    fresh = {Path(v[0]).name for k, v in doc.blocks if k == "fig"}
    for name in stale - fresh:
        (root / "figures" / name).unlink(missing_ok=True)
    return {"md": md, "html": page, "csv": csv, "figures": meta["figures"],
            "trends": meta["trends"], "verdicts": meta["verdicts"]}
