"""Names shared by the study definition, its storage and the report: keys, kinds, files."""

from __future__ import annotations

import re

#: Keys allowed in a study file's ``[study]`` table.
STUDY_KEYS = ("name", "description", "kind", "seed", "runs", "base_runs", "max_time",
              "fields", "include_base", "note")
#: Keys allowed in one ``[[sweeps]]`` table.
SWEEP_KEYS = ("name", "label", "unit", "key", "values", "points", "set", "baseline_x", "paper",
              "verdict", "log_x", "note", "compare")
#: Keys allowed in one ``[[sweeps.points]]`` table.
POINT_KEYS = ("x", "label", "set")
#: Study kinds; the kind selects the report's extra sections.
STUDY_KINDS = ("generic", "paper", "resilience", "ablation")
#: Keys allowed in one ``[sweeps.paper]`` table.
PAPER_KEYS = ("claim", "figure", "checks")
#: Keys allowed in one of its ``checks``.
CHECK_KEYS = ("metric", "expect", "at", "from")
#: Trend expectations of a check (rules in :func:`duavnet.report.check_trend`).
EXPECTATIONS = ("increasing", "decreasing", "flat", "decreasing_saturating", "fails_above",
                "fails_below")
#: Expectations about the success rate, with a threshold ``at``.
FAIL_EXPECTATIONS = ("fails_above", "fails_below")
#: Suffix of a record field divided by ``swarm.n_duavs`` (per-dUAV overhead).
PER_DUAV = "_per_duav"

MANIFEST = "manifest.json"
#: Most runs in one study's plan (each is a file in ``OUT/runs``; the plan is built whole).
MAX_RUNS = 1_000_000
#: Lock file of a results directory while a study writes to it (holds who writes).
LOCK_FILE = ".duavnet-lock"
RUNS_DIR = "runs"
RESULTS_FILE = "results.parquet"
_RUN_FILE = re.compile(r"^([0-9a-f]{16})-r(\d{5})\.parquet$")
#: A study or sweep name: it names a folder (``results/NAME``, ``reports/NAME``) and a file
#: (``figures/NAME.png``), so no path separator, no ``..``, no leading dot or dash.
_SAFE_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.+=-]{0,79}")
