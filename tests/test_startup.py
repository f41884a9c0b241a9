"""Start-up: a short ``duavnet run`` imports only what it needs (issue 17).

scipy (k-d trees of large swarms, the normal CDF of random range models and
normal jitter), pandas, pyarrow (study results, traces) and matplotlib (report
figures) cost 0.1-0.6 s each to import; a default run uses none of them. Each
check runs in a fresh interpreter, so no other test's imports count.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

HEAVY = ("scipy", "pandas", "pyarrow", "matplotlib")


def _imported_after(code: str) -> set[str]:
    prog = (f"import sys\n{code}\n"
            "import json\nprint(json.dumps(sorted({m.split('.')[0] for m in sys.modules})))")
    out = subprocess.run([sys.executable, "-c", prog], capture_output=True, text=True,
                         check=True).stdout
    return set(json.loads(out.strip().splitlines()[-1]))


def test_import_cli_and_a_default_run_import_no_heavy_package():
    mods = _imported_after(
        "import contextlib, io\nfrom duavnet.cli import main\n"
        "with contextlib.redirect_stdout(io.StringIO()):\n"
        "    assert main(['run', '--set', 'sim.max_time=3', '--json']) == 0")
    assert "duavnet" in mods and "numpy" in mods  # the run did happen
    assert mods.isdisjoint(HEAVY), sorted(mods & set(HEAVY))


@pytest.mark.parametrize(("overrides", "needs"), [
    (["swarm.n_duavs=130", "zone.size=[900.0, 900.0, 900.0]"], "scipy"),  # k-d tree
    (["channel.range_model=log_distance"], "scipy"),  # log-normal shadowing: the normal CDF
    (["channel.latency_model=distance", "channel.jitter=normal", "channel.jitter_scale=0.1"],
     "scipy"),
])
def test_what_needs_scipy_still_gets_it(overrides, needs):
    mods = _imported_after(
        "from duavnet.config import load_config\nfrom duavnet.simulation import run\n"
        f"run(load_config(overrides={overrides!r} + ['sim.max_time=3']))")
    assert needs in mods
