"""Start-up cost: total CPU time of a short ``duavnet run`` process (issue 17).

``duavnet run --set sim.max_time=1`` simulates one tick, so its process
time is almost all interpreter start-up and imports. Its CPU time (user +
system, from ``os.wait4``, the child's own figures) is little disturbed by other
programs on a shared machine; the wall time is given beside it. With
``baseline``, the same command of another installation (e.g. a ``git worktree``
of an older commit with its own venv) is timed in the same invocation,
alternating with this one, so that both see the same machine.
"""

from __future__ import annotations

import os
import subprocess
import time
from pathlib import Path

ARGS = ["run", "--set", "sim.max_time=1"]


def _env(bytecode: bool) -> dict[str, str]:
    env = dict(os.environ)
    if bytecode:  # as an installed package runs: from its cached bytecode
        env.pop("PYTHONDONTWRITEBYTECODE", None)
    else:
        env["PYTHONDONTWRITEBYTECODE"] = "1"
    return env


def time_command(cmd: list[str], bytecode: bool = True) -> tuple[float, float]:
    """Run ``cmd`` once; its (CPU seconds user + system, wall seconds).

    With ``bytecode`` False, Python may not write bytecode caches (where none
    exist yet, every module is compiled from source at every start).
    """
    t0 = time.perf_counter()
    p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                         env=_env(bytecode))
    _, status, ru = os.wait4(p.pid, 0)
    wall = time.perf_counter() - t0
    p.returncode = os.waitstatus_to_exitcode(status)
    err = p.stderr.read().decode() if p.stderr else ""
    if p.returncode != 0:
        raise RuntimeError(f"{cmd} failed ({p.returncode}): {err[-2000:]}")
    return ru.ru_utime + ru.ru_stime, wall


def measure(exes: dict[str, Path], repeats: int = 5, bytecode: bool = True) -> dict[str, dict]:
    """Time ``exe run --set sim.max_time=1`` for every named executable.

    The executables take turns, ``repeats`` rounds (after one untimed run
    each, which writes the bytecode caches when ``bytecode``); each gets its
    best CPU time (and the wall time of that run) and the median of its CPU times.
    """
    runs: dict[str, list[tuple[float, float]]] = {k: [] for k in exes}
    for exe in exes.values():
        time_command([str(exe), *ARGS], bytecode)
    for _ in range(repeats):
        for name, exe in exes.items():
            runs[name].append(time_command([str(exe), *ARGS], bytecode))
    out = {}
    for name, rs in runs.items():
        cpus = sorted(c for c, _ in rs)
        best = min(rs)
        out[name] = {"cpu_best_s": best[0], "wall_of_best_s": best[1],
                     "cpu_median_s": cpus[len(cpus) // 2], "runs": rs}
    return out
