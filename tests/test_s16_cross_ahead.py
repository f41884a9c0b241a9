"""BEACONs whose delivery crosses a mobility step, received ahead right after it.

A large swarm's BEACON sent within one latency of a mobility step goes by a
delivery event; ``Network.receive_crossing`` classifies, counts and stores it
ahead right after the step instead (the event then does nothing). Whole runs
with ``cross_ahead`` on and off (the reference: every such BEACON by its
event) must give the same record bit for bit, events included, with nodes
killed between the send and the step (``dead`` at the step) and between the
step and the delivery (``cancel_receptions``), and with a fault schedule
(jamming, a cut link: nothing is received ahead then).
"""

from __future__ import annotations

import math

import pytest

from duavnet import simulation
from duavnet.config import load_config
from duavnet.network import Network

LARGE = ["swarm.n_duavs=150", "zone.size=[900.0, 900.0, 900.0]"]


def _crossing_receivers_as(monkeypatch: pytest.MonkeyPatch, make) -> None:  # noqa: ANN001
    """Run ``Network.receive_crossing`` with ``make(net)`` as its ``_receivers``.

    Only the crossing path's decision changes: the delivery events keep the
    network's own ``_receivers``.
    """
    plain = Network.receive_crossing

    def wrapped(self):  # noqa: ANN001, ANN202
        self._receivers = make(self)
        try:
            plain(self)
        finally:
            del self._receivers

    monkeypatch.setattr(Network, "receive_crossing", wrapped)


def _no_dead(net):  # noqa: ANN001, ANN202
    """``_receivers`` with the liveness check left out (every candidate alive)."""
    def receivers(kind, src, idx, ids, lost):  # noqa: ANN001, ANN202
        return net._classify(kind, ids, [True] * len(ids), net._in_range(src, idx, ids, None),
                             None, False)
    return receivers


def _no_range(net):  # noqa: ANN001, ANN202
    """``_receivers`` with the range check left out (every candidate in range)."""
    def receivers(kind, src, idx, ids, lost):  # noqa: ANN001, ANN202
        alive_b = net.alive.tobytes()
        return net._classify(kind, ids, [alive_b[j] for j in ids], [True] * len(ids),
                             None, False)
    return receivers


def _run(cross: bool, overrides: list[str], seed: int,
         kills: tuple[tuple[float, int], ...],
         monkeypatch: pytest.MonkeyPatch) -> tuple[dict, list[int]]:
    calls = [0, 0]  # the general receivers' calls, the events made idle

    def counted(net):  # noqa: ANN001, ANN202
        plain = Network._receivers.__get__(net)

        def receivers(*args):  # noqa: ANN002, ANN202
            calls[0] += 1
            return plain(*args)
        return receivers

    _crossing_receivers_as(monkeypatch, counted)
    deliver = Network._deliver_beacon

    def deliver_counted(self, arg):  # noqa: ANN001, ANN202
        calls[1] += arg[1] is None  # received ahead after the step: the event does nothing
        return deliver(self, arg)

    monkeypatch.setattr(Network, "_deliver_beacon", deliver_counted)
    sim = simulation.Simulation(load_config(overrides=overrides, seed=seed))
    sim.network.cross_ahead = cross
    for t, node in kills:
        sim.env.call_later(t, lambda _e, node=node: sim.kill(node))
    rec = sim.run()
    rec.pop("wall_time_s")
    monkeypatch.undo()
    return rec, calls


def _differ(a: dict, b: dict) -> list[str]:
    return [k for k in a if not (a[k] == b[k] or (isinstance(a[k], float) and math.isnan(a[k])
                                                  and math.isnan(b[k])))]


# kills in the last latency (0.05) before a step (the victim is a crossing BEACON's
# candidate, dead at its delivery: it has no table then, so the event decides) and
# just after a step (its crossing receptions stored ahead are cancelled)
KILLS = tuple((10.0 + k + (0.97, 0.99, 0.01, 0.03)[k % 4], node)
              for k, node in enumerate(range(3, 150, 7)))


