"""A study's estimated wall time, shown with its plan before it starts (and by ``--dry-run``).

The estimate is a rough cost model, not a measurement: a run costs about
:data:`MS_PER_DUAV_TICK` milliseconds of one core per dUAV and simulated tick,
plus :data:`RUN_OVERHEAD_S` per run for building the world and storing the row,
and :data:`WORKERS_START_S` once for starting worker processes.
The cost per dUAV-tick is calibrated on the committed studies (2 workers on a
shared 2-core machine: paper 1060 runs in 818 s, estimated 795 s; resilience
700 runs in 608 s, estimated 525 s; sensing 300 runs in 259 s, estimated
225 s); the benchmarks' fastest-of-three single runs are about 0.035 ms per
dUAV-tick (benchmarks/RESULTS.md). How long a mission lasts is random: a
successful default mission takes about :data:`TYPICAL_TICKS` ticks (median 1230
in the paper study's default point), a failed one runs to its time limit. So
the estimate is a range: from every run lasting ``min(TYPICAL_TICKS,
max_time)`` ticks to every run reaching its ``sim.max_time``. Runs are spread
over the workers; a loaded or slower machine takes longer.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from duavnet.progress import fmt_duration

#: One core's cost per dUAV and simulated tick in a study (ms), calibrated as above.
MS_PER_DUAV_TICK = 0.05
#: Typical length of a successful mission at the paper's parameters (tick).
TYPICAL_TICKS = 1400.0
#: Per-run cost besides the simulation: building the world, writing the row (s).
RUN_OVERHEAD_S = 0.1
#: Starting the worker processes (spawn: each imports duavnet and numpy/scipy) (s).
WORKERS_START_S = 3.0


def run_cost_s(n_duavs: int, ticks: float) -> float:
    """Estimated wall time of one run of ``n_duavs`` dUAVs lasting ``ticks`` ticks (s)."""
    return RUN_OVERHEAD_S + MS_PER_DUAV_TICK * 1e-3 * n_duavs * ticks


def estimate_s(runs: Iterable[tuple[Any, int]], workers: int = 1) -> tuple[float, float]:
    """Estimated wall time of a set of runs: (typical, at most) (s).

    Args:
        runs: ``(config, count)`` pairs: each point's configuration and how
            many of its runs are to be run.
        workers: Runs in parallel (local processes or Dask threads).

    Returns:
        The time if every mission lasts :data:`TYPICAL_TICKS` (or its time
        limit if shorter), and the time if every run reaches its time limit.
    """
    typical = upper = 0.0
    for cfg, count in runs:
        n, limit = cfg.swarm.n_duavs, float(cfg.sim.max_time)
        typical += count * run_cost_s(n, min(TYPICAL_TICKS, limit))
        upper += count * run_cost_s(n, limit)
    w = max(int(workers), 1)
    start = WORKERS_START_S if w > 1 and upper > 0 else 0.0
    return start + typical / w, start + upper / w


def study_estimate(study: Any, workers: int = 1, stored: set[tuple[str, int]] | None = None
                   ) -> tuple[float, float]:
    """:func:`estimate_s` of a study's runs not in ``stored`` ((point id, run index) pairs)."""
    from collections import Counter

    stored = stored or set()
    counts = Counter(t.point for t in study.tasks() if (t.point, t.run_index) not in stored)
    return estimate_s(((study.config(study.point(pid)), c) for pid, c in counts.items()),
                      workers)


def estimate_text(study: Any, workers: int = 1,
                  stored: set[tuple[str, int]] | None = None) -> str:
    """``estimated 2m10s (at most 6m40s if every run reaches its time limit) on 2 workers``."""
    typical, upper = study_estimate(study, workers, stored)
    on = f" on {workers} workers" if workers > 1 else " on 1 worker"
    if upper <= typical * 1.05:
        return f"estimated {fmt_duration(typical)}{on}"
    return (f"estimated {fmt_duration(typical)} (at most {fmt_duration(upper)} if every run "
            f"reaches its time limit){on}")
