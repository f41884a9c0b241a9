"""Start-up cost: total CPU time of a short ``duavnet run`` process (issue 17).

``duavnet run --set sim.max_time=1 --json`` simulates one tick, so its process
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

ARGS = ["run", "--set", "sim.max_time=1", "--json"]


def time_command(cmd: list[str]) -> tuple[float, float]:
    """Run ``cmd`` once; its (CPU seconds user + system, wall seconds)."""
    t0 = time.perf_counter()
    p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, ru = os.wait4(p.pid, 0)
    wall = time.perf_counter() - t0
    p.returncode = os.waitstatus_to_exitcode(status)
    err = p.stderr.read().decode() if p.stderr else ""
    if p.returncode != 0:
        raise RuntimeError(f"{cmd} failed ({p.returncode}): {err[-2000:]}")
    return ru.ru_utime + ru.ru_stime, wall


def measure(exes: dict[str, Path], repeats: int = 5) -> dict[str, dict]:
    """Time ``exe run --set sim.max_time=1 --json`` for every named executable.

    The executables take turns, ``repeats`` rounds; each gets its best CPU time
    (and the wall time of that run) and the median of its CPU times.
    """
    runs: dict[str, list[tuple[float, float]]] = {k: [] for k in exes}
    for _ in range(repeats):
        for name, exe in exes.items():
            runs[name].append(time_command([str(exe), *ARGS]))
    out = {}
    for name, rs in runs.items():
        cpus = sorted(c for c, _ in rs)
        best = min(rs)
        out[name] = {"cpu_best_s": best[0], "wall_of_best_s": best[1],
                     "cpu_median_s": cpus[len(cpus) // 2], "runs": rs}
    return out
