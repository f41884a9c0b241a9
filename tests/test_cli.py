"""The command line as a user drives it: exit codes, JSON, determinism across processes."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from duavnet.cli import main

FAST = ["--set", "sim.max_time=60"]


def run_cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "duavnet.cli", *args], capture_output=True,
                          text=True, timeout=300)


def test_misspelt_key_exits_2_with_suggestion():
    p = run_cli("run", "--set", "swarm.n_branchs=3")
    assert p.returncode == 2
    assert "swarm.n_branches" in p.stderr
    assert "Traceback" not in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize("item", ["channel.range=-1", "swarm.n_branches=0", "swarm.speed=0",
                                  "channel.loss_p=2", "zone.size=-3"])
def test_bad_values_exit_2_one_line(item, capsys):
    assert main(["run", "--set", item]) == 2
    err = capsys.readouterr().err
    assert err.startswith("duavnet: error: " + item.split("=")[0])
    assert len(err.strip().splitlines()) == 1


def test_malformed_toml_exits_2(tmp_path, capsys):
    f = tmp_path / "bad.toml"
    f.write_text("this is = = not toml")
    assert main(["run", "--config", str(f)]) == 2
    assert "valid TOML" in capsys.readouterr().err


def test_json_record_fields(capsys):
    assert main(["run", "--json", "--seed", "3", *FAST]) == 0
    rec = json.loads(capsys.readouterr().out)
    for key in ("seed", "config_hash", "success", "mission_time", "messages", "collisions",
                "wall_time_s", "events"):
        assert key in rec
    assert rec["seed"] == 3
    assert rec["messages"] > 0
    assert rec["events"] > 0


def test_same_seed_same_json_across_processes():
    a = run_cli("run", "--json", "--seed", "1", *FAST)
    b = run_cli("run", "--json", "--seed", "1", *FAST)
    assert a.returncode == 0, a.stderr
    ra, rb = json.loads(a.stdout), json.loads(b.stdout)
    ra.pop("wall_time_s")
    rb.pop("wall_time_s")
    assert ra == rb


def test_different_seed_differs(capsys):
    main(["run", "--json", "--seed", "1", *FAST])
    a = json.loads(capsys.readouterr().out)
    main(["run", "--json", "--seed", "2", *FAST])
    b = json.loads(capsys.readouterr().out)
    assert a["config_hash"] == b["config_hash"]
    assert a["min_distance_muav"] != b["min_distance_muav"]


def test_config_show_prints_toml(capsys):
    assert main(["config", "show", "--set", "swarm.n_duavs=5"]) == 0
    out = capsys.readouterr().out
    assert "[swarm]" in out
    assert "n_duavs = 5" in out


def test_human_summary(capsys):
    assert main(["run", "--seed", "1", *FAST]) == 0
    out = capsys.readouterr().out
    assert "seed 1" in out
    assert "messages" in out
    assert "first mUAV sample t = 0.0" in out  # the shared feed: known from the start
    assert main(["run", "--seed", "1", *FAST, "--set", "monitor.source=sensed",
                 "--set", "monitor.sense_range=1"]) == 0
    assert "first mUAV sample t = -, age of the CHs' samples -" in capsys.readouterr().out


def test_version_and_plain_help(capsys):
    from importlib.metadata import version

    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0
    assert capsys.readouterr().out.strip() == f"duavnet {version('duavnet')}"
    with pytest.raises(SystemExit):
        main(["--help"])
    out = capsys.readouterr().out
    assert "duavnet run | config show | study | report" in out and "``" not in out


def test_study_help_states_the_resume_rules(capsys):
    with pytest.raises(SystemExit):
        main(["study", "--help"])
    out = " ".join(capsys.readouterr().out.split())
    assert "without --runs / --base-runs / --max-time it continues the stored plan" in out
    assert "a --runs that would hide stored runs is an error" in out
    assert "SIGINT (Ctrl-C) and SIGTERM stop a study the same way" in out
