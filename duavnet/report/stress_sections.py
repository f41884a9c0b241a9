"""Resilience report sections: collapse of success under stress, and the neighbour timeout."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import pandas as pd

from duavnet.report.collapse import (
    decide_collapse,
    decide_success_trend,
    render_collapse,
    render_success_trend,
)
from duavnet.report.constants import COLLAPSE_RATE, SIGNIFICANCE
from duavnet.report.points import base_setting, has_baseline, setting
from duavnet.report.tables import _numeric, field_values
from duavnet.report.text import _f, _pct, _x
from duavnet.report.timeouts import TimeoutRow, decide_timeout, render_timeout

if TYPE_CHECKING:  # pragma: no cover
    from duavnet.report.build import _Report

#: The configuration key of the neighbour-timeout sweep.
TIMEOUT_KEY = "protocol.neighbor_timeout"


def is_stress_sweep(study: dict[str, Any], sweep: dict[str, Any]) -> bool:
    """A verdict sweep that starts at its baseline, the smallest of its numeric x values."""
    xs = list(sweep["xs"])
    return (bool(sweep.get("verdict")) and has_baseline(study, sweep) and len(xs) > 1
            and _numeric(xs) and float(xs[0]) == min(float(x) for x in xs))


def collapse_section(r: _Report) -> None:
    """``Collapse of success``: per stress sweep, where it collapses and the trend."""
    found = [(sw, t, rows) for sw, t, rows in r.sweep_data if is_stress_sweep(r.study, sw)]
    if not found:
        return
    r.doc.h(2, "Collapse of success as the stress rises")
    r.doc.p(f"Rules: success collapses at the first level, in increasing order after the "
            f"baseline, whose success rate is below {_pct(COLLAPSE_RATE)} and significantly "
            f"below the baseline's (one-sided Fisher exact test, p < {_f(SIGNIFICANCE, 2)}). "
            "Success falls as the level rises if the least-squares slope of the runs' success "
            "(0 or 1) on the level has its 95 % CI below 0 (rises, against the expected "
            "direction, if above 0; otherwise no significant trend).")
    cells = []
    for sw, table, rows in found:
        unit = sw.get("unit", "")
        c = decide_collapse(list(table["x"]), list(table["successes"]), list(table["runs"]))
        ok = rows[rows["status"] == "ok"]
        t = decide_success_trend(ok["x"].astype(float), ok["success"].astype(bool))
        xs = [float(x) for x in table["x"]]
        lo, hi = min(xs), max(xs)
        cells.append((sw["label"], c.status if c.at is None else
                      f"collapses at {_x(c.levels[c.at][0], unit)}", t.outcome))
        r.doc.p(f"{sw['label']}: success {render_collapse(c, unit)}; success "
                f"{render_success_trend(t, lo, hi, unit)}.")
    r.doc.table(pd.DataFrame({"condition": [c[0] for c in cells],
                              "collapse": [c[1] for c in cells],
                              "success as the level rises": [c[2] for c in cells]}))


def timeout_section(r: _Report) -> None:
    """``Link-break detection``: every neighbour-timeout sweep's trade-off table."""
    for sw, table, rows in r.sweep_data:
        if sw.get("key") != TIMEOUT_KEY or not _numeric(list(table["x"])):
            continue
        trs = [_timeout_row(r.study, sw, table, rows, i) for i in range(len(table))]
        default = base_setting(r.study, TIMEOUT_KEY)
        v = decide_timeout(trs, float(default) if default is not None else None)
        unit = sw.get("unit", "")
        r.doc.h(2, f"Link-break detection: {sw['label']}")
        r.doc.p("False link breaks per 1000 ticks of a link that stays up, 1000 (1 - p) p^k, "
                "and the mean delay from a real departure to its detection, k - p / (1 - p) "
                "ticks (closed forms for beacons every tick, each lost with probability p; "
                "docs/model.md), beside the measured missions of the sweep.")
        r.doc.table(_timeout_table(v, unit))
        for s in render_timeout(v, unit):
            r.doc.p(s)


def _timeout_row(study: dict[str, Any], sw: dict[str, Any], table: pd.DataFrame,
                 rows: pd.DataFrame, i: int) -> TimeoutRow:
    pid = table["point"].iloc[i]
    loss = setting(study, pid, "channel.loss")
    p = setting(study, pid, "channel.loss_p")
    p = float(p) if loss == "bernoulli" and p is not None else math.nan
    mine = rows[(rows["x_pos"] == i) & (rows["status"] == "ok")]
    conv = field_values(mine, "convergence_time")
    converged = int(conv.notna().sum()) if conv is not None else -1
    return TimeoutRow(float(table["x"].iloc[i]), p, int(table["runs"].iloc[i]),
                      int(table["successes"].iloc[i]), converged,
                      float(table["mt_mean"].iloc[i]))


def _timeout_table(v: Any, unit: str) -> pd.DataFrame:
    rows = v.rows
    return pd.DataFrame({
        "timeout" + (f" ({unit})" if unit else ""): [_x(t.k) + (" (default)" if t.k == v.default
                                                                else "") for t in rows],
        "false breaks / 1000 ticks": [_f(t.false_breaks, 2) for t in rows],
        "detection delay (ticks)": [_f(t.delay, 2) for t in rows],
        "runs": [t.runs for t in rows],
        "success": [f"{t.successes}/{t.runs} ({_pct(t.successes / t.runs if t.runs else math.nan)})"
                    for t in rows],
        "converged": [("-" if t.converged < 0 else
                       f"{t.converged}/{t.runs} "
                       f"({_pct(t.converged / t.runs if t.runs else math.nan)})") for t in rows],
        "mean mission time (ticks)": [_f(t.mt_mean, 0) for t in rows],
    })
