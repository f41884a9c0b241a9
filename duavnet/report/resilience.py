"""The resilience verdict of a sweep ("holds" / "breaks at"): decision, then paragraph.

:func:`decide_breaks` is pure (numbers in, a :class:`BreakVerdict` out);
:func:`render_breaks` and the sentences after it write the paragraph;
:func:`resilience_verdict` reads a sweep table and does both.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import pandas as pd

from duavnet.report.constants import VERDICT_SUCCESS_POINTS, VERDICT_TIME_FACTOR
from duavnet.report.text import _f, _pct, _x


@dataclass(frozen=True)
class BreakVerdict:
    """Where the resilience claim breaks along a sweep (row 0 is the loss-free baseline).

    Attributes:
        status: ``holds``, ``breaks`` or ``no data``.
        broken: Row of the first point that violates the rule (None if it holds).
        last_ok: Row of the last point before it that satisfies the rule (None if none).
        success_low: The broken point's success is too far below the baseline's.
        no_success: The broken point has no successful run.
        too_slow: The broken point's mean mission time is too far above the baseline's.
    """

    status: str
    broken: int | None = None
    last_ok: int | None = None
    success_low: bool = False
    no_success: bool = False
    too_slow: bool = False


def decide_breaks(runs: Any, success: Any, mt_mean: Any) -> BreakVerdict:
    """The verdict rule: does the claim hold at every point after the baseline (row 0)?

    The claim holds at a point if its success rate is at most
    ``VERDICT_SUCCESS_POINTS`` percentage points below the baseline's and its
    mean mission time at most ``VERDICT_TIME_FACTOR`` above the baseline's (a
    point without a successful run fails the second part). It breaks at the
    first point, in sweep order, that violates either.

    Args:
        runs: Completed runs of every point.
        success: Success rate of every point (0-1).
        mt_mean: Mean mission time of every point (ticks; NaN without success).
    """
    runs, success, mt_mean = list(runs), [float(v) for v in success], [float(v) for v in mt_mean]
    if len(runs) < 2 or not runs[0]:
        return BreakVerdict("no data")
    bs, bt = success[0], mt_mean[0]
    last_ok = None
    for i in range(1, len(runs)):
        low = success[i] < bs - VERDICT_SUCCESS_POINTS / 100
        none = not math.isfinite(mt_mean[i])
        slow = not none and math.isfinite(bt) and mt_mean[i] > bt * (1 + VERDICT_TIME_FACTOR)
        if low or none or slow:
            return BreakVerdict("breaks", i, last_ok, low, none, slow)
        last_ok = i
    return BreakVerdict("holds", None, last_ok)


def _describe(r: pd.Series, bt: float, base: bool = False) -> str:
    """``success 90 %, mean mission time 1234 ticks (+12 %)`` of one row."""
    dt = r["mt_mean"] / bt - 1 if math.isfinite(bt) and bt else math.nan
    if not math.isfinite(r["mt_mean"]):
        t = "no successful run"
    elif base or not math.isfinite(dt):
        t = f"mean mission time {_f(r['mt_mean'], 0)} ticks"
    else:
        t = (f"mean mission time {_f(r['mt_mean'], 0)} ticks "
             f"({'+' if dt >= 0 else ''}{_f(100 * dt, 0)} %)")
    return f"success {_pct(r['success_rate'])}, {t}"


def render_breaks(v: BreakVerdict, label: str, unit: str, table: pd.DataFrame) -> str:
    """The verdict sentences of a :class:`BreakVerdict` (``table``: the sweep table it judged)."""
    if v.status == "no data":
        return f"{label}: not enough runs for a verdict."
    b = table.iloc[0]
    bs, bt = float(b["success_rate"]), float(b["mt_mean"])
    head = (f"{label}: baseline ({_x(b['x'], unit)}) {_describe(b, bt, base=True)}, over "
            f"{int(b['runs'])} runs.")
    if v.broken is None:
        worst = table.iloc[-1]
        return (f"{head} The claim holds over the whole range tested, up to "
                f"{_x(worst['x'], unit)} ({_describe(worst, bt)}).")
    broken = table.iloc[v.broken]
    why = []
    if v.success_low:
        why.append(f"success {_f(100 * (broken['success_rate'] - bs), 0)} points")
    if v.no_success:
        why.append("no successful run")
    elif v.too_slow:
        why.append(f"mission time more than +{_f(100 * VERDICT_TIME_FACTOR, 0)} %")
    held = "It "
    if v.last_ok is not None:
        ok = table.iloc[v.last_ok]
        held = f"It holds up to {_x(ok['x'], unit)} ({_describe(ok, bt)}) and "
    return (f"{head} {held}breaks at {_x(broken['x'], unit)}: {_describe(broken, bt)} "
            f"({'; '.join(why)}).")


def resilience_verdict(sweep: dict[str, Any], table: pd.DataFrame,
                       sensed: frozenset[str] = frozenset()) -> tuple[str, str]:
    """One generated paragraph: does the resilience claim hold along this sweep?

    The first point of the sweep is the loss-free baseline; the rule is
    :func:`decide_breaks`. The paragraph then gives the time to restore
    balance, clusterless dUAVs and messages per dUAV, and names a point where
    no message was delivered at all.

    Args:
        sweep: The sweep (manifest form).
        table: Its :func:`sweep_table`.
        sensed: Ids of the points with ``monitor.source = "sensed"``.

    Returns:
        ``(status, paragraph)`` with status ``holds``, ``breaks`` or ``no data``.
    """
    unit = sweep.get("unit", "")
    v = decide_breaks(table["runs"], table["success_rate"], table["mt_mean"])
    text = render_breaks(v, sweep["label"], unit, table)
    if v.status == "no data":
        return v.status, text
    return v.status, text + _after_sentences(table, unit, sensed)


def _after_sentences(table: pd.DataFrame, unit: str, sensed: frozenset[str]) -> str:
    """Restore time, clusterless dUAVs, messages and a point without any delivery."""
    text = ""
    last = _x(table["x"].iloc[-1], unit)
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
        text += (f" Clusterless dUAVs at the end: {_f(c0, 1)} at the baseline, {_f(c1, 1)} "
                 f"at {last}.")
    if "messages_per_duav" in table:
        m0, m1 = table["messages_per_duav"].iloc[0], table["messages_per_duav"].iloc[-1]
        if m0:
            text += (f" Messages sent per dUAV: {_f(m0, 0)} at the baseline, {_f(m1, 0)} at "
                     f"{last} ({'+' if m1 >= m0 else ''}{_f(100 * (m1 / m0 - 1), 0)} %).")
    return text + _no_network_sentence(table, unit, sensed)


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
