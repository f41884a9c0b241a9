"""Studies: parameter sweeps over many runs, on local processes or a Dask cluster.

A study is a TOML definition (see ``studies/*.toml`` and ``docs/model.md``,
section "Studies and reports"): a base configuration, sweeps (a key with a list
of values, or an explicit list of override sets), runs per point, a study seed
and the record fields of interest. :func:`load_study` turns it into a plan of
points; :func:`run_study` runs every (point, run) pair once and appends each
finished run to a Parquet dataset (one file per run, written atomically), so a
killed study loses only the runs in flight and ``--resume`` continues it.

The seed of a run is a pure function of the study seed, the point's
configuration hash and the run index, so results do not depend on the number of
workers, on the scheduler or on the order in which runs finish.
"""

from duavnet.study.commands import cmd_study
from duavnet.study.constants import (
    CHECK_KEYS,
    EXPECTATIONS,
    FAIL_EXPECTATIONS,
    LOCK_FILE,
    MANIFEST,
    MAX_RUNS,
    PAPER_KEYS,
    PER_DUAV,
    POINT_KEYS,
    RESULTS_FILE,
    RUNS_DIR,
    STUDY_KEYS,
    STUDY_KINDS,
    SWEEP_KEYS,
)
from duavnet.study.definition import (
    Point,
    RunTask,
    Study,
    Sweep,
    resolve_study,
    run_file_name,
    run_seed,
    shipped_studies,
)
from duavnet.study.executors import Interrupted, check_workers, execute_run
from duavnet.study.parse import check_name, label_value, load_study, parse_study, record_fields
from duavnet.study.progress import Progress
from duavnet.study.resume import check_out, resume_plan
from duavnet.study.runner import StudyOutcome, consolidate, lock_out, run_study
from duavnet.study.storage import load_results, read_manifest, read_run, stored_runs, write_row

__all__ = [
    "Point",
    "Progress",
    "RunTask",
    "Study",
    "StudyOutcome",
    "Sweep",
    "Interrupted",
    "check_out",
    "check_workers",
    "execute_run",
    "label_value",
    "load_results",
    "load_study",
    "parse_study",
    "read_manifest",
    "record_fields",
    "resolve_study",
    "resume_plan",
    "run_seed",
    "run_study",
    "shipped_studies",
    "CHECK_KEYS",
    "EXPECTATIONS",
    "FAIL_EXPECTATIONS",
    "LOCK_FILE",
    "MANIFEST",
    "MAX_RUNS",
    "PAPER_KEYS",
    "PER_DUAV",
    "POINT_KEYS",
    "RESULTS_FILE",
    "RUNS_DIR",
    "STUDY_KEYS",
    "STUDY_KINDS",
    "SWEEP_KEYS",
    "check_name",
    "cmd_study",
    "consolidate",
    "lock_out",
    "read_run",
    "run_file_name",
    "stored_runs",
    "write_row",
]
