"""A study writes only inside its --out, one study at a time, and trusts no stored file blindly:
safe study and sweep names, an exclusive lock on the results directory, stored runs checked
against their file names, malformed manifests and write errors as one-line messages."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import pytest

from duavnet.cli import main
from duavnet.errors import StudyError
from duavnet.study import (
    LOCK_FILE,
    MANIFEST,
    RUNS_DIR,
    load_results,
    load_study,
    lock_out,
    read_manifest,
    stored_runs,
)

STUDY = """
[study]
name = {name}
seed = 5
runs = 2
max_time = 20

[base.swarm]
n_duavs = 4

[[sweeps]]
name = {sweep}
key = "channel.range"
values = [60, 100]
"""


def study_file(tmp_path: Path, name: str = '"safe"', sweep: str = '"range"') -> Path:
    f = tmp_path / "s.toml"
    f.write_text(STUDY.format(name=name, sweep=sweep))
    return f


def one_error_line(capsys, after_plan: bool = False) -> str:
    """The error line; the only line on stderr, or the one after the plan line."""
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    if after_plan:
        assert len(lines) == 2 and " -> " in lines[0], err
    else:
        assert len(lines) == 1, err
    assert lines[-1].startswith("duavnet: error: ") and "Traceback" not in err, err
    return lines[-1]


def tree(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*")}


BAD_NAMES = ["../../x/pwned", "/tmp/abs", "a/b", "a\\\\b", "..", ".hidden", "-x", "", "a" * 81,
             "a b", "x..y", "café"]


@pytest.mark.parametrize("bad", BAD_NAMES)
@pytest.mark.parametrize("where", ["study", "sweep"])
def test_unsafe_study_and_sweep_names_are_refused_at_load(tmp_path, capsys, bad, where):
    """Issue 20 item 2: a name becomes a folder (results/NAME, reports/NAME) or a file
    (figures/NAME.png); a name that is not a plain file name is refused before anything."""
    quoted = json.dumps(bad)
    f = study_file(tmp_path, **({"name": quoted} if where == "study" else {"sweep": quoted}))
    with pytest.raises(StudyError, match="name"):
        load_study(str(f))
    before = tree(tmp_path)
    assert main(["study", str(f), "--out", str(tmp_path / "o"), "--workers", "1",
                 "--quiet"]) == 2
    line = one_error_line(capsys)
    assert "name: got " + repr(bad) in line
    assert tree(tmp_path) == before


def test_safe_names_still_load(tmp_path):
    for name in ["paper", "n_duavs", "channel.range", "loss-0.3", "a" * 80, "x+y=z"]:
        f = study_file(tmp_path, name=json.dumps(name), sweep=json.dumps(name))
        st = load_study(str(f))
        assert st.name == name and st.sweeps[0].name == name
    # a file name that is not a safe name needs an explicit [study] name
    g = tmp_path / "my study.toml"
    g.write_text(STUDY.replace("name = {name}\n", "").format(sweep='"r"'))
    with pytest.raises(StudyError, match=r"\(not given, so the file name\)"):
        load_study(str(g))


def test_a_crafted_manifest_name_cannot_pick_the_report_folder(tmp_path, capsys):
    """The default report folder is reports/NAME from the manifest; an absolute or climbing
    name there is refused (exit 2) instead of writing into any folder."""
    f = study_file(tmp_path)
    out = tmp_path / "res"
    assert main(["study", str(f), "--out", str(out), "--workers", "1", "--quiet"]) == 0
    victim = tmp_path / "victim"
    victim.mkdir()
    (victim / "keep.txt").write_text("mine")
    for name in [str(victim), "../victim"]:
        man = json.loads((out / MANIFEST).read_text())
        man["study"]["name"] = name
        (out / MANIFEST).write_text(json.dumps(man))
        capsys.readouterr()
        assert main(["report", str(out)]) == 2
        assert "study name: got " + repr(name) in one_error_line(capsys)
        assert tree(victim) == {"keep.txt"}
    man["study"]["name"] = "safe"
    man["study"]["sweeps"][0]["name"] = "../../pwned"
    (out / MANIFEST).write_text(json.dumps(man))
    assert main(["report", str(out), "--out", str(tmp_path / "rep")]) == 2
    assert "sweep name: got '../../pwned'" in one_error_line(capsys)
    assert not list(tmp_path.rglob("pwned*"))


def test_a_second_study_on_a_locked_out_is_refused_naming_the_holder(tmp_path, capsys):
    """Issue 20 item 3: two studies on one --out mixed their rows; the second now stops."""
    f = study_file(tmp_path)
    out = tmp_path / "res"
    out.mkdir()
    with lock_out(out):
        info = json.loads((out / LOCK_FILE).read_text())
        assert info["pid"] == os.getpid()
        assert main(["study", str(f), "--out", str(out), "--workers", "1", "--quiet"]) == 2
        line = one_error_line(capsys)
        assert f"is in use by another study: pid {os.getpid()} on " in line, line
        assert not stored_runs(out) and not (out / MANIFEST).exists()
        with pytest.raises(StudyError, match="in use"):
            with lock_out(out):
                pass
    # released when the holder ends: the study runs, and --resume of a full study too
    assert main(["study", str(f), "--out", str(out), "--workers", "1", "--quiet"]) == 0
    assert len(stored_runs(out)) == 4
    assert main(["study", str(f), "--out", str(out), "--workers", "1", "--quiet",
                 "--resume"]) == 0


def test_lock_of_a_study_in_another_process(tmp_path, capsys):
    """The lock is the system's: a process that holds it (here a child holding flock) blocks
    the study until it ends, and a dead holder blocks nothing."""
    import subprocess
    import sys

    f = study_file(tmp_path)
    out = tmp_path / "res"
    out.mkdir()
    code = ("import sys, pathlib; from duavnet.study import lock_out\n"
            "with lock_out(pathlib.Path(sys.argv[1])):\n"
            "    print('held', flush=True); sys.stdin.readline()\n")
    holder = subprocess.Popen([sys.executable, "-c", code, str(out)], stdin=subprocess.PIPE,
                              stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        assert main(["study", str(f), "--out", str(out), "--workers", "1", "--quiet"]) == 2
        assert f"pid {holder.pid} on " in one_error_line(capsys)
    finally:
        holder.kill()
        holder.wait()
    assert main(["study", str(f), "--out", str(out), "--workers", "1", "--quiet"]) == 0


def test_a_stored_run_under_another_runs_name_is_refused_on_resume(tmp_path, capsys):
    """Issue 20 item 4: a run file whose content is another (point, run) was taken as that run:
    the results held a duplicate and missed a run. Resume now names the file."""
    f = study_file(tmp_path)
    out = tmp_path / "res"
    assert main(["study", str(f), "--out", str(out), "--workers", "1", "--quiet"]) == 0
    runs = sorted(stored_runs(out).items())
    (_, a), (_, b) = runs[0], runs[1]
    shutil.copy(a, b)  # b's name, a's content
    capsys.readouterr()
    assert main(["study", str(f), "--out", str(out), "--workers", "1", "--quiet",
                 "--resume"]) == 2
    line = one_error_line(capsys)
    assert f"stored run {str(b)!r} holds 1 row, point " in line and "not the point" in line
    os.unlink(b)
    assert main(["study", str(f), "--out", str(out), "--workers", "1", "--quiet",
                 "--resume"]) == 0
    df = load_results(out)
    assert len(df) == 4 and not df.duplicated(["point", "run_index"]).any()


MALFORMED = [
    {"study": {"name": "safe", "points": 5}},
    {"study": {"name": "safe", "points": [{"id": "x"}], "sweeps": []}},
    {"study": {"name": "safe", "points": [], "sweeps": [{"name": "a", "point_ids": 3}]}},
    {"study": {"name": "safe", "points": [], "sweeps": "x"}},
    {"study": {"name": "safe"}, "sessions": 7},
]


@pytest.mark.parametrize("manifest", MALFORMED)
def test_a_malformed_manifest_is_a_one_line_error(tmp_path, capsys, manifest):
    """Issue 20 item 8: a malformed manifest raised TypeError / KeyError in the report."""
    f = study_file(tmp_path)
    out = tmp_path / "res"
    assert main(["study", str(f), "--out", str(out), "--workers", "1", "--quiet"]) == 0
    good = json.loads((out / MANIFEST).read_text())
    merged = {**good, **{k: v for k, v in manifest.items() if k != "study"},
              "study": {**good["study"], **manifest["study"]}}
    (out / MANIFEST).write_text(json.dumps(merged))
    capsys.readouterr()
    assert main(["report", str(out), "--out", str(tmp_path / "rep")]) == 2
    line = one_error_line(capsys)
    assert str(out / MANIFEST) in line and "manifest" in line
    with pytest.raises(StudyError):
        read_manifest(out)


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write into read-only folders")
def test_unwritable_out_during_a_study_names_the_path_and_keeps_stored_runs(tmp_path, capsys):
    """Issue 20 item 8: OSError during a study (full disk, read-only folder)."""
    _unwritable_runs(tmp_path, capsys, chmod=True)


def test_write_error_during_a_study_names_the_path_and_keeps_stored_runs(tmp_path, capsys,
                                                                          monkeypatch):
    """Issue 20 item 8: a full disk during a study (ENOSPC on the third run's file)."""
    import errno

    import duavnet.study.runner as study_mod

    write_row = study_mod.write_row
    n = []

    def full_disk(runs_dir, row):
        n.append(1)
        if len(n) == 3:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC),
                          str(runs_dir / ".tmp-1-x.parquet"))
        return write_row(runs_dir, row)

    monkeypatch.setattr(study_mod, "write_row", full_disk)
    f = study_file(tmp_path)
    out = tmp_path / "res"
    assert main(["study", str(f), "--out", str(out), "--workers", "1", "--quiet"]) == 2
    line = one_error_line(capsys, after_plan=True)
    assert "No space left on device" in line and str(out / RUNS_DIR) in line, line
    assert "2 of 4 runs stored" in line and "intact" in line and "--resume" in line, line
    monkeypatch.setattr(study_mod, "write_row", write_row)
    assert main(["study", str(f), "--out", str(out), "--workers", "1", "--quiet",
                 "--resume"]) == 0
    assert len(load_results(out)) == 4


def _unwritable_runs(tmp_path: Path, capsys, chmod: bool) -> None:
    f = study_file(tmp_path)
    out = tmp_path / "res"
    (out / RUNS_DIR).mkdir(parents=True)
    (out / RUNS_DIR).chmod(0o500)
    try:
        assert main(["study", str(f), "--out", str(out), "--workers", "1", "--quiet"]) == 2
    finally:
        (out / RUNS_DIR).chmod(0o700)
    line = one_error_line(capsys, after_plan=True)
    assert str(out / RUNS_DIR) in line and "intact" in line, line
