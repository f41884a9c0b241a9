"""The cyclic garbage collector while a run's event loop runs (issue 17).

:meth:`duavnet.simulation.CountingEnvironment.run` raises the youngest
generation's threshold for as long as it runs and restores the thresholds
when it returns or raises. The collector decides nothing a run computes (no
``__del__`` or weak reference takes part), so a run's results are the same
whatever the thresholds; only its CPU time and its peak memory differ.
"""

from __future__ import annotations

import gc

#: The youngest generation's collection threshold while :meth:`CountingEnvironment.run` runs
#: (the least, whatever the swarm's size).
RUN_GC_THRESHOLD = 50_000

#: Container allocations per UAV that the threshold allows besides (see :func:`run_gc_threshold`).
RUN_GC_PER_UAV = 50


def run_gc_threshold(uavs: int) -> int:
    """The youngest generation's threshold of a run of ``uavs`` UAVs; 0: CPython's own.

    ``max(RUN_GC_THRESHOLD, RUN_GC_PER_UAV * uavs)``, or 0 when
    ``RUN_GC_THRESHOLD`` is 0 (the reference path of the tests).

    Reason: each mobility step of a large swarm makes its young containers in
    one burst, alive until the step's forces are done: every dUAV's plan, a
    flocking dUAV's group and list, the rule lists (at 10 000 dUAVs late in
    a mission, 8 200 of them flocking, some 45 000, about 4.5 per UAV),
    beside the step's 10 000 rows. A threshold below the burst makes the
    collector run inside every step, where it finds nothing and traverses all
    of it: about 45 ms a tick there, 15 % of the tick. 50 per UAV keeps the
    threshold several bursts above one at any size.
    """
    if RUN_GC_THRESHOLD <= 0:
        return 0
    return max(RUN_GC_THRESHOLD, RUN_GC_PER_UAV * uavs)


def fewer_collections(uavs: int = 0) -> tuple[int, ...]:
    """Raise the youngest generation's collection threshold; return the thresholds to restore.

    Until the caller restores them, the collector runs every
    :func:`run_gc_threshold` net allocations of containers (at least
    ``RUN_GC_THRESHOLD``) instead of CPython's 700.

    Reason: a large swarm keeps tens of thousands of young containers alive
    for a step or so (position lists, tables, messages in flight); with the
    default threshold the collector traverses them about a hundred times per
    tick and promotes them into collections of the whole world: about a third
    of the CPU of a 10 000-dUAV tick, and they find no garbage (a started run
    makes no reference cycles). The collector decides nothing a run computes
    (no ``__del__`` or weak reference takes part), so the results are the
    same; memory grows by at most the threshold's worth of young garbage. A
    higher threshold in place (or 0, no automatic collection) stays;
    ``RUN_GC_THRESHOLD = 0`` keeps CPython's (the reference path of the tests).

    Args:
        uavs: The number of UAVs of the run (0: a bare environment's, the least threshold).
    """
    saved = gc.get_threshold()
    threshold = run_gc_threshold(uavs)
    if 0 < saved[0] < threshold:
        gc.set_threshold(threshold, *saved[1:])
    return saved
