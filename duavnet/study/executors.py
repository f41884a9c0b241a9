"""Running one task, and many: inline, on a process pool or on a Dask cluster."""

from __future__ import annotations

import contextlib
import json
import os
import re
import time
import traceback
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from duavnet.errors import StudyError
from duavnet.study.definition import RunTask
from duavnet.study.spec import study_int


# --------------------------------------------------------------------------- one run
def _plain(v: Any) -> Any:
    """A value Parquet can store in a flat column."""
    if hasattr(v, "item") and not isinstance(v, (list, tuple, dict)):
        try:
            v = v.item()
        except (AttributeError, ValueError):
            pass
    if isinstance(v, (list, tuple, dict)):
        return json.dumps(v)
    return v


def execute_run(task: RunTask) -> dict[str, Any]:
    """Run one (point, run) and return its result row; never raises for a failing run.

    This is the function the worker processes (or Dask workers) execute, so it
    is a top-level, import-safe function.

    Args:
        task: The run.

    Returns:
        The run record plus study columns (``study``, ``point``, ``point_index``,
        ``point_label``, ``run_index``, ``status``, ``error``). A run that
        raised has ``status = "error"``, ``success = False`` and the error text.
    """
    from duavnet.config import build_config
    from duavnet.simulation import run

    row: dict[str, Any] = {
        "study": task.study, "point": task.point, "point_index": task.point_index,
        "point_label": task.point_label, "run_index": task.run_index, "seed": task.seed,
    }
    t0 = time.perf_counter()
    try:
        cfg = build_config(task.base, [*task.overrides, ("sim.seed", task.seed)])
        rec = run(cfg)
    except Exception as e:  # noqa: BLE001 - a failing run is data, not a crash
        tb = traceback.extract_tb(e.__traceback__)
        where = f" at {Path(tb[-1].filename).name}:{tb[-1].lineno}" if tb else ""
        row.update(status="error", error=f"{type(e).__name__}: {e}{where}", success=False,
                   config_hash=task.point, wall_time_s=time.perf_counter() - t0)
        return row
    if rec.get("config_hash", task.point) != task.point:
        row.update(status="error", success=False, config_hash=task.point,
                   wall_time_s=time.perf_counter() - t0,
                   error=f"StudyError: the worker's configuration hash {rec['config_hash']} "
                         f"differs from the planner's {task.point} (different duavnet "
                         f"version on the worker?)")
        return row
    row.update(status="ok", error="")
    for k, v in rec.items():
        row.setdefault(k, _plain(v))
    return row


# --------------------------------------------------------------------------- executors
class _Infrastructure(StudyError):
    """A worker or the scheduler failed (not a run): the study stops, --resume continues."""


class _StopRequest:
    """The SIGINT or SIGTERM that asked the running study to stop (``signum`` 0: none yet).

    The signal handler of :func:`_stop_on_signals` sets it and raises
    :class:`Interrupted`; the run loops also check it after every stored run
    (and while they wait), because a handler that runs inside a finalizer
    (``__del__``, e.g. of pyarrow's ParquetWriter) has its exception ignored
    by Python, and the study would otherwise run to completion.
    """

    def __init__(self) -> None:
        self.signum = 0

    def check(self) -> None:
        """Raise :class:`Interrupted` if a stop signal arrived."""
        if self.signum:
            raise Interrupted(self.signum)


_STOP = _StopRequest()


def run_inline(tasks: list[RunTask], sink: Callable[[dict[str, Any]], None]) -> None:
    """Run ``tasks`` one after the other in this process, handing each row to ``sink``.

    A pending stop signal (:data:`_STOP`) ends the loop before the next run.
    """
    for t in tasks:
        _STOP.check()
        sink(execute_run(t))


#: Seconds between two checks, by a worker process, that the study process still lives.
_PARENT_POLL_S = 1.0


def _exit_with_parent() -> None:
    """Worker initializer: end this worker process as soon as the study process dies.

    A SIGKILL of the study leaves no chance to stop its workers, and an idle
    worker waits on its task queue forever (it holds the queue's write end
    itself, so it never sees an end of file). A daemon thread waits on the
    parent's sentinel (a pipe the parent holds open, ready when it dies; see
    :func:`multiprocessing.parent_process`), or polls :func:`os.getppid` where
    there is none, and then ends the process at once.
    """
    import multiprocessing
    import threading

    parent = multiprocessing.parent_process()
    sentinel = getattr(parent, "sentinel", None)
    ppid = os.getppid()

    def watch() -> None:
        if sentinel is not None:
            from multiprocessing.connection import wait

            wait([sentinel])
        else:  # pragma: no cover - every start method of CPython >= 3.8 passes one
            while os.getppid() == ppid:
                time.sleep(_PARENT_POLL_S)
        os._exit(1)

    threading.Thread(target=watch, name="duavnet-parent-watch", daemon=True).start()


