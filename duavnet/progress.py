"""Live progress bars (tqdm) for one run and for a study; they only read, never change, a run.

A run's bar shows the simulated time out of ``sim.max_time`` (tick), the
mission phase and the time left *at most* (to the time limit: a mission that
succeeds ends sooner). A study's bar shows finished runs, errors, the success
rate so far and the time left, estimated from the mean wall time of the
finished runs; a clock thread redraws it every second, so it moves between
completions.

Bars are drawn only where asked: the command line asks when stderr is a
terminal and ``--json`` is not given; :func:`duavnet.simulation.run` asks with
``progress=True``. Progress never changes a record: the run bar is an observer
that contributes no record field and draws from no random stream.
"""

from __future__ import annotations

import io
import math
import sys
import threading
import time
from typing import TYPE_CHECKING, Any, TextIO

from duavnet.observers import Observer

if TYPE_CHECKING:
    from duavnet.simulation import Simulation

#: Mission phases in the order a mission goes through them (see duavnet.protocols.mission).
PHASE_ORDER = ("cluster", "chase", "escort")
#: What the bar says for each phase.
PHASE_WORDS = {"cluster": "clustering", "chase": "chase", "escort": "escort"}
#: Least wall time between two redraws of a bar (s).
REDRAW_S = 0.1


def is_terminal(stream: Any) -> bool:
    """Whether ``stream`` is an interactive terminal (so a bar redrawn in place is readable)."""
    isatty = getattr(stream, "isatty", None)
    try:
        return bool(isatty is not None and isatty())
    except (ValueError, OSError):  # a closed stream
        return False


def fmt_duration(s: float) -> str:
    """``75.0`` -> ``"1m15s"``; ``"?"`` when unknown (s)."""
    if not math.isfinite(s):
        return "?"
    s = int(round(max(s, 0.0)))
    if s >= 3600:
        return f"{s // 3600}h{s % 3600 // 60:02d}m"
    if s >= 60:
        return f"{s // 60}m{s % 60:02d}s"
    return f"{s}s"


def mission_phase(sim: Simulation) -> str:
    """The phase of the main cluster's CH: ``cluster``, ``chase`` or ``escort``.

    The main cluster is the mission observer's (most live members); without
    one, the furthest phase any live dUAV is in. A mission behaviour without a
    ``phase`` attribute (a plugin) gives ``""``.
    """
    for obs in sim.observers:
        main_cluster = getattr(obs, "main_cluster", None)
        if main_cluster is not None:
            head, _ = main_cluster()
            if head is None:
                return ""
            return str(getattr(sim.nodes[head].mission, "phase", ""))
    best = -1
    for node in sim.nodes:
        if node.alive:
            phase = getattr(node.mission, "phase", "")
            if phase in PHASE_ORDER:
                best = max(best, PHASE_ORDER.index(phase))
    return PHASE_ORDER[best] if best >= 0 else ""


def terminal_size(stream: Any) -> tuple[int, int]:
    """Columns and rows of the terminal ``stream`` draws on; 100 x 24 where unknown (or 0)."""
    import os
    import shutil

    try:
        cols, rows = os.get_terminal_size(stream.fileno())
    except (AttributeError, ValueError, OSError, io.UnsupportedOperation):
        cols, rows = shutil.get_terminal_size((100, 24))
    return (cols if cols > 0 else 100), (rows if rows > 0 else 24)


def _tqdm(file: Any, **kwargs: Any) -> Any:
    """A tqdm bar sized to the terminal of ``file``.

    tqdm hides a bar on a terminal that reports 0 rows (a bare pseudo-terminal);
    the size is therefore given, with 100 x 24 where it is unknown.
    """
    from tqdm import tqdm

    cols, rows = terminal_size(file)
    return tqdm(file=file, ncols=max(cols, 40), nrows=max(rows, 2), **kwargs)


