"""A trace and its events file: names, a shared run identity, no replaced foreign events."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from duavnet.cli import main
from duavnet.config import load_config
from duavnet.errors import ConfigError, TraceError
from duavnet.replay import load_trace, write_replay
from duavnet.simulation import Simulation, run
from duavnet.snapshot import write_snapshot
from duavnet.trace import check_trace_out, events_path

SMALL = ["sim.max_time=10", "swarm.n_duavs=4"]


def _run(path: Path, seed: int = 1, extra: tuple[str, ...] = ()) -> Path:
    run(load_config(overrides=[*SMALL, *extra], seed=seed), trace=path)
    return path


def _meta(path: Path) -> dict:
    return json.loads(pq.read_schema(path).metadata[b"duavnet"])


def _tree(d: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(d.iterdir()) if p.is_file()}


def _cli_error(argv: list[str], capsys) -> str:
    rc = main(argv)
    err = capsys.readouterr().err
    assert rc == 2, err
    assert err.startswith("duavnet: error: --trace: got ") and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1
    return err


# ---------------------------------------------------------------- the --trace name

@pytest.mark.parametrize(("name", "needle"), [
    ("out.txt", "the file name must end with .parquet"),
    ("out", "the file name must end with .parquet"),
    (".parquet", "the file name must end with .parquet"),
    ("keep.events.parquet", "is the events file of the trace 'keep.parquet'"),
    ("keep.EVENTS.Parquet", "is the events file of the trace 'keep.parquet'"),
])
def test_trace_name_must_be_parquet_and_not_an_events_name(tmp_path, name, needle):
    with pytest.raises(ConfigError) as e:
        check_trace_out(tmp_path / name)
    msg = str(e.value)
    assert msg.startswith(f"--trace: got {str(tmp_path / name)!r}")
    assert "expected a writable .parquet file path" in msg and needle in msg


def test_upper_case_suffix_is_a_parquet_name(tmp_path):
    assert check_trace_out(tmp_path / "OUT.Parquet") == tmp_path / "OUT.Parquet"


def test_reported_repro_no_events_file_is_replaced(tmp_path, capsys):
    """`--trace keep.events.parquet` and `--trace keep.txt` fail before the run, change nothing."""
    keep = tmp_path / "keep.parquet"
    assert main(["run", "--seed", "1", *sum((["--set", o] for o in SMALL), []),
                 "--trace", str(keep)]) == 0
    capsys.readouterr()
    before = _tree(tmp_path)
    for bad in ("keep.events.parquet", "keep.txt"):
        err = _cli_error(["run", "--set", "sim.max_time=5", "--trace", str(tmp_path / bad)],
                         capsys)
        assert bad in err
        assert "duavnet run" not in capsys.readouterr().out  # the run did not start
    assert _tree(tmp_path) == before
    data = load_trace(keep)
    assert data.events is not None and data.seed == 1


# ---------------------------------------------------------------- the identity of a pair

def test_both_files_carry_one_run_identity(tmp_path):
    out = _run(tmp_path / "a.parquet", seed=3)
    t, e = _meta(out), _meta(events_path(out))
    assert t["seed"] == e["seed"] == 3
    assert t["config_hash"] == e["config_hash"]
    assert t["trace"] == e["trace"] == "a.parquet"
    assert len(t["write_id"]) == 32 and t["write_id"] == e["write_id"]


def test_rerunning_the_same_path_replaces_both(tmp_path):
    out = _run(tmp_path / "a.parquet", seed=3)
    first = _meta(out)["write_id"]
    _run(out, seed=4, extra=("sim.max_time=12",))
    t, e = _meta(out), _meta(events_path(out))
    assert t["write_id"] == e["write_id"] != first
    assert t["seed"] == e["seed"] == 4
    data = load_trace(out)
    assert data.ticks[-1] == 12.0 and data.events is not None


@pytest.mark.parametrize("same_run", [False, True])
def test_replay_and_snapshot_refuse_another_runs_events(tmp_path, same_run):
    """Another run's events beside a trace are an error, even a run of the same seed and config."""
    a = _run(tmp_path / "a.parquet", seed=1)
    b = _run(tmp_path / "b.parquet", seed=1 if same_run else 2)
    shutil.copy(events_path(b), events_path(a))
    needle = r"events file '.*a\.events\.parquet' does not belong to the trace '.*a\.parquet'"
    with pytest.raises(TraceError, match=needle) as e:
        write_replay(a, tmp_path / "a.html")
    assert "write_id" in str(e.value)
    assert ("seed 1 vs 2" in str(e.value)) is not same_run
    with pytest.raises(TraceError, match=needle):
        write_snapshot(a, "5", tmp_path / "a.png")
    assert not (tmp_path / "a.html").exists() and not (tmp_path / "a.png").exists()
    # the copy names b.parquet, whose own events are elsewhere: re-running a replaces it
    _run(a, seed=1)
    assert write_replay(a, tmp_path / "a.html").exists()


def test_events_without_metadata_beside_a_new_trace_are_refused(tmp_path):
    a = _run(tmp_path / "a.parquet")
    ev = events_path(a)
    pq.write_table(pq.read_table(ev).replace_schema_metadata({}), ev)
    with pytest.raises(TraceError, match="has no 'duavnet' metadata"):
        load_trace(a)


