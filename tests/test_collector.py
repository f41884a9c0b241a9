"""The collector's threshold while a run's loop runs grows with the swarm (duavnet.collector).

A threshold below one mobility step's burst of young containers makes the
collector run inside every step of a large swarm; the threshold of a run is
``max(RUN_GC_THRESHOLD, RUN_GC_PER_UAV * UAVs)``, the UAVs being the dUAVs and
the intruders. The results do not depend on it (the records are compared).
"""

from __future__ import annotations

import gc

import pytest
from run_helpers import differing_keys

import duavnet.collector as collector_mod
from duavnet.config import build_config
from duavnet.simulation import CountingEnvironment, Simulation


def _threshold_seen(sim: Simulation) -> list[tuple[int, ...]]:
    seen: list[tuple[int, ...]] = []
    sim.env.call_later(0.5, lambda _a: seen.append(gc.get_threshold()))
    return seen


@pytest.mark.parametrize("uavs, expected", [(0, 50_000), (1, 50_000), (1000, 50_000),
                                             (1001, 50_050), (10_001, 500_050)])
def test_threshold_is_the_larger_of_the_floor_and_the_per_uav_share(uavs, expected):
    assert collector_mod.run_gc_threshold(uavs) == expected


def test_no_floor_keeps_cpythons_thresholds(monkeypatch):
    monkeypatch.setattr(collector_mod, "RUN_GC_THRESHOLD", 0)
    assert collector_mod.run_gc_threshold(10_000) == 0
    saved = gc.get_threshold()
    env = CountingEnvironment()
    env.swarm_size = 10_000
    seen = []
    env.call_later(1.0, lambda _a: seen.append(gc.get_threshold()))
    env.run()
    assert seen == [saved] and gc.get_threshold() == saved


def test_a_run_uses_its_own_swarm_size_and_restores_the_thresholds(monkeypatch):
    monkeypatch.setattr(collector_mod, "RUN_GC_PER_UAV", 10_000)
    saved = gc.get_threshold()
    cfg = build_config({}, [("sim.max_time", 3.0), ("swarm.n_duavs", 7)])
    sim = Simulation(cfg, keep_events=False)
    assert sim.env.swarm_size == 7 + cfg.muav.count
    seen = _threshold_seen(sim)
    sim.run()
    assert seen == [(10_000 * (7 + cfg.muav.count), *saved[1:])]
    assert gc.get_threshold() == saved


def test_the_threshold_changes_no_record(monkeypatch):
    cfg = build_config({}, [("sim.max_time", 60.0), ("sim.seed", 3)])
    plain = Simulation(cfg, keep_events=False).run()
    monkeypatch.setattr(collector_mod, "RUN_GC_PER_UAV", 1)
    monkeypatch.setattr(collector_mod, "RUN_GC_THRESHOLD", 1)  # a collection every allocation
    often = Simulation(cfg, keep_events=False).run()
    assert often.keys() == plain.keys()
    # every field but the run's own time
    assert [k for k in differing_keys(often, plain) if k != "wall_time_s"] == []
