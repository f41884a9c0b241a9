"""The neighbour-timeout trade-off: false link breaks and detection delay beside the missions.

For each timeout k of a sweep of ``protocol.neighbor_timeout`` at Bernoulli
loss p: the expected false link breaks per 1000 ticks and detection delay
(closed forms of :mod:`duavnet.linkbreaks`), and the measured missions
(success, runs whose clustering converged, mean mission time).
:func:`decide_timeout` is pure; :func:`render_timeout` writes its sentences.

Rule: a timeout is *worse* if its success or its converged fraction is
significantly below the best timeout's (one-sided Fisher exact test, p <
``SIGNIFICANCE``; the best is the one with the highest rate). Of the others,
the numbers favour the shortest (the quickest to notice a real departure)
whose false-break rate is at most ``FALSE_BREAK_MAX`` per 1000 ticks per
link; if none is, the one with the fewest false breaks.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from duavnet.linkbreaks import detection_delay_expected, false_breaks_expected
from duavnet.report.constants import CONVERGED_TARGET, FALSE_BREAK_MAX, SIGNIFICANCE
from duavnet.report.statistics import fisher_less, wilson
from duavnet.report.text import _f, _pct, _x


@dataclass(frozen=True)
class TimeoutRow:
    """One timeout: the link-break closed forms and the measured missions.

    Attributes:
        k: Neighbour timeout (beacon intervals).
        p: Bernoulli loss probability (NaN if the loss is not Bernoulli).
        runs: Completed runs.
        successes: Successful runs.
        converged: Runs with a ``convergence_time`` (clustering stable for
            ``sim.stable_window``); -1 if not recorded.
        mt_mean: Mean mission time of the successful runs (ticks).
    """

    k: float
    p: float
    runs: int
    successes: int
    converged: int
    mt_mean: float

    @property
    def false_breaks(self) -> float:
        """Expected false link breaks per 1000 ticks of a link that stays up."""
        return false_breaks_expected(self.k, self.p) if math.isfinite(self.p) else math.nan

    @property
    def delay(self) -> float:
        """Expected delay from a real departure to its detection (ticks)."""
        return detection_delay_expected(self.k, self.p) if math.isfinite(self.p) else math.nan


@dataclass(frozen=True)
class TimeoutVerdict:
    """What the numbers favour.

    Attributes:
        rows: The timeouts in increasing k.
        default: The configuration's default timeout (None if unknown).
        worse: Timeouts with success or convergence significantly below the best's.
        favoured: The timeout the rule picks (None without runs).
        by_rule: The pick meets the false-break bound (else: fewest false breaks).
    """

    rows: tuple[TimeoutRow, ...]
    default: float | None
    worse: tuple[float, ...]
    favoured: float | None
    by_rule: bool


def _rate(k: int, n: int) -> float:
    return k / n if n else math.nan


def decide_timeout(rows: list[TimeoutRow], default: float | None) -> TimeoutVerdict:
    """The rule of the module docstring over ``rows``."""
    rows_ = tuple(sorted((r for r in rows), key=lambda r: r.k))
    live = [r for r in rows_ if r.runs]
    if not live:
        return TimeoutVerdict(rows_, default, (), None, False)
    best_s = max(live, key=lambda r: _rate(r.successes, r.runs))
    worse = [r.k for r in live if fisher_less(r.successes, r.runs, best_s.successes,
                                              best_s.runs) < SIGNIFICANCE]
    if all(r.converged >= 0 for r in live):
        best_c = max(live, key=lambda r: _rate(r.converged, r.runs))
        worse += [r.k for r in live if r.k not in worse and fisher_less(
            r.converged, r.runs, best_c.converged, best_c.runs) < SIGNIFICANCE]
    cands = [r for r in live if r.k not in worse]
    ok = [r for r in cands if r.false_breaks <= FALSE_BREAK_MAX]
    if ok:
        return TimeoutVerdict(rows_, default, tuple(sorted(worse)), ok[0].k, True)
    pick = min(cands, key=lambda r: (r.false_breaks if math.isfinite(r.false_breaks)
                                     else math.inf, r.k))
    return TimeoutVerdict(rows_, default, tuple(sorted(worse)), pick.k, False)


def render_timeout(v: TimeoutVerdict, unit: str) -> list[str]:
    """The sentences: what the numbers favour, and the convergence at the default."""
    if v.favoured is None:
        return ["No timeout has completed runs yet."]
    p = v.rows[0].p
    at = f"At Bernoulli loss p = {_x(p)}" if math.isfinite(p) else "At this loss"
    rule = (f"the shortest timeout with at most {_f(FALSE_BREAK_MAX, 1)} false breaks per 1000 "
            f"ticks per link, among those whose success and converged fraction are not "
            f"significantly below the best timeout's (one-sided Fisher p < "
            f"{_f(SIGNIFICANCE, 2)})")
    if not v.by_rule:
        rule = (f"no timeout without a significant loss of success or convergence keeps false "
                f"breaks at or below {_f(FALSE_BREAK_MAX, 1)} per 1000 ticks; the fewest "
                "false breaks among them")
    if v.default is None:
        dflt = "the default timeout is not known from the manifest"
    elif v.default == v.favoured:
        dflt = f"this is the default ({_x(v.default, unit)})"
    else:
        dflt = f"this is not the default, {_x(v.default, unit)}"
    out = [f"{at}, the numbers favour a neighbour timeout of {_x(v.favoured, unit)} "
           f"(rule: {rule}); {dflt}."]
    if v.worse:
        out.append(f"Significantly lower success or converged fraction than the best: "
                   f"{', '.join(_x(k, unit) for k in v.worse)}.")
    dr = next((r for r in v.rows if r.k == v.default), None)
    if dr is not None and dr.runs and dr.converged >= 0:
        lo, hi = wilson(dr.converged, dr.runs)
        frac = dr.converged / dr.runs
        out.append(f"With the default timeout {_x(dr.k, unit)}, clustering converged (stable "
                   f"for sim.stable_window) in {dr.converged} of {dr.runs} runs ({_pct(frac)}, "
                   f"95 % Wilson CI {_pct(lo)} to {_pct(hi)}); target at least "
                   f"{_pct(CONVERGED_TARGET)}: {'met' if frac >= CONVERGED_TARGET else 'not met'}"
                   ".")
    return out
