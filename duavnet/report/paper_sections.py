"""The ``Expected outcomes`` section: every paper check, and the targets beside them.

One row per ``[sweeps.paper]`` check (what it expects, what was measured, the
verdict), one per collision-threshold check for the first point beyond the
threshold (target: success at most ``NEAR_FAIL_MAX`` within the time limit),
and the Anderson-Darling test of the default point beside the paper's p.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import pandas as pd

from duavnet.report.constants import _METRIC_LABELS, NEAR_FAIL_MAX, PAPER_AD_P, SIGNIFICANCE
from duavnet.report.text import _f, _pct, _x
from duavnet.report.trends import (
    FailVerdict,
    SlopeVerdict,
    _from,
    check_values,
    decide_check,
    derived_checks,
)
from duavnet.report.verdicts import _EXPECT_WORDS

if TYPE_CHECKING:  # pragma: no cover
    from duavnet.report.build import _Report


@dataclass(frozen=True)
class NearFail:
    """The first point beyond a collision threshold, against the target.

    Attributes:
        x: Its x value.
        successes: Successful runs.
        runs: Completed runs.
        met: Success rate at most ``NEAR_FAIL_MAX``.
    """

    x: Any
    successes: int
    runs: int
    met: bool


def near_fail(expect: str, at: Any, xs: Any, successes: Any, runs: Any) -> NearFail | None:
    """The point nearest beyond ``at``, and whether it meets the target (None if none).

    The nearest is the smallest x above ``at`` for ``fails_above``, the
    largest below it for ``fails_below``.
    """
    pts = [(x, int(k), int(n)) for x, k, n in zip(xs, successes, runs, strict=True) if n]
    beyond = [p for p in pts if (p[0] > at if expect == "fails_above" else p[0] < at)]
    if not beyond:
        return None
    x, k, n = (min if expect == "fails_above" else max)(beyond, key=lambda p: p[0])
    return NearFail(x, k, n, k / n <= NEAR_FAIL_MAX)


@dataclass(frozen=True)
class Spread:
    """How far apart the point means of a metric lie.

    Attributes:
        low: Smallest point mean.
        high: Largest point mean.
        mean: Mean of the point means.
    """

    low: float
    high: float
    mean: float

    @property
    def fraction(self) -> float:
        """``(high - low) / |mean|``."""
        return (self.high - self.low) / abs(self.mean) if self.mean else math.nan


def spread(x: Any, y: Any) -> Spread:
    """The :class:`Spread` of the means of ``y`` per distinct ``x``."""
    means = pd.Series(list(y), dtype=float).groupby(list(x)).mean().dropna()
    if means.empty:
        return Spread(math.nan, math.nan, math.nan)
    return Spread(float(means.min()), float(means.max()), float(means.mean()))


def ad_agrees(p: float, paper_p: float = PAPER_AD_P) -> bool | None:
    """Does the normality test decide as the paper's did (both reject, or neither)?"""
    if not math.isfinite(p):
        return None
    return (p < SIGNIFICANCE) == (paper_p < SIGNIFICANCE)


def expected_section(r: _Report) -> None:
    """Add the section, if the study has paper checks."""
    rows: list[tuple[str, str, str]] = []
    for sw, table, runs in r.sweep_data:
        for check in derived_checks((sw.get("paper") or {}).get("checks", []), table):
            rows += _check_rows(sw, check, table, runs)
    if not rows:
        return
    if r.ad is not None and math.isfinite(r.ad["pvalue"]):
        agree = ad_agrees(r.ad["pvalue"])
        rows.append((f"Anderson-Darling normality of the mission time at the default point, "
                     f"beside the paper's p = {_f(PAPER_AD_P, 3)} (not rejected)",
                     f"p = {_f(r.ad['pvalue'], 3)}, {r.ad['n']} successful runs: "
                     f"{'rejected' if r.ad['pvalue'] < SIGNIFICANCE else 'not rejected'} at "
                     f"{_pct(SIGNIFICANCE)}", "agrees" if agree else "differs"))
    r.doc.h(2, "Expected outcomes: summary")
    r.doc.p(f"One row per check of the study definition (rules above), one per collision "
            f"threshold for the first point beyond it (target: success at most "
            f"{_pct(NEAR_FAIL_MAX)} within the time limit), and the normality test of the "
            "default point.")
    r.doc.table(pd.DataFrame({"expected": [x[0] for x in rows],
                              "measured": [x[1] for x in rows],
                              "verdict": [x[2] for x in rows]}))


def _check_rows(sw: dict[str, Any], check: dict[str, Any], table: pd.DataFrame,
                runs: pd.DataFrame) -> list[tuple[str, str, str]]:
    unit, label = sw.get("unit", ""), sw["label"]
    v = decide_check(check, sw, table, runs)
    name, munit = _METRIC_LABELS.get(check["metric"], (check["metric"], ""))
    scope = f" for {label} >= {_x(check['from'], unit)}" if check.get("from") is not None else ""
    if isinstance(v, FailVerdict):
        rates = ", ".join(f"{_x(x, unit)}: {_pct(q)}" for x, q in v.rates)
        out = [(f"the mission fails {v.side} {_x(v.at, unit)} ({label})", rates, v.outcome)]
        nf = near_fail(check["expect"], v.at, list(table["x"]), list(table["successes"]),
                       list(table["runs"]))
        if nf is not None:
            out.append((f"success at {_x(nf.x, unit)}, the first point {v.side} "
                        f"{_x(v.at, unit)}, at most {_pct(NEAR_FAIL_MAX)}",
                        f"{nf.successes}/{nf.runs} ({_pct(nf.successes / nf.runs)})",
                        "met" if nf.met else "not met"))
        return out
    if not isinstance(v, SlopeVerdict) or v.slope is None:
        return [(f"{name} {_EXPECT_WORDS.get(check['expect'], check['expect'])} with "
                 f"{label}{scope}", "not measurable", v.outcome)]
    s = v.slope
    measured = (f"slope {_f(s.slope, 3)} {munit} per {unit or 'unit'} (95 % CI {_f(s.low, 3)} "
                f"to {_f(s.high, 3)})")
    if v.expect == "decreasing_saturating" and v.saturation is not None:
        sat = v.saturation
        return [(f"{name} falls significantly from {_x(sat.lo, unit)} to {_x(sat.mid, unit)} "
                 f"and changes less from {_x(sat.mid, unit)} to {_x(sat.hi, unit)}",
                 f"{_diff(sat.first, munit)}, then {_diff(sat.second, munit)}; {measured}",
                 v.outcome)]
    if v.expect == "flat":
        data, values = check_values(check["metric"], _from(check, table, runs)[1])
        sp = spread(data["x"], values)
        measured += (f", change {_f(100 * s.relative_change, 0)} % of the mean; point means "
                     f"{_f(sp.low, 0)} to {_f(sp.high, 0)} {munit} (spread "
                     f"{_f(100 * sp.fraction, 0)} % of their mean)")
    words = {"increasing": "increases", "decreasing": "decreases", "flat": "changes little"}
    return [(f"{name} {words.get(v.expect, v.expect)} with {label}{scope}", measured, v.outcome)]


def _diff(d: Any, munit: str) -> str:
    ci = f" [{_f(d.low, 0)}, {_f(d.high, 0)}]" if math.isfinite(d.low) else ""
    return f"{'+' if d.diff >= 0 else ''}{_f(d.diff, 0)} {munit}{ci}"
