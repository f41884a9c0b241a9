"""On-board sensing with sightings relayed by BEACONs (``monitor.source = "sensed"``)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from cluster_helpers import Frozen
from hypothesis import given, settings
from hypothesis import strategies as st

from duavnet.config import load_config
from duavnet.messages import MESSAGE_SIZES, SIGHTING_BYTES, Sighting
from duavnet.network import Network
from duavnet.presets import PRESETS
from duavnet.simulation import Simulation, run
from duavnet.vec3 import norm3

#: Sensed monitoring, in the model before SPEC 13 (the ``literal`` preset: drifting mUAV,
#: lone CHs chasing), where the searches were built and measured.
SENSED = ["monitor.source=sensed",
          *(f"{k}={str(v).lower() if isinstance(v, bool) else v}"
            for k, v in PRESETS["literal"].items())]


def _place(sim: Simulation, i: int, pos: list[float]) -> None:
    sim.kin.pos[i] = pos
    sim.kin.anchor[i] = np.asarray(pos, float) - sim.kin.offset[i]
    sim.kin.moved()


def _line(n: int, *overrides: str, spacing: float = 80.0) -> Simulation:
    """dUAVs 0..n-1 on a line ``spacing`` apart, the mUAV 50 u beyond dUAV 0; nothing moves."""
    sim = Simulation(load_config(overrides=[f"swarm.n_duavs={n}", "monitor.sense_range=100",
                                            *SENSED, *overrides]))
    for i in range(n):
        _place(sim, i, [100.0 + spacing * i, 250.0, 250.0])
    _place(sim, n, [50.0, 250.0, 250.0])
    return sim


def _start(sim: Simulation) -> None:
    """The beacon loops and the monitor, without the mobility loop (positions stay)."""
    sim.env.process(sim.monitor.process())
    for node in sim.nodes:
        node.start()


# --------------------------------------------------------------------------- direct sensing
@given(st.lists(st.floats(0.0, 300.0), min_size=1, max_size=8), st.floats(10.0, 250.0),
       st.integers(0, 7))
@settings(max_examples=40, deadline=None)
def test_a_sample_reaches_exactly_the_live_duavs_within_sense_range(dists, sense, dead):
    n = len(dists)
    sim = Simulation(load_config(overrides=[f"swarm.n_duavs={n}", *SENSED,
                                            f"monitor.sense_range={sense}"]))
    for i, d in enumerate(dists):
        _place(sim, i, [250.0 + d, 250.0, 250.0])
    _place(sim, n, [250.0, 250.0, 250.0])
    if dead < n:
        sim.kill(dead)
    sim.env.process(sim.monitor.process())
    sim.env.run(until=1.5)  # one sample, at t = 1
    for i, d in enumerate(dists):
        seen = sim.monitor.direct[i]
        gap = sim.kin.pos[i] - sim.kin.pos[n]
        inside = math.sqrt(float(np.add.reduce(gap * gap))) <= sense and i != dead
        assert (seen is not None and seen.t == 1.0) is inside, (i, d, seen)
        if inside:
            assert np.array_equal(seen.pos, sim.kin.pos[n])


def test_own_samples_chain_into_the_previous_one():
    sim = _line(2)
    sim.env.process(sim.monitor.process())
    sim.env.run(until=3.5)
    s = sim.monitor.direct[0]
    assert (s.t, s.prev_t) == (3.0, 2.0) and s.prev_pos is not None
    assert sim.monitor.direct[1] is None  # 130 u away
    assert sim.nodes[0].muav_estimate()[2] == 1.0  # the gap of the two samples


def test_each_sensing_duav_has_its_own_noise():
    def samples(noise: float) -> list[np.ndarray]:
        sim = _line(3, f"monitor.noise={noise}", spacing=30.0)  # dUAVs 50, 80, 110 u away
        sim.env.process(sim.monitor.process())
        sim.env.run(until=1.5)
        return [sim.monitor.direct[i].pos for i in (0, 1)], sim.kin.pos[3]

    (a, b), true = samples(5.0)
    assert not np.array_equal(a, b)
    assert all(0.0 < np.linalg.norm(x - true) < 5.0 * 6 for x in (a, b))
    (a, b), true = samples(0.0)
    assert np.array_equal(a, b) and np.array_equal(a, true)
    assert np.array_equal(samples(5.0)[0][1], samples(5.0)[0][1])  # the run's own stream


def test_global_source_keeps_the_shared_feed():
    sim = _line(2, "monitor.source=global")
    sim.env.process(sim.monitor.process())
    sim.env.run(until=2.5)
    assert sim.monitor.direct == [None, None]
    est = sim.nodes[1].muav_estimate()  # far from the mUAV, and still informed
    assert est is not None and np.array_equal(est[0], sim.kin.pos[2])


def test_fresher_than_orders_by_sample_time_then_previous_sample():
    p = np.zeros(3)
    a = Sighting(5.0, p, math.nan, None)
    b = Sighting(5.0, p, 4.0, p)
    c = Sighting(6.0, p, math.nan, None)
    assert a.fresher_than(None)
    assert b.fresher_than(a) and not a.fresher_than(b)
    assert c.fresher_than(b) and not b.fresher_than(c)
    assert not b.fresher_than(b)  # a tie keeps what is known


# --------------------------------------------------------------------------- relay
def test_sightings_travel_hop_by_hop_and_age_with_distance():
    n = 5
    sim = _line(n)
    _start(sim)
    sim.env.run(until=12.0)
    assert all(sim.monitor.direct[i] is None for i in range(1, n))  # only dUAV 0 sees it
    ages = []
    for node in sim.nodes:
        s = node.sighting()
        assert s is not None, node.id
        ages.append(sim.env.now - s.t)
    assert ages == sorted(ages) and ages[-1] > ages[0]  # farther: older news
    assert ages[-1] <= (n - 1) * 1.05 + 1.0  # one beacon interval (+latency) per hop at most


def test_without_the_network_only_the_sensing_duav_knows():
    sim = _line(4, "channel.loss=bernoulli", "channel.loss_p=1.0")
    _start(sim)
    sim.env.run(until=10.0)
    assert sim.nodes[0].sighting() is not None
    assert [node.sighting() for node in sim.nodes[1:]] == [None, None, None]
    assert [node.muav_estimate() for node in sim.nodes[1:]] == [None, None, None]


def test_a_known_sighting_outlives_the_neighbour_that_relayed_it():
    sim = _line(2)
    _start(sim)
    sim.env.run(until=5.0)
    got = sim.nodes[1].sighting()
    assert got is not None
    sim.kill(0)
    sim.env.run(until=20.0)
    assert not sim.nodes[1].neighbors()  # dUAV 0 has timed out
    assert sim.nodes[1].sighting() == got


def test_beacons_that_carry_a_sighting_are_counted_larger(monkeypatch):
    carried = []
    real = Network.broadcast

    def spy(self, src, kind, data):
        if kind == "BEACON":
            carried.append(data.get("sight") is not None)
        return real(self, src, kind, data)

    monkeypatch.setattr(Network, "broadcast", spy)
    sim = _line(3)
    _start(sim)
    sim.env.run(until=8.0)
    c = sim.network.counters
    assert c.sent["BEACON"] == len(carried) and 0 < sum(carried) < len(carried)
    assert c.bytes_sent["BEACON"] == (len(carried) * MESSAGE_SIZES["BEACON"]
                                      + sum(carried) * SIGHTING_BYTES)


# --------------------------------------------------------------------------- mission
def _blind_ch(*overrides: str) -> tuple[Simulation, object]:
    """dUAV 0 a CH with dUAV 1 on its one branch, the mUAV far out of everyone's
    sight; the protocols frozen. The world and the CH's mission."""
    sim = _line(2, "channel.range=1000", *overrides)
    _place(sim, 2, [480.0, 480.0, 480.0])
    for node in sim.nodes:
        node.set_protocol(Frozen(node))
    ch, member = sim.nodes[0].protocol, sim.nodes[1].protocol
    ch.role, ch.cluster, ch.branches = "CH", 0, {1: 1}
    member.role, member.cluster, member.parent, member.w_b = "DUAV", 0, 0, 1
    return sim, sim.nodes[0].mission


