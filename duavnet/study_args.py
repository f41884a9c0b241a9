"""The ``duavnet study`` command's arguments, without importing the study package.

One reason: ``duavnet`` builds every subcommand's parser before it knows which
command runs, and the study package (definitions, executors, storage, ...) is
about 12 ms of CPU to import; ``duavnet run`` never uses it. The command's
function imports it when ``duavnet study`` runs.
"""

from __future__ import annotations

import os
from typing import Any


def _cmd_study(args: Any) -> int:
    """``duavnet study``: :func:`duavnet.study.commands.cmd_study`."""
    from duavnet.study.commands import cmd_study

    return cmd_study(args)


def _default_workers() -> int:
    return max(1, os.cpu_count() or 1)


_STUDY_EPILOG = """\
--resume continues the study stored in --out (default results/NAME):
  * without --runs / --base-runs / --max-time it continues the stored plan
    (runs per point, base point runs, max_time), whatever the definition's
    values are now;
  * a larger --runs or --base-runs extends the plan: the new runs are appended
    with the seeds the seed rule gives them (the stored ones are kept);
  * a smaller one may shorten a plan that is not finished, but never below the
    runs already stored: a --runs that would hide stored runs is an error;
  * --max-time must equal the stored time limit (another limit makes other
    points); to change it, choose another --out.
SIGINT (Ctrl-C) and SIGTERM stop a study the same way: the runs stored so far
stay, the worker processes stop, the exit status is 130 or 143, and --resume
continues it.
"""


def add_commands(sub: Any) -> None:
    """Add ``study`` to the ``duavnet`` subcommand parsers."""
    import argparse

    p = sub.add_parser("study", help="run a parameter study (sweeps x runs) and store results",
                       epilog=_STUDY_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("study", nargs="?", metavar="NAME_OR_FILE",
                   help="shipped study name (see --list) or a TOML file")
    p.add_argument("--runs", type=int, metavar="N",
                   help="runs at every point, the base point too unless --base-runs is given "
                        "(overrides the study; with --resume see below)")
    p.add_argument("--workers", type=int, metavar="N", default=_default_workers(),
                   help="local worker processes (default: CPU count; 1 = in this process)")
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                   help="run on a Dask distributed cluster (needs duavnet[distributed])")
    p.add_argument("--out", metavar="DIR", help="results directory (default results/NAME)")
    p.add_argument("--resume", action="store_true",
                   help="continue the stored study in --out: skip stored runs, keep its plan")
    p.add_argument("--retry-failed", action="store_true",
                   help="with --resume, run again the runs stored with errors")
    p.add_argument("--base-runs", type=int, metavar="N",
                   help="runs of the base (default) point, at least --runs (overrides the study)")
    p.add_argument("--max-time", type=float, metavar="TICKS",
                   help="per-run sim.max_time (overrides the study)")
    p.add_argument("--dry-run", action="store_true", help="print the plan, run nothing")
    p.add_argument("--list", action="store_true", help="list the shipped studies")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.set_defaults(func=_cmd_study)
