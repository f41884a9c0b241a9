"""Study definitions are checked when they load, before any run: trend checks, record field
names (derived from the record a run builds), sim.seed, and the plan text of --dry-run."""

from __future__ import annotations

from pathlib import Path

import pytest

from duavnet.cli import main
from duavnet.config import build_config
from duavnet.errors import StudyError
from duavnet.simulation import run
from duavnet.study import load_study, parse_study, record_fields

HEAD = '[study]\nname = "d"\nruns = 1\nmax_time = 10\n[base.swarm]\nn_duavs = 4\n'
SWEEP = '[[sweeps]]\nname = "n"\nkey = "swarm.n_duavs"\nvalues = [3, 5]\n'


def checks(*items: str) -> str:
    return HEAD + SWEEP + "[sweeps.paper]\nchecks = [" + ", ".join(items) + "]\n"


def write(tmp_path: Path, text: str) -> Path:
    f = tmp_path / "d.toml"
    f.write_text(text)
    return f


@pytest.mark.parametrize("text, needles", [
    # the audit's misspellings: caught at load time, with key, value, expectation and hint
    (checks('{ metric = "mission_time", expect = "increasin" }'),
     ["checks[0] expect: got 'increasin', expected one of ['increasing'",
      "did you mean 'increasing'?"]),
    (checks('{ metric = "misson_time", expect = "increasing" }'),
     ["checks[0] metric: got 'misson_time', expected the name of a run record field",
      "did you mean 'mission_time'?"]),
    (HEAD.replace("max_time = 10\n", 'max_time = 10\nfields = ["succes"]\n') + SWEEP,
     ["[study] fields: got 'succes', expected the name of a run record field",
      "did you mean 'success'?"]),
    # per-kind fields of a registered kind, misspelt, and derived per-dUAV names
    (checks('{ metric = "sent_BEACN", expect = "flat" }'), ["did you mean 'sent_BEACON'?"]),
    (checks('{ metric = "mesages_per_duav", expect = "flat" }'),
     ["did you mean 'messages_per_duav'?"]),
    # the rest of a check
    (checks('{ metric = "success", expect = "fails_above" }'),
     ["checks[0] at: missing", "'fails_above' needs it"]),
    (checks('{ metric = "mission_time", expect = "fails_above", at = 4 }'),
     ["checks[0] metric: got 'mission_time', expected 'success'"]),
    (checks('{ metric = "mission_time", expect = "flat", at = 4 }'),
     ["checks[0] at: got 4, expected no 'at' with expect = 'flat'"]),
    (checks('{ metric = "mission_time", expect = "flat", from = "x" }'),
     ["checks[0] from: got 'x', expected a number"]),
    (checks('{ metric = "mission_time", expcet = "flat" }'),
     ["checks[0] expcet: unknown key, got 'flat'", "did you mean 'expect'?"]),
    (checks('{ expect = "flat" }'), ["checks[0] metric: got None, expected the name"]),
    (HEAD + SWEEP + '[sweeps.paper]\nclaims = "x"\n', ["did you mean 'claim'?"]),
    (HEAD + '[[sweeps]]\nname = "p"\nkey = "protocol.name"\nvalues = ["balanced", "khopca"]\n'
     'paper = { checks = [{ metric = "success", expect = "fails_above", at = 1 }] }\n',
     ["checks[0] at: got 1, but the sweep's x values ['balanced', 'khopca'] are not all numbers"]),
    # sim.seed is set per run by the study: sweeping or setting it means nothing
    (HEAD + '[[sweeps]]\nkey = "sim.seed"\nvalues = [1, 2]\n',
     ["key: got 'sim.seed', expected another configuration key", "[study] seed"]),
    (HEAD + '[[sweeps]]\nname = "s"\nkey = "swarm.n_duavs"\nvalues = [3]\n'
     'set = { "sim.seed" = 5 }\n', ["got key 'sim.seed'", "[study] seed"]),
    (HEAD + '[[sweeps]]\nname = "s"\n[[sweeps.points]]\nset = { sim = { seed = 3 } }\n',
     ["point 0: got key 'sim.seed'"]),
    (HEAD + "[base.sim]\nseed = 4\n", ["[base] sim.seed: got 4, expected no sim.seed"]),
])
def test_definition_errors_at_load_time(tmp_path, capsys, text, needles):
    f = write(tmp_path, text)
    with pytest.raises(StudyError) as e:
        load_study(str(f))
    for n in needles:
        assert n in str(e.value), (n, str(e.value))
    # the command line says it before any run, also with --dry-run; nothing is written
    out = tmp_path / "out"
    for extra in (["--dry-run"], ["--out", str(out), "--workers", "1"]):
        assert main(["study", str(f), *extra]) == 2
        err = capsys.readouterr().err
        assert err.startswith("duavnet: error: ") and len(err.strip().splitlines()) == 1, err
        assert needles[0] in err
    assert not out.exists()


