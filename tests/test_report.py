"""Reports from stored results: tables against pandas/scipy, files, figures, sections."""

from __future__ import annotations

import base64
import json
import math
import re
from pathlib import Path

import pandas as pd
import pytest
from conftest import PNG, SYNTH_DEF, synth_results
from scipy import stats

from duavnet.cli import main
from duavnet.report import sweep_table, write_report
from duavnet.study import MANIFEST, RUNS_DIR, load_results, write_row

RES_DEF = {
    "study": {"name": "rsynth", "kind": "resilience", "seed": 2, "runs": 10, "max_time": 500.0},
    "sweeps": [
        {"name": "bern", "label": "Bernoulli loss", "key": "channel.loss_p",
         "values": [0.2, 0.4], "set": {"channel.loss": "bernoulli"}, "baseline_x": 0.0},
        {"name": "kill", "label": "killed", "unit": "dUAVs", "baseline_x": 0,
         "points": [{"x": 1, "set": {"faults": [{"kind": "kill", "at": 10.0, "node": 3}]}}]},
    ],
}


def expected_stats(raw: pd.DataFrame, pid: str) -> dict[str, float]:
    """Independent pandas/scipy computation of one point's numbers."""
    g = raw[(raw["point"] == pid) & (raw["status"] == "ok")]
    mt = g.loc[g["success"], "mission_time"]
    n = len(mt)
    half = stats.t.ppf(0.975, n - 1) * mt.sem() if n > 1 else math.nan
    return {"runs": len(g), "success_rate": g["success"].mean(), "mt_mean": mt.mean(),
            "mt_lo": mt.mean() - half, "mt_hi": mt.mean() + half, "mt_median": mt.median(),
            "clusterless_mean": g["clusterless_end"].mean(),
            "messages_per_duav": (g["messages"] / g["n_duavs"]).mean()}


def test_sweep_table_matches_pandas(tmp_path):
    out, raw = synth_results(tmp_path)
    manifest = json.loads((out / MANIFEST).read_text())
    df = load_results(out)
    assert len(df) == len(raw)
    for sw in manifest["study"]["sweeps"]:
        t = sweep_table(df, sw)
        assert list(t["x"]) == sw["xs"]
        for _, row in t.iterrows():
            exp = expected_stats(raw, row["point"])
            for k, v in exp.items():
                if isinstance(v, float) and math.isnan(v):
                    assert math.isnan(row[k]), k
                else:
                    assert row[k] == pytest.approx(v, rel=1e-12), k
        assert (t["failed_runs"] == [int(((raw["point"] == p) & (raw["status"] == "error")).sum())
                                     for p in t["point"]]).all()


def test_report_files_figures_and_numbers(tmp_path):
    out, raw = synth_results(tmp_path)
    rep = tmp_path / "rep"
    paths = write_report(out, rep)
    md = (rep / "report.md").read_text()
    page = (rep / "report.html").read_text()
    figs = sorted((rep / "figures").glob("*.png"))
    assert len(figs) == paths["figures"] == 3  # default point + 2 sweeps
    for f in figs:
        assert f.read_bytes()[:8] == PNG
        assert f"figures/{f.name}" in md
    embedded = re.findall(r'src="data:image/png;base64,([A-Za-z0-9+/=]+)"', page)
    assert len(embedded) == len(figs)
    assert all(base64.b64decode(e)[:8] == PNG for e in embedded)
    assert "<img" in page and 'src="figures/' not in page  # self-contained
    # the numbers in the table rows are the independently computed ones
    study = json.loads((out / MANIFEST).read_text())["study"]
    sw = study["sweeps"][0]
    for x, pid in zip(sw["xs"], sw["point_ids"], strict=True):
        e = expected_stats(raw, pid)
        cells = (f"| {x} | {e['runs']} | ",
                 f"| {e['mt_mean']:.1f} | [{e['mt_lo']:.1f}, {e['mt_hi']:.1f}] | "
                 f"{e['mt_median']:.1f} |",
                 f" {100 * e['success_rate']:.0f} % [")
        line = next(ln for ln in md.splitlines() if ln.startswith(cells[0]))
        assert cells[1] in line and cells[2] in line, line
    # summary.csv holds the same numbers
    csv = pd.read_csv(rep / "summary.csv")
    first = csv[csv["sweep"] == "n"].iloc[0]
    assert first["mt_mean"] == pytest.approx(expected_stats(raw, sw["point_ids"][0])["mt_mean"])
    # labels: runs, hash, units; config table; failed run listed; missing field named
    assert "Runs per point: 12 (study definition: 12)" in md
    assert study["base_config_hash"] in md
    assert "| swarm.n_duavs | 20 |" in md
    assert "Boom: x" in md
    assert "Fields of interest not in the records of this version: sent_CUSTOM." in md
    assert "Anderson-Darling" in md and "0.247" in md
    # generated paper-trend sentences: time grows with n (built in), eps fails above 60
    trends = dict((t[0], t[1]) for t in paths["trends"])
    assert trends["dUAV collision threshold"] == "appears"
    assert "(1)" in md and "Verdict: the stated trend" in md


