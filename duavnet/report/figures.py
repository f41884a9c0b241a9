"""The report's figures (matplotlib, Agg canvas, no pyplot): sweeps, verdicts, distribution.

Rules that keep a figure honest:

- numeric x values are drawn in increasing order, whatever the sweep's order
  (a baseline first, then the others), so a line never doubles back;
- categorical x values (``balanced``, ``khopca``; ``true``, ``false``) are
  points with their intervals, not joined by lines: there is nothing between them;
- a 95 % interval needs at least :data:`MIN_N_INTERVAL` values: with fewer
  (2 runs per point: ``t(0.975, 1) = 12.7`` times the s.d.) it is not drawn
  and the point is a hollow marker, "no interval (< 3 values)" in the legend;
  a drawn interval is clipped to the quantity's range (no negative time or count);
- axis labels carry a unit once: none where the label already names it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from duavnet.report.constants import VERDICT_SUCCESS_POINTS, VERDICT_TIME_FACTOR
from duavnet.report.tables import _numeric
from duavnet.report.text import _f, _x

#: Fewest values of a point for which a 95 % interval is drawn.
MIN_N_INTERVAL = 3
#: Legend text of a point drawn without an interval.
NO_INTERVAL = f"no interval (< {MIN_N_INTERVAL} values)"


def _figure(nrows: int, ncols: int, w: float, h: float) -> Any:
    from matplotlib.figure import Figure

    return Figure(figsize=(w, h), dpi=100, layout="constrained")


def save_png(fig: Any, path: Path) -> Path:
    """Write ``fig`` to ``path`` as a PNG with no software stamp (same figure, same bytes).

    Args:
        fig: A :class:`matplotlib.figure.Figure`.
        path: Output file; its folder is created if missing.

    Returns:
        ``path``.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, format="png", metadata={"Software": None})
    return path


def axis_label(label: str, unit: str) -> str:
    """``label (unit)``, once: no unit where the label names it, ``[unit]`` after a ``)``.

    ``("communication range", "u")`` -> ``communication range (u)``;
    ``("dUAVs killed at t = 150 (highest ids)", "dUAVs")`` -> the label alone;
    ``("sensing range (network loss-free)", "u")`` -> ``sensing range (network loss-free) [u]``.
    """
    if not unit or unit in label.split() or f"({unit})" in label:
        return label
    return f"{label} [{unit}]" if label.rstrip().endswith(")") else f"{label} ({unit})"


def sweep_order(xs: Sequence[Any]) -> list[int]:
    """Row order of a sweep's points in a figure: increasing x if numeric, else as defined."""
    if _numeric(xs):
        return sorted(range(len(xs)), key=lambda i: float(xs[i]))
    return list(range(len(xs)))


def _xaxis(ax: Any, sweep: dict[str, Any], xs: Sequence[Any]) -> list[float]:
    ax.set_xlabel(axis_label(sweep["label"], sweep.get("unit", "")))
    if _numeric(xs):
        if sweep.get("log_x"):
            ax.set_xscale("log")
        return [float(x) for x in xs]
    pos = list(range(len(xs)))
    ax.set_xticks(pos, [_x(x) for x in xs])
    ax.set_xlim(-0.5, len(xs) - 0.5)
    return [float(p) for p in pos]


def _ci_plot(ax: Any, xp: list[float], mean: Any, lo: Any, hi: Any, label: str,
             n: Any = None, lines: bool = True, floor: float | None = 0.0,
             ceiling: float | None = None, marker: str = "o") -> None:
    """Means with 95 % intervals; hollow markers and no interval where ``n`` < MIN_N_INTERVAL.

    Args:
        ax: Axes.
        xp: x positions.
        mean: Means.
        lo: Lower interval bounds.
        hi: Upper interval bounds.
        label: Legend text.
        n: Values per point, or None if every interval is defined.
        lines: Join the points (numeric x) or not (categorical x).
        floor: Least value of the quantity; intervals are clipped to it.
        ceiling: Greatest value of the quantity; intervals are clipped to it.
        marker: Marker style.
    """
    mean, lo, hi = (np.asarray(v, dtype=float) for v in (mean, lo, hi))
    xp_a = np.asarray(xp, dtype=float)
    lo = np.clip(lo, floor, ceiling) if floor is not None or ceiling is not None else lo
    hi = np.clip(hi, floor, ceiling) if floor is not None or ceiling is not None else hi
    defined = np.ones(len(mean), bool) if n is None else np.asarray(n, float) >= MIN_N_INTERVAL
    err = np.vstack([mean - lo, hi - mean])
    err = np.clip(np.where(np.isfinite(err), err, 0.0), 0.0, None)
    err[:, ~defined] = 0.0
    line = ax.errorbar(xp_a, mean, yerr=err, marker=marker, capsize=3, label=label,
                       ls="-" if lines else "none")
    if not defined.all() and np.isfinite(mean[~defined]).any():
        color = line[0].get_color()
        ax.plot(xp_a[~defined], mean[~defined], ls="none", marker=marker, ms=9, mfc="white",
                mec=color, label=NO_INTERVAL)