def test_a_ch_that_knows_no_sighting_hovers_and_sends_no_rotation():
    sim, mission = _blind_ch()
    assert sim.nodes[0].muav_estimate() is None
    assert np.array_equal(mission.force(0.0), np.zeros(3))
    mission.send_rotation(0.0)
    assert sim.network.counters.sent["ROTATION"] == 0
    _place(sim, 2, [150.0, 250.0, 250.0])  # now dUAV 0 sees it at the next sample
    sim.env.process(sim.monitor.process())
    sim.env.run(until=1.5)
    assert np.any(mission.force(1.5) != 0.0)
    mission.send_rotation(1.5)
    assert sim.network.counters.sent["ROTATION"] == 1


@pytest.mark.parametrize("point", [None, [300.0, 100.0, 40.0]])
def test_a_guard_ch_without_sighting_flies_to_the_guard_point_and_holds(point):
    extra = [f"mission.guard_point={point}"] if point else []
    sim, mission = _blind_ch("mission.search=guard", *extra)
    goal = np.array(point if point else [250.0, 250.0, 250.0])
    x = sim.nodes[0].position
    f = mission.force(0.0)
    # top speed, straight at the guard point
    assert norm3(f) == pytest.approx(sim.cfg.swarm.speed)
    assert np.allclose(f / norm3(f), (goal - x) / norm3(goal - x))
    _place(sim, 0, list(goal + [0.3, 0.0, 0.0]))  # closer than one step: exactly onto it
    assert np.allclose(mission.force(1.0), [-0.3, 0.0, 0.0])
    _place(sim, 0, list(goal))
    assert np.array_equal(mission.force(2.0), np.zeros(3))
    mission.send_rotation(2.0)  # no axis: still no ROTATION
    assert sim.network.counters.sent["ROTATION"] == 0
    hover_sim, hover = _blind_ch()  # the default, mission.search = "hover"
    assert np.array_equal(hover.force(0.0), np.zeros(3))