def _legacy(path: Path, **changes) -> None:
    """Rewrite a file's metadata as duavnet wrote it before run identities (no write_id, trace)."""
    table = pq.read_table(path)
    meta = json.loads(table.schema.metadata[b"duavnet"])
    meta.pop("write_id", None)
    meta.pop("trace", None)
    meta.update(changes)
    pq.write_table(table.replace_schema_metadata({"duavnet": json.dumps(meta)}), path)


def test_older_pairs_are_read_and_replaced_when_they_match(tmp_path):
    a = _run(tmp_path / "a.parquet")
    _legacy(a)
    _legacy(events_path(a))
    assert load_trace(a).events is not None
    check_trace_out(a)  # the pair of a: may be replaced
    _legacy(events_path(a), seed=99)
    with pytest.raises(TraceError, match="seed 1 vs 99"):
        load_trace(a)
    with pytest.raises(ConfigError, match="is not the events file of"):
        check_trace_out(a)


def test_older_events_file_without_its_trace_is_not_replaced(tmp_path):
    a = _run(tmp_path / "a.parquet")
    _legacy(events_path(a))
    a.unlink()
    with pytest.raises(ConfigError, match="may hold the events of another trace"):
        check_trace_out(a)


def test_events_of_a_case_variant_trace_are_not_replaced(tmp_path):
    a = _run(tmp_path / "keep.parquet")
    upper = tmp_path / "keep.PARQUET"
    if upper.exists():  # a case-insensitive disk: it is the same file, re-running is fine
        assert check_trace_out(upper) == upper
        return
    before = _tree(tmp_path)
    with pytest.raises(ConfigError, match=r"holds the events of the trace '.*keep\.parquet'"):
        _run(upper)
    assert _tree(tmp_path) == before
    assert load_trace(a).events is not None


def test_a_failed_write_replaces_neither_file(tmp_path, monkeypatch):
    a = _run(tmp_path / "a.parquet")
    before = _tree(tmp_path)
    sim = Simulation(load_config(overrides=SMALL, seed=2), trace=True)
    rec = sim.run()
    import duavnet.trace as trace_mod

    real = trace_mod.pq.write_table
    calls = []

    def flaky(table, where):
        calls.append(where)
        if len(calls) == 2:  # the events are written, the trace fails
            raise OSError(28, "No space left on device")
        real(table, where)

    monkeypatch.setattr(trace_mod.pq, "write_table", flaky)
    with pytest.raises(ConfigError, match="No space left on device"):
        sim.write_trace(a, rec)
    assert _tree(tmp_path) == before  # no file replaced, no temporary file left


# ---------------------------------------------------------------- the last frame

def test_write_records_the_end_if_the_last_step_was_not_sampled(tmp_path):
    """A recorder whose last sample() call was skipped still ends with that moment."""
    sim = Simulation(load_config(overrides=["sim.trace_every=5", *SMALL], seed=1), trace=True)
    sim.tracer.sample(0.0)
    sim.tracer.sample(1.0)  # skipped: not on the grid, and not the last step of a 10-tick run
    out = sim.write_trace(tmp_path / "t.parquet", {})
    assert sorted(set(pq.read_table(out).column("t").to_pylist())) == [0.0, 1.0]


def test_trace_name_problem_names_what_a_trace_file_name_must_be():
    from duavnet.trace import trace_name_problem

    assert trace_name_problem("run.parquet") == trace_name_problem("RUN.PARQUET") == ""
    must = "the file name must end with .parquet, e.g. out.parquet"
    assert trace_name_problem("run.txt") == trace_name_problem(".parquet") == must
    assert trace_name_problem("Run.Events.Parquet") == (
        "a name ending with .events.parquet is the events file of the trace 'Run.parquet'; "
        "choose another name")


# ---------------------------------------------------------------- one reader
def test_rows_and_frames_are_read_by_one_reader(tmp_path):
    """read_trace (rows) and load_trace (frames) recognise a trace alike: the same rows,
    the same metadata, and the same refusal of what is not a duavnet trace."""
    import pyarrow as pa

    from duavnet.trace_data import read_trace

    good = _run(tmp_path / "t.parquet")
    rows, meta = read_trace(good)
    frames = load_trace(good)
    assert meta == frames.meta == _meta(good)
    assert sorted(rows["t"].unique()) == list(frames.ticks)
    assert len(rows) == pq.read_metadata(good).num_rows
    foreign = tmp_path / "foreign.parquet"
    pq.write_table(pa.table({"a": [1, 2]}), foreign)
    newer = tmp_path / "newer.parquet"
    table = pq.read_table(good)
    pq.write_table(table.replace_schema_metadata(
        {"duavnet": json.dumps({**meta, "version": 2})}), newer)
    (tmp_path / "text.parquet").write_text("hello")
    for bad, needle in ((tmp_path / "none.parquet", "does not exist"),
                        (tmp_path / "text.parquet", "is not a Parquet file"),
                        (foreign, "not a duavnet trace"),
                        (newer, "trace version 2 is not supported")):
        with pytest.raises(TraceError) as rows_error:
            read_trace(bad)
        with pytest.raises(TraceError) as frames_error:
            load_trace(bad)
        assert needle in str(rows_error.value)
        assert str(rows_error.value) == str(frames_error.value)
