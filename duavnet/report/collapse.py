"""Where success collapses along a stress sweep, and whether it falls as the stress rises.

A stress sweep starts at its baseline, the smallest x (no loss, no jam, no
kill), and the stress grows with x. :func:`decide_collapse` and
:func:`decide_success_trend` are pure (numbers in, a verdict object out);
:func:`render_collapse` and :func:`render_success_trend` write the sentences.

Rules:
    * **collapse**: the first level in increasing x (the baseline excluded)
      whose success rate is below ``COLLAPSE_RATE`` (50 %) and significantly
      below the baseline's (one-sided Fisher exact test, p < ``SIGNIFICANCE``);
      "does not collapse" if no level is;
    * **trend**: success "falls" as x rises if the OLS slope of the runs'
      success (0/1) on x has its 95 % CI below 0, "rises" (against the
      expected direction: reversed) if above, otherwise "no significant trend".
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from duavnet.report.constants import COLLAPSE_RATE, SIGNIFICANCE
from duavnet.report.statistics import Slope, fisher_less, slope_test
from duavnet.report.text import _f, _pct, _x


@dataclass(frozen=True)
class Collapse:
    """Where success collapses along a sweep.

    Attributes:
        status: ``collapses``, ``does not collapse`` or ``no data``.
        levels: ``(x, successes, runs)`` of every level after the baseline, in
            increasing x.
        baseline: ``(x, successes, runs)`` of the baseline.
        at: Position in ``levels`` of the collapse level (None if none).
        p_value: One-sided Fisher p of the collapse level against the baseline.
        recovers: x values after the collapse level whose success is back at
            ``COLLAPSE_RATE`` or above.
    """

    status: str
    levels: tuple[tuple[Any, int, int], ...]
    baseline: tuple[Any, int, int]
    at: int | None = None
    p_value: float = math.nan
    recovers: tuple[Any, ...] = ()


def decide_collapse(xs: Any, successes: Any, runs: Any) -> Collapse:
    """The collapse rule (module docstring); row 0 is the baseline.

    Args:
        xs: x of every point (numbers), the baseline's first.
        successes: Successful runs of every point.
        runs: Completed runs of every point.
    """
    pts = [(x, int(k), int(n)) for x, k, n in zip(xs, successes, runs, strict=True)]
    if len(pts) < 2 or not pts[0][2]:
        return Collapse("no data", tuple(sorted(pts[1:], key=lambda p: float(p[0]))),
                        pts[0] if pts else (None, 0, 0))
    base, levels = pts[0], tuple(sorted(pts[1:], key=lambda p: float(p[0])))
    for i, (_, k, n) in enumerate(levels):
        if not n or k / n >= COLLAPSE_RATE:
            continue
        p = fisher_less(k, n, base[1], base[2])
        if p < SIGNIFICANCE:
            back = tuple(x for x, k2, n2 in levels[i + 1:] if n2 and k2 / n2 >= COLLAPSE_RATE)
            return Collapse("collapses", levels, base, i, p, back)
    return Collapse("does not collapse", levels, base)


def render_collapse(v: Collapse, unit: str) -> str:
    """``collapses at 0.7 (success 3/30 = 10 %, against 30/30 at 0; Fisher p = 1e-08)``."""
    if v.status == "no data":
        return "not enough runs"
    bx, bk, bn = v.baseline
    if v.at is None:
        top = v.levels[-1]
        return (f"does not collapse up to {_x(top[0], unit)} (success {top[1]}/{top[2]} = "
                f"{_pct(top[1] / top[2] if top[2] else math.nan)})")
    x, k, n = v.levels[v.at]
    text = (f"collapses at {_x(x, unit)} (success {k}/{n} = {_pct(k / n)}, against {bk}/{bn} "
            f"at {_x(bx, unit)}; one-sided Fisher p = {_f(v.p_value, 3)})")
    if v.recovers:
        text += (f", though success is back at {_pct(COLLAPSE_RATE)} or more at "
                 f"{', '.join(_x(r, unit) for r in v.recovers)}")
    return text


@dataclass(frozen=True)
class SuccessTrend:
    """How success moves as the stress rises.

    Attributes:
        outcome: ``falls``, ``rises``, ``no significant trend`` or ``not measurable``.
        slope: OLS slope of success (0/1 per run) on x, per unit of x.
    """

    outcome: str
    slope: Slope


def decide_success_trend(x: Any, success: Any) -> SuccessTrend:
    """The trend rule (module docstring) over the runs ``(x, success)``."""
    s = slope_test(x, [float(v) for v in success])
    if not math.isfinite(s.slope):
        return SuccessTrend("not measurable", s)
    outcome = {-1: "falls", 1: "rises", 0: "no significant trend"}[s.sign]
    return SuccessTrend(outcome, s)


def render_success_trend(v: SuccessTrend, lo: Any, hi: Any, unit: str) -> str:
    """``falls significantly from 0 to 1 (slope -0.98 per unit, 95 % CI ..., 270 runs)``."""
    s = v.slope
    if v.outcome == "not measurable":
        return "not measurable (too few runs)"
    per = f"per {unit}" if unit else "per unit"
    words = {"falls": "falls significantly", "rises": "rises significantly (reversed)",
             "no significant trend": "shows no significant trend"}[v.outcome]
    return (f"{words} from {_x(lo, unit)} to {_x(hi, unit)} (slope {_f(100 * s.slope, 2)} "
            f"percentage points {per}, 95 % CI {_f(100 * s.low, 2)} to {_f(100 * s.high, 2)}, "
            f"{s.n} runs)")