def run_pool(tasks: list[RunTask], sink: Callable[[dict[str, Any]], None],
             workers: int) -> None:
    """Run ``tasks`` on ``workers`` spawned processes, handing each row to ``sink`` as it ends.

    At most two tasks per worker are in flight. On a stop signal or a failed
    worker the queued runs are cancelled and the workers stopped.
    """
    import multiprocessing
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    ctx = multiprocessing.get_context("spawn")
    pending = iter(tasks)
    window = 2 * workers
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx,
                             initializer=_exit_with_parent) as pool:
        inflight: dict[Any, RunTask] = {}
        try:
            while True:
                while len(inflight) < window:
                    t = next(pending, None)
                    if t is None:
                        break
                    inflight[pool.submit(execute_run, t)] = t
                if not inflight:
                    break
                done, _ = wait(inflight, timeout=0.5, return_when=FIRST_COMPLETED)
                _STOP.check()
                for f in done:
                    t = inflight.pop(f)
                    try:
                        row = f.result()
                    except Exception as e:  # worker died: not a run failure
                        raise _Infrastructure(
                            f"worker process failed during point {t.point_label!r} run "
                            f"{t.run_index}: {type(e).__name__}: {e}") from None
                    sink(row)
        except BaseException:
            for f in inflight:
                f.cancel()
            _stop_workers(pool)
            raise


def _stop_workers(pool: Any) -> None:
    """Stop a process pool at once: cancel what is queued, terminate the running workers.

    Used when the study stops early (an interrupt, SIGTERM, a worker failure):
    the runs in flight are lost (``--resume`` runs them again) and no worker
    process is left behind to finish them for nobody.
    """
    procs = list((getattr(pool, "_processes", None) or {}).values())
    terminate = getattr(pool, "terminate_workers", None)  # Python >= 3.14
    if terminate is not None:
        terminate()
    else:
        pool.shutdown(wait=False, cancel_futures=True)
    for proc in procs:
        if proc.is_alive():
            proc.terminate()
    for proc in procs:
        proc.join(timeout=5)


def _dask_client(address: str) -> Any:
    try:
        from dask.distributed import Client
    except ImportError:
        raise StudyError("--scheduler needs dask.distributed, which is not installed "
                         "(pip install 'duavnet[distributed]')") from None
    try:
        return Client(address, timeout="5s")
    except (OSError, TimeoutError, ValueError) as e:
        raise StudyError(f"cannot connect to the Dask scheduler {address!r}: {e}") from None


def run_dask(tasks: list[RunTask], sink: Callable[[dict[str, Any]], None],
             address: str) -> None:
    """Run ``tasks`` on the Dask scheduler at ``address``, handing each row to ``sink``.

    At most two tasks per worker thread are submitted at a time; the rest are
    cancelled when the study stops.
    """
    from dask.distributed import as_completed

    client = _dask_client(address)
    futures: dict[Any, RunTask] = {}
    try:
        threads = sum(client.nthreads().values()) or 1
        pending = iter(tasks)
        ac = as_completed()

        def submit_next() -> None:
            t = next(pending, None)
            if t is not None:
                f = client.submit(execute_run, t, pure=False)
                futures[f] = t
                ac.add(f)

        for _ in range(2 * threads):
            submit_next()
        for f in ac:
            t = futures.pop(f)
            try:
                row = f.result()
            except Exception as e:
                raise _Infrastructure(
                    f"Dask task for point {t.point_label!r} run {t.run_index} failed: "
                    f"{type(e).__name__}: {e}") from None
            sink(row)
            submit_next()
    finally:
        if futures:
            client.cancel(list(futures))
        client.close()


def _check_scheduler(address: str) -> None:
    """Reject a ``--scheduler`` that cannot be a Dask address (before any output)."""
    if "://" not in address and not re.search(r":\d+$", address):
        raise StudyError(f"--scheduler: got {address!r}, expected an address like "
                         "tcp://HOST:PORT")


def check_workers(workers: int, scheduler: str | None = None) -> None:
    """Reject a bad ``--workers`` or ``--scheduler`` (also for ``--dry-run``).

    Raises:
        ConfigError: ``workers`` < 1 (the schema's integer check, under ``--workers``).
        StudyError: ``scheduler`` is not a Dask address.
    """
    study_int(1).coerce("--workers", workers)
    if scheduler:
        _check_scheduler(scheduler)
        from duavnet.extras import require

        require("dask.distributed", "--scheduler")  # one line, before any output


class Interrupted(KeyboardInterrupt):
    """A study stopped by SIGINT or SIGTERM; the message says what is stored and how to go on.

    The command line prints it as ``duavnet: <message>`` and exits with
    ``128 + signum`` (130 for SIGINT, 143 for SIGTERM).

    Args:
        signum: The signal that stopped the study.
        message: What to tell the user (empty while the study is still unwinding).
    """

    def __init__(self, signum: int, message: str = "") -> None:
        super().__init__(message)
        self.signum = signum


@contextlib.contextmanager
def _stop_on_signals() -> Iterator[None]:
    """While inside, SIGINT and SIGTERM stop the study: :class:`Interrupted` with the signal.

    Both handlers are installed explicitly, also where SIGINT was inherited as
    ignored (a study started with ``&`` from a script), and both take one path:
    the runs stored so far stay, the worker processes are stopped, the manifest
    records the session. The handler records the signal in :data:`_STOP`,
    which the run loops check, and raises; further signals during the clean-up
    are ignored (SIGKILL still ends the process). The previous handlers are
    restored on the way out.
    """
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():  # pragma: no cover
        yield
        return

    def on_signal(signum: int, frame: Any) -> None:
        if _STOP.signum:
            return
        _STOP.signum = signum
        raise Interrupted(signum)

    _STOP.signum = 0
    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        _STOP.signum = 0
