"""Packaging: the wheel maps protocols/ and channels/ into duavnet; bare imports are banned."""

from __future__ import annotations

import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_wheel_contains_subpackages(tmp_path):
    p = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-w",
         str(tmp_path), str(ROOT)], capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-2000:]
    wheel = next(tmp_path.glob("duavnet-*.whl"))
    names = zipfile.ZipFile(wheel).namelist()
    assert "duavnet/protocols/__init__.py" in names
    assert "duavnet/protocols/balanced.py" in names
    assert "duavnet/channels/__init__.py" in names
    assert "duavnet/channels/loss.py" in names
    assert "duavnet/study/__init__.py" in names
    assert "duavnet/study/runner.py" in names
    assert "duavnet/report/verdicts.py" in names
    assert "duavnet/py.typed" in names
    assert not any(n.startswith(("protocols/", "channels/")) for n in names)


def test_ruff_bans_bare_subpackage_imports(tmp_path):
    ruff = Path(sys.executable).with_name("ruff")
    if not ruff.exists():
        pytest.skip("ruff is not installed in this environment (install the dev extra)")
    bad = tmp_path / "bad.py"
    bad.write_text('"""Bad."""\n\nimport protocols\nfrom channels import loss\n')
    p = subprocess.run([str(ruff), "check", "--config", str(ROOT / "pyproject.toml"),
                        "--select", "TID251", str(bad)], capture_output=True, text=True)
    assert p.returncode == 1
    assert "TID251" in p.stdout
    assert "duavnet.protocols" in p.stdout


def test_project_passes_ruff():
    ruff = Path(sys.executable).with_name("ruff")
    if not ruff.exists():
        pytest.skip("ruff is not installed in this environment (install the dev extra)")
    p = subprocess.run([str(ruff), "check", "duavnet", "protocols", "channels", "studies"],
                       cwd=ROOT, capture_output=True, text=True)
    assert p.returncode == 0, p.stdout[-3000:]