@given(st.lists(st.floats(0.0, 500.0), min_size=3, max_size=3),
       st.lists(st.floats(0.0, 500.0), min_size=3, max_size=3))
@settings(max_examples=25, deadline=None)
def test_guard_force_is_move_to_the_guard_point(point, at):
    """Anywhere in the zone, a blind guard CH steers straight at the guard point,
    at top speed until it is closer than one step."""
    sim, mission = _blind_ch("mission.search=guard", f"mission.guard_point={point}")
    _place(sim, 0, at)
    x = sim.nodes[0].position
    gap = np.asarray(point) - x
    d = norm3(gap)
    f = mission.force(0.0)
    assert norm3(f) == pytest.approx(min(sim.cfg.swarm.speed, d), abs=1e-9)
    if d > 1e-9:
        assert np.allclose(f, gap / d * norm3(f), atol=1e-9)


def test_a_guard_ch_chases_once_it_knows_a_sighting():
    sim, mission = _blind_ch("mission.search=guard")
    _place(sim, 2, [150.0, 250.0, 250.0])  # dUAV 0 at 100 u sees it at the next sample
    sim.env.process(sim.monitor.process())
    sim.env.run(until=1.5)
    f = mission.force(1.5)
    to_muav = sim.kin.pos[2] - sim.nodes[0].position
    assert float(np.dot(f, to_muav)) > 0.0  # towards the mUAV, not the zone centre
    assert mission.phase == "chase"


def test_guard_search_finds_an_intruder_that_hovering_never_sees():
    # seed 2, 50 u sensing: the hovering swarm never sees the mUAV (none by t = 20000)
    ov = [*SENSED, "monitor.sense_range=50", "sim.max_time=1500"]
    # the search finds it under the default (resisting) intruder ...
    hover = run(load_config(overrides=ov, seed=2))
    guard = run(load_config(overrides=[*ov, "mission.search=guard"], seed=2))
    assert math.isnan(hover["muav_detected"]) and not hover["success"]
    assert guard["muav_detected"] < 1000.0
    # ... and, with the drifting intruder of the literal preset, the mission also ends in time
    lit = run(load_config(overrides=[*ov, "mission.search=guard"], seed=2, preset="literal"))
    assert lit["muav_detected"] < 1000.0 and lit["success"]


def test_guard_search_leaves_the_global_feed_alone():
    a = run(load_config(overrides=["sim.max_time=200"], seed=1))
    b = run(load_config(overrides=["sim.max_time=200", "mission.search=guard"], seed=1))
    for r in (a, b):
        r.pop("wall_time_s")
        r.pop("config_hash")
    assert all(a[k] == b[k] or a[k] != a[k] and b[k] != b[k] for k in a) and a.keys() == b.keys()


