"""Report: statistics against independent pandas/scipy computations, rules, valid figures."""

from __future__ import annotations

import base64
import json
import math
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from duavnet.cli import main
from duavnet.report import (
    anderson_normal,
    check_trend,
    comparison_sentence,
    mean_ci,
    resilience_verdict,
    slope_test,
    sweep_rows,
    sweep_table,
    wilson,
    write_report,
)
from duavnet.study import MANIFEST, RUNS_DIR, load_results, parse_study, write_row

PNG = b"\x89PNG\r\n\x1a\n"

DEF = {
    "study": {"name": "synth", "kind": "paper", "seed": 1, "runs": 12, "max_time": 500.0,
              # sent_CUSTOM: a message kind no protocol registers, so only the runs can tell
              # whether it is recorded (it is not: the report says so)
              "fields": ["success", "mission_time", "clusterless_end", "sent_CUSTOM"]},
    "sweeps": [
        {"name": "n", "label": "number of dUAVs", "key": "swarm.n_duavs",
         "values": [10, 20, 30, 40],
         "paper": {"figure": "F", "claim": "time grows with n",
                   "checks": [{"metric": "mission_time", "expect": "increasing"},
                              {"metric": "clusterless_end", "expect": "flat"}]}},
        {"name": "eps", "label": "dUAV collision threshold", "unit": "u", "key": "swarm.eps_d",
         "values": [30, 40, 50, 70],
         "paper": {"figure": "G", "claim": "fails above 60",
                   "checks": [{"metric": "success", "expect": "fails_above", "at": 60}]}},
    ],
}


RES_DEF = {
    "study": {"name": "rsynth", "kind": "resilience", "seed": 2, "runs": 10, "max_time": 500.0},
    "sweeps": [
        {"name": "bern", "label": "Bernoulli loss", "key": "channel.loss_p",
         "values": [0.2, 0.4], "set": {"channel.loss": "bernoulli"}, "baseline_x": 0.0},
        {"name": "kill", "label": "killed", "unit": "dUAVs", "baseline_x": 0,
         "points": [{"x": 1, "set": {"faults": [{"kind": "kill", "at": 10.0, "node": 3}]}}]},
    ],
}


def synth_results(tmp_path: Path, definition: dict | None = None) -> tuple[Path, pd.DataFrame]:
    """A results directory with synthetic rows written by the real storage code."""
    study = parse_study(definition or DEF, "synth.toml")
    out = tmp_path / "res"
    (out / RUNS_DIR).mkdir(parents=True)
    (out / MANIFEST).write_text(json.dumps({
        "format": 1, "study": study.to_dict(), "sessions": [{"wall_s": 12.5, "workers": 2}],
        "cpu_count": 2}))
    rng = np.random.default_rng(5)
    rows = []
    for p in study.points:
        cfg = study.config(p)
        n, eps = cfg.swarm.n_duavs, cfg.swarm.eps_d
        p_succ = 0.05 if eps > 60 else 0.9 - 2 * cfg.channel.loss_p
        for r in range(study.runs_of(p.id)):
            if r == 11 and p.index == 1:
                row = {"point": p.id, "point_index": p.index, "point_label": p.label,
                       "run_index": r, "seed": r, "status": "error", "error": "Boom: x",
                       "success": False, "config_hash": p.id, "wall_time_s": 0.1}
            else:
                ok = bool(rng.random() < p_succ)
                row = {"point": p.id, "point_index": p.index, "point_label": p.label,
                       "run_index": r, "seed": r, "status": "ok", "error": "",
                       "config_hash": p.id, "n_duavs": n, "success": ok,
                       "mission_time": float(300 + 5 * n + rng.normal(0, 20)) if ok else math.nan,
                       "clusterless_end": float(rng.integers(0, 3)),
                       "messages": int(100 * n + rng.integers(0, 50)),
                       "sent_BEACON": int(80 * n), "sent_CM": int(rng.integers(0, 40)),
                       "sent_JOIN_REQ": 0, "dropped_lost": int(rng.integers(0, 9)),
                       "wall_time_s": 0.5}
            rows.append(row)
            write_row(out / RUNS_DIR, row)
    return out, pd.DataFrame(rows)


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


def test_mean_ci_and_wilson_reference_values():
    x = np.array([1.0, 2.0, 4.0, 7.0, np.nan])
    m, lo, hi, n = mean_ci(x)
    ref = stats.t.interval(0.95, 3, loc=np.mean(x[:4]), scale=stats.sem(x[:4]))
    assert n == 4 and m == pytest.approx(3.5)
    assert (lo, hi) == pytest.approx(ref)
    assert math.isnan(mean_ci([3.0])[1])
    # textbook Wilson intervals
    assert wilson(0, 10) == pytest.approx((0.0, 0.2775), abs=1e-4)
    assert wilson(5, 10) == pytest.approx((0.2366, 0.7634), abs=1e-4)


