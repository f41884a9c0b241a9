"""Examples are tested by running them."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pandas as pd

ROOT = Path(__file__).resolve().parents[1]


def test_loss_sweep_example_runs():
    p = subprocess.run([sys.executable, str(ROOT / "examples" / "loss_sweep.py"), "--seeds", "1",
                        "--max-time", "40"], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    lines = p.stdout.strip().splitlines()
    assert lines[0].split()[:3] == ["runs", "success_rate", "mission_time_median"]
    assert [ln.split()[0] for ln in lines[2:]] == ["0.0", "0.1", "0.2", "0.3"]


def test_fault_example_config_runs(tmp_path):
    trace = tmp_path / "t.parquet"
    p = subprocess.run([sys.executable, "-m", "duavnet.cli", "run", "--json", "--config",
                        str(ROOT / "examples" / "faults.toml"), "--set", "sim.max_time=450",
                        "--trace", str(trace)],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    rec = json.loads(p.stdout)
    assert rec["dropped_lost"] > 0
    assert rec["dropped_cut"] + rec["dropped_jammed"] > 0
    events = pd.read_parquet(tmp_path / "t.events.parquet")
    killed = events[events.kind == "killed"]
    assert killed[["t", "node"]].values.tolist() == [[400.0, 3]]
    frames = pd.read_parquet(trace)
    assert (frames[(frames.id == 3) & (frames.t > 400)].role == "DEAD").all()


def _cli(*args: str, cwd: Path = ROOT) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "duavnet.cli", *args], capture_output=True,
                          text=True, timeout=600, cwd=cwd)


def test_my_toml_runs_and_its_values_take_effect():
    from duavnet.config import load_config

    p = _cli("run", "--json", "--config", "examples/my.toml", "--set", "sim.max_time=100")
    assert p.returncode == 0, p.stderr
    rec = json.loads(p.stdout)
    assert rec["n_duavs"] == 30 and rec["seed"] == 7 and rec["end_time"] <= 100
    same = load_config(overrides=["swarm.n_duavs=30", "swarm.n_branches=3", "channel.range=120",
                                  "channel.loss=bernoulli", "channel.loss_p=0.1",
                                  "muav.behaviour=evader", "sim.max_time=100"], seed=7)
    assert rec["config_hash"] == same.config_hash()
    assert rec["dropped_lost"] > 0  # the file's loss is in force


def test_my_study_plans_runs_and_reports(tmp_path):
    p = _cli("study", "examples/my_study.toml", "--dry-run", "--workers", "1")
    assert p.returncode == 0, p.stderr
    assert "5 points x 10 runs = 50 runs" in p.stdout  # as its header comment says
    assert "1 base point + 3 loss points + 1 protocol point = 5 points x 10 runs = 50 runs" in (
        ROOT / "examples" / "my_study.toml").read_text()
    out, rep = tmp_path / "o", tmp_path / "r"
    p = _cli("study", "examples/my_study.toml", "--runs", "1", "--max-time", "60",
             "--workers", "1", "--out", str(out))
    assert p.returncode == 0, p.stderr
    assert "5 runs in" in p.stdout and "0 errors" in p.stdout
    p = _cli("report", str(out), "--out", str(rep))
    assert p.returncode == 0, p.stderr
    md = (rep / "report.md").read_text()
    assert "Sweep: Bernoulli loss probability" in md and "Sweep: clustering protocol" in md
    assert sorted(f.name for f in (rep / "figures").glob("*.png")) == ["loss.png",
                                                                      "protocol.png"]


def test_readme_names_the_shipped_examples():
    readme = (ROOT / "README.md").read_text()
    for name in ("examples/my.toml", "examples/my_study.toml", "docs/studies.md"):
        assert name in readme and (ROOT / name).is_file()


def test_studies_doc_documents_every_key_kind_and_expectation():
    import re

    from duavnet.study import (
        CHECK_KEYS,
        EXPECTATIONS,
        PAPER_KEYS,
        POINT_KEYS,
        STUDY_KEYS,
        STUDY_KINDS,
        SWEEP_KEYS,
    )

    doc = (ROOT / "docs" / "studies.md").read_text()
    quoted = set(re.findall(r"`([a-z_]+)", doc))
    for names in (STUDY_KEYS, SWEEP_KEYS, POINT_KEYS, PAPER_KEYS, CHECK_KEYS, EXPECTATIONS,
                  STUDY_KINDS):
        missing = [n for n in names if n not in quoted]
        assert not missing, missing
