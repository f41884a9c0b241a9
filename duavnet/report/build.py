"""Building a report: every table, figure and generated sentence of a study."""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from duavnet.report.constants import VERDICT_SUCCESS_POINTS, VERDICT_TIME_FACTOR
from duavnet.report.document import Doc, _config_table, _format_table, _overrides_text
from duavnet.report.statistics import anderson_normal
from duavnet.report.tables import (
    drop_causes,
    field_values,
    message_kinds,
    point_stats,
    sweep_rows,
    sweep_table,
)
from duavnet.report.verdicts import (
    _f,
    _pct,
    _x,
    ablation_sentences,
    check_claim,
    check_trend,
    comparison_sentence,
    resilience_verdict,
)


def build_report(manifest: dict[str, Any], df: pd.DataFrame, root: Path) -> Doc:
    """Compute every table, figure and generated sentence of a report.

    Args:
        manifest: The results directory's manifest.
        df: :func:`duavnet.study.load_results` of the directory.
        root: Report directory; figures go to ``root / "figures"``.

    Returns:
        The document.
    """
    from duavnet.report.figures import distribution_figure, sweep_figure, verdict_figure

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
