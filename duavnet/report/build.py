"""Building a report: every table, figure and generated sentence of a study.

:func:`build_report` walks the sections in order; each section is one
function of a :class:`_Report` (the study, its runs and the document being
written). The decisions behind the sentences are the pure functions of
:mod:`duavnet.report.trends`, :mod:`duavnet.report.resilience` and
:mod:`duavnet.report.verdicts`.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from duavnet.report.constants import PAPER_AD_P, VERDICT_SUCCESS_POINTS, VERDICT_TIME_FACTOR
from duavnet.report.document import Doc, _config_table, _format_table, _overrides_text
from duavnet.report.network_sections import network_section
from duavnet.report.paper_sections import expected_section
from duavnet.report.points import _point, has_baseline, sensed_points
from duavnet.report.provenance import source_path
from duavnet.report.statistics import anderson_normal
from duavnet.report.stress_sections import collapse_section, timeout_section
from duavnet.report.tables import (
    drop_causes,
    field_values,
    message_kinds,
    point_stats,
    sweep_rows,
    sweep_table,
)
from duavnet.report.text import _f, _pct, _x
from duavnet.report.trends import derived_checks
from duavnet.report.verdicts import (
    ablation_sentences,
    check_claim,
    check_trend,
    comparison_sentence,
    resilience_verdict,
)

FIGDIR = Path("figures")


@dataclass
class _Report:
    """A report being built: the study, its runs, and what the sections collect."""

    manifest: dict[str, Any]
    df: pd.DataFrame
    root: Path
    doc: Doc = field(default_factory=Doc)
    n_fig: int = 0
    summaries: list[pd.DataFrame] = field(default_factory=list)
    trends: list[tuple[str, str, str, str]] = field(default_factory=list)
    verdicts: list[tuple[str, str, str]] = field(default_factory=list)
    verdict_inputs: list[tuple[dict[str, Any], pd.DataFrame]] = field(default_factory=list)
    #: every sweep's definition, table and runs, for the summary sections
    sweep_data: list[tuple[dict[str, Any], pd.DataFrame, pd.DataFrame]] = field(
        default_factory=list)
    #: the Anderson-Darling test of the default point (None without one)
    ad: dict[str, Any] | None = None

    def __post_init__(self) -> None:
        if "status" not in self.df:
            self.df = self.df.assign(status="ok")
        study = self.study
        self.ok = self.df[self.df["status"] == "ok"]
        # Sweeps use the first `runs` runs of every point, so all points weigh alike; the
        # default point's section uses all its runs (`base_runs`).
        self.bp = study.get("base_point")
        self.sdf = self.df[self.df["run_index"] < int(study["runs"])]
        # the sweeps' columns: kinds and causes of the runs the sweeps use (a kind sent only in
        # the default point's extra runs is no column of theirs)
        sok = self.sdf[self.sdf["status"] == "ok"]
        self.kinds, self.causes = message_kinds(self.ok), drop_causes(self.ok)
        self.skinds, self.scauses = message_kinds(sok), drop_causes(sok)
        per = self.sdf.groupby("point").size() if len(self.sdf) else pd.Series(dtype=int)
        self.n_min = int(per.min()) if len(per) else 0
        self.n_max = int(per.max()) if len(per) else 0
        self.n_str = str(self.n_min) if self.n_min == self.n_max else f"{self.n_min}-{self.n_max}"

    @property
    def study(self) -> dict[str, Any]:
        """The manifest's study definition and plan."""
        return self.manifest["study"]

    @property
    def name(self) -> str:
        """The study's name."""
        return str(self.study["name"])

    @property
    def base_hash(self) -> str:
        """The base configuration's hash."""
        return str(self.study.get("base_config_hash", ""))

    def figure(self, path: Path, caption: str) -> None:
        """Add a written figure (its path under :attr:`root`)."""
        self.n_fig += 1
        self.doc.figure(path.relative_to(self.root), caption)


def build_report(manifest: dict[str, Any], df: pd.DataFrame, root: Path) -> Doc:
    """Compute every table, figure and generated sentence of a report.

    Args:
        manifest: The results directory's manifest.
        df: :func:`duavnet.study.load_results` of the directory.
        root: Report directory; figures go to ``root / "figures"``.

    Returns:
        The document.
    """
    r = _Report(manifest, df, root)
    _header(r)
    if r.bp and len(r.df):
        _default_point(r)
    for sw in r.study["sweeps"]:
        _sweep(r, sw)
    if r.trends:
        _trend_summary(r)
    if r.verdicts:
        _verdict_summary(r)
    expected_section(r)
    collapse_section(r)
    timeout_section(r)
    network_section(r)
    _fields(r)
    _errors(r)
    _configuration(r)
    r.doc.blocks.append(("meta", {"figures": r.n_fig, "summaries": r.summaries,
                                  "trends": r.trends, "verdicts": r.verdicts}))
    return r.doc