def test_slope_and_trend_rules():
    rng = np.random.default_rng(0)
    x = np.repeat([1.0, 2.0, 3.0, 4.0, 5.0], 20)
    s = slope_test(x, 10 * x + rng.normal(0, 1, x.size))
    ref = stats.linregress(x, 10 * x + rng.normal(0, 1, x.size))
    assert s.sign == 1 and s.low < 10 < s.high and abs(s.slope - ref.slope) < 0.5
    assert slope_test(x, rng.normal(0, 1, x.size)).sign == 0

    sweep = {"name": "s", "label": "L", "unit": "u", "xs": [1, 2, 3, 4, 5]}
    y = 100 + 30 * x + rng.normal(0, 5, x.size)
    rows = pd.DataFrame({"x": x, "status": "ok", "success": True, "mission_time": y})
    table = pd.DataFrame({"x": [1, 2, 3, 4, 5], "success_rate": [1.0, 1.0, 0.9, 0.2, 0.0]})
    assert check_trend({"metric": "mission_time", "expect": "increasing"}, sweep, table,
                       rows)[0] == "appears"
    out, text = check_trend({"metric": "mission_time", "expect": "decreasing"}, sweep, table,
                            rows)
    assert out == "reversed" and "against the stated direction" in text
    # not significant against the direction: does not appear (neither partly nor reversed)
    noise = rows.assign(mission_time=100 + rng.normal(0, 5, x.size))
    assert slope_test(x, noise["mission_time"]).sign == 0
    o = check_trend({"metric": "mission_time", "expect": "decreasing"}, sweep, table, noise)[0]
    assert o in ("does not appear", "partly")
    assert check_trend({"metric": "mission_time", "expect": "flat"}, sweep, table,
                       rows)[0] == "does not appear"
    assert check_trend({"metric": "success", "expect": "fails_above", "at": 3}, sweep, table,
                       rows)[0] == "appears"
    assert check_trend({"metric": "success", "expect": "fails_above", "at": 2}, sweep, table,
                       rows)[0] == "partly"
    assert check_trend({"metric": "success", "expect": "fails_below", "at": 2}, sweep, table,
                       rows)[0] == "partly"
    # saturating decrease: steep then flat
    ys = np.where(x <= 3, 500 - 100 * x, 200) + rng.normal(0, 5, x.size)
    rs = rows.assign(mission_time=ys)
    out, text = check_trend({"metric": "mission_time", "expect": "decreasing_saturating"},
                            sweep, table, rs)
    assert out == "appears" and "diminishing returns" in text
    # flat from x >= 3
    yf = np.where(x < 3, 900.0, 300.0) + rng.normal(0, 5, x.size)
    assert check_trend({"metric": "mission_time", "expect": "flat", "from": 3}, sweep, table,
                       rows.assign(mission_time=yf))[0] == "appears"


def test_resilience_verdict_rule():
    sweep = {"name": "b", "label": "loss", "unit": "", "xs": [0, 0.1, 0.2, 0.3]}
    t = pd.DataFrame({"x": [0.0, 0.1, 0.2, 0.3], "runs": 20,
                      "success_rate": [1.0, 0.95, 0.85, 0.5],
                      "mt_mean": [400.0, 450.0, 500.0, 700.0],
                      "messages_per_duav": [100.0, 100.0, 100.0, 100.0]})
    status, text = resilience_verdict(sweep, t)
    assert status == "breaks" and "holds up to 0.1" in text and "breaks at 0.2" in text
    t2 = t.assign(success_rate=[1.0, 1.0, 1.0, 1.0], mt_mean=[400.0, 450.0, 610.0, 650.0])
    status, text = resilience_verdict(sweep, t2)
    assert status == "breaks" and "breaks at 0.2" in text and "+50 %" in text
    t3 = t.assign(success_rate=[1.0, 1.0, 0.95, 0.9], mt_mean=[400.0, 410.0, 420.0, 590.0])
    assert resilience_verdict(sweep, t3)[0] == "holds"
    assert "no message was delivered" not in resilience_verdict(sweep, t3)[1]


