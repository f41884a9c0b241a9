"""A plain install runs the core commands; a missing optional package is one clear line."""

from __future__ import annotations

import ast
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import study_toml

from duavnet.config import load_config, tomllib
from duavnet.extras import MissingPackageError, installed, missing_message, require
from duavnet.simulation import run

ROOT = Path(__file__).resolve().parents[1]

#: Runs duavnet's command line with the named top-level packages made unimportable.
BLOCKED_MAIN = """
import sys
blocked = set(sys.argv[1].split(","))
class Block:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in blocked:
            raise ModuleNotFoundError(f"No module named {name!r}", name=name)
        return None
sys.meta_path.insert(0, Block())
from duavnet.cli import main
sys.exit(main(sys.argv[2:]))
"""

TINY = study_toml(seed=1, runs=1, max_time=30)


def blocked(modules: str, *args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-c", BLOCKED_MAIN, modules, *args], cwd=cwd,
                          capture_output=True, text=True, timeout=300)


def test_base_dependencies_include_plots_and_progress_not_dask():
    deps = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]
    names = {d.split(">")[0].split("=")[0].split(";")[0].strip() for d in deps}
    assert {"matplotlib", "tqdm"} <= names
    assert not names & {"dask", "distributed", "selenium"}


def test_test_tools_are_a_development_extra_that_no_package_module_imports():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    names = {d.split(">")[0].split("=")[0].split(";")[0].strip()
             for d in project["dependencies"]}
    dev = {d.split(">")[0].split("=")[0].strip() for d in project["optional-dependencies"]["dev"]}
    assert not names & {"pytest", "hypothesis"} and {"pytest", "hypothesis"} <= dev
    imported = set()
    for d in ("duavnet", "protocols", "channels"):
        for f in (ROOT / d).rglob("*.py"):
            for node in ast.walk(ast.parse(f.read_text(encoding="utf-8"))):
                if isinstance(node, ast.Import):
                    imported |= {a.name.split(".")[0] for a in node.names}
                elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
                    imported.add(node.module.split(".")[0])
    assert "numpy" in imported and not imported & {"pytest", "hypothesis", "_pytest"}


def test_missing_dask_for_scheduler_is_one_line_exit_2(tmp_path):
    (tmp_path / "tiny.toml").write_text(TINY)
    for extra in ([], ["--dry-run"]):
        p = blocked("dask,distributed", "study", "tiny.toml", "--scheduler",
                    "tcp://127.0.0.1:1", "--out", "o", *extra, cwd=tmp_path)
        assert p.returncode == 2, p.stderr
        assert p.stderr.count("\n") == 1 and "Traceback" not in p.stderr
        assert p.stderr.startswith("duavnet: error: --scheduler needs the Python package 'dask'")
        assert "pip install 'duavnet[distributed]'" in p.stderr
        assert not (tmp_path / "o").exists()  # stopped before creating anything


def test_missing_matplotlib_for_snapshot_and_report_is_one_line_exit_2(tmp_path):
    run(load_config(overrides=["sim.max_time=20"]), trace=tmp_path / "t.parquet")
    p = blocked("matplotlib", "snapshot", "t.parquet", "--at", "10", "--out", "s.png",
                cwd=tmp_path)
    assert p.returncode == 2 and "Traceback" not in p.stderr, p.stderr
    assert p.stderr.count("\n") == 1 and "'matplotlib'" in p.stderr
    assert "pip install matplotlib" in p.stderr
    assert not (tmp_path / "s.png").exists()
    (tmp_path / "tiny.toml").write_text(TINY)
    p = blocked("", "study", "tiny.toml", "--workers", "1", "--out", "o", "--quiet",
                cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    p = blocked("matplotlib", "report", "o", "--out", "r", cwd=tmp_path)
    assert p.returncode == 2 and p.stderr.count("\n") == 1, p.stderr
    assert p.stderr.startswith("duavnet: error: duavnet report needs the Python package "
                               "'matplotlib'")


def test_require_and_messages():
    assert installed("numpy") and not installed("duavnet_no_such_module.sub")
    require("numpy")
    with pytest.raises(MissingPackageError, match="a test needs the Python package "
                       "'duavnet_no_such', which is not installed .*: pip install duavnet_no_such"):
        require("duavnet_no_such.x", "a test")
    assert "duavnet[distributed]" in missing_message("dask.distributed")


def _source_copy(dst: Path) -> Path:
    """The committed and working-tree files of the project (what a checkout holds)."""
    files = subprocess.run(["git", "ls-files", "--cached", "--others", "--exclude-standard"],
                           cwd=ROOT, capture_output=True, text=True, check=True).stdout.split()
    for f in files:
        src = ROOT / f
        if src.is_file() and not f.startswith(("reports/", "docs/images/")):
            (dst / f).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dst / f)
    return dst


@pytest.mark.slow
def test_plain_pip_install_runs_run_report_and_snapshot(tmp_path):
    """``pip install .`` without extras, in a fresh venv, from a copy of the source tree."""
    src = _source_copy(tmp_path / "src")
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, timeout=300)
    py, duavnet = venv / "bin" / "python", venv / "bin" / "duavnet"
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    p = subprocess.run([str(py), "-m", "pip", "install", "-q", "."], cwd=src, env=env,
                       capture_output=True, text=True, timeout=1800)
    assert p.returncode == 0, p.stderr[-3000:]
    work = tmp_path / "work"
    work.mkdir()
    (work / "tiny.toml").write_text(TINY)

    def cli(*args: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run([str(duavnet), *args], cwd=work, env=env, capture_output=True,
                              text=True, timeout=900)

    where = subprocess.run([str(py), "-c", "import duavnet, importlib.util as u; "
                            "print(duavnet.__file__, u.find_spec('dask') is None)"],
                           cwd=work, env=env, capture_output=True, text=True, timeout=300)
    path, no_dask = where.stdout.split()
    assert path.startswith(str(venv)) and no_dask == "True"  # installed, and no extras
    p = cli("run", "--set", "sim.max_time=50", "--trace", "t.parquet")
    assert p.returncode == 0 and "duavnet run  seed 0" in p.stdout, p.stderr
    p = cli("replay", "t.parquet", "--out", "r.html")  # its page comes from package data
    assert p.returncode == 0, p.stderr
    assert '<script id="duavnet-data"' in (work / "r.html").read_text(encoding="utf-8")
    p = cli("snapshot", "t.parquet", "--at", "clustering", "--out", "s.png")
    assert p.returncode == 0, p.stderr
    assert (work / "s.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    p = cli("study", "tiny.toml", "--workers", "1", "--out", "o")
    assert p.returncode == 0, p.stderr
    p = cli("report", "o", "--out", "r")
    assert p.returncode == 0, p.stderr
    assert (work / "r" / "report.md").is_file() and (work / "r" / "report.html").is_file()
    assert list((work / "r").rglob("*.png"))
    p = cli("study", "tiny.toml", "--scheduler", "tcp://127.0.0.1:1", "--out", "o2")
    assert p.returncode == 2 and "duavnet[distributed]" in p.stderr and "Traceback" not in p.stderr
