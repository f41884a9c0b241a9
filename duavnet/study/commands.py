"""The ``duavnet study`` command."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

from duavnet.errors import StudyError
from duavnet.study.constants import LOCK_FILE, MANIFEST
from duavnet.study.definition import Study, shipped_studies
from duavnet.study.executors import Interrupted, _stop_on_signals, check_workers
from duavnet.study.parse import _n, label_value, load_study
from duavnet.study.progress import _fmt_duration
from duavnet.study.resume import check_out, resume_plan
from duavnet.study.runner import StudyOutcome, _make_dir, lock_out, run_study
from duavnet.study.storage import stored_runs


def _plan_text(study: Study) -> str:
    """``33 points x 1 run (base point 100) = 132 runs``."""
    extra = (f" (base point {study.runs_of(study.base_point)})"
             if study.base_point and study.runs_of(study.base_point) > study.runs else "")
    return (f"{_n(len(study.points), 'point')} x {_n(study.runs, 'run')}{extra} = "
            f"{_n(study.total_runs, 'run')}")


def _max_time_text(study: Study) -> str:
    """The per-run time limit of the plan, and the sweeps that set their own."""
    from duavnet.config import build_config

    if study.max_time is not None:
        text = label_value(study.max_time)
    else:
        text = f"{label_value(build_config(study.base, []).sim.max_time)} (from the base)"
    swept = []
    for s in study.sweeps:
        vals = [dict(study.point(pid).overrides).get("sim.max_time") for pid in s.point_ids]
        if any(v is not None for v in vals):
            swept.append(f"sweep {s.name!r}: "
                         + ", ".join("base" if v is None else label_value(v) for v in vals))
    return text + (f", except where swept ({'; '.join(swept)})" if swept else "")


def _n_stored(study: Study, out: Path) -> int:
    """How many runs of ``study``'s points are stored in ``out``."""
    ids = {p.id for p in study.points}
    return sum(pid in ids for pid, _ in stored_runs(out))


def _continue_command(args: Any, out: Path) -> str:
    import shlex

    return f"duavnet study {shlex.quote(args.study)} --out {shlex.quote(str(out))} --resume"


def cmd_study(args: Any) -> int:
    """``duavnet study``."""
    if args.list or not args.study:
        for name, path in shipped_studies().items():
            print(f"{name:12s} {path}")
        return 0
    if args.retry_failed and not args.resume:
        raise StudyError("--retry-failed: expected together with --resume (it re-runs the "
                         "failed runs of a stored study)")
    check_workers(args.workers, args.scheduler)
    study, out = _study_and_out(args)
    stored_keys = set(stored_runs(out)) if args.resume else set()
    workers = 1 if args.scheduler else args.workers  # a cluster's size is not known yet
    if args.dry_run:
        _print_plan(args, study, out, workers, stored_keys)
        return 0
    where = args.scheduler or (f"{args.workers} local worker processes" if args.workers > 1
                               else "this process")
    check_out(study, out, workers=args.workers, scheduler=args.scheduler, resume=args.resume)
    if (out / LOCK_FILE).is_file():  # say it before the plan line, not after it
        with lock_out(out):
            pass
    _make_dir(out, out)
    from duavnet.estimate import estimate_text

    print(f"study {study.name}: {_plan_text(study)} on {where} -> {out}; "
          f"{estimate_text(study, workers, stored_keys)}", file=sys.stderr)
    res = _run(args, study, out)
    print(f"study {study.name}: {_n(res.ran, 'run')} in {_fmt_duration(res.wall_s)} "
          f"({res.wall_s:.1f} s wall), {_n(res.errors, 'error')}, {res.skipped} already stored; "
          f"results in {out}  (next: duavnet report {out})")
    return 0


def _study_and_out(args: Any) -> tuple[Study, Path]:
    """The study as the options give it, and its results directory.

    With ``--resume`` and a stored study in ``--out``, the study is loaded with
    the plan :func:`~duavnet.study.resume.resume_plan` continues, and its notes
    go to stderr.
    """
    study = load_study(args.study, runs=args.runs, max_time=args.max_time,
                       base_runs=args.base_runs)
    out = Path(args.out) if args.out else Path("results") / study.name
    given = {"runs": args.runs, "base_runs": args.base_runs, "max_time": args.max_time}
    if args.resume and (out / MANIFEST).is_file():
        plan, notes = resume_plan(out, study, **given)
        if plan != given:
            study = load_study(args.study, **plan)
        for note in notes:
            print(f"study {study.name}: {note}", file=sys.stderr)
    return study, out


def _print_plan(args: Any, study: Study, out: Path, workers: int,
                stored_keys: set[tuple[str, int]]) -> None:
    """``--dry-run``: the plan, its time limit, the estimate and every sweep's values."""
    from duavnet.estimate import estimate_text

    n_stored = _n_stored(study, out) if args.resume else 0
    print(f"study {study.name} ({study.kind}) from {study.source}: {_plan_text(study)}, "
          f"per-run max_time {_max_time_text(study)}"
          + (f"; {n_stored} already stored in {out}" if n_stored else ""))
    print(f"  {estimate_text(study, workers, stored_keys)}")
    for s in study.sweeps:
        xs = ", ".join(label_value(x) for x in s.xs)
        print(f"  sweep {s.name}: {s.label} = [{xs}]")


def _run(args: Any, study: Study, out: Path) -> StudyOutcome:
    """Run the study; a stop signal or a write error says what is stored and how to go on.

    Raises:
        Interrupted: SIGINT or SIGTERM (exit status 130 or 143).
        StudyError: ``out`` cannot be written (the stored runs are intact).
    """
    try:
        with _stop_on_signals():
            return run_study(study, out, workers=args.workers, scheduler=args.scheduler,
                             resume=args.resume, retry_failed=args.retry_failed,
                             progress=None if args.quiet else sys.stderr)
    except KeyboardInterrupt as e:
        import signal

        signum = getattr(e, "signum", signal.SIGINT)
        n = _n_stored(study, out)
        raise Interrupted(signum, f"interrupted ({signal.Signals(signum).name}): {n} of "
                                  f"{_n(study.total_runs, 'run')} stored in {out}; "
                                  f"'{_continue_command(args, out)}' continues the study") from None
    except OSError as e:  # a full disk, a folder made read-only, a removed --out
        where = e.filename or out
        raise StudyError(f"cannot write {str(where)!r}: {e.strerror or e}; the "
                         f"{_n_stored(study, out)} of {_n(study.total_runs, 'run')} stored in "
                         f"{out} are intact; when it can be written, "
                         f"'{_continue_command(args, out)}' continues the study") from None