# --------------------------------------------------------------------------- header
def _header(r: _Report) -> None:
    study, df, bp = r.study, r.df, r.bp
    n_base = int((df["point"] == bp).sum()) if bp else 0
    base_note = f" (default point: {n_base})" if bp and n_base > r.n_max else ""
    r.doc.h(1, f"Study report: {r.name}")
    if study.get("description"):
        r.doc.p(study["description"])
    r.doc.items([
        f"Runs per point: {r.n_str}{base_note} (study definition: {study['runs']}"
        f"{', base point ' + str(study.get('base_runs')) if base_note else ''}); "
        f"{len(df)} runs stored over {len(study['points'])} points, "
        f"{int((df['status'] != 'ok').sum())} errors (runs that raised an exception, not "
        "missions that failed).",
        f"Per-run time limit sim.max_time = {_x(study.get('max_time') or '-')} ticks: a run "
        "still inside the zone then is a mission failure (\"mission failed\").",
        f"Study seed {study['seed']}; run seeds = SeedSequence([study seed, point hash, run "
        "index]), independent of worker count and order.",
        _wall_line(r),
        f"duavnet {r.manifest.get('duavnet_version', '?')}, commit "
        f"{r.manifest.get('git_commit') or 'unknown'}, base configuration hash {r.base_hash}; "
        f"generated from {source_path(study.get('source', ''))}.",
        "Mission time statistics use the successful runs of a point; success rates use every "
        "run that completed. Every sentence below is generated from the numbers.",
    ])
    if study.get("note"):
        r.doc.p(study["note"])


def _wall_line(r: _Report) -> str:
    sessions = r.manifest.get("sessions", [])
    wall = sum(float(s.get("wall_s", 0)) for s in sessions)
    if "wall_time_s" not in r.df:
        return f"Wall time of the study: {_f(wall, 1)} s."
    workers = sorted({s.get("scheduler") or f"{s.get('workers')} local workers"
                      for s in sessions})
    return (f"Wall time of the study: {_f(wall, 1)} s over {len(sessions)} session(s) on "
            f"{', '.join(workers) or '-'} ({r.manifest.get('cpu_count')} CPUs, "
            f"mean load {_f(_mean_load(sessions), 1)}, "
            f"{r.manifest.get('platform', '')}); run wall times summed "
            f"{_f(r.df['wall_time_s'].sum(), 1)} s.")


# --------------------------------------------------------------------------- default point
def _default_point(r: _Report) -> None:
    from duavnet.report.figures import distribution_figure

    bp = r.bp
    rows = r.df[r.df["point"] == bp]
    st = point_stats(rows, r.kinds, r.causes)
    okb = rows[rows["status"] == "ok"]
    mt = okb.loc[okb["success"].astype(bool), "mission_time"]
    ad = r.ad = anderson_normal(mt)
    r.doc.h(2, "Default point")
    r.doc.p(f"The base configuration (hash {bp}), {st['runs']} runs: success "
            f"{_pct(st['success_rate'])}, mission time mean {_f(st['mt_mean'])} ticks "
            f"(95 % CI {_f(st['mt_lo'])} to {_f(st['mt_hi'])}), median "
            f"{_f(st['mt_median'])}, s.d. {_f(st['mt_std'])}.")
    if math.isfinite(ad["pvalue"]):
        verdict = ("is not rejected" if ad["pvalue"] >= 0.05 else "is rejected")
        r.doc.p(f"Anderson-Darling normality test of the mission time ({ad['n']} successful "
                f"runs, {ad['method']}): A\u00b2 = {_f(ad['statistic'], 3)}, p = "
                f"{_f(ad['pvalue'], 3)}; normality {verdict} at the 5 % level. "
                f"The paper reports p = {_f(PAPER_AD_P, 3)} over 100 runs.")
    else:
        r.doc.p(f"Anderson-Darling normality test: {ad['method']}.")
    n = len(mt.dropna())
    if n:
        path = distribution_figure(
            mt, ad, f"{r.name}: mission time at the default point - {n} "
            f"successful of {st['runs']} runs - config {bp}", r.root / FIGDIR / "default.png")
        r.figure(path, f"Distribution of mission time (ticks) at the default point, "
                       f"{n} successful runs, config hash {bp}.")


