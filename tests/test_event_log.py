"""The event log is kept only where something reads it; the record is the same without it.

``Simulation(cfg, keep_events=False)`` (what ``simulation.run`` does without a
trace) keeps only the :class:`~duavnet.simulation.EventTally` the cluster
observer reads; these tests compare it with the kept log and the records of
both whole runs.
"""

from __future__ import annotations

import math
from collections import Counter

import pytest

from duavnet.config import build_config
from duavnet.observers import Observer
from duavnet.simulation import Simulation, run

FAULTS = [{"kind": "kill", "at": 60.0, "node": 3},
          {"kind": "cut_link", "at": 30.0, "until": 90.0, "nodes": [1, 2]}]


def _cfg(seed: int, n: int = 20, ticks: float = 150.0):
    return build_config({"faults": FAULTS}, [("sim.seed", seed), ("swarm.n_duavs", n),
                                             ("sim.max_time", ticks)])


def _same(a: dict, b: dict) -> bool:
    a, b = dict(a), dict(b)
    a.pop("wall_time_s"), b.pop("wall_time_s")
    return a.keys() == b.keys() and all(
        a[k] == b[k] or (isinstance(a[k], float) and math.isnan(a[k]) and math.isnan(b[k]))
        for k in a)


@pytest.mark.parametrize("seed", [0, 3])
def test_a_run_without_the_log_has_the_same_record_and_tally(seed):
    kept = Simulation(_cfg(seed))
    rec_kept = kept.run()
    bare = Simulation(_cfg(seed), keep_events=False)
    rec_bare = bare.run()
    assert bare.events is None and kept.events
    assert _same(rec_kept, rec_bare)
    assert _same(rec_kept, run(_cfg(seed)))
    counts = Counter(kind for _, kind, _, _ in kept.events)
    first: dict[str, float] = {}
    for t, kind, _, _ in kept.events:
        first.setdefault(kind, t)
    for sim in (kept, bare):
        assert sim.event_tally.counts == dict(counts)
        assert sim.event_tally.first == first
    assert counts["ch_elected"] and counts["killed"] == 1


def test_the_log_is_kept_for_a_trace_and_for_an_observer_that_reads_it(monkeypatch):
    class Reader(Observer):
        reads_events = True

    assert Simulation(_cfg(0), trace=True, keep_events=False).events == []
    import duavnet.simulation as simulation

    classes = simulation.observer_classes()
    monkeypatch.setattr(simulation, "observer_classes", lambda: [*classes, Reader])
    assert Simulation(_cfg(0), keep_events=False).events == []
