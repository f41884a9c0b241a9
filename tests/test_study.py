"""Study runner: seeds, worker-count independence, failures, interrupt + resume, Dask, CLI."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
from conftest import study_toml

from duavnet.cli import main
from duavnet.config import build_config
from duavnet.errors import StudyError
from duavnet.simulation import run
from duavnet.study import (
    RUNS_DIR,
    load_results,
    load_study,
    parse_study,
    read_manifest,
    run_seed,
    run_study,
    shipped_studies,
    stored_runs,
)

BROKEN_POINT = """
[[sweeps]]
name = "broken"
[[sweeps.points]]
x = 1
label = "missing deployment file"
set = { swarm = { deployment = "file", deployment_file = "/nonexistent/duavnet.csv" } }
"""


def tiny_file(tmp_path: Path, runs: int = 2, max_time: int = 40, broken: bool = False,
              name: str = "tiny.toml") -> Path:
    f = tmp_path / name
    f.write_text(study_toml(seed=11, runs=runs, max_time=max_time,
                            fields=["success", "mission_time"], loss_sweep=True,
                            loss_label="Bernoulli loss") + (BROKEN_POINT if broken else ""))
    return f


def table(out: Path) -> pd.DataFrame:
    return load_results(out).drop(columns=["wall_time_s"])


# ----------------------------------------------------------------------------- definition
def test_run_seed_is_pure_and_distinct():
    a = run_seed(1, "0123456789abcdef", 0)
    assert a == run_seed(1, "0123456789abcdef", 0)
    seeds = {run_seed(s, p, r) for s in (1, 2) for p in ("0123456789abcdef", "fedcba9876543210")
             for r in range(50)}
    assert len(seeds) == 200
    assert all(0 <= s < 2**63 for s in seeds)


def test_plan_shares_the_default_point_and_validates(tmp_path):
    st = load_study(str(tiny_file(tmp_path, runs=3)))
    # base, range=60, (range=100 is the base), loss 0.3 (baseline_x reuses the base)
    assert len(st.points) == 3
    assert st.sweeps[0].point_ids[1] == st.base_point
    assert st.sweeps[1].point_ids[0] == st.base_point
    assert st.sweeps[1].xs == (0.0, 0.3)
    assert len(list(st.tasks())) == 9
    # every point id is its configuration's hash
    for p in st.points:
        assert st.config(p).config_hash() == p.id
        assert st.config(p).sim.max_time == 40.0


def test_base_runs_add_runs_to_the_default_point_only(tmp_path):
    st = load_study(str(tiny_file(tmp_path, runs=2)), base_runs=5)
    tasks = list(st.tasks())
    assert len(tasks) == st.total_runs == 2 * 2 + 5
    base = sorted(t.run_index for t in tasks if t.point == st.base_point)
    assert base == [0, 1, 2, 3, 4]
    assert all(t.run_index < 2 for t in tasks if t.point != st.base_point)
    # the first runs of the base point keep their seeds
    plain = {(t.point, t.run_index): t.seed for t in load_study(str(tiny_file(tmp_path, runs=2)))
             .tasks()}
    assert all(plain[(t.point, t.run_index)] == t.seed for t in tasks if t.run_index < 2)
    assert load_study(str(tiny_file(tmp_path, runs=6)), base_runs=5).total_runs == 3 * 6


@pytest.mark.parametrize("text, needle", [
    ('[study]\nrnus = 3\n', "did you mean 'runs'"),
    ('[[sweeps]]\nkey = "channel.rnage"\nvalues = [1]\n', "did you mean 'channel.range'"),
    ('[[sweeps]]\nkey = "swarm.n_duavs"\nvalues = [0]\n', "swarm.n_duavs"),
    ('[[sweeps]]\nname = "a"\nvalues = [1]\n', "needs a 'key'"),
    ('[[sweeps]]\nname = "a"\nkey = "swarm.n_duavs"\n', "either key + values or points"),
    ('[study]\nkind = "papr"\n', "did you mean 'paper'"),
    ('[study]\nruns = 0\n', "integer >= 1"),
    ('[sweep]\n', "did you mean 'sweeps'"),
    ('[[sweeps]]\nname = "a"\nkey = "swarm.n_duavs"\nvalues = [5]\n'
     '[[sweeps]]\nname = "b"\nkey = "swarm.n_duavs"\nvalues = [5]\ncompare = "aa"\n',
     "did you mean 'a'"),
    ('[[sweeps]]\nname = "a"\nkey = "swarm.n_duavs"\nvalues = [5]\ncompare = "a"\n',
     "expected the name of another sweep"),
    ('[[sweeps]]\nname = "a"\nkey = "swarm.n_duavs"\nvalues = [5]\n'
     '[[sweeps]]\nname = "b"\nkey = "swarm.n_duavs"\nvalues = [6]\ncompare = "a"\n',
     "has none of this sweep's x values"),
    ('[[sweeps]]\nname = "a"\nkey = "swarm.n_duavs"\nvalues = [5]\ncompare = "b"\n',
     "the study has no other sweep"),
    ('[[sweeps]]\nname = "a"\nkey = "swarm.n_duavs"\nvalues = [5]\n'
     '[[sweeps]]\nname = "b"\nkey = "swarm.n_duavs"\nvalues = [5]\ncompare = 1\n',
     "compare: got 1, expected the name of another sweep (a string)"),
    ('[[sweeps]]\nname = "a"\nkey = "swarm.eps_d"\nunit = "u"\nvalues = [40]\n'
     '[[sweeps]]\nname = "b"\nkey = "swarm.eps_d"\nvalues = [40]\ncompare = "a"\n',
     "is in unit 'u', this sweep in ''"),
    ('[[sweeps]]\nname = "a"\nkey = "swarm.n_duavs"\nvalues = [5]\n'
     '[[sweeps]]\nname = "b"\nkey = "swarm.n_branches"\nvalues = [5]\ncompare = "a"\n',
     "expected sweeps of one key"),
])
def test_bad_definitions_are_one_line_errors(tmp_path, capsys, text, needle):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(StudyError) as e:
        load_study(str(f))
    assert needle in str(e.value)
    assert main(["study", str(f), "--dry-run"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("duavnet: error: ") and needle in err
    assert len(err.strip().splitlines()) == 1


def test_unknown_study_name_suggests(capsys):
    assert main(["study", "papr"]) == 2
    err = capsys.readouterr().err
    assert "did you mean 'paper'" in err and len(err.strip().splitlines()) == 1


def test_missing_study_file_and_bad_toml(tmp_path, capsys):
    assert main(["study", str(tmp_path / "nope.toml")]) == 2
    assert "not found" in capsys.readouterr().err
    f = tmp_path / "x.toml"
    f.write_text("[study\n")
    assert main(["study", str(f)]) == 2
    assert "not valid TOML" in capsys.readouterr().err
    f.write_bytes(b"[study]\nname = '\xff'\n")
    assert main(["study", str(f)]) == 2
    assert "not UTF-8" in capsys.readouterr().err


def test_shipped_definitions():
    names = shipped_studies()
    assert {"paper", "resilience", "ablation"} <= set(names)
    paper = load_study("paper")
    assert paper.runs == 100 and paper.kind == "paper" and paper.max_time
    keys = [s.key for s in paper.sweeps]
    assert keys == ["swarm.n_duavs", "channel.range", "swarm.wobble_radius", "swarm.eps_d",
                    "muav.eps_m", "swarm.n_branches"]
    assert all(s.paper.get("claim") and s.paper.get("checks") for s in paper.sweeps)
    # the default point is in every sweep, once in the plan
    assert all(paper.base_point in s.point_ids for s in paper.sweeps)
    assert load_study("paper", runs=10).runs == 10
    res = load_study("resilience")
    assert res.kind == "resilience" and res.max_time
    assert {s.name for s in res.sweeps} >= {"bernoulli", "gilbert_elliott", "kill_members", "jam"}
    # every sweep starts at the loss-free baseline, but the neighbour-timeout sweep, whose
    # points all have Bernoulli loss 0.2 (the link-break trade-off)
    timeout = [s for s in res.sweeps if s.name == "neighbor_timeout"]
    assert len(timeout) == 1 and res.base_point not in timeout[0].point_ids
    assert all(s.point_ids[0] == res.base_point and s.verdict
               for s in res.sweeps if s.name != "neighbor_timeout")
    kills = res.config(res.point(res.sweeps[2].point_ids[-1])).faults
    assert kills and all(f.kind == "kill" for f in kills)


def test_shipped_ablation():
    from duavnet.protocols import PROTOCOLS

    assert "khopca" in PROTOCOLS
    st = load_study("ablation")
    # the revision's sweeps, then each switch of the approach turned off alone
    assert [s.name for s in st.sweeps] == ["model", "no_network", "protocol", "rebalance",
                                           "prediction", "clusterless_chase"]
    assert [len(s.point_ids) for s in st.sweeps] == [3, 4, 2, 2, 2, 2]
    # every sweep starts at the shared default point
    assert all(s.point_ids[0] == st.base_point for s in st.sweeps)


# ----------------------------------------------------------------------------- running
def test_one_vs_two_workers_same_records(tmp_path):
    st = load_study(str(tiny_file(tmp_path)))
    run_study(st, tmp_path / "w1", workers=1)
    run_study(st, tmp_path / "w2", workers=2)
    a, b = table(tmp_path / "w1"), table(tmp_path / "w2")
    assert len(a) == len(st.points) * st.runs
    pd.testing.assert_frame_equal(a, b)
    # each row is exactly the record of an independent direct run with the derived seed
    row = a.iloc[-1]
    p = st.point(row["point"])
    rec = run(build_config(st.base, [*st.base_pairs(), *p.overrides,
                                     ("sim.seed", run_seed(st.seed, p.id, int(row["run_index"])))]))
    for k, v in rec.items():
        if k != "wall_time_s":
            assert row[k] == v or (pd.isna(row[k]) and pd.isna(v)), k
    assert (tmp_path / "w1" / "results.parquet").exists()


def test_failing_run_is_recorded_and_study_continues(tmp_path, capsys):
    st = load_study(str(tiny_file(tmp_path, broken=True)))
    out = run_study(st, tmp_path / "o", workers=1, progress=sys.stderr)
    df = load_results(tmp_path / "o")
    bad = df[df["point_label"] == "missing deployment file"]
    assert len(bad) == st.runs and out.errors == st.runs
    assert (bad["status"] == "error").all()
    assert bad["error"].str.contains("deployment_file").all()
    assert not bad["success"].any()
    good = df[df["point_label"] != "missing deployment file"]
    assert (good["status"] == "ok").all() and len(good) == 3 * st.runs
    err = capsys.readouterr().err
    assert f"{len(df)}/{len(df)} runs, {st.runs} errors" in err and "left" in err


class Stop(Exception):
    pass


def test_interrupt_then_resume_equals_uninterrupted(tmp_path):
    st = load_study(str(tiny_file(tmp_path, runs=3)))
    ref = tmp_path / "ref"
    run_study(st, ref, workers=1)
    out = tmp_path / "cut"
    seen = []

    def stop_after_4(row):
        seen.append(row)
        if len(seen) == 4:
            raise Stop

    with pytest.raises(Stop):
        run_study(st, out, workers=2, on_result=stop_after_4)
    assert len(stored_runs(out)) == 4
    with pytest.raises(StudyError, match="--resume"):
        run_study(st, out, workers=1)
    res = run_study(st, out, workers=2, resume=True)
    assert res.skipped == 4 and res.ran == len(st.points) * st.runs - 4
    pd.testing.assert_frame_equal(table(out), table(ref))
    m = read_manifest(out)
    assert len(m["sessions"]) == 2 and m["sessions"][1]["complete"]


@pytest.mark.slow
def test_killed_process_loses_only_runs_in_flight(tmp_path):
    f = tiny_file(tmp_path, runs=8, max_time=60)
    st = load_study(str(f))
    ref = tmp_path / "ref"
    run_study(st, ref, workers=1)
    out = tmp_path / "killed"
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen([sys.executable, "-m", "duavnet.cli", "study", str(f), "--workers",
                             "1", "--out", str(out), "--quiet"], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while len(stored_runs(out)) < 5 and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.01)
        os.killpg(proc.pid, signal.SIGKILL)
    finally:
        proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL, "the study finished before it could be killed"
    kept = stored_runs(out)
    assert 5 <= len(kept) < len(st.points) * st.runs
    # every stored file is complete and readable
    assert len(load_results(out)) == len(kept)
    assert main(["study", str(f), "--workers", "2", "--out", str(out), "--resume",
                 "--quiet"]) == 0
    assert not list((out / RUNS_DIR).glob(".tmp-*"))
    pd.testing.assert_frame_equal(table(out), table(ref))


def test_retry_failed_and_more_runs_on_resume(tmp_path):
    st = load_study(str(tiny_file(tmp_path, runs=1, broken=True)))
    out = tmp_path / "o"
    run_study(st, out, workers=1)
    r = run_study(st, out, workers=1, resume=True)
    assert r.ran == 0
    r = run_study(st, out, workers=1, resume=True, retry_failed=True)
    assert r.ran == 1 and r.errors == 1
    more = load_study(str(tiny_file(tmp_path, runs=2, broken=True)))
    r = run_study(more, out, workers=1, resume=True)
    assert r.ran == len(more.points) and r.skipped == len(more.points)
    df = load_results(out)
    assert sorted(df.groupby("point").size().unique()) == [2]


def test_resume_after_a_configuration_schema_change_says_so(tmp_path):
    """Runs stored by a duavnet with other configuration keys have other point ids (hashes
    over every key); the refusal names the keys instead of blaming the study definition."""
    st = load_study(str(tiny_file(tmp_path, runs=1)))
    out = tmp_path / "o"
    run_study(st, out, workers=1)
    t2 = tiny_file(tmp_path, runs=1, name="t2.toml")
    t2.write_text(t2.read_text().replace("n_duavs = 4", "n_duavs = 5"))
    changed = load_study(str(t2))
    with pytest.raises(StudyError, match="the study definition changed since they ran"):
        run_study(changed, out, workers=1, resume=True)
    man = json.loads((out / "manifest.json").read_text())
    del man["study"]["base_config"]["monitor"]["sense_range"]  # as an older duavnet wrote it
    man["study"]["base_config"]["swarm"]["retired_key"] = 1
    man["git_commit"] = "abc1234"
    (out / "manifest.json").write_text(json.dumps(man))
    with pytest.raises(StudyError, match=r"ran with abc1234, whose configuration keys differ "
                                         r"from this duavnet's \(new monitor.sense_range, "
                                         r"no swarm.retired_key\)"):
        run_study(changed, out, workers=1, resume=True)


def test_other_study_in_out_dir_is_refused(tmp_path):
    st = load_study(str(tiny_file(tmp_path)))
    run_study(st, tmp_path / "o", workers=1)
    other = parse_study({"study": {"name": "other", "runs": 1, "max_time": 20}}, "other.toml")
    with pytest.raises(StudyError, match="holds results of study 'tiny'"):
        run_study(other, tmp_path / "o", resume=True)


def test_cli_study_end_to_end(tmp_path, capsys):
    f = tiny_file(tmp_path, runs=1)
    assert main(["study", str(f), "--workers", "1", "--out", str(tmp_path / "c")]) == 0
    cap = capsys.readouterr()
    assert "3 runs" in cap.out and "duavnet report" in cap.out
    m = json.loads((tmp_path / "c" / "manifest.json").read_text())
    assert m["study"]["name"] == "tiny" and m["sessions"][0]["runs_done"] == 3
    assert main(["study", "--list"]) == 0
    assert "paper" in capsys.readouterr().out


def test_scheduler_without_server_is_a_clear_error(tmp_path, capsys):
    pytest.importorskip("dask.distributed", reason="dask.distributed not installed")
    f = tiny_file(tmp_path, runs=1)
    rc = main(["study", str(f), "--scheduler", "tcp://127.0.0.1:9", "--out",
               str(tmp_path / "d"), "--quiet"])
    assert rc == 2
    last = capsys.readouterr().err.strip().splitlines()[-1]
    assert last.startswith("duavnet: error: ") and "Dask scheduler" in last


@pytest.mark.slow
def test_dask_local_cluster_gives_the_same_records(tmp_path):
    distributed = pytest.importorskip(
        "dask.distributed", reason="dask.distributed not installed (extra duavnet[distributed])")
    st = load_study(str(tiny_file(tmp_path)))
    run_study(st, tmp_path / "local", workers=1)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        res = run_study(st, tmp_path / "dask", scheduler=cluster.scheduler_address)
    assert res.ran == len(st.points) * st.runs
    pd.testing.assert_frame_equal(table(tmp_path / "dask"), table(tmp_path / "local"))


def test_shipped_sensing():
    st = load_study("sensing")
    assert st.kind == "resilience"
    assert [s.name for s in st.sweeps] == ["bernoulli", "sense_range", "sense_range_alone",
                                           "guard"]
    # a verdict only where the first point is the base point (with its network)
    assert [s.verdict for s in st.sweeps] == [True, True, False, False]
    assert [s.compare for s in st.sweeps] == ["", "", "sense_range", "sense_range"]
    assert all(s.point_ids[0] == st.base_point for s in st.sweeps[:2])
    cfgs = {pid: st.config(st.point(pid)) for s in st.sweeps for pid in s.point_ids}
    assert all(c.monitor.source == "sensed" for c in cfgs.values())
    alone = [cfgs[pid] for pid in st.sweeps[2].point_ids]
    assert all(c.channel.loss == "bernoulli" and c.channel.loss_p == 1.0 for c in alone)
    assert sorted(c.monitor.sense_range for c in alone) == [50.0, 100.0, 200.0, 400.0]
    guard = [cfgs[pid] for pid in st.sweeps[3].point_ids]
    assert all(c.mission.search == "guard" and c.channel.loss == "none" for c in guard)
    assert sorted(c.monitor.sense_range for c in guard) == [50.0, 100.0, 200.0, 400.0]
    assert all(c.mission.search == "hover" for s in st.sweeps[:3] for pid in s.point_ids
               for c in [cfgs[pid]])
    # the no-network point of the loss sweep is the 200 u point of the last sweep, run once
    assert st.sweeps[0].point_ids[-1] == st.sweeps[2].point_ids[2]


def test_point_labels_name_the_sweep_when_it_sets_more_than_its_key():
    st = load_study("sensing")
    labels = {st.point(pid).label for s in st.sweeps for pid in s.point_ids}
    assert "sense_range: monitor.sense_range=50" not in labels  # no settings of its own
    assert "monitor.sense_range=50" in labels
    assert "sense_range_alone: monitor.sense_range=50" in labels
    assert "bernoulli: channel.loss_p=0.2" in labels
