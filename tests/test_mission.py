"""Formation, chase and escort behaviour (SPEC 8-10) and the mission record."""

from __future__ import annotations

import math

import numpy as np
import pytest
from cluster_helpers import frozen_sim, place, set_muav

from duavnet.config import load_config
from duavnet.formation import formation_radius, predict, unit
from duavnet.messages import Beacon
from duavnet.protocols.mission import CHASE, CLUSTER, ESCORT
from duavnet.protocols.steering import chase_force, move_to
from duavnet.simulation import run
from duavnet.trace_data import read_trace


def _chain(protos, ch, chain):
    """Make ``ch`` a CH with one branch ``chain`` (root first)."""
    protos[ch].role, protos[ch].cluster = "CH", ch
    protos[ch].branches = {chain[0]: len(chain)}
    parent = ch
    for depth, i in enumerate(chain, start=1):
        p = protos[i]
        p.role, p.cluster, p.parent, p.w_b = "DUAV", ch, parent, depth
        protos[parent].child = i
        parent = i
    protos[chain[-1]].child = None


def _line_world(sim, protos):
    """CH 0 at (100, 100, 250), chain 1-2-3 beside it, mUAV at (300, 100, 250)."""
    _chain(protos, 0, [1, 2, 3])
    for i in range(4):
        place(sim, i, [100.0 - 40.0 * i, 100.0, 250.0])
    set_muav(sim, [300.0, 100.0, 250.0])


# --------------------------------------------------------------------------- ROTATION chain
def test_rotation_forwarded_down_the_branch_with_hop_latency():
    sim, protos = frozen_sim("channel.latency=0.05")
    _line_world(sim, protos)
    ch = sim.nodes[0].mission
    ch.phase = CHASE
    ch.send_rotation(0.0)
    env = sim.env
    arrivals = {}
    for t in np.arange(0.01, 0.3, 0.01):
        env.run(until=float(t))
        for i in (1, 2, 3):
            if i not in arrivals and sim.nodes[i].mission.target is not None:
                arrivals[i] = float(t)
    assert arrivals[1] == pytest.approx(0.06)  # first poll after 0.05
    assert arrivals[2] == pytest.approx(0.11)
    assert arrivals[3] == pytest.approx(0.16)
    # each member computed its own target from the CH's data and its depth
    x = np.array([100.0, 100.0, 250.0])
    k = np.array([1.0, 0.0, 0.0])
    r_f = formation_radius(40.0, 3)
    centre = x + k * r_f
    for i in (1, 2, 3):
        mi = sim.nodes[i].mission
        assert np.linalg.norm(mi.target - centre) == pytest.approx(r_f)
        a = i * (math.pi / 2) / 3
        assert float(np.dot(mi.target - centre, -k)) == pytest.approx(r_f * math.cos(a))
        assert mi.phase == CHASE
    gaps = [np.linalg.norm(sim.nodes[i].mission.target - sim.nodes[i - 1].mission.target)
            for i in (2, 3)]
    assert gaps == pytest.approx([40.0, 40.0])
    assert sim.network.counters.sent["ROTATION"] == 3


def test_lost_rotation_keeps_last_target_then_timeout_follows_parent():
    cut = ('faults=[{kind = "cut_link", at = 0.5, until = 100.0, nodes = [1, 2]}]')
    cfg_over = ["mission.formation_timeout=5.0"]
    sim, protos = frozen_sim(*cfg_over)
    _line_world(sim, protos)
    from duavnet.config import parse_override

    key, val = parse_override(cut)
    sim.fault_schedule = None
    from duavnet.faults import FaultSchedule, parse_faults

    sched = FaultSchedule(sim.env, parse_faults(val, sim.n), kill=sim.kill, event=sim.record_event)
    sim.network.blocker = sched
    sched.start()
    ch = sim.nodes[0].mission
    ch.send_rotation(0.0)
    sim.env.run(until=0.4)
    first = {i: sim.nodes[i].mission.target.copy() for i in (1, 2, 3)}
    # the CH moves; the new ROTATION reaches node 1 but is lost on the cut link 1-2
    place(sim, 0, [100.0, 160.0, 250.0])
    sim.env.run(until=1.0)
    ch.send_rotation(1.0)
    sim.env.run(until=1.5)
    assert not np.allclose(sim.nodes[1].mission.target, first[1])
    assert sim.nodes[2].mission.target == pytest.approx(first[2])  # last target kept
    assert sim.nodes[3].mission.target == pytest.approx(first[3])
    assert sim.network.counters.dropped[("ROTATION", "cut")] == 1
    m2 = sim.nodes[2].mission
    assert m2.has_target(1.5)
    f = m2.force(1.5)
    assert f == pytest.approx(move_to(sim.kin.pos[2], first[2], 0.8))
    # no ROTATION for longer than the timeout: follow the parent at eps_d
    sim.env.run(until=5.2)
    assert not m2.has_target(5.2)
    p1 = np.array([60.0, 100.0, 250.0])
    sim.nodes[2].table.heard(Beacon(1, p1, 0, "DUAV", 0, 1, False, 5.2))
    x2 = sim.kin.pos[2]
    expected = move_to(x2, p1 + unit(x2 - p1) * 40.0, 0.8)
    assert m2.force(5.2) == pytest.approx(expected)