def sweep_figure(sweep: dict[str, Any], table: pd.DataFrame, kinds: Sequence[str],
                 causes: Sequence[str], title: str, path: Path) -> Path:
    """:func:`draw_sweep`, written to ``path`` (PNG); returns ``path``."""
    return save_png(draw_sweep(sweep, table, kinds, causes, title), path)


def draw_sweep(sweep: dict[str, Any], table: pd.DataFrame, kinds: Sequence[str],
               causes: Sequence[str], title: str) -> Any:
    """Six panels along one sweep: mission time, success, clusterless, restore, messages, drops.

    Returns:
        The :class:`matplotlib.figure.Figure` (not saved).
    """
    table = table.iloc[sweep_order(list(table["x"]))].reset_index(drop=True)
    fig = _figure(2, 3, 15, 8.5)
    axs = fig.subplots(2, 3, sharex=True)
    xs = list(table["x"])
    lines = _numeric(xs)
    xp = _xaxis(axs[0, 0], sweep, xs)
    for ax in axs.flat[1:]:
        _xaxis(ax, sweep, xs)
    for ax in axs.flat:
        ax.tick_params(labelbottom=True)
    _time_panel(axs[0, 0], xp, table, lines)
    _success_panel(axs[0, 1], xp, table, lines)
    _mean_panels(axs, xp, table, lines)
    _bar_panels(axs, xp, table, kinds, causes)
    fig.suptitle(title, fontsize=10)
    return fig


def _time_panel(ax: Any, xp: list[float], table: pd.DataFrame, lines: bool) -> None:
    _ci_plot(ax, xp, table["mt_mean"], table["mt_lo"], table["mt_hi"], "mean, 95 % t interval",
             n=table.get("mt_n"), lines=lines)
    ax.plot(xp, table["mt_median"], "s--" if lines else "s", label="median", alpha=0.8)
    if not table["mt_mean"].notna().any():
        ax.text(0.5, 0.5, "no successful run", ha="center", va="center", transform=ax.transAxes)
    ax.set_ylabel("mission time (ticks)")
    ax.set_title("mission time of successful runs")
    ax.legend(fontsize=8)


def _success_panel(ax: Any, xp: list[float], table: pd.DataFrame, lines: bool) -> None:
    _ci_plot(ax, xp, 100 * table["success_rate"], 100 * table["success_lo"],
             100 * table["success_hi"], "success, 95 % Wilson interval", lines=lines,
             ceiling=100.0)
    ax.set_ylim(-5, 105)
    ax.set_ylabel("success rate (%)")
    ax.set_title("success rate")
    ax.legend(fontsize=8)


def _mean_panels(axs: Any, xp: list[float], table: pd.DataFrame, lines: bool) -> None:
    for ax, key, ylab, ttl in (
        (axs[0, 2], "clusterless", "clusterless dUAVs at the end", "clusterless dUAVs"),
        (axs[1, 0], "restore", "mean time to restore balance (ticks)",
         "time to restore balance"),
    ):
        if f"{key}_mean" in table and table[f"{key}_mean"].notna().any():
            _ci_plot(ax, xp, table[f"{key}_mean"], table[f"{key}_lo"], table[f"{key}_hi"],
                     "mean, 95 % t interval", n=table.get(f"{key}_n"), lines=lines)
            ax.legend(fontsize=8)
        else:
            empty = ("not recorded" if f"{key}_mean" not in table else
                     "no balance violation ended" if key == "restore" else "no value")
            ax.text(0.5, 0.5, empty, ha="center", va="center", transform=ax.transAxes)
        ax.set_ylabel(ylab)
        ax.set_title(ttl)


def _bar_panels(axs: Any, xp: list[float], table: pd.DataFrame, kinds: Sequence[str],
                causes: Sequence[str]) -> None:
    width = _bar_width(xp)
    for ax, cols, names, ylab, ttl in (
        (axs[1, 1], [f"sent_{k}_per_duav" for k in kinds], list(kinds),
         "messages sent per dUAV", "message overhead by type"),
        (axs[1, 2], [f"dropped_{c}_per_duav" for c in causes], list(causes),
         "dropped receptions per dUAV", "drops by cause"),
    ):
        bottom = np.zeros(len(xp))
        drawn = 0
        for c, nm in zip(cols, names, strict=True):
            if c in table:
                v = table[c].fillna(0).to_numpy(dtype=float)
                ax.bar(xp, v, width=width, bottom=bottom, label=nm)
                bottom += v
                drawn += 1
        if drawn:
            ax.legend(fontsize=7, ncols=2)
        else:
            ax.text(0.5, 0.5, "none", ha="center", va="center", transform=ax.transAxes)
        ax.set_ylabel(ylab)
        ax.set_title(ttl)


def _bar_width(xp: list[float]) -> float:
    if len(xp) < 2:
        return 0.6
    return 0.6 * float(np.min(np.diff(sorted(xp))))