def test_cli_report_default_out(tmp_path, monkeypatch, capsys):
    out, _ = synth_results(tmp_path)
    monkeypatch.chdir(tmp_path)
    assert main(["report", str(out)]) == 0
    assert (tmp_path / "reports" / "synth" / "report.html").exists()
    assert main(["report", str(tmp_path / "nothing")]) == 2
    err = capsys.readouterr().err
    assert "not a study results directory" in err and len(err.strip().splitlines()) == 1


def test_report_compares_sweeps_and_reads_manifests_without_compare(tmp_path):
    definition = json.loads(json.dumps(SYNTH_DEF))
    definition["sweeps"].append({"name": "n_more_branches", "label": "dUAVs, 4 branches",
                                 "key": "swarm.n_duavs", "values": [20, 40, 50],
                                 "set": {"swarm.n_branches": 4}, "compare": "n"})
    out, raw = synth_results(tmp_path, definition)
    study = json.loads((out / MANIFEST).read_text())["study"]
    assert [s["compare"] for s in study["sweeps"]] == ["", "", "n"]
    write_report(out, tmp_path / "rep")
    md = (tmp_path / "rep" / "report.md").read_text()
    para = next(ln for ln in md.splitlines() if ln.startswith("dUAVs, 4 branches against"))
    # x = 20 and 40 are in both sweeps, 50 only in this one
    ids = dict(zip(study["sweeps"][2]["xs"], study["sweeps"][2]["point_ids"], strict=True))
    ok = raw[raw["status"] == "ok"]
    k = int(ok.loc[ok["point"] == ids[20], "success"].sum())
    n = int((ok["point"] == ids[20]).sum())
    assert f"at 20 success {k}/{n} vs " in para and "at 40 success" in para
    assert "at 50 " not in para and "of the 2 values" in para
    # a results directory written before sweeps had ``compare``
    man = json.loads((out / MANIFEST).read_text())
    for sw in man["study"]["sweeps"]:
        del sw["compare"]
    (out / MANIFEST).write_text(json.dumps(man))
    write_report(out, tmp_path / "old")
    assert " against " not in (tmp_path / "old" / "report.md").read_text()


def test_resilience_report_has_verdicts_and_overview(tmp_path):
    out, raw = synth_results(tmp_path, RES_DEF)
    paths = write_report(out, tmp_path / "rep")
    md = (tmp_path / "rep" / "report.md").read_text()
    assert [v[0] for v in paths["verdicts"]] == ["Bernoulli loss", "killed"]
    study = json.loads((out / MANIFEST).read_text())["study"]
    # the verdict follows the rule applied to independently computed success rates
    sw = study["sweeps"][0]
    rates = [expected_stats(raw, p)["success_rate"] for p in sw["point_ids"]]
    times = [expected_stats(raw, p)["mt_mean"] for p in sw["point_ids"]]
    broken = next((x for x, r, t in zip(sw["xs"][1:], rates[1:], times[1:], strict=True)
                   if r < rates[0] - 0.10 or t > 1.5 * times[0]), None)
    status = paths["verdicts"][0][1]
    assert status == ("holds" if broken is None else "breaks")
    if broken is not None:
        assert f"breaks at {broken}" in paths["verdicts"][0][2]
    assert "Resilience verdicts" in md and "figures/verdicts.png" in md
    figs = sorted((tmp_path / "rep" / "figures").glob("*.png"))
    assert "verdicts.png" in [f.name for f in figs] and len(figs) == paths["figures"]
    assert all(f.read_bytes()[:8] == PNG for f in figs)


