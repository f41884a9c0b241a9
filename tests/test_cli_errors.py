"""Bad input at every subcommand: one line ``duavnet: error: ...``, exit 2, nothing lost.

Each case names the argument or key and the offending value; misspelt names get
a "did you mean". The last tests check that failing commands leave existing
files (traces, configurations, study results, report figures) untouched.
"""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import pytest
from conftest import study_toml

from duavnet.cli import main

TINY_STUDY = study_toml(kind="resilience", seed=1, runs=1, max_time=30.0, include_base=True,
                        n_duavs=None, values=None)


def call(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    """Run the CLI in-process; argparse's own errors exit through SystemExit."""
    try:
        rc = main(argv)
    except SystemExit as e:
        rc = e.code if isinstance(e.code, int) else 1
    return rc, capsys.readouterr().err


def assert_one_line_error(rc: int, err: str, *needles: str) -> None:
    assert rc == 2, err
    assert "Traceback" not in err
    assert err.startswith("duavnet: error: "), err
    assert len(err.strip().splitlines()) == 1, err
    for n in needles:
        assert n in err, (n, err)


@pytest.fixture(scope="module")
def ws(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A work directory with a trace, a study file, its results and assorted bad files."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    d = tmp_path_factory.mktemp("cli_errors")
    assert main(["run", "--set", "sim.max_time=30", "--trace", str(d / "t.parquet")]) == 0
    (d / "tiny.toml").write_text(TINY_STUDY)
    (d / "other.toml").write_text(TINY_STUDY.replace('name = "tiny"', 'name = "other"'))
    (d / "seed2.toml").write_text(TINY_STUDY.replace("seed = 1", "seed = 2"))
    (d / "changed.toml").write_text(TINY_STUDY + "[base.swarm]\nn_duavs = 5\n")
    assert main(["study", str(d / "tiny.toml"), "--workers", "1", "--quiet",
                 "--out", str(d / "res")]) == 0
    (d / "adir").mkdir()
    (d / "cfg.toml").write_text("[sim]\nmax_time = 30\n")
    (d / "quoted.toml").write_text('"swarm.eps_d" = 50\n')
    (d / "strnum.toml").write_text('[sim]\nmax_time = "fifty"\n')
    (d / "latin1.toml").write_bytes(b"[sim]\n# caf\xe9\n")
    (d / "bad.toml").write_text("this = = not toml")
    (d / "notparquet.parquet").write_text("hello")
    pq.write_table(pa.table({"a": [1, 2]}), d / "foreign.parquet")
    (d / "user").mkdir()
    (d / "user" / "notes.txt").write_text("precious")
    (d / "emptyman").mkdir()
    (d / "emptyman" / "manifest.json").write_text("{}")
    bad = d / "badrun"
    shutil.copytree(d / "res", bad)
    for f in (bad / "runs").glob("*.parquet"):
        f.write_text("junk")
    return d


M = ["--set", "sim.max_time=30"]

# (case id, argv with {d} for the work directory, substrings the message must hold)
CASES = [
    # ---------------------------------------------------------------- run / config show
    ("config-missing", ["run", "--config", "{d}/nope.toml"], ["--config", "nope.toml"]),
    ("config-dir", ["run", "--config", "{d}/adir"], ["--config", "adir", "directory"]),
    ("config-not-utf8", ["run", "--config", "{d}/latin1.toml"], ["--config", "UTF-8"]),
    ("config-bad-toml", ["run", "--config", "{d}/bad.toml"], ["--config", "valid TOML"]),
    ("config-quoted-dotted-key", ["run", "--config", "{d}/quoted.toml"],
     ["swarm.eps_d", "quoted dotted name", "without quotes", "eps_d under [swarm]"]),
    ("config-string-for-number", ["config", "show", "--config", "{d}/strnum.toml"],
     ["sim.max_time", "'fifty'", "a number"]),
    ("set-no-equals", ["run", "--set", "sim.max_time"], ["--set", "'sim.max_time'", "key=value"]),
    ("set-empty-key", ["run", "--set", "=5"], ["--set", "'=5'", "key=value"]),
    ("set-misspelt-key", ["run", "--set", "swarm.n_branchs=3"],
     ["swarm.n_branchs", "did you mean 'swarm.n_branches'"]),
    ("set-misspelt-section", ["config", "show", "--set", "simm.max_time=5"],
     ["simm.max_time", "did you mean 'sim.max_time'"]),
    ("set-string-for-number", ["run", "--set", "sim.max_time=abc"],
     ["sim.max_time", "'abc'", "a number"]),
    ("faults-malformed", ["run", *M, "--set", 'faults=[{kind="kill",at=1'],
     ["faults", "TOML array of inline tables", "Unclosed inline table"]),
    ("faults-not-array", ["run", *M, "--set", 'faults={kind="kill"}'],
     ["faults", "array of tables"]),
    ("fault-node-range", ["run", *M, "--set", 'faults=[{kind="kill",at=1.0,node=99}]'],
     ["faults[0].node", "99", "0..19"]),
    ("fault-until-before-at",
     ["run", *M, "--set", 'faults=[{kind="cut_link",at=100.0,until=50.0,nodes=[1,2]}]'],
     ["faults[0].until", "50.0", ">= at"]),
    ("fault-kind-misspelt", ["run", *M, "--set", 'faults=[{kind="kil",at=1.0,node=1}]'],
     ["faults[0].kind", "'kil'", "did you mean 'kill'"]),
    ("monitor-source-misspelt", ["run", *M, "--set", "monitor.source=sensd"],
     ["monitor.source", "'sensd'", "did you mean 'sensed'"]),
    ("sense-range-zero", ["run", *M, "--set", "monitor.sense_range=0"],
     ["monitor.sense_range", "0.0", "> 0"]),
    ("search-misspelt", ["run", *M, "--set", "mission.search=gaurd"],
     ["mission.search", "'gaurd'", "did you mean 'guard'"]),
    ("guard-point-outside", ["run", *M, "--set", "mission.guard_point=[250, 250, 900]"],
     ["mission.guard_point", "900", "z = 900.0 is outside [0, 500.0]"]),
    ("guard-point-two-numbers", ["run", *M, "--set", "mission.guard_point=[250, 250]"],
     ["mission.guard_point", "three coordinates"]),
    ("seed-negative", ["run", *M, "--seed", "-1"], ["sim.seed", "-1", ">= 0"]),
    ("seed-not-int", ["run", *M, "--seed", "abc"], ["--seed", "'abc'", "an integer"]),
    ("seed-no-value", ["run", "--seed"], ["--seed", "expected one argument"]),
    ("option-misspelt", ["run", "--sed", "3"], ["--sed", "did you mean '--seed'"]),
    # a prefix is not taken for the option (it would bind silently to a new one later)
    ("option-prefix", ["run", "--see", "3"], ["--see", "did you mean '--seed'"]),
    ("option-prefix-study", ["study", "paper", "--work", "2"], ["--work", "--workers"]),
    ("command-misspelt", ["rnu"], ["'rnu'", "did you mean 'run'"]),
    ("config-subcommand-misspelt", ["config", "shwo"], ["'shwo'", "did you mean 'show'"]),
    ("trace-is-dir", ["run", *M, "--trace", "{d}/adir"], ["--trace", "adir", "directory"]),
    ("trace-empty", ["run", *M, "--trace", ""], ["--trace", "''"]),
    ("trace-parent-is-file", ["run", *M, "--trace", "{d}/cfg.toml/x.parquet"],
     ["--trace", "cfg.toml/x.parquet", "cannot write"]),
    ("trace-over-config", ["run", "--config", "{d}/cfg.toml", "--trace", "{d}/cfg.toml"],
     ["--trace", "cfg.toml", "not a duavnet trace"]),
    # ---------------------------------------------------------------- study
    ("study-retry-without-resume", ["study", "{d}/tiny.toml", "--retry-failed", "--out", "{d}/x"],
     ["--retry-failed", "--resume"]),
    ("snapshot-not-png", ["snapshot", "{d}/t.parquet", "--at", "10", "--out", "{d}/s.jpg"],
     ["--out", "s.jpg", ".png"]),
    ("study-runs-0", ["study", "{d}/tiny.toml", "--runs", "0", "--out", "{d}/x"],
     ["--runs", "0", ">= 1"]),
    ("study-runs-negative", ["study", "{d}/tiny.toml", "--runs", "-1", "--out", "{d}/x"],
     ["--runs", "-1", ">= 1"]),
    ("study-runs-not-int", ["study", "{d}/tiny.toml", "--runs", "abc"],
     ["--runs", "'abc'", "an integer"]),
    ("study-workers-0", ["study", "{d}/tiny.toml", "--workers", "0", "--out", "{d}/x"],
     ["--workers", "0", ">= 1"]),
    ("study-max-time-not-number", ["study", "{d}/tiny.toml", "--max-time", "x"],
     ["--max-time", "'x'", "a number"]),
    # the option's value is checked by the spec of the key it overrides, under its own name
    ("study-max-time-negative", ["study", "{d}/tiny.toml", "--max-time", "-5", "--dry-run"],
     ["--max-time: got -5.0, expected a number > 0"]),
    # a dry run checks the options a real run checks
    ("study-workers-0-dry-run", ["study", "{d}/tiny.toml", "--workers", "0", "--dry-run"],
     ["--workers", "0", ">= 1"]),
    ("study-workers-negative-dry-run", ["study", "{d}/tiny.toml", "--workers", "-1", "--dry-run"],
     ["--workers", "-1", ">= 1"]),
    ("study-base-runs-0", ["study", "{d}/tiny.toml", "--base-runs", "0", "--dry-run"],
     ["--base-runs", "0", ">= 1"]),
    # --resume keeps the stored time limit (another one makes other points)
    ("study-resume-other-max-time",
     ["study", "{d}/tiny.toml", "--workers", "1", "--resume", "--max-time", "20", "--out",
      "{d}/res"], ["--max-time", "got 20", "expected 30", "res"]),
    ("study-resume-other-max-time-dry-run",
     ["study", "{d}/tiny.toml", "--resume", "--max-time", "20", "--out", "{d}/res", "--dry-run"],
     ["--max-time", "got 20", "expected 30"]),
    ("study-missing-file", ["study", "{d}/nope.toml"], ["nope.toml", "not found"]),
    ("study-dir", ["study", "{d}/adir"], ["adir", "directory"]),
    ("study-name-misspelt", ["study", "resilince", "--dry-run"],
     ["'resilince'", "did you mean 'resilience'"]),
    ("study-bad-toml", ["study", "{d}/bad.toml"], ["bad.toml", "not valid TOML"]),
    ("study-scheduler", ["study", "{d}/tiny.toml", "--scheduler", "nohost", "--out", "{d}/x"],
     ["--scheduler", "'nohost'", "tcp://HOST:PORT"]),
    ("study-out-is-file", ["study", "{d}/tiny.toml", "--workers", "1", "--out", "{d}/cfg.toml"],
     ["--out", "cfg.toml", "it is a file"]),
    ("study-out-user-dir", ["study", "{d}/tiny.toml", "--workers", "1", "--out", "{d}/user"],
     ["--out", "user", "notes.txt"]),
    ("study-out-has-runs", ["study", "{d}/tiny.toml", "--workers", "1", "--out", "{d}/res"],
     ["res", "--resume"]),
    ("study-resume-other-study",
     ["study", "{d}/other.toml", "--workers", "1", "--resume", "--out", "{d}/res"],
     ["'tiny'", "'other'", "--out"]),
    ("study-resume-other-seed",
     ["study", "{d}/seed2.toml", "--workers", "1", "--resume", "--out", "{d}/res"],
     ["seed", "got 2", "expected 1"]),
    ("study-resume-changed-points",
     ["study", "{d}/changed.toml", "--workers", "1", "--resume", "--out", "{d}/res"],
     ["res", "does not have", "--out"]),
    ("study-resume-bad-manifest",
     ["study", "{d}/tiny.toml", "--workers", "1", "--resume", "--out", "{d}/emptyman"],
     ["manifest.json", "not a duavnet study manifest"]),
    ("study-resume-unreadable-run",
     ["study", "{d}/tiny.toml", "--workers", "1", "--resume", "--out", "{d}/badrun"],
     ["badrun", "not a readable Parquet file"]),
    # ---------------------------------------------------------------- report
    ("report-empty-dir", ["report", "{d}/adir", "--out", "{d}/rep"],
     ["adir", "not a study results directory"]),
    ("report-missing-dir", ["report", "{d}/nope", "--out", "{d}/rep"],
     ["nope", "not a study results directory"]),
    ("report-file", ["report", "{d}/cfg.toml", "--out", "{d}/rep"], ["cfg.toml", "it is a file"]),
    ("report-bad-manifest", ["report", "{d}/emptyman"], ["manifest.json", "not a duavnet"]),
    ("report-unreadable-run", ["report", "{d}/badrun", "--out", "{d}/rep"],
     ["badrun", "not a readable Parquet file"]),
    ("report-out-is-file", ["report", "{d}/res", "--out", "{d}/cfg.toml"],
     ["--out", "cfg.toml", "it is a file"]),
    ("report-out-under-file", ["report", "{d}/res", "--out", "{d}/cfg.toml/rep"],
     ["--out", "cfg.toml/rep", "writable"]),
    # ---------------------------------------------------------------- replay / snapshot
    ("replay-missing", ["replay", "{d}/nope.parquet", "--out", "{d}/o.html"],
     ["nope.parquet", "does not exist"]),
    ("replay-not-parquet", ["replay", "{d}/notparquet.parquet", "--out", "{d}/o.html"],
     ["notparquet.parquet", "not a Parquet file"]),
    ("replay-foreign-parquet", ["replay", "{d}/foreign.parquet", "--out", "{d}/o.html"],
     ["foreign.parquet", "not a duavnet trace"]),
    ("replay-no-out", ["replay", "{d}/t.parquet"], ["--out", "required"]),
    ("replay-out-is-trace", ["replay", "{d}/t.parquet", "--out", "{d}/t.parquet"],
     ["--out", "t.parquet", "refusing to overwrite"]),
    ("snapshot-phase-misspelt", ["snapshot", "{d}/t.parquet", "--at", "chse", "--out", "{d}/o.png"],
     ["--at", "'chse'", "did you mean 'chase'"]),
    ("snapshot-negative-tick", ["snapshot", "{d}/t.parquet", "--at", "-1", "--out", "{d}/o.png"],
     ["--at -1", "0..30"]),
    ("snapshot-past-end", ["snapshot", "{d}/t.parquet", "--at", "99999", "--out", "{d}/o.png"],
     ["--at 99999", "0..30"]),
    ("snapshot-nan-tick", ["snapshot", "{d}/t.parquet", "--at", "nan", "--out", "{d}/o.png"],
     ["--at nan", "finite"]),
    ("snapshot-foreign-parquet",
     ["snapshot", "{d}/foreign.parquet", "--at", "1", "--out", "{d}/o.png"],
     ["foreign.parquet", "not a duavnet trace"]),
    ("snapshot-out-is-trace", ["snapshot", "{d}/t.parquet", "--at", "1", "--out", "{d}/t.parquet"],
     ["--out", "t.parquet", "refusing to overwrite"]),
    ("snapshot-out-is-events",
     ["snapshot", "{d}/t.parquet", "--at", "1", "--out", "{d}/t.events.parquet"],
     ["--out", "t.events.parquet", "refusing to overwrite"]),
    ("snapshot-out-is-results",
     ["snapshot", "{d}/t.parquet", "--at", "1", "--out", "{d}/res/results.parquet"],
     ["--out", "results.parquet", "Parquet file"]),
    ("snapshot-out-is-dir", ["snapshot", "{d}/t.parquet", "--at", "1", "--out", "{d}/adir"],
     ["--out", "adir", "directory"]),
]


def _tree(d: Path) -> dict[str, bytes]:
    return {str(p.relative_to(d)): p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file()}


@pytest.mark.parametrize(("argv", "needles"), [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_bad_input_is_one_line_exit_2(ws, capsys, argv, needles):
    before = _tree(ws)
    rc, err = call([a.replace("{d}", str(ws)) for a in argv], capsys)
    assert_one_line_error(rc, err, *needles)
    assert _tree(ws) == before  # a failing command changes no file (and creates none)


# (file name, its text, argv with {f} for the file, key as named, value as shown, right name)
UNKNOWN_KEYS = [
    ("set-key", None, None, ["run", "--set", "swarm.n_branchs=3"], "swarm.n_branchs", "3",
     "swarm.n_branches"),
    ("set-section", None, None, ["run", "--set", "simm.max_time=5"], "simm.max_time", "5",
     "sim.max_time"),
    ("file-key", "k.toml", "[swarm]\nn_duav = 5\n", ["run", "--config", "{f}"],
     "swarm.n_duav", "5", "swarm.n_duavs"),
    ("file-section", "s.toml", "[swarmm]\nn_duavs = 5\n", ["config", "show", "--config", "{f}"],
     "swarmm", "{'n_duavs': 5}", "swarm"),
    ("fault-field", None, None, ["run", "--set", "faults=[{kind='kill', at=1.0, node=1, nod=3}]"],
     "faults[0].nod", "3", "node"),
    ("study-key", "st.toml", TINY_STUDY.replace("seed = 1", "sede = 1"),
     ["study", "{f}", "--dry-run"], "st.toml [study] sede", "1", "seed"),
    ("study-sweep-key", "sw.toml", TINY_STUDY + '[[sweeps]]\nkey = "swarm.n_duavs"\n'
     'values = [3]\nlabl = "n"\n', ["study", "{f}", "--dry-run"], "sweeps[0] labl", "'n'",
     "label"),
    ("study-base-key", "b.toml", TINY_STUDY + "[base.sim]\nmax_tim = 5\n",
     ["study", "{f}", "--dry-run"], "sim.max_tim", "5", "sim.max_time"),
]


@pytest.mark.parametrize(("name", "text", "argv", "key", "value", "right"),
                         [c[1:] for c in UNKNOWN_KEYS], ids=[c[0] for c in UNKNOWN_KEYS])
def test_every_unknown_key_has_one_form(tmp_path, capsys, name, text, argv, key, value, right):
    """Configuration keys and sections, fault fields and study keys: the key as written,
    its value, what is expected and the right name, in one form."""
    if name is not None:
        (tmp_path / name).write_text(text)
    rc, err = call([a.replace("{f}", str(tmp_path / (name or ""))) for a in argv], capsys)
    assert_one_line_error(rc, err)
    form = re.compile(r"duavnet: error: (?P<key>.+?): unknown key, got (?P<value>.+?), "
                      r"expected (?P<what>.+) \(did you mean '(?P<right>[^']+)'\?")
    m = form.match(err)
    assert m is not None, err
    assert m["key"].endswith(key) and m["value"] == value and m["right"] == right, err


def test_report_keeps_unrelated_figures_and_drops_its_stale_ones(ws, capsys):
    rep = ws / "rep_keep"
    (rep / "figures").mkdir(parents=True)
    (rep / "figures" / "mine.png").write_bytes(b"user's own picture")
    (rep / "figures" / "gone.png").write_bytes(b"old report figure")
    # an older report duavnet wrote (its source line), naming a figure the new one lacks
    src = '{"study": "x", "seed": 1, "created": "", "results": "old"}'
    (rep / "report.md").write_text(f"<!-- duavnet report of {src} -->\n\n"
                                   "![old](figures/gone.png)\n")
    assert main(["report", str(ws / "res"), "--out", str(rep)]) == 0
    assert (rep / "figures" / "mine.png").read_bytes() == b"user's own picture"
    assert not (rep / "figures" / "gone.png").exists()
    assert "figures/gone.png" not in (rep / "report.md").read_text()
    shutil.rmtree(rep)


def test_trace_may_replace_an_older_trace(ws, capsys):
    out = ws / "again.parquet"
    shutil.copy(ws / "t.parquet", out)
    assert main(["run", "--set", "sim.max_time=20", "--trace", str(out)]) == 0
    assert (ws / "again.events.parquet").exists()
    assert out.read_bytes() != (ws / "t.parquet").read_bytes()
    out.unlink()
    (ws / "again.events.parquet").unlink()
