"""Every protocol mutant of ``benchmarks.mutants`` still applies to the current sources.

A mutant is an exact text replaced in a copy of a source file; when the code
it patches is rewritten, its text no longer occurs and the benchmark stops
with an error (four of them had gone stale before session 19, unnoticed).
This applies each one to a copy of its file, without running its tests.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from benchmarks.mutants import MUTANTS, ROOT, Mutant, apply


@pytest.mark.parametrize("mutant", MUTANTS, ids=[m.name for m in MUTANTS])
def test_the_mutant_applies_and_changes_its_file(mutant: Mutant, tmp_path: Path) -> None:
    src = ROOT / mutant.file
    copy = tmp_path / mutant.file
    copy.parent.mkdir(parents=True)
    shutil.copy(src, copy)
    apply(mutant, tmp_path)
    patched = copy.read_text()
    assert patched != src.read_text()
    for old, new in ((mutant.old, mutant.new), *mutant.also):  # every replacement was made
        assert new in patched
        assert old in new or old not in patched


def test_a_stale_text_is_reported_not_applied(tmp_path: Path) -> None:
    m = MUTANTS[0]
    stale = Mutant(m.name, m.what, m.file, "no such text in the file", "x", m.tests)
    copy = tmp_path / m.file
    copy.parent.mkdir(parents=True)
    shutil.copy(ROOT / m.file, copy)
    with pytest.raises(SystemExit, match="occurs 0 times"):
        apply(stale, tmp_path)
    assert copy.read_text() == (ROOT / m.file).read_text()


def test_names_are_unique() -> None:
    names = [m.name for m in MUTANTS]
    assert len(names) == len(set(names))
