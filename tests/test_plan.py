"""A study's plan: --runs N at every point, the plan and its estimate shown first, two words."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

from conftest import study_toml

from duavnet.cli import main, summary
from duavnet.config import load_config
from duavnet.estimate import TYPICAL_TICKS, WORKERS_START_S, estimate_s, run_cost_s, study_estimate
from duavnet.simulation import run
from duavnet.study import load_study

ROOT = Path(__file__).resolve().parents[1]

TINY = study_toml(seed=3, runs=2, base_runs=6, max_time=30, values=[60, 100, 150])


def _paper_points() -> int:
    """Points of the shipped paper study, counted from its TOML: the base point plus every
    sweep value that differs from the default configuration (the base is shared)."""
    from duavnet.config import Config, tomllib  # tomli on Python 3.10

    data = tomllib.loads((ROOT / "studies" / "paper.toml").read_text())
    cfg = Config()
    moved = set()
    for sw in data["sweeps"]:
        section, name = sw["key"].split(".")
        default = getattr(getattr(cfg, section), name)
        moved |= {(sw["key"], v) for v in sw["values"] if v != default}
    return 1 + len(moved)


def test_paper_runs_2_dry_run_says_points_times_2_runs():
    # 33 points x 2 = 66 runs when the issue was written (the full paper grid); the
    # revised paper study keeps a subset of each sweep, so the count comes from the file
    n = _paper_points()
    p = subprocess.run([sys.executable, "-m", "duavnet.cli", "study", "paper", "--runs", "2",
                        "--dry-run"], capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert p.returncode == 0, p.stderr
    first, second = p.stdout.splitlines()[:2]
    assert f"{n} points x 2 runs = {2 * n} runs" in first, first
    assert re.search(r"estimated \S+ \(at most \S+ if every run reaches its time limit\)",
                     second), second
    st = load_study("paper", runs=2)
    assert st.total_runs == 2 * n == len(list(st.tasks()))
    assert {st.runs_of(p.id) for p in st.points} == {2}


def test_runs_is_per_point_unless_base_runs_says_otherwise(tmp_path):
    f = tmp_path / "tiny.toml"
    f.write_text(TINY)
    # the definition: 3 points (150 is its own point, 100 the base), base 6, others 2
    st = load_study(str(f))
    assert [st.runs_of(p.id) for p in st.points] == [6, 2, 2] and st.total_runs == 10
    st = load_study(str(f), runs=3)
    assert [st.runs_of(p.id) for p in st.points] == [3, 3, 3] and st.total_runs == 9
    st = load_study(str(f), runs=3, base_runs=5)
    assert [st.runs_of(p.id) for p in st.points] == [5, 3, 3] and st.total_runs == 11


def test_study_prints_plan_and_estimate_before_the_first_run(tmp_path, capsys):
    f = tmp_path / "tiny.toml"
    f.write_text(TINY)
    assert main(["study", str(f), "--runs", "1", "--workers", "1", "--out",
                 str(tmp_path / "o"), "--quiet"]) == 0
    cap = capsys.readouterr()
    first = cap.err.splitlines()[0]
    assert "3 points x 1 run = 3 runs" in first and "estimated" in first, cap.err
    assert "0 errors" in cap.out and "failed" not in cap.out


def test_estimate_is_a_range_that_scales_with_runs_workers_and_size():
    cfg20 = load_config(overrides=["sim.max_time=4000"])
    cfg40 = load_config(overrides=["sim.max_time=4000", "swarm.n_duavs=40"])
    short = load_config(overrides=["sim.max_time=100"])
    typ, up = estimate_s([(cfg20, 10)])
    assert typ == 10 * run_cost_s(20, TYPICAL_TICKS) and up == 10 * run_cost_s(20, 4000)
    assert up > typ > 0
    # two workers halve the runs' time and add the processes' start
    assert estimate_s([(cfg20, 10)], workers=2) == (WORKERS_START_S + typ / 2,
                                                    WORKERS_START_S + up / 2)
    assert estimate_s([(cfg40, 10)])[0] > typ
    assert estimate_s([(short, 1)]) == (run_cost_s(20, 100),) * 2  # limit below typical
    st = load_study("paper", runs=2)
    tasks = list(st.tasks())
    done = {(t.point, t.run_index) for t in tasks[: len(tasks) // 2]}  # half of it stored
    whole, rest = study_estimate(st), study_estimate(st, stored=done)
    assert 0 < rest[0] < whole[0] and 0 < rest[1] < whole[1]


def test_summary_says_mission_failed_not_failed():
    rec = run(load_config(overrides=["sim.max_time=20"]))
    text = summary(rec)
    assert "MISSION FAILED: mUAV still inside at t = 20.0 (the time limit" in text
