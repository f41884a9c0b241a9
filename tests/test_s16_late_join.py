"""A UAV's join step skips its walk when its table knows no neighbour accepts (session 16).

``Balanced._try_join`` asks the table's ``none_accepts`` first; the plain path
(always walk) must give the same runs, bit for bit, in a large swarm whose
late phase has many UAVs and few accepting members.
"""

from __future__ import annotations

import pytest
from run_helpers import differing_keys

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



def test_an_overridden_khopca_is_still_called(monkeypatch):
    """Balanced._update calls khopca_weight directly only while khopca() is the base one."""
    from duavnet.protocols.balanced import Balanced
    from duavnet.protocols.khopca import KhopcaProtocol

    calls = []

    def counted(self, neighbors):
        calls.append(1)
        return KhopcaProtocol.khopca(self, neighbors)

    overrides = ["sim.max_time=60"]
    plain = _run(overrides, 2)
    assert not calls
    monkeypatch.setattr(Balanced, "khopca", counted)
    over = _run(overrides, 2)
    assert len(calls) > 100
    assert differing_keys(plain, over) == []