def test_valid_names_are_the_fields_of_a_run_record():
    cfg = build_config({}, [("sim.max_time", 5.0), ("swarm.n_duavs", 4)])
    assert set(record_fields(cfg)) == set(run(cfg))
    # every field and every numeric field per dUAV is accepted; checks without claim too
    d = {"study": {"name": "ok", "runs": 1, "max_time": 10.0,
                   "fields": ["restore_time_mean", "sent_ARQ_ACK", "dropped_JOIN_REQ_cut",
                              "messages_per_duav", "sent_ROTATION_per_duav"]},
         "sweeps": [{"name": "n", "key": "swarm.n_duavs", "values": [3, 5],
                     "paper": {"checks": [{"metric": "clusterless_end", "expect": "flat"}]}}]}
    st = parse_study(d, "ok.toml")
    assert st.sweeps[0].paper == {"checks": [{"metric": "clusterless_end", "expect": "flat"}]}


def test_message_kind_fields_follow_the_kind_registry():
    """Per-kind names come from the registered kinds: a kind no protocol registers may still be
    sent, so it is let through to the report; a near miss of a registered one is not."""
    from duavnet.messages import MESSAGE_SIZES, register_kind

    def with_field(name: str) -> dict:
        return {"study": {"name": "k", "runs": 1, "max_time": 10.0, "fields": [name]}}

    parse_study(with_field("sent_ZZPROBE"), "k.toml")  # unknown kind: the runs will tell
    with pytest.raises(StudyError, match="did you mean 'sent_BEACON'"):
        parse_study(with_field("sent_BEACONS"), "k.toml")
    register_kind("ZZPROBE", 20)
    try:
        parse_study(with_field("delivered_ZZPROBE"), "k.toml")
        with pytest.raises(StudyError, match="did you mean 'sent_ZZPROBE'"):
            parse_study(with_field("sent_ZZPROBES"), "k.toml")
    finally:
        del MESSAGE_SIZES["ZZPROBE"]


def test_dry_run_names_a_swept_max_time_and_counts_in_the_singular(tmp_path, capsys):
    f = write(tmp_path, HEAD.replace("runs = 1", "runs = 1\nfields = []")
              + '[[sweeps]]\nname = "mt"\nkey = "sim.max_time"\nvalues = [5, 20]\n')
    assert main(["study", str(f), "--dry-run"]) == 0
    line = capsys.readouterr().out.splitlines()[0]
    assert "3 points x 1 run = 3 runs" in line
    assert line.endswith("per-run max_time 10, except where swept (sweep 'mt': 5, 20)"), line
    f = write(tmp_path, HEAD)  # the base point alone
    assert main(["study", str(f), "--dry-run"]) == 0
    assert "1 point x 1 run = 1 run, per-run max_time 10" in capsys.readouterr().out


@pytest.mark.parametrize("argv, needle", [
    (["--workers", "0", "--dry-run"], "--workers: got 0, expected an integer >= 1"),
    (["--workers", "-1", "--dry-run"], "--workers: got -1, expected an integer >= 1"),
    (["--scheduler", "nohost", "--dry-run"], "--scheduler: got 'nohost'"),
    (["--base-runs", "0", "--dry-run"], "--base-runs: got 0, expected an integer >= 1"),
])
def test_dry_run_validates_the_options_of_a_real_run(capsys, argv, needle):
    assert main(["study", "paper", *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("duavnet: error: " + needle) and len(err.strip().splitlines()) == 1