def test_base_runs_feed_the_default_point_not_the_sweeps(tmp_path):
    d = json.loads(json.dumps(SYNTH_DEF))
    d["study"]["base_runs"] = 20
    out, raw = synth_results(tmp_path, d)
    paths = write_report(out, tmp_path / "rep")
    md = (tmp_path / "rep" / "report.md").read_text()
    study = json.loads((out / MANIFEST).read_text())["study"]
    bp = study["base_point"]
    assert (raw["point"] == bp).sum() == 20
    assert "Runs per point: 12 (default point: 20)" in md
    n_ok = int(((raw["point"] == bp) & (raw["status"] == "ok")).sum())
    assert f"(hash {bp}), {n_ok} runs" in md
    csv = pd.read_csv(paths["csv"])
    assert (csv.loc[csv["point"] == bp, "runs"] == 12).all()


def _rewrite(out: Path, pid: str, run_index: int, **changes) -> None:
    """Change one stored run in place (the storage code writes it again)."""
    from duavnet.study import read_run, run_file_name

    row = read_run(out / RUNS_DIR / run_file_name(pid, run_index)).to_pylist()[0]
    row.update(changes)
    write_row(out / RUNS_DIR, row)


def test_report_when_sweeps_use_fewer_runs_than_the_default_point(tmp_path):
    """Audit: `study paper --runs 1` then `report` raised KeyError 'sent_LEAVE_per_duav' (a kind
    sent only in the default point's extra runs) after a legend warning; a point whose every run
    failed had no per-dUAV columns at all."""
    import warnings

    d = json.loads(json.dumps(SYNTH_DEF))
    d["study"]["runs"], d["study"]["base_runs"] = 2, 5
    out, _ = synth_results(tmp_path, d)
    study = json.loads((out / MANIFEST).read_text())["study"]
    bp = study["base_point"]
    for r in (2, 3, 4):  # runs the sweeps do not use
        _rewrite(out, bp, r, sent_LEAVE=7, dropped_cut=3)
    failing = study["sweeps"][1]["point_ids"][-1]
    for r in (0, 1):
        _rewrite(out, failing, r, status="error", error="Boom: y", success=False)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # matplotlib's "No artists with labels" included
        paths = write_report(out, tmp_path / "rep")
    md = (tmp_path / "rep" / "report.md").read_text()
    assert "LEAVE" not in md and paths["figures"] == 3
    lines = md.splitlines()
    at = lines.index("| x (u) | BEACON | CM |")  # the eps sweep's messages per dUAV by type
    assert "| 70 | - | - |" in lines[at:at + 7]  # no completed run there: no overhead
    csv = pd.read_csv(paths["csv"])
    assert "sent_LEAVE_per_duav" not in csv and "dropped_cut_per_duav" not in csv


def small(definition: dict) -> dict:
    """``definition`` with 4 runs per point and no default point (a fast report)."""
    d = json.loads(json.dumps(definition))
    d["study"].update(runs=4, include_base=False)
    return d


def test_checks_without_a_claim_state_the_checks(tmp_path):
    """Audit: a sweep with checks but no claim ran to completion, then KeyError 'claim'."""
    d = small(SYNTH_DEF)
    d["sweeps"][0]["paper"] = {"checks": [{"metric": "mission_time", "expect": "increasing"},
                                          {"metric": "clusterless_end", "expect": "flat",
                                           "from": 20}]}
    out, _ = synth_results(tmp_path, d)
    paths = write_report(out, tmp_path / "rep")
    md = (tmp_path / "rep" / "report.md").read_text()
    assert "Checks: mission time increases; clusterless dUAVs at the end is flat from 20 on. " \
           "Measured: (1)" in md
    claims = {t[0]: t[3] for t in paths["trends"]}
    assert claims["number of dUAVs"].startswith("mission time increases;")
    assert claims["dUAV collision threshold"] == "fails above 60"  # its own claim, as written
    assert 'Paper (figure \u201cG\u201d): fails above 60.' in md


def test_trend_of_a_per_duav_metric_and_fields_per_duav(tmp_path):
    d = small(SYNTH_DEF)
    d["study"]["fields"] = ["messages_per_duav"]
    d["sweeps"][0]["paper"]["checks"] = [{"metric": "messages_per_duav", "expect": "flat"}]
    out, raw = synth_results(tmp_path, d)
    write_report(out, tmp_path / "rep")
    md = (tmp_path / "rep" / "report.md").read_text()
    assert "messages sent per dUAV: slope" in md
    pid = json.loads((out / MANIFEST).read_text())["study"]["sweeps"][0]["point_ids"][0]
    ok = raw[(raw["point"] == pid) & (raw["status"] == "ok")]
    line = next(ln for ln in md.splitlines() if ln.startswith("| swarm.n_duavs=10 | "))
    assert line == (f"| swarm.n_duavs=10 | {pid} | "
                    f"{(ok['messages'] / ok['n_duavs']).mean():.2f} |")
