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
