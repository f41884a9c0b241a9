"""Continuing a stored study: the plan to resume and the checks of its results directory."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from duavnet.errors import StudyError
from duavnet.study.constants import LOCK_FILE, MANIFEST, RUNS_DIR
from duavnet.study.definition import Study
from duavnet.study.executors import check_workers
from duavnet.study.parse import _n, label_value
from duavnet.study.storage import _bad_run, read_manifest, stored_runs


def _stored_counts(stored: Iterable[tuple[str, int]], base_point: str) -> tuple[int, int]:
    """Runs per point that stored runs need: (other points, base point), from the run indices."""
    other = max((r + 1 for pid, r in stored if pid != base_point), default=0)
    base = max((r + 1 for pid, r in stored if pid == base_point), default=0)
    return other, base


def resume_plan(out: str | Path, study: Study, runs: int | None = None,
                base_runs: int | None = None,
                max_time: float | None = None) -> tuple[dict[str, Any], list[str]]:
    """The plan a ``--resume`` continues: the one stored in ``out``, or extended by the options.

    Rules (``duavnet study --help``): without ``--runs`` / ``--base-runs`` /
    ``--max-time`` the stored values are kept, whatever the definition says
    now; a larger ``--runs`` / ``--base-runs`` extends the plan (the new runs
    get the seeds the seed rule gives them); a smaller one is accepted only
    while it keeps every stored run (it shortens an unfinished plan) and is
    refused if stored runs would fall outside it; ``--max-time`` must equal
    the stored time limit (another limit makes other points). A manifest whose
    plan has fewer runs than are stored (as an older duavnet wrote after a
    smaller ``--runs``) is raised to cover them.

    Args:
        out: The results directory (with a manifest).
        study: The study as loaded with the command-line options.
        runs: ``--runs``, or None.
        base_runs: ``--base-runs``, or None.
        max_time: ``--max-time``, or None.

    Returns:
        ``{"runs", "base_runs", "max_time"}`` to load the study with, and notes
        for the user (what the plan is and why).

    Raises:
        StudyError: An option would hide stored runs or change the time limit.
    """
    prev = read_manifest(out)["study"]
    given = {"runs": runs, "base_runs": base_runs, "max_time": max_time}
    if prev.get("name") != study.name or prev.get("seed", study.seed) != study.seed:
        return given, []  # not this study's results: check_out says so
    where = str(out)
    bp = str(prev.get("base_point", ""))
    need = _stored_counts(stored_runs(out), bp)
    notes: list[str] = []
    p_runs, p_base = _stored_plan(prev, study, need, where, notes)
    runs = _plan_runs(runs, p_runs, need[0], study, where, notes)
    if not bp or not study.base_point:
        base_runs = None
    else:
        base_runs = _plan_base_runs(base_runs, runs, p_base, need[1], study, where, notes)
    max_time = _plan_max_time(max_time, prev.get("max_time"), study, where, notes)
    return {"runs": runs, "base_runs": base_runs, "max_time": max_time}, notes


def _stored_plan(prev: Mapping[str, Any], study: Study, need: tuple[int, int], where: str,
                 notes: list[str]) -> tuple[int, int]:
    """The manifest's ``(runs, base_runs)``, raised to cover the stored runs ``need``.

    Appends a note to ``notes`` when the manifest plans fewer runs than are stored.
    """
    p_runs = int(prev.get("runs", study.runs))
    p_base = int(prev.get("base_runs", 0) or 0)
    if need[0] > p_runs or need[1] > max(p_runs, p_base):
        notes.append(f"{where!r} holds more runs than its manifest plans ({_n(p_runs, 'run')} per "
                     "point); the plan is raised to cover every stored run")
        p_runs, p_base = max(p_runs, need[0]), max(p_base, need[1])
    return p_runs, p_base


def _plan_runs(runs: int | None, p_runs: int, need: int, study: Study, where: str,
               notes: list[str]) -> int:
    """Runs per point of the resumed plan: ``--runs``, else the stored plan ``p_runs``.

    Raises:
        StudyError: ``--runs`` is below ``need``, the runs per point that are stored.
    """
    if runs is None:
        if p_runs != study.runs:
            notes.append(f"continuing the stored plan of {_n(p_runs, 'run')} per point (the "
                         f"definition says {study.runs}; --runs N extends it)")
        return p_runs
    if runs < need:
        raise StudyError(f"--runs: got {runs}, expected at least {need}: {where!r} holds runs up "
                         f"to run index {need - 1} of a point, which a plan of {_n(runs, 'run')} "
                         "per point would hide (omit --runs to continue the stored plan of "
                         f"{p_runs})")
    if runs != p_runs:
        notes.append(f"the plan changes from {p_runs} to {_n(runs, 'run')} per point"
                     + (" (new runs are appended)" if runs > p_runs else
                        " (no stored run is beyond it)"))
    return runs


def _plan_base_runs(base_runs: int | None, runs: int, p_base: int, need_base: int,
                    study: Study, where: str, notes: list[str]) -> int | None:
    """Runs of the base point of the resumed plan: ``--base-runs``, else the stored plan.

    Raises:
        StudyError: ``--base-runs`` (or ``runs``, if larger) is below ``need_base``,
            the base point's stored runs.
    """
    if base_runs is None:
        defined = study.runs_of(study.base_point)
        if p_base > runs and p_base != defined:
            notes.append(f"continuing the stored plan of {_n(p_base, 'run')} of the base point "
                         f"(the definition gives {defined}; --base-runs N extends it)")
        return p_base or None
    if max(runs, base_runs) < need_base:
        raise StudyError(f"--base-runs: got {base_runs}, expected at least {need_base}: "
                         f"{where!r} holds {_n(need_base, 'run')} of the base point, which a "
                         f"plan of {max(runs, base_runs)} would hide (omit --base-runs to "
                         "continue the stored plan)")
    return base_runs


def _plan_max_time(max_time: float | None, p_mt: float | None, study: Study, where: str,
                   notes: list[str]) -> float | None:
    """The per-run time limit of the resumed plan: the stored one ``p_mt``.

    Raises:
        StudyError: ``--max-time`` differs from ``p_mt``.
    """
    if max_time is None:
        if p_mt != study.max_time and p_mt is not None:
            now = "none" if study.max_time is None else label_value(study.max_time)
            notes.append(f"continuing with the stored per-run max_time {label_value(p_mt)} (the "
                         f"definition says {now})")
        return p_mt
    if p_mt is None or float(max_time) != float(p_mt):
        stored_mt = "none (the base's sim.max_time)" if p_mt is None else label_value(p_mt)
        raise StudyError(f"--max-time: got {label_value(max_time)}, expected {stored_mt} as "
                         f"stored in {where!r} (another time limit makes other points, whose runs "
                         "cannot be mixed with these); omit --max-time to continue, or choose "
                         "another --out")
    return max_time


def check_out(study: Study, out: str | Path, *, workers: int = 1, scheduler: str | None = None,
              resume: bool = False) -> dict[str, Any]:
    """Check, before anything is written, that ``study`` may store its runs in ``out``.

    Args:
        study: The study about to run.
        out: Its results directory.
        workers: ``--workers``.
        scheduler: ``--scheduler``.
        resume: ``--resume``.

    Returns:
        The manifest already in ``out`` (empty if there is none).

    Raises:
        StudyError: Bad ``--workers`` or ``--scheduler``; ``out`` is a file, a
            non-empty directory that is not a results directory, holds another
            study (other name, other seed, other time limit, or runs of points
            this study does not have), holds runs and ``resume`` is false, or
            holds runs beyond the study's plan (a smaller ``runs`` would hide
            them). Nothing is changed.
    """
    check_workers(workers, scheduler)
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise StudyError(f"--out: got {str(out)!r}, expected a results directory (it is a file)")
    old: dict[str, Any] = {}
    if (out / MANIFEST).exists():
        old = read_manifest(out)
        _check_same_study(study, old["study"], out)
    elif out.is_dir():
        _check_no_other_files(out)
    stored = stored_runs(out)
    if stored and not resume:
        raise StudyError(f"{str(out)!r} already holds {len(stored)} stored runs; use --resume "
                         f"to continue the study or choose another --out")
    _check_stored_in_plan(study, stored, out, old)
    if stored:
        _check_run_files(stored)
    return old


def _check_same_study(study: Study, prev: Mapping[str, Any], out: Path) -> None:
    """Refuse results of another study: the manifest's name, seed and time limit must match."""
    if prev["name"] != study.name:
        raise StudyError(f"{str(out)!r} holds results of study {prev['name']!r}, not "
                         f"{study.name!r}; choose another --out")
    if "seed" in prev and prev["seed"] != study.seed:
        raise StudyError(f"[study] seed: got {study.seed}, expected {prev['seed']} as stored "
                         f"in {str(out)!r} (runs with another seed cannot be mixed); "
                         "choose another --out")
    if "max_time" in prev and prev["max_time"] != study.max_time:
        then = "none" if prev["max_time"] is None else label_value(prev["max_time"])
        now = "none" if study.max_time is None else label_value(study.max_time)
        raise StudyError(f"[study] max_time: got {now}, expected {then} as stored in "
                         f"{str(out)!r} (runs with another time limit cannot be mixed); "
                         "choose another --out")