def test_rotation_from_a_non_parent_is_ignored():
    sim, protos = frozen_sim()
    _line_world(sim, protos)
    sim.nodes[1].send(3, "ROTATION", frac=0.5, k=np.array([1.0, 0, 0]), v=np.array([0, 0, 1.0]),
                      r_f=50.0, ch_pos=np.zeros(3), phase=ESCORT, time=0.0, ch=0)
    sim.env.run(until=1.0)
    assert sim.nodes[3].mission.target is None
    assert sim.nodes[3].mission.phase == CLUSTER


def test_branches_get_distinct_stable_meridians():
    sim, protos = frozen_sim(n=7)
    p = protos
    p[0].role, p[0].cluster = "CH", 0
    p[0].branches = {}
    for root, chain in ((1, [1, 4]), (2, [2, 5]), (3, [3, 6])):
        parent = 0
        for depth, i in enumerate(chain, start=1):
            p[i].role, p[i].cluster, p[i].parent, p[i].w_b = "DUAV", 0, parent, depth
            p[parent].child = i if parent else None
            parent = i
        p[0].branches[root] = 2
    for i in range(7):
        place(sim, i, [250.0 + 10 * i, 100.0, 250.0])
    set_muav(sim, [250.0, 300.0, 250.0])
    ch = sim.nodes[0].mission
    ch.send_rotation(0.0)
    sim.env.run(until=0.5)
    k = np.array([0.0, 1.0, 0.0])
    radial = []
    for i in (1, 2, 3):
        t = sim.nodes[i].mission.target - sim.kin.pos[0]
        radial.append(unit(t - k * np.dot(t, k)))
    for a, b in ((0, 1), (1, 2), (2, 0)):
        assert float(np.dot(radial[a], radial[b])) == pytest.approx(math.cos(2 * math.pi / 3))
    first = {i: sim.nodes[i].mission.target.copy() for i in range(1, 7)}
    # branch 2 disappears and comes back: the others keep their meridians (re-numbering
    # the two roots left, 1 and 3, would move branch 3 onto branch 2's meridian)
    del p[0].branches[2]
    for i in (2, 5):
        sim.nodes[i].mission.target = None  # no ROTATION reaches the dropped branch
    ch.send_rotation(1.0)
    sim.env.run(until=1.5)
    assert sim.nodes[2].mission.target is None and sim.nodes[5].mission.target is None
    for i in (1, 3, 4, 6):
        np.testing.assert_allclose(sim.nodes[i].mission.target, first[i], atol=1e-9)
    assert not np.allclose(first[3], first[2], atol=1.0)
    p[0].branches[2] = 2
    ch.send_rotation(2.0)
    sim.env.run(until=2.5)
    for i in range(1, 7):
        np.testing.assert_allclose(sim.nodes[i].mission.target, first[i], atol=1e-9)


# --------------------------------------------------------------------------- phases
def test_phase_hysteresis_and_fixed_escort_direction():
    sim, protos = frozen_sim()
    _chain(protos, 0, [1, 2, 3])
    x = np.array([250.0, 100.0, 250.0])
    place(sim, 0, x)
    ch = sim.nodes[0].mission
    r_f = formation_radius(40.0, 3)

    def at(dist, t):
        set_muav(sim, x + np.array([0.0, 1.0, 0.0]) * dist)
        ch.force(t)
        return ch.phase

    assert at(r_f + 1.0, 1) == CHASE
    assert at(r_f - 1.0, 2) == ESCORT
    e = ch.escort_dir.copy()
    assert e == pytest.approx(nearest_face(x + np.array([0, r_f - 1.0, 0])))
    assert at(1.5 * r_f, 3) == ESCORT  # inside the hysteresis band
    assert at(2.0 * r_f - 1.0, 4) == ESCORT
    assert ch.escort_dir == pytest.approx(e)  # fixed while escorting
    assert at(2.0 * r_f + 1.0, 5) == CHASE
    assert ch.escort_dir is None
    assert at(1.5 * r_f, 6) == CHASE  # band again: stays in chase
    assert at(r_f - 1.0, 7) == ESCORT
    assert (ch.chase_to_escort, ch.escort_to_chase) == (2, 1)
    kinds = [(e[1], e[3]["phase"]) for e in sim.events if e[1] == "phase"]
    assert [k[1] for k in kinds] == [ESCORT, CHASE, ESCORT]