@pytest.mark.parametrize(("overrides", "seed", "kills", "taken"), [
    ([*LARGE, "sim.max_time=40"], 8, KILLS, True),
    ([*LARGE, "sim.max_time=30", "swarm.speed=3.0"], 3, KILLS[:12], True),
    # a fault schedule: no BEACON is received ahead, the events decide (cut, jammed)
    ([*LARGE, "sim.max_time=30",
      'faults=[{kind = "cut_link", at = 5.0, until = 25.0, nodes = [1, 2]}, '
      '{kind = "jam", at = 10.0, until = 12.0, center = [450, 450, 450], radius = 1e4}]'],
     2, KILLS[:12], False),
])
def test_whole_runs_equal_the_delivery_events(overrides, seed, kills, taken, monkeypatch):
    fast, n_fast = _run(True, overrides, seed, kills, monkeypatch)
    slow, n_slow = _run(False, overrides, seed, kills, monkeypatch)
    assert n_slow == [0, 0]
    # the path was taken: BEACONs received after the step, some by the general receivers
    assert (n_fast[1] > 40 and n_fast[0] > 0) == taken, n_fast
    assert fast["dropped_BEACON_dead"] > 0
    assert fast["dropped_BEACON_out_of_range"] > 0
    if not taken:
        assert fast["dropped_jammed"] + fast["dropped_cut"] > 0
    assert fast.keys() == slow.keys()
    differ = _differ(fast, slow)
    assert differ == [], {k: (fast[k], slow[k]) for k in differ}


def _silent_run(overrides: list[str], seed: int, deaths: tuple[tuple[float, int], ...],
                breaks: bool = False) -> dict:
    """A run where dUAVs stop counting as alive (``kin.set_alive``) but keep their tables.

    Each death falls in the last latency before a step, so that crossing
    BEACONs meet the victim dead at the step, with a table (a check of the
    liveness there); ``breaks``: that check is left out (all alive).
    """
    sim = simulation.Simulation(load_config(overrides=overrides, seed=seed))
    for t, node in deaths:
        sim.env.call_later(t, lambda _e, node=node: sim.kin.set_alive(node, False))
    with pytest.MonkeyPatch.context() as mp:
        if breaks:
            _crossing_receivers_as(mp, _no_dead)
        rec = sim.run()
    rec.pop("wall_time_s")
    return rec


DEATHS = tuple((10.0 + k + (0.97, 0.99)[k % 2], node) for k, node in enumerate(range(3, 150, 5)))


def test_deaths_before_the_step_are_dead_at_it():
    overrides = [*LARGE, "sim.max_time=45"]
    fast = _silent_run(overrides, 8, DEATHS)
    sim = simulation.Simulation(load_config(overrides=overrides, seed=8))
    sim.network.cross_ahead = False
    for t, node in DEATHS:
        sim.env.call_later(t, lambda _e, node=node: sim.kin.set_alive(node, False))
    slow = sim.run()
    slow.pop("wall_time_s")
    assert slow["dropped_BEACON_dead"] > 0
    differ = _differ(fast, slow)
    assert differ == [], {k: (fast[k], slow[k]) for k in differ}
    # and the test sees a liveness check left out
    assert _differ(_silent_run(overrides, 8, DEATHS, breaks=True), slow)


def test_a_skipped_range_check_is_seen(monkeypatch):
    """With the range check left out for the candidates not in the step's rows, records differ."""
    overrides = [*LARGE, "sim.max_time=30"]
    slow, _ = _run(False, overrides, 8, KILLS[:12], monkeypatch)
    _crossing_receivers_as(monkeypatch, _no_range)
    sim = simulation.Simulation(load_config(overrides=overrides, seed=8))
    for t, node in KILLS[:12]:
        sim.env.call_later(t, lambda _e, node=node: sim.kill(node))
    rec = sim.run()
    rec.pop("wall_time_s")
    assert _differ(rec, slow)
