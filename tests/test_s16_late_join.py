"""Whole runs with the late-phase shortcuts of session 16 and without them, bit for bit.

- A UAV's join step skips its walk when its table knows no neighbour accepts:
  ``Balanced._try_join`` asks the table's ``none_accepts`` first; the plain
  path always walks.
- A BEACON's receivers ahead come from the rows the step's first BEACON found
  (``AheadStep``) after a check of what they hold for; the plain path makes
  the full check and the cache lookup for every BEACON.
"""

from __future__ import annotations

import pytest
from run_helpers import differing_keys

import duavnet.network_ahead as network_ahead
import duavnet.simulation as simulation
from duavnet.config import load_config
from duavnet.neighbors import NeighborTable


def _run(overrides: list[str], seed: int) -> dict:
    rec = simulation.Simulation(load_config(overrides=overrides, seed=seed)).run()
    rec.pop("wall_time_s")
    return rec


@pytest.mark.parametrize(("overrides", "seed"), [
    (["swarm.n_duavs=150", "zone.size=[900.0, 900.0, 900.0]", "sim.max_time=120"], 3),
    (["sim.max_time=300"], 5),
])
def test_skipping_the_join_walk_changes_no_run(overrides, seed, monkeypatch):
    calls = {"skipped": 0}
    real = NeighborTable.none_accepts

    def counting(self, view, now):
        got = real(self, view, now)
        calls["skipped"] += got
        return got

    monkeypatch.setattr(NeighborTable, "none_accepts", counting)
    fast = _run(overrides, seed)
    assert calls["skipped"] > 100  # the skip was taken
    monkeypatch.setattr(NeighborTable, "none_accepts", lambda self, view, now: False)
    slow = _run(overrides, seed)
    differ = differing_keys(fast, slow)
    assert differ == [], {k: (fast[k], slow[k]) for k in differ}


@pytest.mark.parametrize(("overrides", "seed", "kills"), [
    (["swarm.n_duavs=150", "zone.size=[900.0, 900.0, 900.0]", "sim.max_time=80"], 8,
     ((20.0, 5), (20.02, 77), (25.5, 140))),
    (["sim.max_time=300"], 5, ((40.0, 3), (40.37, 7))),
])
def test_the_steps_rows_change_no_run(overrides, seed, kills, monkeypatch):
    def run() -> dict:
        sim = simulation.Simulation(load_config(overrides=overrides, seed=seed))
        for t, node in kills:
            sim.env.call_later(t, lambda _e, node=node: sim.kill(node))
        rec = sim.run()
        rec.pop("wall_time_s")
        return rec

    made = []
    real = network_ahead.AheadStep

    def counting(*args):
        made.append(1)
        return real(*args)

    monkeypatch.setattr(network_ahead, "AheadStep", counting)
    fast = run()
    assert len(made) > 10
    monkeypatch.setattr(network_ahead, "AheadStep", lambda *args: None)  # never kept
    slow = run()
    differ = differing_keys(fast, slow)
    assert differ == [], {k: (fast[k], slow[k]) for k in differ}