def nearest_face(p):
    from duavnet.formation import nearest_face_normal

    return nearest_face_normal(p, np.array([500.0, 500.0, 500.0]))


@pytest.mark.parametrize("detour", [True, False])
def test_escort_force_steers_behind_the_muav(detour):
    sim, protos = frozen_sim("mission.escort_push=0.7",
                             f"mission.escort_detour={str(detour).lower()}")
    _chain(protos, 0, [1, 2, 3])
    m = np.array([250.0, 60.0, 250.0])  # nearest face: -y, so e = -y
    place(sim, 0, [250.0, 90.0, 250.0])  # behind the mUAV w.r.t. e
    set_muav(sim, m)
    ch = sim.nodes[0].mission
    ch.force(1.0)
    assert ch.phase == ESCORT
    assert ch.escort_dir == pytest.approx([0.0, -1.0, 0.0])
    goal = m + np.array([0.0, 0.7 * 60.0, 0.0])
    assert ch.force(2.0) == pytest.approx(move_to(sim.kin.pos[0], goal, 0.8))
    # a CH in front of the mUAV (between it and the exit face) goes round it
    x = np.array([250.0, 20.0, 250.0])
    place(sim, 0, x)
    f = ch.force(3.0)
    if not detour:
        assert f == pytest.approx(move_to(x, goal, 0.8))
        return
    way = ch.escort_goal(x, m)
    assert np.linalg.norm(way - m) == pytest.approx(100.0)  # eps_m + eps_d
    r_hat = unit(x - m)
    assert float(np.dot(unit(way - m), r_hat)) == pytest.approx(math.cos(math.pi / 4))
    assert float(np.dot(unit(way - m), [0.0, 1.0, 0.0])) > float(np.dot(r_hat, [0.0, 1.0, 0.0]))
    assert f == pytest.approx(move_to(x, way, 0.8))
    # far away, or already behind within 45 degrees: straight to the push point
    far = np.array([250.0, -200.0, 250.0])
    assert ch.escort_goal(far, m) == pytest.approx(goal)
    side = m + 80.0 * unit(np.array([0.0, 1.0, 0.9]))
    assert ch.escort_goal(side, m) == pytest.approx(goal)


def test_role_change_resets_phase_and_target():
    sim, protos = frozen_sim()
    _chain(protos, 0, [1, 2, 3])
    place(sim, 0, [250.0, 200.0, 250.0])
    set_muav(sim, [250.0, 250.0, 250.0])
    ch = sim.nodes[0].mission
    ch.force(1.0)
    assert ch.phase == ESCORT
    # the CH merges into another cluster and becomes a member of node 3's chain
    protos[0].role, protos[0].parent, protos[0].branches, protos[0].w_b = "DUAV", 3, {}, 4
    ch.force(2.0)
    assert ch.phase == CLUSTER and ch.target is None and ch.escort_dir is None
    assert ch.chase_to_escort == 1  # counts are kept


def test_ch_without_branches_only_chases():
    """With ``mission.clusterless_chase`` (SPEC 9 as first written; tests/test_revision2.py
    has the default, where it stands aside)."""
    sim, protos = frozen_sim("mission.clusterless_chase=true")
    protos[0].role, protos[0].cluster = "CH", 0
    place(sim, 0, [250.0, 240.0, 250.0])
    set_muav(sim, [250.0, 250.0, 250.0])
    ch = sim.nodes[0].mission
    for t in range(1, 5):
        ch.force(float(t))
        assert ch.phase == CHASE
    assert ch.chase_to_escort == 0


@pytest.mark.parametrize("prediction", [True, False])
def test_chase_force_is_algorithm_6(prediction):
    sim, protos = frozen_sim(f"mission.prediction={str(prediction).lower()}",
                       "mission.prediction_factor=20", "mission.w0=1.0", "mission.w1=1.0")
    protos[0].role, protos[0].cluster = "CH", 0
    protos[0].branches = {1: 1}  # r_F = 28 u: the mUAV stays far, the CH chases
    x = np.array([100.0, 20.0, 250.0])
    place(sim, 0, x)
    m, prev = np.array([300.0, 400.0, 250.0]), np.array([299.0, 400.0, 250.0])
    set_muav(sim, m, prev)
    f = sim.nodes[0].mission.force(1.0)
    n = m - x
    n_hat = n / np.linalg.norm(n)
    v = (m + 20.0 * (m - prev) if prediction else m) - x
    v_p = v - n_hat * np.dot(v, n_hat)
    assert f == pytest.approx(v_p + n)
    assert float(np.dot(f - n, n)) == pytest.approx(0.0, abs=1e-9)  # v_p is perpendicular to n
    if prediction:
        assert np.linalg.norm(f - n) == pytest.approx(20.0 * 380.0 / np.hypot(200.0, 380.0))
    else:
        assert f == pytest.approx(n)
    # weights
    assert chase_force(x, m, predict(m, prev, 1.0, 20.0), 0.5, 2.0) == pytest.approx(
        0.5 * (chase_force(x, m, predict(m, prev, 1.0, 20.0), 1.0, 0.0)) + 2.0 * n)


