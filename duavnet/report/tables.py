"""Per-point tables of a study's runs: the statistics of each point of a sweep."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import pandas as pd

from duavnet.report.statistics import mean_ci, wilson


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
