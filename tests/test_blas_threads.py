"""The ``duavnet`` command gives numpy's BLAS one thread unless the user chose (duavnet.cli)."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

SHOW = ("import os, sys; from duavnet.cli import main; "
        "rc = main(['run', '--set', 'sim.max_time=1', '--json']); "
        "print('BLAS', os.environ.get('OPENBLAS_NUM_THREADS'), rc, file=sys.stderr)")


def _run(code: str, **env: str) -> str:
    full = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    full.update(env)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=full, check=True)
    return out.stderr


def test_importing_the_command_does_not_import_numpy() -> None:
    err = _run("import sys, duavnet.cli; print('numpy' in sys.modules, file=sys.stderr)")
    assert err.strip() == "False"


def test_the_package_names_import_on_use() -> None:
    import duavnet

    assert duavnet.run is duavnet.simulation.run
    assert duavnet.Config is duavnet.config.Config
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        duavnet.nope  # noqa: B018


@pytest.mark.parametrize(("env", "expected"), [({}, "1"), ({"OPENBLAS_NUM_THREADS": "2"}, "2")])
def test_the_command_sets_one_blas_thread_unless_chosen(env: dict[str, str],
                                                        expected: str) -> None:
    line = [x for x in _run(SHOW, **env).splitlines() if x.startswith("BLAS")]
    assert line == [f"BLAS {expected} 0"]
