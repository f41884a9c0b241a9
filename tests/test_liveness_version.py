"""The liveness version (issue 17, session 15) against the liveness bytes it replaced.

The ahead rows of a BEACON (:class:`~duavnet.ahead.AheadRowsCache`,
``AheadRowsDense.live_others``) and the kinematics' id rows are keyed by
``Kinematics.alive_version`` instead of ``alive.tobytes()``. It is exact
because ``alive`` is read-only but in ``Kinematics.set_alive``, which bumps
the version:

- a direct write to ``alive`` (also through a view, or the network's shared
  array) raises;
- on whole runs with kills, every lookup of the
  rows cache hits by version exactly when it would hit by bytes, and the
  record equals that of a run that never reuses rows (the plain path).
"""

from __future__ import annotations

import numpy as np
import pytest
from run_helpers import differing_keys

from duavnet.ahead import AheadRowsCache, AheadRowsDense
from duavnet.config import build_config
from duavnet.kinematics import Kinematics
from duavnet.simulation import Simulation

#: (overrides, seed, kills as (time, node)): the default mission, and a large swarm (bulk
#: ball rows). The kills are made by a process calling ``Simulation.kill``, not by a fault
#: schedule: a schedule is a blocker, under which nothing is received ahead.
_RUNS = [
    ([("sim.max_time", 400.0)], 1, [(60.0, 3), (61.0, 7), (150.0, 0), (230.0, 11)]),
    ([("swarm.n_duavs", 150), ("zone.size", [1305.0] * 3), ("sim.max_time", 30.0)], 0,
     [(4.0, 5), (9.0, 60), (9.5, 61), (20.0, 149)]),
]


def _simulation(over: list, seed: int, kills: list[tuple[float, int]]) -> Simulation:
    """The run of ``over`` and ``seed``, with a process killing each node at its time."""
    sim = Simulation(build_config({}, [("sim.seed", seed), *over]))

    def killer():
        for t, k in kills:
            yield sim.env.timeout(t - sim.env.now)
            sim.kill(k)

    sim.env.process(killer())
    return sim


def test_alive_is_written_only_by_set_alive():
    """A direct write raises (array, view, the network's array); set_alive writes and bumps."""
    sim = Simulation(build_config({}, [("sim.max_time", 2.0)]))
    kin = sim.kin
    for arr in (kin.alive, kin.alive[:5], sim.network.alive):
        with pytest.raises(ValueError):
            arr[1] = False
        assert arr[1]
    v = kin.alive_version
    kin.set_alive(1, False)
    assert not kin.alive[1] and not sim.network.alive[1] and kin.alive_version == v + 1
    with pytest.raises(IndexError):
        kin.set_alive(kin.m, False)
    with pytest.raises(ValueError):  # read-only again after a failed write
        kin.alive[2] = False


class _BytesChecked(AheadRowsCache):
    """The rows cache, also keeping the liveness bytes of its rows (the key it had before).

    Each lookup asserts that the version hits exactly when the bytes do.
    """

    __slots__ = ("live", "raw", "hits")

    def __init__(self, live: np.ndarray) -> None:
        super().__init__()
        self.live = live
        self.raw = b""
        self.hits = [0, 0]  # version hits, misses (with a stored key)

    def put(self, key, alive, model, attach, rows, version=-1):
        super().put(key, alive, model, attach, rows, version)
        self.raw = self.live.tobytes()

    def _check(self, alive: int) -> None:
        if self.alive >= 0:
            hit = alive == self.alive
            assert hit == (self.live.tobytes() == self.raw)
            self.hits[not hit] += 1

    def get(self, key, alive, model, attach):
        self._check(alive)
        return super().get(key, alive, model, attach)

    def now(self, version, alive, model, attach):
        self._check(alive)
        return super().now(version, alive, model, attach)


@pytest.mark.parametrize("over,seed,kills", _RUNS)
def test_version_key_decides_as_the_bytes_key(over, seed, kills, monkeypatch):
    """Runs with kills: version and bytes agree at every lookup, and the record is
    that of a run that rebuilds the rows at every BEACON (and the kinematics' id rows
    at every query)."""
    sim = _simulation(over, seed, kills)
    checked = sim.network._ahead = _BytesChecked(sim.kin.alive)
    fast = sim.run()
    assert sim.kin.alive_version >= len(kills) and not sim.kin.alive[: sim.n].all()
    assert checked.hits[0] > 1000 and checked.hits[1] > len(kills), checked.hits
    monkeypatch.setattr(AheadRowsCache, "get", lambda self, *a: False)
    monkeypatch.setattr(AheadRowsCache, "now", lambda self, *a: False)
    monkeypatch.setattr(AheadRowsDense, "live_others",
                        lambda self, others, alive, key: others & alive[None, :])
    monkeypatch.setattr(Kinematics, "within_ids",
                        lambda self, i, r, limit=None: self.within(i, r, limit)[0].tolist())
    slow = _simulation(over, seed, kills).run()
    diff = [k for k in differing_keys(fast, slow) if k != "wall_time_s"]
    assert diff == [], {k: (fast[k], slow[k]) for k in diff}
