"""The paper's stated trends against the measured numbers: decisions, then sentences.

:func:`decide_fail` and :func:`decide_slope` are pure: numbers in, a small
verdict object out. :func:`render_fail` and :func:`render_slope` turn a
verdict into its sentence. :func:`check_trend` reads a sweep's table and runs
and does both.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from duavnet.errors import StudyError
from duavnet.report.constants import _METRIC_LABELS, FAIL_RATE, FLAT_FRACTION
from duavnet.report.statistics import Difference, Slope, mean_difference, slope_test
from duavnet.report.tables import _numeric, field_values
from duavnet.report.text import _f, _pct, _x


# --------------------------------------------------------------------------- fails above/below
@dataclass(frozen=True)
class FailVerdict:
    """Outcome of a ``fails_above`` / ``fails_below`` check.

    Attributes:
        outcome: ``appears``, ``partly``, ``does not appear`` or ``not measurable``.
        side: ``above`` or ``below``.
        at: The threshold X of the check.
        rates: ``(x, success rate)`` of every point, in table order.
        still_ok: x values beyond X whose success rate is at least ``FAIL_RATE``.
        fail_inside: x values not beyond X whose success rate is below ``FAIL_RATE``.
    """

    outcome: str
    side: str
    at: Any
    rates: tuple[tuple[Any, float], ...]
    still_ok: tuple[Any, ...]
    fail_inside: tuple[Any, ...]


def decide_fail(expect: str, at: Any, xs: Any, rates: Any) -> FailVerdict:
    """Does the mission fail (success < ``FAIL_RATE``) exactly beyond ``at``?

    Args:
        expect: ``fails_above`` or ``fails_below``.
        at: The threshold X.
        xs: x value of every point.
        rates: Success rate of every point (0-1).

    Returns:
        ``appears`` if every point beyond X fails and no other does,
        ``partly`` if some fail, ``does not appear`` if none does,
        ``not measurable`` without a point beyond X.
    """
    pairs = tuple(zip(xs, (float(r) for r in rates), strict=True))
    side = "above" if expect == "fails_above" else "below"

    def beyond(x: Any) -> bool:
        return x > at if side == "above" else x < at

    out = [(x, r) for x, r in pairs if beyond(x)]
    inside = [(x, r) for x, r in pairs if not beyond(x)]
    still_ok = tuple(x for x, r in out if r >= FAIL_RATE)
    fail_inside = tuple(x for x, r in inside if r < FAIL_RATE)
    if not out:
        outcome = "not measurable"
    elif not still_ok and not fail_inside:
        outcome = "appears"
    elif len(still_ok) < len(out) or fail_inside:
        outcome = "partly"
    else:
        outcome = "does not appear"
    return FailVerdict(outcome, side, at, pairs, still_ok, fail_inside)


def render_fail(v: FailVerdict, label: str, unit: str) -> str:
    """The sentence of a :class:`FailVerdict`."""
    desc = ", ".join(f"{_x(x, unit)}: {_pct(r)}" for x, r in v.rates)
    measured = f"success rate by {label}: {desc}"
    at = _x(v.at, unit)
    if v.outcome == "not measurable":
        return f"{measured}; no point {v.side} {at} was run."
    if v.outcome == "appears":
        return (f"{measured}; every point {v.side} {at} fails (< {_pct(FAIL_RATE)}) and none of "
                "the others does.")
    if v.outcome == "does not appear":
        return f"{measured}; no point fails (< {_pct(FAIL_RATE)})."
    parts = []
    if v.still_ok:
        parts.append(f"{v.side} {at} the mission still succeeds at "
                     f"{', '.join(_x(x, unit) for x in v.still_ok)}")
    if v.fail_inside:
        parts.append(f"it also fails at {', '.join(_x(x, unit) for x in v.fail_inside)}")
    return f"{measured}; {'; '.join(parts)}."


# --------------------------------------------------------------------------- slopes
@dataclass(frozen=True)
class Saturation:
    """Diminishing returns of a decrease: the change of the mean over two spans.

    Attributes:
        lo: Smallest x.
        mid: The middle x: the ``n // 2``-th of the ``n`` distinct x values in
            increasing order, counting from 0 (150 of 50, 75, 100, 150, 200, 300).
        hi: Largest x.
        first: ``mean(mid) - mean(lo)`` with its Welch CI.
        second: ``mean(hi) - mean(mid)`` with its Welch CI.
    """

    lo: float
    mid: float
    hi: float
    first: Difference
    second: Difference

    @property
    def diminishing(self) -> bool:
        """A significant fall over the first span, and a smaller change over the second."""
        return self.first.sign == -1 and abs(self.second.diff) < abs(self.first.diff)


@dataclass(frozen=True)
class SlopeVerdict:
    """Outcome of an ``increasing`` / ``decreasing`` / ``flat`` / ``decreasing_saturating`` check.

    Attributes:
        outcome: ``appears``, ``partly``, ``reversed``, ``does not appear`` or
            ``not measurable``.
        expect: The check's ``expect``.
        slope: The OLS slope over the runs (None if not measurable).
        tail: Why, in a word: ``significant``, ``not significant``, ``against``,
            ``not in direction``, ``flat``, ``not flat``; for not measurable
            ``too few``.
        saturation: The two spans of ``decreasing_saturating`` (else None).
    """

    outcome: str
    expect: str
    slope: Slope | None
    tail: str
    saturation: Saturation | None = None


def saturation(x: Any, y: Any) -> Saturation | None:
    """:class:`Saturation` of ``y`` over x (None with fewer than 3 distinct x values)."""
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    xs = sorted(set(x[np.isfinite(x)].tolist()))
    if len(xs) < 3:
        return None
    lo, mid, hi = xs[0], xs[len(xs) // 2], xs[-1]
    return Saturation(lo, mid, hi, mean_difference(y[x == lo], y[x == mid]),
                      mean_difference(y[x == mid], y[x == hi]))


def decide_slope(expect: str, x: Any, y: Any) -> SlopeVerdict:
    """The trend rule of ``expect`` applied to the runs ``(x, y)``.

    Rules: ``increasing`` / ``decreasing``: the OLS slope's 95 % CI is above /
    below 0 (``partly``: right sign, not significant; ``reversed``: significant
    the other way). ``flat``: the CI contains 0, or the fitted change across
    the x range is below ``FLAT_FRACTION`` of the mean. ``decreasing_saturating``:
    see :func:`_saturating_outcome`.
    """
    s = slope_test(x, y)
    if not math.isfinite(s.slope):
        return SlopeVerdict("not measurable", expect, None, "too few")
    if expect == "flat":
        flat = s.sign == 0 or abs(s.relative_change) < FLAT_FRACTION
        return SlopeVerdict("appears" if flat else "does not appear", expect, s,
                            "flat" if flat else "not flat")
    want = 1 if expect == "increasing" else -1
    if s.sign == want:
        outcome, tail = "appears", "significant"
    elif s.sign == 0 and np.sign(s.slope) == want:
        outcome, tail = "partly", "not significant"
    elif s.sign == -want:
        outcome, tail = "reversed", "against"
    else:
        outcome, tail = "does not appear", "not in direction"
    if expect != "decreasing_saturating":
        return SlopeVerdict(outcome, expect, s, tail)
    sat = saturation(x, y)
    return SlopeVerdict(_saturating_outcome(outcome, s, sat), expect, s, tail, sat)


def _saturating_outcome(slope_outcome: str, s: Slope, sat: Saturation | None) -> str:
    """``decreasing_saturating``: a significant fall first, then a smaller change.

    ``appears``: the mean falls significantly from the smallest to the middle x
    (Welch CI below 0) and changes less (in absolute value) from the middle to
    the largest x. ``reversed``: the overall slope or the first change is
    significantly positive. ``partly``: a decrease (the first change or the
    overall slope below 0) without the rest. Otherwise ``does not appear``.
    Without three x values with runs, the slope rule decides and ``appears``
    becomes ``partly`` (the shape is not tested).
    """
    if sat is None or not math.isfinite(sat.first.diff) or not math.isfinite(sat.second.diff):
        return "partly" if slope_outcome == "appears" else slope_outcome
    if s.sign == 1 or sat.first.sign == 1:
        return "reversed"
    if sat.diminishing:
        return "appears"
    if sat.first.diff < 0 or s.slope < 0:
        return "partly"
    return "does not appear"


_TAILS = {"significant": " - significantly {dir}creasing",
          "not significant": " - in the stated direction but not significant",
          "against": " - significantly {anti}creasing, against the stated direction",
          "not in direction": " - not in the stated direction"}


def render_slope(v: SlopeVerdict, name: str, scope: str, per: str, munit: str,
                 unit: str) -> str:
    """The sentence of a :class:`SlopeVerdict` (``name``: the metric in words)."""
    s = v.slope
    if s is None:
        return f"too few runs with a {name}{scope} to fit a trend."
    desc = (f"{name}{scope}: slope {_f(s.slope, 3)} {per} (95 % CI {_f(s.low, 3)} to "
            f"{_f(s.high, 3)}, {s.n} runs), a change of {_f(100 * s.relative_change, 0)} % of "
            f"the mean ({_f(s.mean)} {munit}) across the range")
    if v.expect == "flat":
        if v.tail == "flat":
            small = abs(s.relative_change) < FLAT_FRACTION
            why = " and ".join(w for w, c in (("the CI contains 0", s.sign == 0),
                                              (f"the change is below {_f(100 * FLAT_FRACTION, 0)}"
                                               " %", small)) if c)
            return f"{desc} - flat by the rule ({why})."
        return (f"{desc} - not flat (significant, and the change exceeds "
                f"{_f(100 * FLAT_FRACTION, 0)} %).")
    up = v.expect == "increasing"
    tail = _TAILS[v.tail].format(dir="in" if up else "de", anti="de" if up else "in")
    if v.expect == "decreasing_saturating":
        tail += _saturation_text(v.saturation, munit, unit)
    return desc + tail + "."


def _saturation_text(sat: Saturation | None, munit: str, unit: str) -> str:
    if sat is None:
        return "; fewer than 3 x values, so diminishing returns cannot be tested"

    def span(d: Difference, a: float, b: float) -> str:
        ci = (f" (95 % CI {_f(d.low)} to {_f(d.high)}, {d.n_a} and {d.n_b} runs)"
              if math.isfinite(d.low) else f" ({d.n_a} and {d.n_b} runs, no CI)")
        return f"from {_x(a, unit)} to {_x(b, unit)} {_f(d.diff)} {munit}{ci}"

    first, second = sat.first, sat.second
    if not (math.isfinite(first.diff) and math.isfinite(second.diff)):
        return (f"; the change of the mean from {_x(sat.lo, unit)} over {_x(sat.mid, unit)} to "
                f"{_x(sat.hi, unit)} cannot be computed (a point without successful runs)")
    if sat.diminishing:
        words = "diminishing returns (a significant fall, then a smaller change)"
    elif first.sign == 1:
        words = "a significant rise over the first span, against the stated direction"
    elif first.sign == 0:
        words = "no diminishing returns shown (the first change is not a significant fall)"
    else:
        words = "no diminishing returns (the second change is not smaller than the first)"
    return (f"; change of the mean {span(first, sat.lo, sat.mid)}, then "
            f"{span(second, sat.mid, sat.hi)}: {words}")


# --------------------------------------------------------------------------- the check
@dataclass(frozen=True)
class Unmeasurable:
    """A check that cannot be decided: ``missing`` field or ``categorical`` x values."""

    why: str
    outcome: str = "not measurable"


Verdict = FailVerdict | SlopeVerdict | Unmeasurable


def decide_check(check: dict[str, Any], sweep: dict[str, Any], table: pd.DataFrame,
                 rows: pd.DataFrame) -> Verdict:
    """The verdict of one ``[sweeps.paper]`` check on a sweep's table and runs.

    ``from = X`` restricts the test to points with x >= X; ``fails_*`` checks
    read the success rates of the table (:func:`decide_fail`), the others the
    runs (:func:`decide_slope`; mission time over the successful runs).
    """
    from duavnet.study.constants import FAIL_EXPECTATIONS

    metric, expect = check["metric"], _expectation(check, sweep)
    table, rows = _from(check, table, rows)
    if expect in FAIL_EXPECTATIONS:
        return decide_fail(expect, check["at"], list(table["x"]), list(table["success_rate"]))
    data, values = check_values(metric, rows)
    if values is None:
        return Unmeasurable("missing")
    if not _numeric(list(table["x"])):
        return Unmeasurable("categorical")
    return decide_slope(expect, data["x"].astype(float), values)


def check_values(metric: str, rows: pd.DataFrame) -> tuple[pd.DataFrame, pd.Series | None]:
    """The runs a check uses and their ``metric``.

    ``mission_time`` uses the successful runs only (the paper's simulation
    time). ``success`` is each run's 0 or 100 (%), so a slope is in
    percentage points per unit of x. ``time_to_success`` uses every
    completed run: a successful run's mission time, a failed run's
    ``end_time`` (the time limit at which it was stopped), so the mean is
    the restricted mean time to success.
    """
    ok = rows["status"] == "ok"
    if metric == "mission_time":
        data = rows[ok & rows["success"].astype(bool)]
        return data, field_values(data, metric)
    data = rows[ok]
    if metric == TIME_TO_SUCCESS:
        if "end_time" not in data or "mission_time" not in data:
            return data, None
        won = data["success"].astype(bool)
        return data, data["mission_time"].where(won, data["end_time"]).astype(float)
    if metric == "success":
        values = field_values(data, metric)
        return data, None if values is None else 100.0 * values.astype(float)
    return data, field_values(data, metric)


#: The censored mission time of :func:`check_values` (failed runs at their time limit).
TIME_TO_SUCCESS = "time_to_success"


def derived_checks(checks: list[dict[str, Any]], table: pd.DataFrame) -> list[dict[str, Any]]:
    """The checks of a sweep, each ``mission_time`` trend followed by its censored twin.

    When some point of the sweep has failed runs, the mean of the successful
    runs alone is biased: it leaves out exactly the runs that took longest (a
    failure took more than the time limit), and the share left out changes
    with x. Each ``mission_time`` trend check is then repeated on
    ``time_to_success`` (failed runs counted at the time limit, the restricted
    mean of survival analysis), marked ``derived``. Fail checks and other
    metrics are unchanged.
    """
    out: list[dict[str, Any]] = []
    some_fail = "success_rate" in table and bool((table["success_rate"] < 1.0).any())
    for check in checks:
        out.append(check)
        if (some_fail and check.get("metric") == "mission_time"
                and not str(check.get("expect", "")).startswith("fails_")):
            out.append({**check, "metric": TIME_TO_SUCCESS, "derived": True})
    return out


def _from(check: dict[str, Any], table: pd.DataFrame,
          rows: pd.DataFrame) -> tuple[pd.DataFrame, pd.DataFrame]:
    start = check.get("from")
    if start is None:
        return table, rows
    return table[table["x"] >= start], rows[rows["x"] >= start]


def render_check(v: Verdict, check: dict[str, Any], sweep: dict[str, Any]) -> str:
    """The sentence of a :func:`decide_check` verdict."""
    unit = sweep.get("unit", "")
    name, munit = _METRIC_LABELS.get(check["metric"], (check["metric"], ""))
    if isinstance(v, FailVerdict):
        return render_fail(v, sweep["label"], unit)
    if isinstance(v, Unmeasurable):
        if v.why == "missing":
            return f"{name} is not in the records of this version."
        return (f"the x values of {sweep['label']} are not numbers, so no trend of {name} can "
                "be fitted.")
    start = check.get("from")
    scope = f" for {sweep['label']} >= {_x(start, unit)}" if start is not None else ""
    per = f"{munit} per {unit}" if unit else f"{munit} per unit of {sweep['label']}"
    return render_slope(v, name, scope, per, munit, unit)


def check_trend(check: dict[str, Any], sweep: dict[str, Any], table: pd.DataFrame,
                rows: pd.DataFrame) -> tuple[str, str]:
    """Compare one of the paper's stated trends with the measured numbers.

    Rules (``expect``): see :func:`decide_slope` and :func:`decide_fail`;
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
    v = decide_check(check, sweep, table, rows)
    return v.outcome, render_check(v, check, sweep)


def _expectation(check: dict[str, Any], sweep: dict[str, Any]) -> str:
    """The check's ``expect``; an unknown one (an old manifest's) is refused."""
    from duavnet.registry import suggest
    from duavnet.study.constants import EXPECTATIONS

    expect = check["expect"]
    if expect not in EXPECTATIONS:
        hint = suggest(str(expect), EXPECTATIONS)
        raise StudyError(f"sweep {sweep['name']!r} paper checks expect: got {expect!r}, expected "
                         f"one of {list(EXPECTATIONS)}" + (f" ({hint})" if hint else ""))
    return str(expect)
