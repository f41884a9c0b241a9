"""--resume continues the stored plan: runs per point, base runs and max_time are the stored
ones unless the command extends them, and no option hides stored runs."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest
from conftest import study_toml

from duavnet.cli import main
from duavnet.errors import StudyError
from duavnet.study import MANIFEST, load_results, load_study, read_manifest, run_study, stored_runs

POINTS = 3  # base (= range 100), range 60, loss 0.3


def tiny(tmp_path: Path, base_runs: int = 0) -> Path:
    f = tmp_path / "tiny.toml"
    f.write_text(study_toml(seed=11, runs=3, max_time=20, base_runs=base_runs, loss_sweep=True))
    return f


def study(f: Path, out: Path, *extra: str) -> int:
    return main(["study", str(f), "--out", str(out), "--workers", "1", "--quiet", *extra])


def per_point(out: Path) -> list[int]:
    return sorted(load_results(out).groupby("point").size().tolist())


def table(out: Path) -> pd.DataFrame:
    return load_results(out).drop(columns=["wall_time_s"])


def test_resume_without_runs_continues_the_stored_plan(tmp_path, capsys):
    """The audit's repro: --runs 1, then --resume alone planned the definition's 3."""
    f, out = tiny(tmp_path), tmp_path / "rr"
    assert study(f, out, "--runs", "1") == 0
    capsys.readouterr()
    assert study(f, out, "--resume") == 0
    cap = capsys.readouterr()
    assert "3 points x 1 run = 3 runs" in cap.err, cap.err
    assert "continuing the stored plan of 1 run per point (the definition says 3" in cap.err
    assert "0 runs in" in cap.out and "3 already stored" in cap.out
    assert per_point(out) == [1] * POINTS
    assert read_manifest(out)["study"]["runs"] == 1
    # --dry-run with --resume shows the same plan
    assert study(f, out, "--resume", "--dry-run") == 0
    assert "3 points x 1 run = 3 runs, per-run max_time 20; 3 already stored" in \
        capsys.readouterr().out


def test_larger_runs_on_resume_extends_with_the_seed_rule(tmp_path, capsys):
    f, out = tiny(tmp_path), tmp_path / "rr"
    assert study(f, out, "--runs", "1") == 0
    assert study(f, out, "--resume", "--runs", "2") == 0
    assert "the plan changes from 1 to 2 runs per point (new runs are appended)" in \
        capsys.readouterr().err
    assert per_point(out) == [2] * POINTS
    # the same records as a study planned with 2 runs from the start
    fresh = tmp_path / "fresh"
    run_study(load_study(str(f), runs=2), fresh, workers=1)
    pd.testing.assert_frame_equal(table(out), table(fresh))
    # and the extended plan is now the stored one
    assert study(f, out, "--resume") == 0
    assert "0 runs in" in capsys.readouterr().out


def test_smaller_runs_on_resume_is_refused_when_it_would_hide_stored_runs(tmp_path, capsys):
    f, out = tiny(tmp_path), tmp_path / "rr"
    assert study(f, out, "--runs", "2") == 0
    manifest = (out / MANIFEST).read_bytes()
    capsys.readouterr()
    assert study(f, out, "--resume", "--runs", "1") == 2
    err = capsys.readouterr().err
    assert err.startswith("duavnet: error: --runs: got 1, expected at least 2") and \
        len(err.strip().splitlines()) == 1, err
    assert (out / MANIFEST).read_bytes() == manifest  # the plan is not rewritten to 1
    assert read_manifest(out)["study"]["runs"] == 2
    # the library refuses such a plan as well (it would hide runs from the report)
    with pytest.raises(StudyError, match=r"holds 3 stored runs beyond this plan of 1 run"):
        run_study(load_study(str(f), runs=1), out, workers=1, resume=True)


def test_smaller_runs_may_shorten_an_unfinished_plan(tmp_path, capsys):
    f, out = tiny(tmp_path), tmp_path / "rr"
    assert study(f, out, "--runs", "1") == 0
    man = json.loads((out / MANIFEST).read_text())
    man["study"]["runs"] = 5  # a plan of 5 of which 1 run per point is stored
    (out / MANIFEST).write_text(json.dumps(man))
    capsys.readouterr()
    assert study(f, out, "--resume", "--runs", "2") == 0
    assert "the plan changes from 5 to 2 runs per point (no stored run is beyond it)" in \
        capsys.readouterr().err
    assert per_point(out) == [2] * POINTS and read_manifest(out)["study"]["runs"] == 2


def test_a_manifest_planning_fewer_runs_than_stored_is_raised_to_cover_them(tmp_path, capsys):
    """An older duavnet rewrote the plan to a smaller --runs; resume shows every run again."""
    f, out = tiny(tmp_path), tmp_path / "rr"
    assert study(f, out, "--runs", "2") == 0
    man = json.loads((out / MANIFEST).read_text())
    man["study"]["runs"] = man["study"]["base_runs"] = 1
    (out / MANIFEST).write_text(json.dumps(man))
    capsys.readouterr()
    assert study(f, out, "--resume") == 0
    assert "holds more runs than its manifest plans (1 run per point)" in capsys.readouterr().err
    assert read_manifest(out)["study"]["runs"] == 2 and per_point(out) == [2] * POINTS


def test_resume_keeps_the_stored_max_time_and_refuses_another(tmp_path, capsys):
    """--max-time 10 then --resume: the definition's 20 made other points (an error before)."""
    f, out = tiny(tmp_path), tmp_path / "rr"
    assert study(f, out, "--runs", "1", "--max-time", "10") == 0
    capsys.readouterr()
    assert study(f, out, "--resume", "--runs", "2") == 0
    assert "continuing with the stored per-run max_time 10 (the definition says 20)" in \
        capsys.readouterr().err
    assert read_manifest(out)["study"]["max_time"] == 10.0 and per_point(out) == [2] * POINTS
    assert study(f, out, "--resume", "--max-time", "30") == 2
    err = capsys.readouterr().err
    assert err.startswith("duavnet: error: --max-time: got 30, expected 10 as stored in"), err
    with pytest.raises(StudyError, match=r"\[study\] max_time: got 20, expected 10 as stored"):
        run_study(load_study(str(f), runs=2), out, workers=1, resume=True)


def test_resume_keeps_the_stored_base_runs(tmp_path, capsys):
    f, out = tiny(tmp_path), tmp_path / "rr"
    assert study(f, out, "--runs", "1", "--base-runs", "3") == 0
    assert len(stored_runs(out)) == 2 + 3
    capsys.readouterr()
    assert study(f, out, "--resume", "--runs", "2") == 0
    assert "3 points x 2 runs (base point 3) = 7 runs" in capsys.readouterr().err
    assert per_point(out) == [2, 2, 3]
    assert study(f, out, "--resume", "--base-runs", "2") == 2
    assert "--base-runs: got 2, expected at least 3" in capsys.readouterr().err
    assert per_point(out) == [2, 2, 3]