# --------------------------------------------------------------------------- sweeps
def _sweep(r: _Report, sw: dict[str, Any]) -> None:
    from duavnet.report.figures import sweep_figure

    table = sweep_table(r.sdf, sw, r.skinds, r.scauses)
    rows = sweep_rows(r.sdf, sw)
    r.summaries.append(table.assign(sweep=sw["name"]))
    unit = sw.get("unit", "")
    r.doc.h(2, f"Sweep: {sw['label']}")
    what = f"key {sw['key']}" if sw.get("key") else "explicit override sets"
    n_runs = (str(int(a) + int(b)) for a, b in zip(table["runs"], table["failed_runs"],
                                                   strict=True))
    r.doc.p(f"{len(table)} points ({what}); runs per point: {', '.join(n_runs)}.")
    if sw.get("note"):
        r.doc.p(sw["note"])
    title = (f"{r.name}: {sw['label']} - n = {r.n_str} runs per point - base config "
             f"{r.base_hash} (per-point hashes in the table)")
    path = sweep_figure(sw, table, r.skinds, r.scauses, title,
                        r.root / FIGDIR / f"{sw['name']}.png")
    r.figure(path, f"{sw['label']}: mission time (ticks, mean with 95 % t CI and median), "
                   f"success rate (%), clusterless dUAVs, time to restore balance (ticks), "
                   f"messages per dUAV by type and drops per dUAV by cause; {r.n_str} runs per "
                   f"point, base config hash {r.base_hash}.")
    _sweep_tables(r, sw, table, unit)
    _sweep_sentences(r, sw, table, rows)
    r.sweep_data.append((sw, table, rows))


def _sweep_tables(r: _Report, sw: dict[str, Any], table: pd.DataFrame, unit: str) -> None:
    """The sweep's statistics, its messages by type, and its points' hashes and overrides.

    Rows are in increasing x for numeric x values (as in the figures), else in
    the sweep's order.
    """
    from duavnet.report.figures import sweep_order

    table = table.iloc[sweep_order(list(table["x"]))].reset_index(drop=True)
    has = {k: f"{k}_mean" in table and table[f"{k}_mean"].notna().any()
           for k in ("clusterless", "restore")}
    r.doc.table(_format_table(table, unit, has))
    if r.skinds:
        mt_ = pd.DataFrame({"x" + (f" ({unit})" if unit else ""): [_x(x) for x in table["x"]]})
        for k in r.skinds:
            col = f"sent_{k}_per_duav"
            vals = table[col] if col in table else [math.nan] * len(table)
            mt_[k] = [_f(v, 1) for v in vals]
        r.doc.p("Messages sent per dUAV by type (mean over completed runs):")
        r.doc.table(mt_)
    r.doc.table(pd.DataFrame({
        "x": [_x(x, unit) for x in table["x"]], "config hash": table["point"],
        "overrides": [_overrides_text(_point(r.study, p)["overrides"]) for p in table["point"]]}))


def _sweep_sentences(r: _Report, sw: dict[str, Any], table: pd.DataFrame,
                     rows: pd.DataFrame) -> None:
    """The sweep's paper checks, resilience verdict, ablation and comparison sentences."""
    paper = sw.get("paper") or {}
    if paper.get("checks"):
        _paper_checks(r, sw, paper, table, rows)
    if sw.get("verdict") and not has_baseline(r.study, sw):
        r.doc.p(f"{sw['label']}: no resilience verdict, since the sweep has no baseline point "
                "(baseline_x): its points are compared with each other.")
    elif sw.get("verdict"):
        status, text = resilience_verdict(sw, table, sensed_points(r.study))
        r.doc.p(text)
        r.verdict_inputs.append((sw, table))
        r.verdicts.append((sw["label"], status, text))
    if r.study.get("kind", "generic") == "ablation":
        for s in ablation_sentences(sw, table, rows):
            r.doc.p(s)
    other = next((o for o in r.study.get("sweeps", []) if sw.get("compare")
                  and o["name"] == sw["compare"]), None)
    if other is not None:
        r.doc.p(comparison_sentence(sw, table, other,
                                    sweep_table(r.sdf, other, r.skinds, r.scauses)))


def overall_outcome(outcomes: Sequence[str]) -> str:
    """A sweep's verdict from its checks' outcomes.

    ``cannot be measured`` if none is measurable, ``appears`` if all appear,
    ``is reversed`` if one is reversed, ``does not appear`` if none appears,
    else ``appears partly``.
    """
    if all(o == "not measurable" for o in outcomes):
        return "cannot be measured"
    if all(o == "appears" for o in outcomes):
        return "appears"
    if "reversed" in outcomes:
        return "is reversed"
    if all(o == "does not appear" for o in outcomes):
        return "does not appear"
    return "appears partly"


