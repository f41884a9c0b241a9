"""benchmarks.fork_pair runs (examples are tested by running them) and tells a patch that
changes the run from one that does not."""

from __future__ import annotations

import os

import pytest

from benchmarks import fork_pair

pytestmark = pytest.mark.skipif(not hasattr(os, "fork"), reason="os.fork (POSIX) only")

SMALL = ["--n", "20", "--at", "20", "--warm", "2", "--window", "4", "--pairs", "2"]


def _table(out: str) -> list[list[str]]:
    lines = out.splitlines()
    last = max(i for i, line in enumerate(lines) if line.startswith("pair "))
    return [line.split() for line in lines[last + 1:] if line[:4].strip().isdigit()]


def test_a_patch_that_changes_nothing_has_the_same_events(tmp_path, capsys):
    patch = tmp_path / "same.py"
    patch.write_text("from duavnet import neighbors\n"
                     "neighbors.NeighborTable.view = neighbors.NeighborTable.view\n")
    assert fork_pair.main([*SMALL, "--patch", str(patch)]) == 0
    out = capsys.readouterr().out
    rows = _table(out)
    assert [r[0] for r in rows] == ["1", "2"]
    assert all(r[4] == "same" for r in rows)
    assert all(float(r[1]) > 0.0 and float(r[2]) > 0.0 for r in rows)
    assert "median ratio patched / plain" in out


def test_a_patch_that_changes_the_run_is_flagged(tmp_path, capsys):
    patch = tmp_path / "kill.py"
    patch.write_text("for i in range(10):\n    sim.kill(i)\n")
    assert fork_pair.main([*SMALL, "--patch", str(patch)]) == 0
    rows = _table(capsys.readouterr().out)
    assert rows and all(r[4] == "DIFFER" for r in rows)


def test_a_failing_patch_is_a_row_with_its_error(tmp_path, capsys):
    patch = tmp_path / "bad.py"
    patch.write_text("raise RuntimeError('no such hook')\n")
    assert fork_pair.main([*SMALL, "--pairs", "1", "--patch", str(patch)]) == 0
    out = capsys.readouterr().out
    assert "error: RuntimeError: no such hook" in out
    assert "median ratio" not in out


def test_bad_arguments_name_the_option(tmp_path, capsys):
    assert fork_pair.main(["--patch", str(tmp_path / "missing.py")]) == 2
    assert "--patch" in capsys.readouterr().err
    patch = tmp_path / "p.py"
    patch.write_text("")
    assert fork_pair.main([*SMALL, "--pairs", "0", "--patch", str(patch)]) == 2
    assert "--pairs" in capsys.readouterr().err


def test_a_control_runs_in_the_plain_copy(tmp_path, capsys):
    """The same change as patch and as control: the events agree again."""
    kill = tmp_path / "kill.py"
    kill.write_text("for i in range(10):\n    sim.kill(i)\n")
    assert fork_pair.main([*SMALL, "--pairs", "1", "--patch", str(kill),
                           "--control", str(kill)]) == 0
    rows = _table(capsys.readouterr().out)
    assert rows and all(r[4] == "same" for r in rows)
    bad = tmp_path / "bad.py"
    bad.write_text("raise RuntimeError('control broke')\n")
    assert fork_pair.main([*SMALL, "--pairs", "1", "--patch", str(kill),
                           "--control", str(bad)]) == 0
    assert "error: RuntimeError: control broke" in capsys.readouterr().out
    assert fork_pair.main([*SMALL, "--patch", str(kill),
                           "--control", str(tmp_path / "none.py")]) == 2
    assert "--control" in capsys.readouterr().err