def test_comparison_sentence_matches_x_values_and_tests_success():
    guard = {"name": "guard", "label": "guarding", "unit": "u"}
    hover = {"name": "sense_range", "label": "hovering", "unit": "u"}
    g = pd.DataFrame({"x": [50.0, 100.0, 300.0], "runs": 20, "successes": [20, 12, 20],
                      "mt_mean": [900.0, 1000.0, 800.0]})
    h = pd.DataFrame({"x": [200.0, 50.0, 100.0], "runs": 20, "successes": [20, 2, 12],
                      "mt_mean": [1300.0, 2000.0, math.nan]})
    text = comparison_sentence(guard, g, hover, h)
    m = re.search(r"at 50 u success 20/20 vs 2/20 \(Fisher p = ([0-9.e+-]+)\)", text)
    assert m and float(m.group(1)) == pytest.approx(
        stats.fisher_exact([[20, 0], [2, 18]]).pvalue, rel=0.02)
    assert "mean mission time 900 vs 2000 ticks" in text
    assert "at 100 u success 12/20 vs 12/20 (Fisher p = 1.000), no mission times" in text
    assert "300 u" not in text and "200 u" not in text  # values only one sweep has
    assert "higher at 1, lower at 0 and the same at 1 of the 2 values" in text
    none = comparison_sentence(guard, g.assign(x=[1.0, 2.0, 3.0]), hover, h)
    assert "no x value in common" in none


def test_report_compares_sweeps_and_reads_manifests_without_compare(tmp_path):
    definition = json.loads(json.dumps(DEF))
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


def test_resilience_verdict_names_a_point_without_any_delivery():
    sweep = {"name": "b", "label": "loss", "unit": "", "xs": [0, 0.5, 1.0]}
    t = pd.DataFrame({"x": [0.0, 0.5, 1.0], "runs": 20, "success_rate": [1.0, 1.0, 0.95],
                      "mt_mean": [400.0, 420.0, 430.0],
                      "delivered_per_duav": [900.0, 300.0, 0.0]})
    text = resilience_verdict(sweep, t)[1]
    assert "At 1 no message was delivered" in text and "succeeds without the network" in text
    assert "out-of-band monitoring feed" in text
    text = resilience_verdict(sweep, t.assign(success_rate=[1.0, 1.0, 0.2]))[1]
    assert "the mission needs the network" in text and "without the network" not in text
    # the dUAVs sensed the mUAV themselves: the reason named is their own sensing
    ts = t.assign(point=["p0", "p1", "p2"])
    text = resilience_verdict(sweep, ts, frozenset({"p2"}))[1]
    assert "what it senses of the mUAV itself" in text and "out-of-band" not in text
    assert "out-of-band" in resilience_verdict(sweep, ts, frozenset({"p0"}))[1]


def test_no_network_sentence_needs_a_baseline_with_a_network():
    """A sweep that has no network at any point (its baseline included) says nothing of it."""
    sweep = {"name": "alone", "label": "range", "unit": "u", "xs": [50, 100, 400]}
    t = pd.DataFrame({"x": [50.0, 100.0, 400.0], "runs": 20, "point": ["a", "b", "c"],
                      "success_rate": [0.0, 0.3, 1.0], "mt_mean": [math.nan, 2156.0, 957.0],
                      "delivered_per_duav": [0.0, 0.0, 0.0]})
    text = resilience_verdict(sweep, t, frozenset({"a", "b", "c"}))[1]
    assert "no message was delivered" not in text
    # with a network at the baseline, the same rows do make the point
    t2 = t.assign(delivered_per_duav=[5.0, 0.0, 0.0], success_rate=[0.3, 0.3, 1.0])
    assert "At 100 u no message was delivered" in resilience_verdict(sweep, t2)[1]


def test_sensed_points_follow_the_base_and_the_overrides():
    from duavnet.report import sensed_points

    points = [{"id": "a", "overrides": []},
              {"id": "b", "overrides": [["channel.loss_p", 1.0]]},
              {"id": "c", "overrides": [["monitor.source", "global"]]},
              {"id": "d", "overrides": [["monitor.source", "sensed"]]}]
    sensed = {"base_config": {"monitor": {"source": "sensed"}}, "points": points}
    assert sensed_points(sensed) == {"a", "b", "d"}
    assert sensed_points({"base_config": {"monitor": {"source": "global"}},
                           "points": points}) == {"d"}
    assert sensed_points({"points": points}) == {"d"}  # a manifest of an older version


def test_anderson_darling_against_scipy():
    rng = np.random.default_rng(3)
    x = rng.normal(500, 50, 100)
    ad = anderson_normal(x)
    assert ad["statistic"] == pytest.approx(stats.anderson(x, dist="norm",
                                                           method="interpolate").statistic)
    assert 0.05 < ad["pvalue"] <= 1.0
    assert anderson_normal(rng.exponential(100, 200))["pvalue"] < 0.01
    assert math.isnan(anderson_normal([1.0, 2.0])["pvalue"])


