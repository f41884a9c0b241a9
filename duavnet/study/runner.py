"""Running a study into its results directory, under a lock, appending as runs finish."""

from __future__ import annotations

import contextlib
import json
import os
import platform
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

from duavnet.atomic import atomic_write_bytes
from duavnet.errors import StudyError
from duavnet.study.constants import LOCK_FILE, MANIFEST, RESULTS_FILE, RUNS_DIR
from duavnet.study.definition import Study
from duavnet.study.executors import _STOP, run_dask, run_inline, run_pool
from duavnet.study.progress import Progress
from duavnet.study.resume import check_out
from duavnet.study.storage import _git_commit, load_results, read_run, stored_runs, write_row


# --------------------------------------------------------------------------- the study
@dataclass
class StudyOutcome:
    """Summary of one :func:`run_study` call.

    Attributes:
        out: Results directory.
        total: Runs in the plan.
        skipped: Runs already stored and not run again.
        ran: Runs executed in this call.
        errors: Runs of this call that raised.
        wall_s: Wall time of this call (s).
    """

    out: Path
    total: int
    skipped: int
    ran: int
    errors: int
    wall_s: float


def _lock_holder(path: Path) -> str:
    """What the lock file says about the study that holds it."""
    try:
        info = json.loads(path.read_text(encoding="utf-8"))
        return (f"pid {info['pid']} on {info['host']} since {info['since']} "
                f"({info['command']})")
    except (OSError, ValueError, KeyError, TypeError):
        return "another process"


@contextlib.contextmanager
def lock_out(out: Path) -> Iterator[None]:
    """Hold an exclusive lock on the results directory ``out`` (which exists) while inside.

    An advisory ``flock`` on ``out/.duavnet-lock``, which also records the
    holder (pid, host, start time, command). The system releases it when the
    holder ends, however it ends, so a killed study never leaves ``out``
    locked. Where ``fcntl`` does not exist (Windows) no lock is taken.

    Raises:
        StudyError: Another process holds the lock (the message names it).
    """
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        yield
        return
    path = out / LOCK_FILE
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as e:
        raise StudyError(f"--out: got {str(out)!r}, expected a writable directory (cannot "
                         f"create {str(path)!r}: {e.strerror or e})") from None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            raise StudyError(f"--out: {str(out)!r} is in use by another study: "
                             f"{_lock_holder(path)}; wait until it ends or choose another "
                             "--out") from None
        info = {"pid": os.getpid(), "host": platform.node(),
                "since": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                "command": " ".join(["duavnet", *sys.argv[1:]])[:300]}
        os.ftruncate(fd, 0)
        os.write(fd, json.dumps(info).encode())
        yield
    finally:
        os.close(fd)  # releases the lock


def _make_dir(path: Path, out: Path) -> None:
    """Create ``path`` (``out`` or a directory in it), or say which ``--out`` cannot be."""
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise StudyError(f"--out: got {str(out)!r}, expected a directory that can be created "
                         f"({e.strerror or e})") from None


def run_study(
    study: Study,
    out: str | Path,
    workers: int = 1,
    scheduler: str | None = None,
    resume: bool = False,
    retry_failed: bool = False,
    progress: TextIO | None = None,
    on_result: Callable[[dict[str, Any]], None] | None = None,
) -> StudyOutcome:
    """Run every (point, run) of a study not yet stored, storing each as it finishes.

    Args:
        study: The study.
        out: Results directory (created; holds ``manifest.json`` and ``runs/``).
        workers: Local worker processes; 1 runs in this process.
        scheduler: Dask scheduler address (``tcp://host:port``); overrides ``workers``.
        resume: Continue a study in ``out``; without it a non-empty ``out`` is an error.
        retry_failed: With ``resume``, run again the runs stored as failed.
        progress: Stream for the progress line (``sys.stderr``), or None.
        on_result: Called with each stored row (after it is on disk).

    Returns:
        The outcome.

    Raises:
        StudyError: ``out`` holds another study or results without ``resume``;
            a worker or the scheduler failed (finished runs stay stored).
    """
    out = Path(out)
    if not (out / MANIFEST).is_file():  # refuse a folder of other files before the lock file
        check_out(study, out, workers=workers, scheduler=scheduler, resume=resume)
    _make_dir(out, out)
    with lock_out(out):
        # again under the lock: another study may have written here meanwhile
        old = check_out(study, out, workers=workers, scheduler=scheduler, resume=resume)
        return _run_locked(study, out, old, workers, scheduler, retry_failed, progress,
                           on_result)