def _paper_checks(r: _Report, sw: dict[str, Any], paper: dict[str, Any], table: pd.DataFrame,
                  rows: pd.DataFrame) -> None:
    results = [check_trend(c, sw, table, rows) for c in derived_checks(paper["checks"], table)]
    overall = overall_outcome([o for o, _ in results])
    claim = check_claim(paper)
    head = (f"Paper (figure \u201c{paper['figure']}\u201d)" if paper.get("figure") else
            "Paper" if paper.get("claim") else "Checks")
    text = (f"{head}: {claim}. "
            f"Measured: " + " ".join(f"({i + 1}) {s}" for i, (_, s) in enumerate(results))
            + f" Verdict: the stated trend {overall}.")
    r.doc.p(text)
    r.trends.append((sw["label"], overall, text, claim))


# --------------------------------------------------------------------------- summaries
def _trend_summary(r: _Report) -> None:
    r.doc.h(2, "Paper trends: summary")
    r.doc.table(pd.DataFrame({"sweep": [t[0] for t in r.trends],
                              "paper's claim (paraphrase)": [t[3] for t in r.trends],
                              "stated trend": [t[1] for t in r.trends]}))


def _verdict_summary(r: _Report) -> None:
    from duavnet.report.figures import verdict_figure

    r.doc.h(2, "Resilience verdicts: summary")
    r.doc.p(f"Rule: the claim holds at a point while its success rate is within "
            f"{_f(VERDICT_SUCCESS_POINTS, 0)} percentage points of the loss-free baseline and "
            f"its mean mission time within +{_f(100 * VERDICT_TIME_FACTOR, 0)} % of the "
            f"baseline mean; it breaks at the first point that violates either.")
    r.doc.table(pd.DataFrame({"condition": [v[0] for v in r.verdicts],
                              "verdict": [v[1] for v in r.verdicts]}))
    path = verdict_figure([v[0] for v in r.verdict_inputs], [v[1] for v in r.verdict_inputs],
                          f"{r.name}: every condition against its baseline - n = {r.n_str} runs "
                          f"per point - base config {r.base_hash}",
                          r.root / FIGDIR / "verdicts.png")
    r.figure(path, "Success rate (%) and mean mission time relative to the loss-free baseline "
                   "(%) per condition, with the verdict rule's thresholds (dashed); "
                   f"{r.n_str} runs per point, base config hash {r.base_hash}.")


# --------------------------------------------------------------------------- fields, config
def _fields(r: _Report) -> None:
    ok = r.ok
    columns = {f: field_values(ok, f) for f in r.study.get("fields", [])}
    fields_ = [f for f, v in columns.items() if v is not None]
    missing = [f for f, v in columns.items() if v is None]
    if fields_ and len(ok):
        r.doc.h(2, "Fields of interest (mean over completed runs per point)")
        g = ok.groupby("point", sort=False)
        ft = pd.DataFrame({"point": [_point(r.study, p)["label"] for p in g.groups],
                           "hash": list(g.groups)})
        for f in fields_:
            col = columns[f]
            ft[f] = [_f(col[(ok["point"] == p).to_numpy()].mean(), 2) for p in g.groups]
        r.doc.table(ft)
    if missing:
        r.doc.p(f"Fields of interest not in the records of this version: {', '.join(missing)}.")


def _errors(r: _Report) -> None:
    errs = r.df[r.df["status"] != "ok"]
    if len(errs):
        r.doc.h(2, "Runs with errors")
        c = errs.groupby("error").size().sort_values(ascending=False).head(10)
        r.doc.table(pd.DataFrame({"error": c.index, "runs": c.values}))


def _configuration(r: _Report) -> None:
    r.doc.h(2, "Configuration")
    r.doc.p(f"Base configuration (hash {r.base_hash}); each point applies its overrides "
            f"(tables above) on top of it, and sim.seed is set per run.")
    r.doc.table(_config_table(r.study.get("base_config", {})))


# --------------------------------------------------------------------------- helpers
def _mean_load(sessions: Sequence[dict[str, Any]]) -> float:
    loads = [s["load_avg"] for s in sessions if isinstance(s.get("load_avg"), (int, float))]
    return float(np.mean(loads)) if loads else math.nan


def _report_figures(md: Path) -> set[str]:
    """Names of the ``figures/*.png`` an existing ``report.md`` refers to."""
    try:
        text = md.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError):
        return set()
    return set(re.findall(r"\(figures/([^)/]+\.png)\)", text))
