"""The bounds of the configuration (issue 20 items 7, 8 and 9): the values an adversarial trial
found hanging a run, exhausting memory, running with NaN positions or raising a traceback are
refused with exit 2 and one line naming the key; files are read only if regular and small."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from duavnet.cli import main
from duavnet.config import BOUNDS, build_config

BIG = "9" * 400

ISSUE_VALUES = [
    # item 7: the clock cannot advance, memory
    ("monitor.interval", "1e-320"), ("protocol.beacon_interval", "1e-320"),
    ("protocol.retransmit_interval", "1e-320"), ("mission.formation_interval", "1e-320"),
    ("sim.dt", "1e-320"), ("swarm.n_branches", "1e308"), ("sim.max_time", "1e9"),
    # item 8: tracebacks
    ("swarm.n_duavs", "1e308"), ("swarm.wobble_frequency", "1e308"),
    ("sim.max_time", "1e308"), ("channel.range", BIG), ("swarm.n_duavs", BIG),
    ("swarm.eps_d", "[" * 3000 + "]" * 3000),
    # item 9: NaN positions
    ("zone.size", "inf"), ("zone.size", "1e308"),
]


def one_line(capsys) -> str:
    cap = capsys.readouterr()
    lines = cap.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("duavnet: error: "), cap.err
    assert "Traceback" not in cap.err
    return lines[0]


@pytest.mark.parametrize(("key", "text"), ISSUE_VALUES, ids=[f"{k}={t[:12]}" for k, t in
                                                             ISSUE_VALUES])
def test_values_of_the_issue_are_refused(capsys, key, text):
    assert main(["run", "--set", f"{key}={text}"]) == 2
    assert one_line(capsys).startswith(f"duavnet: error: {key}: got ")


def test_jam_radius_and_huge_fault_fields(capsys):
    jam = 'faults=[{kind="jam", at=0, center=[250, 250, 250], radius=1e200}]'
    assert main(["run", "--set", jam]) == 2
    assert "faults[0].radius: got 1e+200, expected a value in [1e-09, 1e+07]" in one_line(capsys)
    assert main(["run", "--set", f'faults=[{{kind="kill", at={BIG}, node=1}}]']) == 2
    assert "expected an integer of magnitude at most 2**63 - 1" in one_line(capsys)


def test_the_wobble_table_is_bounded_with_the_swarm(capsys):
    """max_time and n_duavs are each within bounds, together the noise table is not."""
    assert main(["run", "--set", "swarm.n_duavs=10000", "--set", "sim.max_time=1e7"]) == 2
    line = one_line(capsys)
    assert "sim.max_time: got 10000000.0, expected at most " in line and "MiB" in line
    # the largest allowed value is accepted: 8 * 3 * (n + 1) * (t f + 4) <= 512 MiB
    most = float(line.split("expected at most ")[1].split()[0])
    cfg = build_config({}, [("swarm.n_duavs", 10000), ("sim.max_time", most * 0.999)])
    assert 24 * 10001 * (cfg.sim.max_time * 0.005 + 4) <= 2**29


def test_bounds_accept_their_ends_and_the_shipped_values():
    for key, (lo, hi) in BOUNDS.items():
        if key in ("sim.max_time", "sim.dt", "zone.size"):
            continue  # tied to other keys: below
        for v in (lo, hi):
            if key.endswith(("goal", "start", "guard_point")):
                continue
            cfg = build_config({}, [(key, v)])
            assert cfg.get(key) == v
    build_config({}, [("zone.size", 1e7), ("sim.max_time", 1e7), ("sim.dt", 1e-3)])
    build_config({}, [("zone.size", 1.0), ("sim.max_time", 1e-3), ("sim.dt", 1e-3)])
    from duavnet.study import load_study, shipped_studies

    for name in shipped_studies():
        load_study(name)  # every shipped point within the bounds


def test_a_deeply_nested_config_file_and_huge_integer(tmp_path, capsys):
    f = tmp_path / "deep.toml"
    f.write_text("[swarm]\nn_duavs = " + "[" * 3000 + "]" * 3000 + "\n")
    assert main(["run", "--config", str(f)]) == 2
    assert "--config: got " in one_line(capsys)
    f.write_text("[swarm]\nn_duavs = " + "9" * 5000 + "\n")
    assert main(["run", "--config", str(f)]) == 2
    assert "a number too large" in one_line(capsys)
    f.write_text("[swarm]\nn_duavs = [[[[[1]]]]]\n")
    assert main(["run", "--config", str(f)]) == 2
    assert "swarm.n_duavs: got a value nested deeper" in one_line(capsys)


def _cli(*args: str) -> subprocess.CompletedProcess:
    """The command in a subprocess with a generous timeout (a FIFO blocked the old code)."""
    return subprocess.run([sys.executable, "-m", "duavnet.cli", *args], capture_output=True,
                          text=True, timeout=120)


@pytest.mark.skipif(not hasattr(os, "mkfifo") or not Path("/dev/zero").exists(),
                    reason="needs POSIX FIFOs and /dev/zero")
def test_config_and_deployment_files_must_be_regular_and_small(tmp_path):
    fifo = tmp_path / "fifo.toml"
    os.mkfifo(fifo)
    big = tmp_path / "big.toml"
    big.write_text("# padding\n" * 120_000)  # 1.2 MB, more than 1 MiB
    cases = [
        (["run", "--config", str(fifo)], "not a regular file"),
        (["run", "--config", "/dev/zero"], "not a regular file"),
        (["run", "--config", str(big)], "larger than 1024 KiB"),
        (["run", "--set", "swarm.deployment=file", "--set",
          f"swarm.deployment_file={fifo}"], "not a regular file"),
        (["run", "--set", "swarm.deployment=file", "--set",
          "swarm.deployment_file=/dev/zero"], "not a regular file"),
    ]
    for argv, needle in cases:
        p = _cli(*argv)
        lines = p.stderr.strip().splitlines()
        assert p.returncode == 2 and len(lines) == 1 and needle in lines[0], (argv, p.stderr)


STUDY = """
[study]
name = "b"
runs = {runs}
max_time = {max_time}
[[sweeps]]
name = "n"
key = "swarm.n_duavs"
values = [{value}]
"""


@pytest.mark.parametrize(("runs", "max_time", "value", "needle"), [
    (1, 20, BIG, "swarm.n_duavs: got 9999"),
    (1, BIG, 4, "[study] max_time: got 9999"),
    (1, 20, "1e308", "swarm.n_duavs: got 1e+308"),
    (10**400, 20, 4, "[study] runs: got 9999"),
], ids=["sweep-value-400-digits", "max_time-400-digits", "sweep-value-1e308",
        "runs-400-digits"])
def test_study_values_are_bounded(tmp_path, capsys, runs, max_time, value, needle):
    f = tmp_path / "b.toml"
    f.write_text(STUDY.format(runs=runs if runs != 10**400 else BIG, max_time=max_time,
                              value=value))
    assert main(["study", str(f), "--dry-run"]) == 2
    assert needle in one_line(capsys)


def test_a_huge_runs_option_is_refused_before_any_plan(tmp_path, capsys):
    """``--runs 100000000`` built the whole plan (10^8 tasks) before running anything."""
    f = tmp_path / "b.toml"
    f.write_text(STUDY.format(runs=1, max_time=20, value=4))
    assert main(["study", str(f), "--runs", "100000000", "--out", str(tmp_path / "o")]) == 2
    assert ("--runs: got 100000000, expected an integer in [1, 1000000]"
            in one_line(capsys))
    assert not (tmp_path / "o").exists()
    assert main(["study", str(f), "--runs", "600000", "--dry-run"]) == 2  # 2 points
    assert "expected a plan of at most 1000000 runs (2 points x 600000 runs" in one_line(capsys)
