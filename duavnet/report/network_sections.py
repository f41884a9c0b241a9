"""The ablation report's ``Does the network decide?`` section: decisions, then rows.

The points of an ablation sweep that starts at the networked defaults are
recognised by their settings, not their names:

- **lone chaser**: ``swarm.n_duavs = 1``; target: success at most ``LONE_MAX``;
- **no network**: Bernoulli loss ``channel.loss_p = 1`` (every message lost)
  with clusterless dUAVs standing aside (``mission.clusterless_chase`` false);
  target: success at most ``LOST_MAX``, or a median mission time at least
  ``LOST_TIME_FACTOR`` times the networked baseline's;
- **mob**: every message lost with ``mission.clusterless_chase`` true: a
  finding, its success and time against the formation;
- **literal preset**: the point's overrides include those of
  ``duavnet.presets.PRESETS["literal"]``: beside the defaults.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from duavnet.report.constants import LONE_MAX, LOST_MAX, LOST_TIME_FACTOR, SIGNIFICANCE
from duavnet.report.points import _point, has_baseline, setting
from duavnet.report.text import _f, _pct, _x

if TYPE_CHECKING:  # pragma: no cover
    from duavnet.report.build import _Report


@dataclass(frozen=True)
class Outcome:
    """Success and mission times of one point.

    Attributes:
        successes: Successful runs.
        runs: Completed runs.
        median: Median mission time of the successful runs (ticks; NaN if none).
        mean: Mean mission time of the successful runs (ticks; NaN if none).
    """

    successes: int
    runs: int
    median: float
    mean: float

    @property
    def rate(self) -> float:
        """Success rate (0-1)."""
        return self.successes / self.runs if self.runs else math.nan


def outcome(runs: pd.DataFrame) -> Outcome:
    """The :class:`Outcome` of a point's runs (all statuses)."""
    ok = runs[runs["status"] == "ok"]
    succ = ok["success"].astype(bool)
    mt = ok.loc[succ.values, "mission_time"].astype(float).dropna()
    return Outcome(int(succ.sum()), len(ok), float(np.median(mt)) if len(mt) else math.nan,
                   float(mt.mean()) if len(mt) else math.nan)


def classify(study: dict[str, Any], pid: str) -> str | None:
    """``lone``, ``aside``, ``mob``, ``literal`` or None (module docstring)."""
    from duavnet.presets import LITERAL_CORE

    over = dict(map(tuple, _point(study, pid)["overrides"]))
    if over and all(over.get(k) == v for k, v in LITERAL_CORE.items()):
        return "literal"
    if setting(study, pid, "swarm.n_duavs") == 1:
        return "lone"
    p = setting(study, pid, "channel.loss_p")
    if setting(study, pid, "channel.loss") == "bernoulli" and p is not None and float(p) >= 1:
        return "mob" if setting(study, pid, "mission.clusterless_chase") else "aside"
    return None


def lone_met(o: Outcome) -> bool:
    """One dUAV chasing alone succeeds at most ``LONE_MAX`` of the time."""
    return o.rate <= LONE_MAX


def aside_met(o: Outcome, base: Outcome) -> tuple[bool, bool]:
    """``(success at most LOST_MAX, median at least LOST_TIME_FACTOR x the baseline's)``.

    The target is met if either holds. A point without a successful run has no
    median; its success rate decides.
    """
    slow = (math.isfinite(o.median) and math.isfinite(base.median)
            and o.median >= LOST_TIME_FACTOR * base.median)
    return o.rate <= LOST_MAX, slow


def fisher_two_sided(a: Outcome, b: Outcome) -> float:
    """Two-sided Fisher exact p of the difference of two success rates."""
    from scipy import stats

    if not a.runs or not b.runs:
        return math.nan
    return float(stats.fisher_exact([[a.successes, a.runs - a.successes],
                                     [b.successes, b.runs - b.successes]]).pvalue)


def network_section(r: _Report) -> None:
    """Add the section for every ablation sweep with a networked baseline and such points."""
    if r.study.get("kind") != "ablation":
        return
    found = []
    for sw, _table, rows in r.sweep_data:
        if not has_baseline(r.study, sw):
            continue
        base = outcome(rows[rows["x_pos"] == 0])
        for i, pid in enumerate(sw["point_ids"][1:], start=1):
            kind = classify(r.study, pid)
            if kind is not None:
                found.append(_row(kind, sw["xs"][i], outcome(rows[rows["x_pos"] == i]), base,
                                  _collisions(rows[rows["x_pos"] == i])))
    if not found:
        return
    r.doc.h(2, "Does the network decide? summary")
    r.doc.p(f"Against the networked defaults (the first point of the sweep): one dUAV chasing "
            f"alone must succeed in at most {_pct(LONE_MAX)} of runs; with every message lost "
            f"and clusterless dUAVs standing aside, in at most {_pct(LOST_MAX)}, or take a "
            f"median mission time at least {_f(LOST_TIME_FACTOR, 0)} times the networked one; "
            "the mob (every message lost, clusterless dUAVs chasing) and the literal preset are "
            "findings, compared with the defaults by Fisher's exact test (two-sided).")
    r.doc.table(pd.DataFrame(found, columns=["point", "success", "median time (ticks)",
                                             "against the networked defaults", "verdict"]))


def _collisions(rows: pd.DataFrame) -> float:
    ok = rows[rows["status"] == "ok"]
    return float(ok["collisions"].astype(float).mean()) if "collisions" in ok and len(ok) \
        else math.nan


def _row(kind: str, x: Any, o: Outcome, base: Outcome, coll: float) -> list[str]:
    succ = f"{o.successes}/{o.runs} ({_pct(o.rate)})"
    med = _f(o.median, 0)
    p = fisher_two_sided(o, base)
    vs = (f"success {base.successes}/{base.runs} ({_pct(base.rate)}), median "
          f"{_f(base.median, 0)} ticks; Fisher p = {_f(p, 3)}")
    if kind == "lone":
        verdict = (f"{'met' if lone_met(o) else 'not met'} (target: success <= "
                   f"{_pct(LONE_MAX)})")
    elif kind == "aside":
        few, slow = aside_met(o, base)
        verdict = (f"{'met' if few or slow else 'not met'} (target: success <= "
                   f"{_pct(LOST_MAX)} or median >= {_f(LOST_TIME_FACTOR, 0)}x the networked)")
    else:
        ref = "the formation's" if kind == "mob" else "the defaults'"
        if not math.isfinite(p):
            how = "not comparable"
        elif p >= SIGNIFICANCE:
            how = f"success not significantly different from {ref}"
        else:
            how = (f"success significantly {'lower' if o.rate < base.rate else 'higher'} than "
                   f"{ref}")
        verdict = f"finding: {how}"
        if math.isfinite(coll):
            verdict += f"; {_f(coll, 1)} collisions per run"
    return [_x(x), succ, med, vs, verdict]