def _run_locked(study: Study, out: Path, old: dict[str, Any], workers: int,
                scheduler: str | None, retry_failed: bool, progress: TextIO | None,
                on_result: Callable[[dict[str, Any]], None] | None) -> StudyOutcome:
    """:func:`run_study` once ``out`` is checked and locked."""
    runs_dir = out / RUNS_DIR
    stored = stored_runs(out)
    _make_dir(runs_dir, out)
    for f in runs_dir.glob(".tmp-*"):  # half-written files of a killed study
        f.unlink(missing_ok=True)
    kept = _kept(stored, retry_failed)
    all_tasks = list(study.tasks())
    todo = [t for t in all_tasks if (t.point, t.run_index) not in kept]
    done_before = len(all_tasks) - len(todo)
    session = _new_session(workers, scheduler, len(todo))
    manifest = _manifest(study, old, session)
    _save_manifest(out, manifest)
    from duavnet.progress import study_progress

    # a live bar on a terminal, else a line every 5 % (Progress)
    prog = (study_progress(study.name, len(all_tasks), done_before, progress)
            or Progress(study.name, len(all_tasks), done_before, progress))
    sink = _Sink(runs_dir, session, prog, on_result)
    t0 = time.monotonic()
    try:
        _execute(todo, sink, workers, scheduler)
    finally:
        prog.close()
        _close_session(session, time.monotonic() - t0, sink.loads, len(todo))
        _save_manifest(out, manifest)
    if len(stored_runs(out)) >= len(all_tasks):
        consolidate(out)
    return StudyOutcome(out, len(all_tasks), done_before, session["runs_done"], sink.errors,
                        session["wall_s"])


def _kept(stored: dict[tuple[str, int], Path], retry_failed: bool) -> dict[tuple[str, int], Path]:
    """The stored runs not to run again: all of them, or with ``retry_failed`` the successes."""
    if not (retry_failed and stored):
        return stored
    return {key: f for key, f in stored.items()
            if read_run(f, columns=["status"]).column("status")[0].as_py() != "error"}


def _new_session(workers: int, scheduler: str | None, planned: int) -> dict[str, Any]:
    """The manifest entry of this call, before any run."""
    return {"started": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "workers": workers,
            "scheduler": scheduler or "", "runs_planned": planned, "runs_done": 0, "errors": 0,
            "wall_s": 0.0}


def _manifest(study: Study, old: dict[str, Any], session: dict[str, Any]) -> dict[str, Any]:
    """The manifest: the study, where and with what it ran, and every session (this one last)."""
    return {
        "format": 1, "study": study.to_dict(), "created": old.get("created", session["started"]),
        "duavnet_version": _version(), "git_commit": _git_commit(),
        "python": platform.python_version(), "platform": platform.platform(),
        "cpu_count": os.cpu_count(), "sessions": [*old.get("sessions", []), session],
    }


def _save_manifest(out: Path, manifest: dict[str, Any]) -> None:
    atomic_write_bytes(out / MANIFEST, json.dumps(manifest, indent=1, default=str).encode(),
                       fsync=True)


class _Sink:
    """Stores each finished run, counts it in the session, shows progress, then may stop.

    Attributes:
        errors: Runs of this call stored with status ``error``.
        loads: One-minute load average at each stored run (where the system has one).
    """

    def __init__(self, runs_dir: Path, session: dict[str, Any], prog: Any,
                 on_result: Callable[[dict[str, Any]], None] | None) -> None:
        self.runs_dir, self.session, self.prog, self.on_result = runs_dir, session, prog, on_result
        self.errors = 0
        self.loads: list[float] = []

    def __call__(self, row: dict[str, Any]) -> None:
        """Store ``row``; afterwards a pending stop signal ends the study."""
        write_row(self.runs_dir, row)
        if hasattr(os, "getloadavg"):
            self.loads.append(os.getloadavg()[0])
        self.errors += row.get("status") == "error"
        self.session["runs_done"] += 1
        self.session["errors"] = self.errors
        self.prog.update(row)
        if self.on_result is not None:
            self.on_result(row)
        _STOP.check()  # the run is stored: now a stop signal may end the study


def _execute(todo: list[Any], sink: Callable[[dict[str, Any]], None], workers: int,
             scheduler: str | None) -> None:
    """Run ``todo`` on the scheduler, in this process (one worker) or in a process pool."""
    if not todo:
        return
    if scheduler:
        run_dask(todo, sink, scheduler)
    elif workers == 1:
        run_inline(todo, sink)
    else:
        run_pool(todo, sink, workers)


def _close_session(session: dict[str, Any], wall_s: float, loads: list[float],
                   planned: int) -> None:
    """Record the end of this call in its session: wall time, mean load, completeness."""
    session["wall_s"] = round(wall_s, 3)
    if loads:
        session["load_avg"] = round(sum(loads) / len(loads), 2)
    session["finished"] = time.strftime("%Y-%m-%dT%H:%M:%S%z")
    session["complete"] = session["runs_done"] == planned


def consolidate(out: str | Path) -> Path:
    """Write ``results.parquet``: every stored run in one file, in plan order."""
    import io

    df = load_results(out)
    buf = io.BytesIO()
    df.to_parquet(buf, index=False)
    path = Path(out) / RESULTS_FILE
    atomic_write_bytes(path, buf.getvalue(), fsync=True)
    return path


def _version() -> str:
    from duavnet import __version__

    return __version__