def test_parentless_uav_flocks_or_hovers():
    # the search with N empty: tests/test_revision2.py
    sim, protos = frozen_sim("mission.standoff=0")
    node = sim.nodes[0]
    place(sim, 0, [100.0, 100.0, 100.0])
    assert not node.mission.force(1.0).any()  # N empty: hover
    node.table.heard(Beacon(1, np.array([200.0, 100.0, 100.0]), 0, "UAV", -1, 0, False, 1.0))
    node.table.heard(Beacon(2, np.array([100.0, 300.0, 100.0]), 0, "UAV", -1, 0, False, 1.0))
    mean = np.array([150.0, 200.0, 100.0])
    assert node.mission.force(1.0) == pytest.approx(move_to(sim.kin.pos[0], mean, 0.8))
    assert node.mission.phase == CLUSTER


# --------------------------------------------------------------------------- whole runs
RECORD_KEYS = {"escort_start", "time_chase", "time_escort", "chase_to_escort", "escort_to_chase",
               "formation_error", "success", "mission_time", "min_distance_muav"}


@pytest.mark.parametrize("seed", [1, 2])
def test_default_mission_succeeds(seed):
    rec = run(load_config(seed=seed))
    assert RECORD_KEYS <= set(rec)
    assert rec["success"] is True
    assert 0 < rec["mission_time"] < 20000
    assert rec["time_chase"] + rec["time_escort"] <= rec["mission_time"] + 1e-9
    assert rec["chase_to_escort"] >= 1
    assert rec["escort_start"] <= rec["mission_time"]


def test_record_keys_stable_when_nothing_happens():
    rec = run(load_config(overrides=["sim.max_time=5", "swarm.n_duavs=3"], seed=0))
    assert RECORD_KEYS <= set(rec)
    assert math.isnan(rec["escort_start"])
    assert rec["chase_to_escort"] == 0


def test_trace_holds_positions_roles_and_phase_per_tick(tmp_path):
    out = tmp_path / "t.parquet"
    rec = run(load_config(seed=1), trace=out)
    df, meta = read_trace(out)
    n = meta["n_duavs"]
    ticks = np.sort(df["t"].unique())
    assert ticks[0] == 0.0 and ticks[-1] == rec["mission_time"]
    assert np.diff(ticks) == pytest.approx(np.ones(len(ticks) - 1))
    assert (df.groupby("t").size() == n + 1).all()
    for col in ("x", "y", "z", "role", "phase", "parent", "cluster", "w_b"):
        assert col in df.columns
    duav = df[df.kind == "duav"]
    assert set(duav.role) <= {"UAV", "DUAV", "CH", "DEAD"}
    assert {CHASE, ESCORT} <= set(duav.phase)
    # the mUAV's last sampled position is outside the zone (the run's success)
    last = df[(df.kind == "muav") & (df.t == ticks[-1])][["x", "y", "z"]].to_numpy()[0]
    assert ((last < 0) | (last > 500)).any()


@pytest.mark.slow
def test_collision_threshold_finding():
    """Paper Figs. output4/output5: the dUAVs must yield later than the mUAV.

    With eps_m = 30 < eps_d = 40 escorting fails outright (0 of 20 seeds within
    20 000 ticks, docs/model.md). With eps_d = 70 > eps_m = 60 it becomes several
    times slower (wobble still brings dUAVs inside eps_m), so both are checked
    at a horizon of 3000 ticks, about 2.5 times the default's median mission time.
    """
    seeds = [1, 2]

    def times(*ovr):  # the model before SPEC 13, where this was found
        recs = [run(load_config(overrides=["sim.max_time=3000", *ovr], seed=s, preset="literal"))
                for s in seeds]
        return [r["mission_time"] if r["success"] else math.inf for r in recs]

    assert all(t < 3000 for t in times())
    assert all(t == math.inf for t in times("muav.eps_m=30"))
    assert all(t == math.inf for t in times("swarm.eps_d=70"))