def test_sweep_rows_repeat_shared_points():
    df = pd.DataFrame({"point": ["a", "a", "b"], "run_index": [0, 1, 0], "status": "ok"})
    sw = {"xs": [1, 2, 3], "point_ids": ["a", "b", "a"]}
    r = sweep_rows(df, sw)
    assert list(r["x"]) == [1, 1, 2, 3, 3]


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
    d = json.loads(json.dumps(DEF))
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


#: One sweep of one point, two runs: a report with one figure.
ONE = {"study": {"name": "one", "runs": 2, "max_time": 50.0, "include_base": False},
       "sweeps": [{"name": "n", "key": "swarm.n_duavs", "values": [10]}]}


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

    d = json.loads(json.dumps(DEF))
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
    d = small(DEF)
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


def test_resilience_verdict_when_no_balance_violation_ended():
    """Audit: 'Time to restore balance is not in the records' although the records have it
    (NaN at every point: no violation ended)."""
    sweep = {"name": "b", "label": "loss", "unit": "", "xs": [0, 0.5]}
    t = pd.DataFrame({"x": [0.0, 0.5], "runs": 20, "success_rate": [1.0, 1.0],
                      "mt_mean": [400.0, 420.0], "restore_mean": [math.nan, math.nan]})
    text = resilience_verdict(sweep, t)[1]
    assert "not in the records" not in text
    assert "No balance violation ended before the end of its run at any point" in text
    text = resilience_verdict(sweep, t.assign(violations=[0, 0]))[1]
    assert "No run had a balance violation at any point" in text
    text = resilience_verdict(sweep, t.assign(violations=[0, 3]))[1]
    assert "(3 began, all still open when their run ended)" in text
    assert "not in the records of this version" in resilience_verdict(
        sweep, t.drop(columns="restore_mean"))[1]
    # point_stats counts the violations that began
    from duavnet.report import point_stats

    rows = pd.DataFrame({"status": "ok", "success": [True, False], "mission_time": [5.0, None],
                         "balance_violations": [2, 1], "restore_time_mean": [math.nan] * 2})
    st = point_stats(rows)
    assert st["violations"] == 3 and math.isnan(st["restore_mean"])


def test_trend_of_a_per_duav_metric_and_fields_per_duav(tmp_path):
    d = small(DEF)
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