class RunProgress(Observer):
    """The bar of one run: ticks done out of ``sim.max_time``, phase, time left at most.

    Drawn as soon as it is made, before the world is built (which takes a
    while for a large swarm); :meth:`attach` then adds it to
    :attr:`duavnet.simulation.Simulation.observers`, where it is called after
    each mobility step, redraws at most every :data:`REDRAW_S` seconds and
    contributes no record field.

    Args:
        cfg: The run's configuration.
        stream: Where to draw (stderr by default).
    """

    def __init__(self, cfg: Any, stream: TextIO | None = None) -> None:
        self.sim: Simulation | None = None  # set by attach
        self.max_time = float(cfg.sim.max_time)
        self._last = 0.0
        self.bar = _tqdm(
            stream if stream is not None else sys.stderr, total=self.max_time,
            desc=f"run seed {cfg.sim.seed}, {cfg.swarm.n_duavs} dUAVs", unit="tick",
            leave=False, mininterval=REDRAW_S, postfix="building the world",
            bar_format=("{desc}: {percentage:3.0f}%|{bar}| t = {n:.0f}/{total:.0f} ticks"
                        "{postfix} [{elapsed}, at most {remaining} left]"))

    def attach(self, sim: Simulation) -> None:
        """Follow ``sim`` (built, not yet run) from its first mobility step on."""
        self.sim = sim
        sim.observers.append(self)
        self.bar.set_postfix_str("phase clustering", refresh=True)

    def observe(self, now: float) -> None:
        """Redraw with the simulated time ``now`` (tick), at most every REDRAW_S seconds."""
        t = time.monotonic()
        if t - self._last < REDRAW_S:
            return
        self._last = t
        phase = mission_phase(self.sim)
        self.bar.set_postfix_str(f"phase {PHASE_WORDS.get(phase, phase or '-')}",
                                 refresh=False)
        self.bar.update(min(float(now), self.max_time) - self.bar.n)

    def close(self) -> None:
        """Erase the bar (the run's summary follows it)."""
        self.bar.close()


class StudyBar:
    """The bar of a study: runs done, errors, success so far, time left.

    The time left is the mean wall time per finished run (in this session)
    times the runs left, less the time since the last one finished; a clock
    thread redraws the bar every second, so it moves between completions.
    Same interface as :class:`duavnet.study.Progress` (``update``, ``close``).

    Args:
        name: Study name.
        total: Runs in the plan.
        done: Runs already stored (resume).
        stream: Where to draw (stderr).
        tick_s: Clock period of the redraw thread (s).
    """

    def __init__(self, name: str, total: int, done: int, stream: TextIO,
                 tick_s: float = 1.0) -> None:
        self.total, self.done, self.start_done = total, done, done
        self.errors = self.successes = self.ok = 0
        self.t0 = self._t_last = time.monotonic()
        self._lock = threading.Lock()
        self.bar = _tqdm(stream, total=total, initial=done, desc=f"study {name}",
                         unit="run", mininterval=0, postfix=self.postfix(),
                         bar_format="{desc}: {percentage:3.0f}%|{bar}| {n}/{total} runs "
                                    "[{elapsed}{postfix}]")
        self._stop = threading.Event()
        self._redraw()
        self._clock = threading.Thread(target=self._tick, args=(tick_s,), daemon=True)
        self._clock.start()

    def postfix(self) -> str:
        """``0 errors, success 95 %, about 1m20s left`` (the part after the elapsed time)."""
        new = self.done - self.start_done
        now = time.monotonic()
        if new:
            per_run = (self._t_last - self.t0) / new
            left = fmt_duration(max(per_run * (self.total - self.done) - (now - self._t_last),
                                    0.0))
        else:
            left = "?"
        succ = f", success {100 * self.successes / self.ok:.0f} %" if self.ok else ""
        word = "error" if self.errors == 1 else "errors"
        return f"{self.errors} {word}{succ}, about {left} left"  # tqdm puts ", " before it

    def _redraw(self) -> None:
        with self._lock:
            self.bar.set_postfix_str(self.postfix(), refresh=False)
            self.bar.refresh()

    def _tick(self, tick_s: float) -> None:
        while not self._stop.wait(tick_s):
            self._redraw()

    def update(self, row: dict[str, Any]) -> None:
        """Count one finished run (a stored row) and redraw."""
        with self._lock:
            self.done += 1
            self._t_last = time.monotonic()
            if row.get("status") == "error":
                self.errors += 1
            else:
                self.ok += 1
                self.successes += bool(row.get("success"))
            self.bar.update(1)
        self._redraw()

    def close(self) -> None:
        """Stop the clock and leave the final line."""
        self._stop.set()
        self._clock.join()
        self._redraw()
        self.bar.close()


def study_progress(name: str, total: int, done: int, stream: TextIO | None) -> Any | None:
    """A :class:`StudyBar` when ``stream`` is a terminal, else None (the caller prints lines).

    Args:
        name: Study name.
        total: Runs in the plan.
        done: Runs already stored.
        stream: The progress stream (stderr), or None for silence.
    """
    if stream is None or not is_terminal(stream):
        return None
    return StudyBar(name, total, done, stream)


def run_progress(cfg: Any, progress: bool | TextIO | None) -> RunProgress | None:
    """A run bar, drawn at once, if ``progress`` asks for one; attach it to the simulation.

    Args:
        cfg: The run's configuration.
        progress: False/None for none, True for stderr, or a stream to draw on.

    Returns:
        The bar (:meth:`RunProgress.attach` it, close it after the run), or None.
    """
    if progress is None or progress is False:
        return None
    return RunProgress(cfg, None if progress is True else progress)
