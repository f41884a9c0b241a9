"""BEACONs received ahead (no delivery event) are the BEACONs delivered by events.

The network stores a BEACON in its receivers' neighbour tables at send time, to
be shown from its delivery time on, when nothing that decides the delivery can
change before it is due (see docs/developer.md, "Event loop"); a fault schedule
(any :class:`~duavnet.network.Blocker` but the base class) turns this off, and
every BEACON is then delivered by an event. These tests compare it with the
delivery events it replaces: a neighbour table against an eager reference on
random interleavings, and whole runs, with and without nodes killed while
BEACONs are in flight.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import duavnet.simulation as simulation
from duavnet.config import load_config
from duavnet.messages import Beacon
from duavnet.neighbors import NeighborTable
from duavnet.network import Blocker


def _beacon(src: int, t: float) -> Beacon:
    return Beacon(src, np.zeros(3), 0, "UAV", -1, 0, False, t)


# one step: ("send", sender, latency) stores a reception due later; ("hear", sender)
# one due now; ("read",) reads the table; each step then advances the clock
STEPS = st.lists(st.one_of(
    st.tuples(st.just("send"), st.integers(0, 4), st.sampled_from([0.05, 0.3, 1.0])),
    st.tuples(st.just("hear"), st.integers(0, 4)),
    st.tuples(st.just("read")),
), min_size=1, max_size=40)
GAPS = st.lists(st.sampled_from([0.01, 0.05, 0.2, 0.7, 1.5]), min_size=40, max_size=40)


@settings(max_examples=150, deadline=None)
@given(STEPS, GAPS)
def test_table_with_pending_receptions_equals_eager_table(steps, gaps):
    """Reads see exactly what a table fed at the receptions' own times would hold,
    in the same (insertion) order, with the same expiry."""
    lazy = NeighborTable(2.0)
    eager = NeighborTable(2.0)
    due: list[Beacon] = []  # the eager side's receptions in flight
    t = 0.0
    latency = None
    for step, gap in zip(steps, gaps, strict=False):
        # the eager side receives what is due strictly before now, in time order
        for b in sorted((b for b in due if b.heard_at < t), key=lambda b: b.heard_at):
            eager.heard(b)
        due = [b for b in due if not b.heard_at < t]
        if step[0] == "send":
            # receptions ahead must come in delivery order: one latency per table
            latency = step[2] if latency is None else latency
            b = _beacon(step[1], t + latency)
            lazy.expect(b)
            due.append(b)
        elif step[0] == "hear":
            b = _beacon(step[1], t)
            lazy.heard(b)
            eager.heard(b)
        else:
            assert list(lazy.current(t).items()) == list(eager.current(t).items())
        t += gap
    for b in sorted(due, key=lambda b: b.heard_at):
        eager.heard(b)
    end = t + 10.0
    assert list(lazy.current(end - 1.5).items()) == list(eager.current(end - 1.5).items())


def test_cancel_pending_keeps_what_was_due():
    tab = NeighborTable(5.0)
    tab.expect(_beacon(1, 1.0))
    tab.expect(_beacon(2, 2.0))
    # due strictly after heard_at: at 1.0 the first is still in flight
    assert [tab.in_flight(t) for t in (0.5, 1.0, 1.5, 2.0, 2.5)] == [2, 2, 1, 1, 0]
    assert tab.in_flight(1.5) == 1  # a read does not settle
    assert tab.cancel_pending(1.5) == 1
    assert list(tab.current(3.0)) == [1]


class _NeverBlocks(Blocker):
    """A fault schedule with no faults: the network can no longer receive BEACONs ahead."""


def _run(ahead: bool, overrides: list[str], seed: int,
         kills: tuple[tuple[float, int], ...] = ()) -> dict:
    sim = simulation.Simulation(load_config(overrides=overrides, seed=seed))
    if not ahead:
        sim.network.blocker = _NeverBlocks()
    for t, node in kills:
        sim.env.call_later(t, lambda _e, node=node: sim.kill(node))
    rec = sim.run()
    rec.pop("wall_time_s")
    return rec


def _same(a: dict, b: dict) -> list[str]:
    return [k for k in a if not (a[k] == b[k] or (isinstance(a[k], float) and math.isnan(a[k])
                                                  and math.isnan(b[k])))]


@pytest.mark.parametrize(("overrides", "seed", "kills"), [
    (["sim.max_time=400"], 4, ()),
    # kills at times a BEACON of the killed node's neighbours is in flight, or not
    (["sim.max_time=300"], 5, ((40.0, 3), (40.37, 7), (120.5, 0), (150.02, 11))),
    (["sim.max_time=300", "protocol.name=khopca"], 6, ((60.0, 2), (61.01, 9))),
    # sightings relayed by BEACONs (read from the tables at every beacon)
    (["sim.max_time=300", "monitor.source=sensed", "monitor.sense_range=220"], 2,
     ((80.0, 1), (80.51, 6))),
    # a large swarm (k-d tree path, receivers from the bulk ball rows)
    (["swarm.n_duavs=150", "zone.size=[900.0, 900.0, 900.0]", "sim.max_time=40"], 8,
     ((20.0, 5), (20.02, 77), (25.5, 140))),
])
def test_whole_runs_equal_event_delivery(overrides, seed, kills):
    fast = _run(True, overrides, seed, kills)
    slow = _run(False, overrides, seed, kills)
    # the fast path was taken: each BEACON received ahead is a delivery event fewer
    assert slow.pop("events") - fast.pop("events") > 1000
    if "monitor.source=sensed" in overrides:  # BEACONs did carry sightings
        from duavnet.messages import MESSAGE_SIZES

        assert fast["bytes_BEACON"] > fast["sent_BEACON"] * MESSAGE_SIZES["BEACON"]
    assert fast.keys() == slow.keys()
    differ = _same(fast, slow)
    assert differ == [], {k: (fast[k], slow[k]) for k in differ}


def test_kill_while_beacons_in_flight_counts_them_dead():
    """Kill a node while BEACONs to it are in flight: those received ahead and not yet
    due are dropped as dead, as their delivery events would have dropped them."""
    sim = simulation.Simulation(load_config(overrides=["sim.max_time=50"], seed=7))
    env = sim.env
    victim = 0
    counted: dict[str, int] = {}

    def maybe_kill(_e):
        if counted:
            return
        table = sim.nodes[victim].table
        in_flight = table.in_flight(env.now)
        if not in_flight:
            return
        before = sim.network.counters.dropped[("BEACON", "dead")]
        sim.kill(victim)
        counted["in_flight"] = in_flight
        counted["dead"] = sim.network.counters.dropped[("BEACON", "dead")] - before

    for k in range(200):  # look every 0.01 tick from t = 20 on (latency 0.05)
        env.call_later(20.0 + 0.01 * k, maybe_kill)
    sim.run()
    assert counted["in_flight"] > 0
    assert counted["dead"] == counted["in_flight"]