def test_default_out_keeps_a_report_of_other_results(tmp_path, monkeypatch, capsys):
    """`duavnet report results/paper` from the repository root replaced the committed
    reports/paper; without --out a report of other results is now kept unless --force."""
    out, _ = synth_results(tmp_path, ONE)
    monkeypatch.chdir(tmp_path)
    committed = tmp_path / "reports" / "one"
    committed.mkdir(parents=True)
    (committed / "report.md").write_text("# Study report: one\n")  # no source line
    assert main(["report", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("duavnet: error: --out: not given") and "--force" in err
    assert (committed / "report.md").read_text() == "# Study report: one\n"
    assert main(["report", str(out), "--force"]) == 0
    assert "(1 figure)" in capsys.readouterr().out
    assert main(["report", str(out)]) == 0  # written from these results: replaced again
    # other results of the same study (another run of it) are not
    man = json.loads((out / MANIFEST).read_text())
    man["created"] = "2030-01-01T00:00:00+0000"
    other = tmp_path / "other"
    other.mkdir()
    (other / MANIFEST).write_text(json.dumps(man))
    (other / RUNS_DIR).symlink_to(out / RUNS_DIR)
    capsys.readouterr()
    assert main(["report", str(other)]) == 2
    assert "holds a report of other results ('res', study 'one'" in capsys.readouterr().err
    # an explicit --out is the user's choice, as the README regenerates the committed reports
    assert main(["report", str(other), "--out", str(committed)]) == 0
    assert '"created": "2030-01-01T00:00:00+0000"' in (committed / "report.md").read_text()




def test_explicit_out_never_replaces_files_duavnet_did_not_write(tmp_path, capsys):
    """Issue 20 item 1: `report R --out V` read V/report.md that duavnet did not write, deleted
    the figures it named, and overwrote report.md and summary.csv. Now exit 2, nothing touched,
    unless --force, which replaces the report files but still removes no figure."""
    from duavnet.report import written_from

    out, _ = synth_results(tmp_path, ONE)
    v = tmp_path / "V"
    (v / "figures").mkdir(parents=True)
    theirs = {"report.md": "![r](figures/important.png)\n", "summary.csv": "a,b\n1,2\n"}
    for name, text in theirs.items():
        (v / name).write_text(text)
    (v / "figures" / "important.png").write_bytes(PNG + b"mine")
    assert main(["report", str(out), "--out", str(v)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("duavnet: error: --out: got ")
    assert "report.md, summary.csv, figures/ not written by duavnet" in err[0]
    assert "--force" in err[0]
    assert {p.name for p in v.rglob("*")} == {"report.md", "summary.csv", "figures",
                                             "important.png"}
    assert all((v / n).read_text() == t for n, t in theirs.items())
    # a folder with only figures, or only a report.html, is refused as well
    for only in ("figures/x.png", "report.html"):
        w = tmp_path / ("W" + only.replace("/", "_"))
        (w / only).parent.mkdir(parents=True, exist_ok=True)
        (w / only).write_bytes(b"x")
        assert main(["report", str(out), "--out", str(w)]) == 2
        assert (w / only).read_bytes() == b"x"
    capsys.readouterr()
    # --force: the report files are replaced, the figure their report named is kept
    assert main(["report", str(out), "--out", str(v), "--force"]) == 0
    assert (v / "figures" / "important.png").read_bytes() == PNG + b"mine"
    assert written_from(v / "report.md") is not None
    # now duavnet's own report: replaced without --force
    assert main(["report", str(out), "--out", str(v)]) == 0
    assert (v / "figures" / "important.png").read_bytes() == PNG + b"mine"


PAYLOADS = ['<img src=x onerror=alert(1)>', "<script>alert(2)</script>",
            "[click](javascript:alert(3))", "![i](http://example.invalid/x.png)",
            "# not a heading", "| not | a cell", "*bold* _em_ `code` ~~s~~", "1. not a list",
            "> not a quote", "a &lt; entity", "$\\frac{a$", "line\n- two"]


def test_report_shows_study_text_literally(tmp_path):
    """Issue 20 item 6 (report.md copied study text unescaped: HTML, links, markup) and item 8
    (a sweep label with "$\\frac{a$" broke matplotlib's mathtext)."""
    import html as html_mod

    from duavnet.report import md_escape

    d = json.loads(json.dumps(ONE))
    d["study"]["description"] = PAYLOADS[0] + " " + PAYLOADS[2]
    d["study"]["note"] = PAYLOADS[11]
    d["sweeps"][0].update(label=PAYLOADS[10] + " " + PAYLOADS[1], unit=PAYLOADS[6],
                          note=PAYLOADS[3] + " " + PAYLOADS[8])
    d["sweeps"].append({"name": "pts", "label": PAYLOADS[4],
                        "points": [{"x": 1, "label": p, "set": {"swarm.n_duavs": 20 + i}}
                                   for i, p in enumerate(PAYLOADS[5:10])]})
    out, _ = synth_results(tmp_path, d)
    paths = write_report(out, tmp_path / "rep")
    md = paths["md"].read_text()
    body = md.split("\n", 1)[1]  # after the source line (an HTML comment duavnet writes)
    assert "<" not in body and ">" not in body.replace("&gt;", "")
    # links and images only for the figures: every other "](", "][", "]:" is escaped
    assert all(m.startswith("](figures/") for m in re.findall(r"(?<!\\)\][(\[:][^)]*", body))
    assert len(re.findall(r"(?<!\\)\]\(", body)) == body.count("](figures/") == paths["figures"]
    assert not re.search(r"^(#+ (?!Study report|Sweep|Default|Fields|Config|Failed|Paper|"
                         r"Resilience)|> |\d+\. )", body, re.M)
    for p in PAYLOADS[:11]:
        assert md_escape(p, block=False).split("\n")[0] in md, p
    page = paths["html"].read_text()
    for p in PAYLOADS:
        if any(c in p for c in "<>&"):
            assert p not in page
    assert html_mod.escape(PAYLOADS[0]) in page and "<script>alert" not in page
    assert paths["figures"] >= 2  # the figure with the mathtext-breaking label was drawn


def test_md_escape_reference_cases():
    from duavnet.report import md_escape

    assert md_escape("swarm.n_duavs=10") == "swarm.n_duavs=10"
    assert md_escape("_a_ *b*") == "\\_a\\_ \\*b\\*"
    assert md_escape("<b>&amp;") == "&lt;b&gt;&amp;amp;"
    assert md_escape("1. x\n# y\n  - z") == "1\\. x\n\\# y\n  \\- z"
    assert md_escape("10.5 ± 2.0 (n = 3)") == "10.5 ± 2.0 (n = 3)"
    assert md_escape("[a](b) | c [1, 2]") == "\\[a\\](b) \\| c [1, 2]"
    assert md_escape("x [a]: y") == "x [a\\]: y"
