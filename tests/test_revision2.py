"""SPEC 13 (revision 2): the resisting mUAV, clusterless dUAVs standing aside, the
enclosing escort formation, the enclosure record and the ``literal`` preset."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from cluster_helpers import frozen_sim, place, set_muav
from conftest import intruder_kin as _kin
from conftest import resister as _resister
from scipy.optimize import linprog
from scipy.spatial.transform import Rotation

from duavnet.config import load_config
from duavnet.errors import UnknownNameError
from duavnet.formation import largest_gap, member_target
from duavnet.presets import PRESETS
from duavnet.protocols.mission import CLUSTER, ESCORT
from duavnet.protocols.steering import move_to
from duavnet.simulation import run

DATA = Path(__file__).parent / "data"
CENTRE = np.array([250.0, 250.0, 250.0])


def _fly(kin, beh, steps):
    """Step the mUAV under its behaviour; return its track."""
    me = kin.m - 1
    track = []
    desired = np.zeros((kin.m, 3))
    for t in range(1, steps + 1):
        desired[:] = 0.0
        desired[me] = beh.force(float(t), kin, me)
        kin.step(float(t), 1.0, desired)
        track.append(kin.pos[me].copy())
    return np.array(track)


def _octahedron(r, centre=CENTRE):
    return np.array([centre + r * s * e for e in np.eye(3) for s in (1.0, -1.0)])


# --------------------------------------------------------------------------- largest gap
def _in_hull(bearings):
    """Origin in the convex hull of the bearings (an LP, independent of the grid)."""
    k = len(bearings)
    res = linprog(np.zeros(k), A_eq=np.vstack([bearings.T, np.ones(k)]),
                  b_eq=np.r_[0.0, 0.0, 0.0, 1.0], bounds=[(0, None)] * k, method="highs")
    return res.status == 0


def test_largest_gap_of_known_sets():
    assert largest_gap(np.empty((0, 3))) == 2 * math.pi
    assert largest_gap(np.array([[1.0, 0.0, 0.0]])) == 2 * math.pi
    octa = _octahedron(1.0, np.zeros(3))
    # widest empty cone of the octahedron: around a face centre, arccos(1/sqrt 3) half-angle
    assert largest_gap(octa) == pytest.approx(2 * math.acos(1 / math.sqrt(3)), abs=0.2)
    half = octa[1:]  # -x, +-y, +-z: the +x half-space is free
    assert largest_gap(half) == pytest.approx(math.pi, abs=0.2)


@pytest.mark.parametrize("seed", range(12))
def test_enclosed_means_inside_the_hull_of_the_bearings(seed):
    rng = np.random.default_rng(seed)
    b = rng.normal(size=(int(rng.integers(3, 9)), 3))
    b /= np.linalg.norm(b, axis=1)[:, None]
    gap = largest_gap(b)
    rot = Rotation.random(random_state=seed).as_matrix()
    assert largest_gap(b @ rot.T) == pytest.approx(gap, abs=0.4)  # grid: ~0.18 rad
    if abs(gap - math.pi) > 0.4:  # away from the boundary the grid decides right
        assert (gap < math.pi) == _in_hull(b)


# --------------------------------------------------------------------------- the resister
def test_resister_holds_its_goal_without_duavs():
    cfg, beh = _resister()
    kin = _kin([[0.0, 0.0, 0.0]], [300.0, 250.0, 250.0])  # the dUAV is far beyond sense_range
    f = beh.force(0.0, kin, 1)
    assert f == pytest.approx([-cfg.muav.speed * cfg.muav.goal_weight, 0.0, 0.0])


def test_resister_escapes_toward_the_largest_gap_at_top_speed():
    cfg, beh = _resister()
    # dUAVs on -x and +-y at 120 u (sensed, not close): the widest gap is around +x
    x = CENTRE
    kin = _kin([x - [120, 0, 0], x + [0, 120, 0], x - [0, 120, 0]], x)
    f = beh.force(0.0, kin, 3)
    assert np.linalg.norm(f) == pytest.approx(cfg.muav.speed)
    assert f[0] > 0.6 * cfg.muav.speed


def test_resister_never_heads_toward_a_near_duav_and_is_not_shoved():
    """One pursuer 30 u inside, a face 100 u ahead: it turns along the face instead."""
    cfg, beh = _resister("muav.border_margin=threshold")  # revision 2; the trap: test_trap_*
    x = np.array([250.0, 400.0, 250.0])  # 100 u from the +y face
    pursuer = x - [0.0, 30.0, 0.0]
    kin = _kin([pursuer], x)
    f = beh.force(0.0, kin, 1)
    assert np.linalg.norm(f) == pytest.approx(cfg.muav.speed)
    assert np.dot(f, pursuer - x) <= 1e-12  # not toward the pursuer
    assert f[1] < 0.5 * cfg.muav.speed  # mostly along the face, not out through it
    # the drifter of SPEC 11 is shoved straight out by the separation of the same pursuer
    drift = _kin([pursuer], x)
    drift.steers_clear = None
    drift.step(1.0, 1.0, np.zeros((2, 3)))
    assert drift.velocity[1] == pytest.approx([0.0, 0.75, 0.0])


def test_closed_formation_stops_the_resister_an_open_one_does_not():
    cfg, beh = _resister()
    ring = _octahedron(50.0)  # six dUAVs 50 u away on the axes: no free half-space
    track = _fly(_kin(ring, CENTRE), beh, 600)
    assert np.linalg.norm(track - CENTRE, axis=1).max() < 1.0  # boxed in, held in the middle
    # remove the +x dUAV: it leaves through the gap
    track = _fly(_kin(ring[1:], CENTRE), beh, 600)
    assert track[-1][0] - CENTRE[0] > 100.0


def test_boxed_resister_yields_like_spec_separation():
    cfg, beh = _resister()
    ring = _octahedron(50.0)
    ring[1] = CENTRE - [30.0, 0.0, 0.0]  # the -x dUAV presses to 30 u
    kin = _kin(ring, CENTRE)
    f = beh.force(0.0, kin, 6)
    # SPEC 3: sum of (x - x_j)/d (eps_m - d): +x 10 u, -x 30 u from the near one
    assert f == pytest.approx([(60 - 30) - (60 - 50), 0.0, 0.0])


def test_one_pursuer_cannot_escort_the_resister_but_can_the_drifter():
    """Seeded: a lone dUAV chasing (clusterless_chase) fails against the resister, by physics."""
    common = ["swarm.n_duavs=1", "mission.clusterless_chase=true", "sim.max_time=3000"]
    rec = run(load_config(overrides=common, seed=3))
    assert rec["success"] is False
    assert rec["min_distance_muav"] < 60.0  # the pursuer did get inside eps_m
    drifter = run(load_config(overrides=[*common, "muav.behaviour=drifter"], seed=3))
    assert drifter["success"] is True


# --------------------------------------------------------------------------- mission
def test_clusterless_ch_stands_aside_and_searches():
    sim, protos = frozen_sim()
    protos[0].role, protos[0].cluster = "CH", 0  # a CH without branches: clusterless
    x = np.array([250.0, 240.0, 250.0])
    place(sim, 0, x)
    set_muav(sim, CENTRE)
    mi = sim.nodes[0].mission
    for t in range(1, 4):
        f = mi.force(float(t))
        assert mi.phase == CLUSTER
    # no neighbour: it flies to the standoff distance, away from the mUAV here
    goal = CENTRE + (x - CENTRE) / np.linalg.norm(x - CENTRE) * sim.cfg.mission.standoff
    assert f == pytest.approx(move_to(sim.kin.pos[0], goal, 0.8))
    assert np.dot(f, CENTRE - x) < 0


def test_clusterless_chase_restores_the_lone_chaser():
    sim, protos = frozen_sim("mission.clusterless_chase=true")
    protos[0].role, protos[0].cluster = "CH", 0
    place(sim, 0, [250.0, 100.0, 250.0])
    set_muav(sim, CENTRE)
    mi = sim.nodes[0].mission
    f = mi.force(1.0)
    assert mi.phase == "chase" and f[1] > 0  # toward the mUAV


def test_lone_uav_hovers_with_standoff_zero():
    sim, _ = frozen_sim("mission.standoff=0")
    place(sim, 0, [100.0, 100.0, 100.0])
    set_muav(sim, CENTRE)
    assert not sim.nodes[0].mission.force(1.0).any()


def test_enclosing_escort_targets_surround_the_muav():
    """ROTATION in escort: a cap of radius escort_radius whose pole is the push point."""
    n = 10
    sim, protos = frozen_sim(n=n)
    chain = list(range(1, n))
    protos[0].role, protos[0].cluster = "CH", 0
    protos[0].branches = {1: len(chain)}
    parent = 0
    for depth, i in enumerate(chain, start=1):
        p = protos[i]
        p.role, p.cluster, p.parent, p.w_b = "DUAV", 0, parent, depth
        protos[parent].child = i
        parent = i
    m = np.array([250.0, 420.0, 250.0])  # nearest face +y: e = +y
    set_muav(sim, m)
    place(sim, 0, m - [0.0, 60.0, 0.0])
    ch = sim.nodes[0].mission
    ch.force(1.0)
    assert ch.phase == ESCORT and ch.escort_dir == pytest.approx([0.0, 1.0, 0.0])
    sent = []
    sim.nodes[0].send_data = lambda dst, kind, d: sent.append(d)
    ch.send_rotation(1.0)
    (d,) = sent
    mc, e = sim.cfg.mission, np.array([0.0, 1.0, 0.0])
    push = m - e * mc.escort_push * sim.cfg.muav.eps_m
    assert d["ch_pos"] == pytest.approx(push) and d["r_f"] == mc.escort_radius
    targets = np.array([member_target(d["ch_pos"], d["k"], d["v"], d["r_f"], d["frac"] * j)
                        for j in chain])
    centre = push + e * mc.escort_radius
    assert np.linalg.norm(targets - centre, axis=1) == pytest.approx(mc.escort_radius)
    dist = np.linalg.norm(targets - m, axis=1)
    polar = np.arccos(np.clip((targets - m) @ -e / dist, -1, 1))  # from the back
    order = np.argsort(polar)
    assert (np.diff(dist[order]) > 0).all()  # nearest behind, farthest ahead
    assert (dist[polar < math.pi / 3] < sim.cfg.muav.eps_m).all()  # the back pushes
    assert (dist[polar > math.pi / 2] > sim.cfg.muav.eps_m).all()  # the front does not
    assert (dist < sim.cfg.muav.avoid_range).all()  # ... but every member bars its way
    assert polar.max() < math.pi - math.pi / 8  # open on the exit side


def test_record_has_enclosure_fields():
    rec = run(load_config(seed=1, overrides=["sim.max_time=4000"]))
    for k in ("enclosure_gap_escort_start", "enclosed_fraction", "captured"):
        assert k in rec
    assert rec["success"] is True
    assert 0.0 <= rec["enclosed_fraction"] <= 1.0
    assert 0.0 <= rec["enclosure_gap_escort_start"] <= 360.0
    none = run(load_config(overrides=["sim.max_time=5", "swarm.n_duavs=3"], seed=0))
    assert math.isnan(none["enclosed_fraction"]) and none["captured"] is False


# --------------------------------------------------------------------------- the preset
#: Record fields that protocol fixes merged after 4253393 change (7600579: a parent re-sends
#: BM_D to a dropped child that still beacons as its child, with its ARQ_ACKs), and the totals.
PROTOCOL_FIX_FIELDS = {"bytes_ARQ_ACK", "bytes_BM_D", "sent_ARQ_ACK", "sent_BM_D",
                       "delivered_ARQ_ACK", "delivered_BM_D", "bytes_sent", "messages",
                       "messages_delivered", "events"}


def test_literal_preset_reproduces_the_record_before_revision2():
    """Seed 0 of the model before SPEC 13 (stored from commit 4253393), field by field.

    Every mission, clustering and physics field is identical; only the counters of
    the BM_D re-sends added by a later protocol fix differ, by less than 2 %.
    """
    old = json.loads((DATA / "pre_revision2_seed0.json").read_text())
    rec = run(load_config(seed=0, preset="literal"))
    for key, value in old.items():
        got = rec[key]
        if value is None:  # the stored JSON writes NaN as null
            assert isinstance(got, float) and math.isnan(got), key
        elif key in PROTOCOL_FIX_FIELDS:
            assert abs(got - value) <= 0.02 * value, key
        else:
            assert got == value, key
    assert rec["success"] and rec["mission_time"] == old["mission_time"] == 2079.0


def test_literal_preset_keys_and_layering(tmp_path):
    cfg = load_config(preset="literal")
    for key, value in PRESETS["literal"].items():
        assert cfg.get(key) == value
    f = tmp_path / "c.toml"
    f.write_text('[muav]\nbehaviour = "evader"\n')
    cfg = load_config(f, ["mission.standoff=5"], preset="literal")
    assert cfg.muav.behaviour == "evader"  # the file wins over the preset
    assert cfg.mission.standoff == 5.0  # and --set over both
    assert cfg.mission.clusterless_chase is True  # the rest of the preset stays
    with pytest.raises(UnknownNameError, match="literal"):
        load_config(preset="litteral")


def test_ablation_study_has_the_literal_preset_as_a_point():
    from duavnet import studies
    from duavnet.config import tomllib

    data = tomllib.loads((Path(studies.__file__).parent / "ablation.toml").read_text())
    sweep = next(s for s in data["sweeps"] if s["name"] == "model")
    literal = next(p for p in sweep["points"] if p["x"] == "literal")
    assert literal["set"] == PRESETS["literal"]
    rev2 = next(p for p in sweep["points"] if p["x"] == "revision 2")
    assert rev2["set"] == PRESETS["revision2"]
