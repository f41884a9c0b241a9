"""The trap (revision 3, the defaults): dUAVs steer clear of the intruder (``swarm.avoidance``) and
the intruder keeps the wind's reach from the border (``muav.border_margin``)."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import intruder_kin
from conftest import resister as _resister
from hypothesis import given, settings
from hypothesis import strategies as st

from duavnet.config import load_config
from duavnet.errors import ConfigError
from duavnet.simulation import Simulation

CENTRE = np.array([250.0, 250.0, 250.0])


def _kin(duavs, muav, duav_speed=0.8):
    """:func:`conftest.intruder_kin` with moving dUAVs (top speed 0.8)."""
    return intruder_kin(duavs, muav, duav_speed)


# --------------------------------------------------------------------------- dUAV steering
@settings(max_examples=60, deadline=None)
@given(d=st.floats(5.0, 39.0), extra=st.floats(0.01, 5.0), side=st.floats(-0.5, 0.5))
def test_a_steering_duav_never_heads_toward_a_near_intruder(d, extra, side):
    duav = CENTRE - [d, 0.0, 0.0]  # the intruder is at +x, d < eps_d = 40
    sep = 40.0 - d  # the separation pushes the dUAV back along -x by this much
    desired = np.zeros((2, 3))
    desired[0] = [sep + extra, side, 0.0]  # it wants in harder than separation pushes out
    free = _kin([duav], CENTRE)
    free.step(1.0, 1.0, desired.copy())
    assert free.velocity[0][0] > 0.0  # separation alone lets it close in
    kin = _kin([duav], CENTRE)
    kin.steer_from = (1, [1])
    kin.step(1.0, 1.0, desired.copy())
    assert abs(kin.velocity[0][0]) <= 1e-12  # no component toward the intruder
    assert kin.velocity[0][1] == side  # the sideways part is kept: it still flies round
    assert np.array_equal(kin.velocity[1], free.velocity[1])  # the intruder is untouched


def test_steering_changes_nothing_outside_the_threshold_or_moving_away():
    for duav, v in (([190.0, 250.0, 250.0], [0.5, 0.1, 0.0]),   # 60 u: outside eps_d
                    ([230.0, 250.0, 250.0], [-0.5, 0.1, 0.0])):  # 20 u, but moving away
        a, b = _kin([duav], CENTRE), _kin([duav], CENTRE)
        b.steer_from = (1, [1])
        desired = np.zeros((2, 3))
        desired[0] = v
        a.step(1.0, 1.0, desired.copy())
        b.step(1.0, 1.0, desired.copy())
        assert np.array_equal(a.velocity, b.velocity)


def test_avoidance_key_wires_the_kinematics_and_is_checked():
    sim = Simulation(load_config(overrides=["swarm.avoidance=steer", "sim.max_time=1"]))
    assert sim.kin.steer_from == (20, [20])
    sep = load_config(overrides=["swarm.avoidance=separation", "sim.max_time=1"])
    assert Simulation(sep).kin.steer_from is None
    assert Simulation(load_config(overrides=["sim.max_time=1"])).kin.steer_from == (20, [20])
    with pytest.raises(ConfigError, match="swarm.avoidance"):
        load_config(overrides=["swarm.avoidance=stear"])
    with pytest.raises(ConfigError, match="muav.border_margin"):
        load_config(overrides=["muav.border_margin=gust"])


# --------------------------------------------------------------------------- border margin
def test_wind_margin_stops_outward_motion_at_the_winds_reach():
    x = np.array([250.0, 380.0, 250.0])  # 120 u from the +y face: beyond eps_m, within 150
    f = np.array([0.0, 0.75, 0.0])
    thr = _resister("muav.border_margin=threshold")[1]
    wind = _resister("muav.border_margin=wind")[1]
    from duavnet.muav import border_rule

    assert wind.border == 150.0 and thr.border == 60.0
    assert border_rule(f, x, x, thr.zone, thr.border)[1] == 0.75
    assert border_rule(f, x, x, wind.zone, wind.border)[1] == 0.0


def _behind(x, r, axis=1):
    """Five dUAVs r away behind x along -axis: one on the axis, four beside and back 20 u.

    Seen from x they leave open a cone of about 22 degrees around +axis.
    """
    e = np.eye(3)
    others = [a for a in range(3) if a != axis]
    return np.array([x - r * e[axis]] + [x + s * r * e[a] - 20.0 * e[axis]
                                          for a in others for s in (1.0, -1.0)])


def test_a_formation_behind_and_the_border_ahead_box_it_in_only_with_the_wind_margin():
    x = np.array([250.0, 380.0, 250.0])  # 120 u from the +y face
    duavs = _behind(x, 50.0)
    duavs[0] = x - [0.0, 30.0, 0.0]  # the one behind presses to 30 u
    kin = _kin(duavs, x)
    me = len(duavs)
    wind = _resister("muav.border_margin=wind")[1]
    f = wind.force(0.0, kin, me)
    # boxed: it yields as the separation says, toward the face it refuses to fly to
    rel = x - duavs
    d = np.linalg.norm(rel, axis=1)
    expect = sum(r / k * (60.0 - k) for r, k in zip(rel, d, strict=True) if k < 60.0)
    assert f == pytest.approx(expect) and f[1] > 30.0
    # with the threshold margin the +y half is open: its own flight, at most its speed
    thr = _resister("muav.border_margin=threshold")[1]
    g = thr.force(0.0, kin, me)
    assert np.linalg.norm(g) <= 0.75 + 1e-9 and g[1] > 0.0


def test_defaults_are_revision_3_and_the_presets_restore_revision_2():
    cfg = load_config()
    assert cfg.swarm.avoidance == "steer" and cfg.muav.border_margin == "wind"
    for name in ("revision2", "literal"):
        old = load_config(preset=name)
        assert old.swarm.avoidance == "separation" and old.muav.border_margin == "threshold"


def test_one_pursuer_and_the_border_do_not_box_it_in_it_slides_along_the_face():
    """A pursuer 30 u behind and a face 100 u ahead leave the directions along the face."""
    cfg, wind = _resister("muav.border_margin=wind")
    x = np.array([250.0, 400.0, 250.0])
    pursuer = x - [0.0, 30.0, 0.0]
    kin = _kin([pursuer], x)
    f = wind.force(0.0, kin, 1)
    # its own flight (not a yield of 60 - 30 = 30 u/tick), minus the little outward part
    speed = np.linalg.norm(f)
    assert cfg.muav.speed * np.cos(np.radians(5.0)) <= speed <= cfg.muav.speed + 1e-12
    assert f[1] == 0.0  # the border rule removed the outward part: it slides along the face
    assert wind.escape(x, kin.pos[:1], x)[1] is False
