"""Conformance of every registered plugin (protocols, missions, mUAV behaviours).

Parametrised over the registries, so a newly registered plugin is checked
automatically, in the manner of Gymnasium's env checker: it runs, it keeps its
public state well-formed, and it is deterministic for a fixed seed.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import run_record
from hypothesis import given, settings
from hypothesis import strategies as st

from duavnet.config import load_config
from duavnet.errors import UnknownNameError
from duavnet.muav import BEHAVIOURS
from duavnet.protocols import MISSIONS, PROTOCOLS
from duavnet.record import jsonable

SHORT = ["sim.max_time=120", "swarm.n_duavs=12"]


def _run(overrides, seed=5):
    sim, rec = run_record(SHORT + overrides, seed)
    return sim, jsonable(rec)


@pytest.mark.parametrize("name", PROTOCOLS.names())
def test_protocol_conformance(name):
    sim, rec = _run([f"protocol.name={name}"])
    n = sim.n
    for node in sim.nodes:
        p = node.protocol
        assert p.role in ("UAV", "DUAV", "CH")
        assert p.parent is None or 0 <= p.parent < n
        assert p.child is None or 0 <= p.child < n
        assert isinstance(p.w_k, (int, np.integer))
        assert 0 <= p.w_k <= sim.cfg.khopca_max
        if p.role == "CH":
            assert p.parent is None and p.cluster == node.id
        if p.role == "UAV":
            assert p.parent is None
        if p.role == "DUAV":
            assert p.parent is not None
        fields = p.beacon_fields()
        assert set(fields) >= {"w_k", "role", "cluster", "w_b", "accept"}
    assert rec["messages"] > 0
    _, again = _run([f"protocol.name={name}"])
    assert rec == again


@pytest.mark.parametrize("name", MISSIONS.names())
def test_mission_conformance(name):
    sim, rec = _run([f"mission.name={name}"])
    cls = MISSIONS.get(name)
    live = [node.mission for node in sim.nodes if node.alive]
    assert live and all(type(m) is cls for m in live)
    # forces of every live dUAV: finite, one row per UAV, the mUAV row left to its behaviour
    desired = np.zeros((sim.n + 1, 3))
    cls.forces(live, sim.env.now, desired)
    assert np.isfinite(desired).all()
    assert not desired[sim.n].any()
    assert rec["messages"] > 0
    _, again = _run([f"mission.name={name}"])
    assert rec == again


def test_mission_name_chooses_the_behaviour():
    from duavnet.protocols.mission import PaperMission

    class Still(PaperMission):
        """The paper's mission with no own force: the swarm moves by separation only."""

        @classmethod
        def forces(cls, missions, now, out):
            pass

    MISSIONS.add("still", Still)  # a test's own plugin, through the registry's public hooks
    try:
        sim, rec = _run(["mission.name=still"])
    finally:
        MISSIONS.remove("still")
    assert all(type(node.mission) is Still for node in sim.nodes)
    _, paper = _run([])
    assert rec["messages"] > 0 and rec != paper


def test_unknown_mission_suggests():
    with pytest.raises(UnknownNameError) as e:
        load_config(overrides=["mission.name=papr"])
    assert "paper" in str(e.value)
    assert e.value.key == "mission.name"


def test_unknown_protocol_suggests():
    with pytest.raises(UnknownNameError) as e:
        load_config(overrides=["protocol.name=balancd"])
    assert "balanced" in str(e.value)


@pytest.mark.parametrize("name", BEHAVIOURS.names())
def test_muav_behaviour_conformance(name):
    sim, rec = _run([f"muav.behaviour={name}"])
    cfg = sim.cfg
    beh = BEHAVIOURS.get(name)(cfg, np.random.default_rng(0))
    kin = sim.kin
    f = beh.force(sim.env.now, kin, sim.n)
    assert f.shape == (3,) and np.isfinite(f).all()
    assert np.linalg.norm(f) <= cfg.muav.speed * (1 + cfg.muav.goal_weight) + 1e-9
    # never pushes itself out through the border: put it at a face, dUAVs inside
    kin.pos[sim.n] = [1.0, 250.0, 250.0]
    kin.pos[: sim.n] = [[1.0 + 30.0, 250.0, 250.0]] * sim.n
    kin.moved()
    f = beh.force(0.0, kin, sim.n)
    assert f[0] >= 0.0
    _, again = _run([f"muav.behaviour={name}"])
    assert rec == again


def test_unknown_behaviour_suggests():
    with pytest.raises(UnknownNameError) as e:
        load_config(overrides=["muav.behaviour=driftr"])
    assert "drifter" in str(e.value)


_REGISTRIES = {"protocol.name": PROTOCOLS, "mission.name": MISSIONS,
               "muav.behaviour": BEHAVIOURS}


@pytest.mark.parametrize("key", sorted(_REGISTRIES))
@given(data=st.data())
@settings(max_examples=30, deadline=None)
def test_a_registered_name_in_another_case_is_suggested(key, data):
    # e.g. protocol.name=KHOPCA: not accepted (names are exact) but suggested
    name = data.draw(st.sampled_from(_REGISTRIES[key].names()))
    flips = data.draw(st.lists(st.booleans(), min_size=len(name), max_size=len(name)))
    spelt = "".join(c.upper() if f else c for c, f in zip(name, flips, strict=True))
    if spelt == name:
        spelt = name.upper() if name.upper() != name else name + "x"
    with pytest.raises(UnknownNameError) as e:
        load_config(overrides=[f"{key}={spelt}"])
    assert e.value.key == key
    assert f"did you mean {name!r}?" in str(e.value)