def _check_no_other_files(out: Path) -> None:
    """Refuse a directory without a manifest that holds anything but runs and the lock."""
    others = sorted(e.name for e in out.iterdir() if e.name not in (RUNS_DIR, LOCK_FILE))
    if others:
        raise StudyError(f"--out: got {str(out)!r}, expected a new or empty directory or a "
                         f"study results directory (it holds {len(others)} other entries, "
                         f"e.g. {others[0]!r}, and no {MANIFEST})")


def _check_stored_in_plan(study: Study, stored: Mapping[tuple[str, int], Path], out: Path,
                          old: Mapping[str, Any]) -> None:
    """Refuse stored runs of points the study lacks, or beyond its runs per point."""
    ids = {p.id for p in study.points}
    foreign = sorted({pid for pid, _ in stored if pid not in ids})
    if foreign:
        raise StudyError(f"{str(out)!r} holds runs of {len(foreign)} point(s) this study does not "
                         f"have (e.g. {foreign[0]!r}): {_why_points_differ(study, old)}; choose "
                         "another --out")
    beyond = sorted((r, pid) for pid, r in stored if r >= study.runs_of(pid))
    if beyond:
        r, pid = beyond[-1]
        raise StudyError(f"{str(out)!r} holds {_n(len(beyond), 'stored run')} beyond this plan of "
                         f"{_n(study.runs_of(pid), 'run')} for point {study.point(pid).label!r} "
                         f"(up to run index {r}), which it would hide; plan at least {r + 1} "
                         "runs (--runs / --base-runs), or choose another --out")


