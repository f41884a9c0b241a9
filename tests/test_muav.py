"""mUAV behaviours (SPEC 11): drifter, evader, goal_seeker and the border rule."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from duavnet.config import load_config
from duavnet.errors import ConfigError
from duavnet.kinematics import Kinematics
from duavnet.muav import BEHAVIOURS, border_rule

ZONE = np.array([500.0, 500.0, 500.0])


def _kin(duavs, muav, wobble=0.0):
    pos = np.vstack([np.asarray(duavs, float).reshape(-1, 3), np.asarray(muav, float)[None]])
    m = len(pos)
    return Kinematics(pos, eps=np.r_[np.full(m - 1, 40.0), 60.0], vmax=np.r_[np.full(m - 1, 0.8),
                      0.75], wobble_radius=np.r_[np.zeros(m - 1), wobble],
                      wobble_frequency=np.full(m, 0.005), body_radius=10.0, separation_c=0.0,
                      horizon=5000.0, rng=np.random.default_rng(1))


def _behaviour(name, *overrides):
    cfg = load_config(overrides=[f"muav.behaviour={name}", *overrides])
    return cfg, BEHAVIOURS.get(name)(cfg, np.random.default_rng(0))


def test_drifter_has_no_own_force():
    _, beh = _behaviour("drifter")
    kin = _kin([[250.0, 200.0, 250.0]], [250.0, 250.0, 250.0])
    assert not beh.force(0.0, kin, 1).any()


def test_evader_flees_at_top_speed_from_sensed_duav_only():
    cfg, beh = _behaviour("evader")
    kin = _kin([[250.0, 150.0, 250.0]], [250.0, 250.0, 250.0])  # 100 u behind (-y), sensed
    f = beh.force(0.0, kin, 1)
    assert f == pytest.approx([0.0, cfg.muav.speed, 0.0])
    kin = _kin([[250.0, 50.0, 250.0]], [250.0, 250.0, 250.0])  # 200 u > sense_range 150
    assert not beh.force(0.0, kin, 1).any()


def test_evader_weights_near_duavs_more():
    _, beh = _behaviour("evader")
    # one dUAV 30 u to -x, one 120 u to -y: flight mostly along +x
    kin = _kin([[220.0, 250.0, 250.0], [250.0, 130.0, 250.0]], [250.0, 250.0, 250.0])
    f = beh.force(0.0, kin, 2)
    w_x = (1 - 30 / 150) / 30 * 30
    w_y = (1 - 120 / 150) / 120 * 120
    expected = np.array([w_x, w_y, 0.0]) / np.hypot(w_x, w_y) * 0.75
    assert f == pytest.approx(expected)


def test_goal_seeker_pulls_to_goal_without_duavs():
    cfg, beh = _behaviour("goal_seeker", "muav.goal=[300, 250, 250]", "muav.goal_weight=0.5")
    kin = _kin([[0.0, 0.0, 0.0]], [250.0, 250.0, 250.0])
    assert beh.force(0.0, kin, 1) == pytest.approx([0.5 * 0.75, 0.0, 0.0])
    kin = _kin([[0.0, 0.0, 0.0]], [299.8, 250.0, 250.0])  # closer than a step: move-to slows
    assert beh.force(0.0, kin, 1) == pytest.approx([0.5 * 0.2, 0.0, 0.0], abs=1e-9)


@pytest.mark.parametrize("key", ["muav.goal", "muav.start"])
@pytest.mark.parametrize("point", ["[600, 10, 10]", "[10, -1, 10]", "[10, 10, 500.5]"])
def test_points_outside_zone_are_config_errors_at_load(key, point):
    # at the public edge, before any run: a config that loads is one that can run
    with pytest.raises(ConfigError) as e:
        load_config(overrides=[f"{key}={point}"])
    assert e.value.key == key
    assert "outside" in str(e.value)


@pytest.mark.parametrize("key", ["muav.goal", "muav.start"])
def test_points_on_the_zone_border_are_accepted(key):
    cfg = load_config(overrides=[f"{key}=[0, 500, 250]"])
    assert cfg.get(key) == (0.0, 500.0, 250.0)


@pytest.mark.parametrize("axis", [0, 1, 2])
@pytest.mark.parametrize("high", [False, True])
def test_border_rule_removes_outward_component_only(axis, high):
    pos = np.full(3, 250.0)
    pos[axis] = 470.0 if high else 30.0  # within eps_m = 60 of the face
    out = np.zeros(3)
    out[axis] = 1.0 if high else -1.0
    f = out * 0.5 + np.array([0.1, 0.2, 0.3])
    g = border_rule(f, pos, pos, ZONE, 60.0)
    assert g[axis] == 0.0
    other = [a for a in range(3) if a != axis]
    assert g[other] == pytest.approx(f[other])
    # inward motion near the same face is kept
    assert border_rule(-out, pos, pos, ZONE, 60.0) == pytest.approx(-out)


def test_border_rule_checks_the_anchor_too():
    pos = np.array([250.0, 250.0, 250.0])  # wind carried the position inward ...
    anchor = np.array([250.0, 480.0, 250.0])  # ... but the anchor is at the +y face
    g = border_rule(np.array([0.0, 0.7, 0.0]), pos, anchor, ZONE, 60.0)
    assert not g.any()


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-20, 520), min_size=3, max_size=3),
       st.lists(st.floats(-20, 20), min_size=3, max_size=3),
       st.lists(st.floats(-1, 1), min_size=3, max_size=3))
def test_border_rule_property(pos, wobble, f):
    pos, f = np.array(pos), np.array(f)
    anchor = pos - np.array(wobble)
    g = border_rule(f, pos, anchor, ZONE, 60.0)
    assert np.linalg.norm(g) <= np.linalg.norm(f) + 1e-12
    for a in range(3):
        assert g[a] == f[a] or g[a] == 0.0
        if min(pos[a], anchor[a]) < 60.0:
            assert g[a] >= 0.0
        if max(pos[a], anchor[a]) > 440.0:
            assert g[a] <= 0.0


@pytest.mark.parametrize("name", ["evader", "goal_seeker"])
def test_hunted_muav_never_leaves_by_its_own_force(name):
    """A dUAV keeps 100 u behind the mUAV (sensed, but outside both collision
    thresholds, so no separation): the mUAV flees to the +y face and stops there."""
    cfg, beh = _behaviour(name, "muav.goal_weight=0.2")
    kin = _kin([[250.0, 150.0, 250.0]], [250.0, 250.0, 250.0])
    ys = []
    for step in range(1, 2001):
        kin.pos[0] = kin.pos[1] - [0.0, 100.0, 0.0]
        kin.anchor[0] = kin.pos[0]
        kin.moved()
        desired = np.zeros((2, 3))
        desired[1] = beh.force(float(step), kin, 1)
        kin.step(float(step), 1.0, desired)
        ys.append(kin.pos[1, 1])
    assert (kin.pos[1] >= 0).all() and (kin.pos[1] <= ZONE).all()
    assert max(ys) <= 500.0 - 60.0 + 0.75 + 1e-9  # stopped at the margin
    if name == "evader":
        assert max(ys) > 430.0  # it really fled up to the margin
