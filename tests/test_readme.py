"""The README's Python examples run as written (each in a fresh interpreter)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

README = Path(__file__).resolve().parent.parent / "README.md"


def python_blocks() -> list[str]:
    return re.findall(r"```python\n(.*?)```", README.read_text(encoding="utf-8"), flags=re.S)


def run_python(code: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=600)


def test_readme_has_the_api_and_plugin_examples():
    blocks = python_blocks()
    assert any("from duavnet import load_config, run" in b for b in blocks)
    assert any("LOSS_MODELS.register" in b for b in blocks)


def _block_params() -> list:
    """One parameter per block; the API loop (20 full missions, minutes) is a slow test."""
    return [pytest.param(i, marks=pytest.mark.slow) if "for seed in range" in b else i
            for i, b in enumerate(python_blocks())]


@pytest.mark.parametrize("i", _block_params())
def test_readme_python_block_runs(i):
    code = python_blocks()[i]
    if "LOSS_MODELS.register" in code:
        # The plugin must also work inside a run, chosen by its name.
        name = re.search(r'LOSS_MODELS\.register\("([^"]+)"\)', code).group(1)
        code += (
            "\nfrom duavnet import load_config, run\n"
            f"r = run(load_config(overrides=['channel.loss={name}', 'sim.max_time=20']))\n"
            "assert r['dropped_lost'] > 0 and r['messages_delivered'] > 0, r\n"
        )
    p = run_python(code)
    assert p.returncode == 0, p.stderr[-3000:]