def verdict_figure(sweeps: Sequence[dict[str, Any]], tables: Sequence[pd.DataFrame],
                   title: str, path: Path) -> Path:
    """:func:`draw_verdict`, written to ``path`` (PNG); returns ``path``."""
    return save_png(draw_verdict(sweeps, tables, title), path)


def draw_verdict(sweeps: Sequence[dict[str, Any]], tables: Sequence[pd.DataFrame],
                 title: str) -> Any:
    """Per condition: success rate and mission time relative to baseline, with the rule's lines.

    The baseline is each table's first row (the sweep's ``baseline_x``), as in
    :func:`duavnet.report.resilience_verdict`; the points are then drawn in x order.

    Returns:
        The :class:`matplotlib.figure.Figure` (not saved).
    """
    fig = _figure(len(sweeps), 2, 11, 3.0 * len(sweeps) + 0.6)
    axs = np.asarray(fig.subplots(len(sweeps), 2)).reshape(len(sweeps), 2)
    for (a1, a2), sw, t in zip(axs, sweeps, tables, strict=True):
        b_s, b_t = float(t["success_rate"].iloc[0]), float(t["mt_mean"].iloc[0])
        t = t.iloc[sweep_order(list(t["x"]))].reset_index(drop=True)
        lines = _numeric(list(t["x"]))
        a2.sharex(a1)
        xp = _xaxis(a1, sw, list(t["x"]))
        _xaxis(a2, sw, list(t["x"]))
        _ci_plot(a1, xp, 100 * t["success_rate"], 100 * t["success_lo"], 100 * t["success_hi"],
                 "success, 95 % Wilson interval", lines=lines, ceiling=100.0)
        a1.axhline(100 * b_s - VERDICT_SUCCESS_POINTS, ls="--", c="r",
                   label=f"verdict threshold: baseline success - "
                         f"{_f(VERDICT_SUCCESS_POINTS, 0)} percentage points")
        a1.set_ylim(-5, 105)
        a1.set_ylabel("success rate (%)")
        a1.set_title(sw["label"], fontsize=9)
        a1.legend(fontsize=7)
        if math.isfinite(b_t) and b_t:
            rel = [100 * (t[c] / b_t - 1) for c in ("mt_mean", "mt_lo", "mt_hi")]
            _ci_plot(a2, xp, *rel, "mean mission time, 95 % t interval", n=t.get("mt_n"),
                     lines=lines, floor=-100.0)
            a2.axhline(100 * VERDICT_TIME_FACTOR, ls="--", c="r",
                       label=f"verdict threshold: baseline mean time "
                             f"+{_f(100 * VERDICT_TIME_FACTOR, 0)} %")
            a2.axhline(0, c="0.6", lw=0.8)
            a2.legend(fontsize=7)
        else:
            a2.text(0.5, 0.5, "no successful baseline run", ha="center", va="center",
                    transform=a2.transAxes)
        a2.set_ylabel("mission time vs baseline (%)")
        a2.set_title(sw["label"], fontsize=9)
    fig.suptitle(title, fontsize=10)
    return fig


def distribution_figure(mt: pd.Series, ad: dict[str, Any], title: str, path: Path) -> Path:
    """:func:`draw_distribution`, written to ``path`` (PNG); returns ``path``."""
    return save_png(draw_distribution(mt, ad, title), path)


def draw_distribution(mt: pd.Series, ad: dict[str, Any], title: str) -> Any:
    """Histogram with the fitted normal density, and a normal Q-Q plot of mission time (ticks).

    Args:
        mt: Mission times of the successful runs (ticks; NaN are dropped).
        ad: The Anderson-Darling test, ``statistic`` and ``pvalue``.
        title: Figure title.

    Returns:
        The :class:`matplotlib.figure.Figure` (not saved).
    """
    from scipy import stats

    fig = _figure(1, 2, 11, 4.5)
    a1, a2 = fig.subplots(1, 2)
    x = mt.dropna().to_numpy(dtype=float)
    a1.hist(x, bins="auto", density=True, alpha=0.7, label=f"{len(x)} successful runs")
    if len(x) > 1 and np.ptp(x) > 0:
        g = np.linspace(x.min(), x.max(), 200)
        a1.plot(g, stats.norm.pdf(g, x.mean(), x.std(ddof=1)), "r-",
                label="normal, fitted mean and s.d.")
        (osm, osr), (sl, ic, _) = stats.probplot(x, dist="norm")
        a2.plot(osm, osr, "o", ms=3)
        a2.plot(osm, sl * np.asarray(osm) + ic, "r-")
    a1.set_xlabel("mission time (ticks)")
    a1.set_ylabel("density (1/tick)")
    a1.legend(fontsize=8)
    a1.set_title(f"A\u00b2 = {_f(ad['statistic'], 3)}, p = {_f(ad['pvalue'], 3)}")
    a2.set_xlabel("standard normal quantile")
    a2.set_ylabel("ordered mission time (ticks)")
    a2.set_title("normal Q-Q plot")
    fig.suptitle(title, fontsize=10)
    return fig
