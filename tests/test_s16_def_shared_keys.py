"""The hot objects of a run keep CPython's shared instance keys (at most 29 dict attributes).

CPython 3.11 shares one keys table among the instances of a class up to 30
keys (``SHARED_KEYS_MAX_SIZE``); past that, or when ``__dict__`` is asked for,
an instance's attributes move into a dict of its own, and every attribute
read of it takes the slower path. Measured on the default mission, seed 1:
Kinematics with 37 dict attributes cost 15M instructions (0.6 %) more than
with its most read ones in slots; a 30th attribute of Network cost 22M.
"""

from __future__ import annotations

from duavnet.config import build_config
from duavnet.kinematics import Kinematics
from duavnet.simulation import Simulation

#: Dict attributes an instance may have and still share its class's keys.
SHARED_LIMIT = 29


def test_kinematics_and_network_share_their_keys() -> None:
    """After a run (every lazily made attribute made), the dicts stay under the limit."""
    sim = Simulation(build_config({}, [("sim.seed", 1), ("sim.max_time", 40.0)]))
    sim.run()
    for obj in (sim.kin, sim.network, sim.nodes[0], sim.nodes[0].mission, sim.nodes[0].protocol):
        assert len(vars(obj)) <= SHARED_LIMIT, type(obj).__name__


def test_balanced_attributes_made_in_init_and_shared() -> None:
    """Balanced's dict stays under the limit and gains no key in a run (slots hold the rest)."""
    from duavnet.protocols.balanced import Balanced

    sim = Simulation(build_config({}, [("sim.seed", 1), ("sim.max_time", 200.0)]))
    protos = [node.protocol for node in sim.nodes]
    assert all(type(p) is Balanced for p in protos)
    before = set(vars(protos[0]))
    sim.run()
    for p in protos:
        assert set(vars(p)) <= before
        assert len(vars(p)) <= SHARED_LIMIT
    for name in Balanced.__slots__:
        assert name not in before


def test_kinematics_slots_hold_the_hot_attributes() -> None:
    """The slotted attributes are not in the instance dict, the others are."""
    sim = Simulation(build_config({}, [("sim.seed", 1), ("sim.max_time", 3.0)]))
    sim.run()
    kin = sim.kin
    d = vars(kin)
    for name in Kinematics.__slots__:
        if name != "__dict__":
            assert name not in d
            getattr(kin, name)  # set in __init__
    assert "anchor" in d and "eps" in d


def test_plain_fields_check_leaves_the_protocol_keys_shared() -> None:
    """Node._plain_fields asks no ``__dict__`` (which would give the protocol a dict of its own)."""
    from duavnet.node import _instance_attribute

    class P:
        def beacon_fields(self) -> dict:
            return {}

    plain, own = P(), P()
    own.beacon_fields = lambda: {"x": 1}  # type: ignore[method-assign]
    assert not _instance_attribute(plain, "beacon_fields")
    assert _instance_attribute(own, "beacon_fields")
    assert not _instance_attribute(plain, "missing")
    plain.extra = 1  # type: ignore[attr-defined]
    assert _instance_attribute(plain, "extra")


def test_node_and_network_make_their_attributes_in_init() -> None:
    """No attribute of a node, its mission and protocol, or the network is first set in a run.

    A key added to the shared keys after the instances were made (a node's
    beacon interval, set at its first wake-up) gave them dicts of their own:
    23M instructions on the default mission.
    """
    sim = Simulation(build_config({}, [("sim.seed", 1), ("sim.max_time", 30.0)]))
    objs = (sim.network, sim.nodes[0], sim.nodes[0].mission, sim.nodes[0].protocol)
    before = [set(vars(o)) for o in objs]
    sim.run()
    after = [set(vars(o)) for o in objs]
    assert after == before