def _check_run_files(stored: Mapping[tuple[str, int], Path]) -> None:
    """Refuse a stored run file whose one row is not the point and run its name says."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    for key, f in sorted(stored.items()):  # two columns only: cheap, fails before any run
        try:
            t = pq.read_table(f, columns=["point", "run_index"])
            got = (t.column("point")[0].as_py(), t.column("run_index")[0].as_py())
        except (OSError, pa.ArrowException, KeyError, IndexError) as e:
            raise _bad_run(f, e) from None
        if t.num_rows != 1 or got != key:
            raise StudyError(f"stored run {str(f)!r} holds {_n(t.num_rows, 'row')}, point "
                             f"{got[0]!r} run {got[1]!r}, not the point {key[0]!r} run "
                             f"{key[1]} its name says (copied or renamed?); move it away, "
                             "then --resume runs it again")


def _config_keys(cfg: Mapping[str, Any]) -> set[str]:
    """The dotted keys of a configuration in its stored (``Config.to_dict``) form."""
    return {f"{sec}.{k}" for sec, body in cfg.items() if isinstance(body, Mapping) for k in body}


def _why_points_differ(study: Study, old: Mapping[str, Any]) -> str:
    """Why stored point ids are not this study's: its definition, or duavnet's configuration keys.

    Point ids are configuration hashes over every key, so a duavnet that has
    keys the stored runs' configuration lacked (or lacks keys it had) gives
    every point another id.
    """
    then = old.get("study", {}).get("base_config")
    if isinstance(then, Mapping):
        now = _config_keys(study.to_dict()["base_config"])
        added, gone = sorted(now - _config_keys(then)), sorted(_config_keys(then) - now)
        if added or gone:
            what = ", ".join([*(f"new {k}" for k in added), *(f"no {k}" for k in gone)][:4])
            version = old.get("git_commit") or old.get("duavnet_version") or "another version"
            return (f"they ran with {version}, whose configuration keys differ from this "
                    f"duavnet's ({what}), which changes every point's configuration hash")
    return "the study definition changed since they ran"