@pytest.mark.parametrize("overrides", [
    ["sim.max_time=300", "monitor.sense_range=220"],
    ["sim.max_time=300", "monitor.sense_range=220", "monitor.delay=2", "monitor.noise=5"],
])
def test_sensed_runs_are_deterministic_and_differ_from_global(overrides):
    a = run(load_config(overrides=[*SENSED, *overrides], seed=2))
    b = run(load_config(overrides=[*SENSED, *overrides], seed=2))
    g = run(load_config(overrides=overrides, seed=2))
    for r in (a, b, g):
        r.pop("wall_time_s")
    assert all(a[k] == b[k] or a[k] != a[k] and b[k] != b[k] for k in a)
    # sightings were relayed, and the CH acted on older news than the shared feed's
    assert a["bytes_BEACON"] > a["sent_BEACON"] * MESSAGE_SIZES["BEACON"]
    assert g["bytes_BEACON"] == g["sent_BEACON"] * MESSAGE_SIZES["BEACON"]
    assert a["sighting_age_mean"] > g["sighting_age_mean"] + 1.0


# --------------------------------------------------------------------------- record fields
def test_record_detection_time_and_sighting_age():
    g = run(load_config(overrides=["sim.max_time=60"], seed=2))
    assert g["muav_detected"] == 0.0 and 0.0 <= g["sighting_age_mean"] <= 1.0
    late = run(load_config(overrides=["sim.max_time=60", "monitor.delay=2"], seed=2))
    # two ticks older, but for the first steps, which still act on the start position
    assert late["sighting_age_mean"] - g["sighting_age_mean"] == pytest.approx(2.0, abs=0.1)
    blind = run(load_config(overrides=[*SENSED, "monitor.sense_range=1", "sim.max_time=30"],
                            seed=2))
    assert math.isnan(blind["muav_detected"]) and math.isnan(blind["sighting_age_mean"])
    seen = run(load_config(overrides=[*SENSED, "monitor.sense_range=1000", "sim.max_time=60"],
                           seed=2))
    assert seen["muav_detected"] == 0.0 and 0.0 <= seen["sighting_age_mean"] <= 1.0
    later = run(load_config(overrides=[*SENSED, "monitor.sense_range=200",
                                       "sim.max_time=300"], seed=0))
    assert later["muav_detected"] > 0.0  # the swarm starts farther than 200 u away


def _relay_then_lose(read: str) -> tuple[object, object]:
    """dUAV 1 learns a sighting only from dUAV 0's BEACONs and reads it with ``read`` at t = 6;
    dUAV 0 then dies. What dUAV 1 finds at t = 6, and at t = 20 (dUAV 0 timed out)."""
    sim = _line(3)
    _start(sim)
    sim.env.run(until=6.0)
    node = sim.nodes[1]
    node.forget_sighting()  # forget what its own beacons made it read
    node.relay_sightings = sim.nodes[2].relay_sightings = False  # dUAV 2 carries none
    sim.env.run(until=7.5)  # dUAV 2's next beacon (without a sighting) reaches dUAV 1
    first = getattr(node, read)()
    sim.kill(0)
    sim.env.run(until=20.0)
    assert 0 not in node.neighbors()
    return first, node.peek_sighting()


def test_peeking_does_not_remember():
    """``peek_sighting`` (what observers read) finds what ``sighting`` finds but keeps
    nothing: once the only neighbour that carried it has timed out, it is gone for a
    node that only peeked, and still known to one that read it."""
    peeked, later = _relay_then_lose("peek_sighting")
    assert peeked is not None and later is None
    read, kept = _relay_then_lose("sighting")
    assert read.t == peeked.t and np.array_equal(read.pos, peeked.pos)
    assert kept is read


def test_a_delayed_sample_reaches_those_in_range_when_it_was_taken():
    sim = _line(3, "monitor.delay=0.5")
    sim.env.process(sim.monitor.process())
    sim.env.run(until=1.2)  # sample taken at 1 with dUAV 0 in range; it arrives at 1.5
    _place(sim, 0, [400.0, 250.0, 250.0])  # dUAV 0 leaves, dUAV 1 comes in range
    _place(sim, 1, [60.0, 250.0, 250.0])
    sim.env.run(until=1.7)
    assert sim.monitor.direct[0].t == 1.0
    assert sim.monitor.direct[1] is None  # was 130 u away when the sample was taken
    assert sim.monitor.first_seen == 1.5 and isinstance(sim.monitor.first_seen, float)
    sim.env.run(until=2.2)  # sample of t = 2 taken: now dUAV 1 in range, dUAV 0 not
    sim.kill(1)  # killed before it arrives at 2.5
    sim.env.run(until=2.7)
    assert sim.monitor.direct[1] is None and sim.monitor.direct[0].t == 1.0
