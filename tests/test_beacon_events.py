"""A node's BEACON by delivery events (one shared Beacon) against its payload dict, bit for bit.

``Network.broadcast_beacon`` sends a BEACON that cannot be received ahead by
one delivery event carrying the :class:`~duavnet.messages.Beacon` its
receivers' tables keep (``_beacon_events``, ``_deliver_beacon``); the
reference is ``Network.broadcast`` of the payload dict (a Message, a closure,
``_deliver_many``). Random worlds: moves and deaths while BEACONs are in
flight, receivers without a table, a fault schedule set after the send.
"""

from __future__ import annotations

import numpy as np
import simpy
from hypothesis import given, settings
from hypothesis import strategies as st

from duavnet.channels import make_channel
from duavnet.config import ChannelConfig
from duavnet.kinematics import Kinematics
from duavnet.messages import Beacon, beacon_data
from duavnet.neighbors import NeighborTable
from duavnet.network import Blocker, Network


class _CutOdd(Blocker):
    def blocked(self, src, dst, t, src_pos, dst_pos):  # noqa: ANN001, ANN201
        return "cut" if (src + dst) % 2 else None


def _world(pos, tables_of, latency):  # noqa: ANN001, ANN202
    m = len(pos)
    kin = Kinematics(np.array(pos, dtype=float), np.full(m, 1e-6), np.full(m, 1.0),
                     np.zeros(m), np.full(m, 0.005), 0.0, 0.0, 100.0,
                     np.random.default_rng(0))
    env = simpy.Environment()
    net = Network(env, kin, make_channel(ChannelConfig(range=100.0, latency=latency),
                                         np.random.default_rng(1)), m)
    got: list = []
    tables = []
    for i in range(m):
        tab = NeighborTable(50.0) if tables_of[i] else None
        tables.append(tab)

        def handler(msg, i=i):  # noqa: ANN001, ANN202
            got.append((env.now, i, msg.kind, msg.src, msg.dst, msg.data, msg.sent_at, msg.size))
        net.attach(i, handler, table=tab)
    return env, kin, net, got, tables


def _plain(x):  # noqa: ANN001, ANN202
    """``x`` with every array as a list (to compare with ``==``)."""
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, Beacon):
        return ("Beacon", *(_plain(getattr(x, f)) for f in Beacon.__slots__))
    if isinstance(x, dict):
        return {k: _plain(v) for k, v in x.items()}
    if isinstance(x, tuple | list):
        return type(x)(_plain(v) for v in x) if type(x) in (tuple, list) else \
            type(x)(*(_plain(v) for v in x))
    return x


FIELDS = st.tuples(st.integers(0, 5), st.sampled_from(["UAV", "DUAV", "CH"]),
                   st.integers(-1, 7), st.integers(0, 4), st.booleans(), st.booleans())
# an action: send a BEACON of a sender with fields; move a UAV; kill one; set a fault schedule
ACTIONS = st.lists(st.one_of(
    st.tuples(st.just("send"), st.integers(0, 6), FIELDS),
    st.tuples(st.just("move"), st.integers(0, 6), st.floats(-60.0, 60.0)),
    st.tuples(st.just("kill"), st.integers(0, 6)),
    st.tuples(st.just("block"),),
), min_size=1, max_size=25)


@settings(max_examples=120, deadline=None)
@given(pos=st.lists(st.tuples(*[st.floats(0.0, 150.0)] * 3), min_size=7, max_size=7),
       tables_of=st.lists(st.booleans(), min_size=7, max_size=7),
       actions=ACTIONS, gaps=st.lists(st.sampled_from([0.0, 0.1, 0.25, 0.6]), min_size=25,
                                      max_size=25))
def test_beacon_events_equal_the_payload_dicts_delivery(pos, tables_of, actions, gaps):
    sides = []
    for direct in (True, False):
        env, kin, net, got, tables = _world(pos, tables_of, 0.3)
        net.unicast(0, 1, "CM", {})  # the latency model is asked once: its delay is known
        for act, gap in zip(actions, gaps, strict=False):
            if act[0] == "send":
                src, (w_k, role, cluster, w_b, accept, relay) = act[1], act[2]
                p = kin.position_row(src)
                sight = ("sighting", src) if relay else None
                if direct:
                    net.broadcast_beacon(src, p, w_k, role, cluster, w_b, accept, sight, relay)
                else:
                    net.broadcast(src, "BEACON", beacon_data(w_k, role, cluster, w_b, accept, p,
                                                             sight, relay))
            elif act[0] == "move":
                kin.pos[act[1], 0] += act[2]
                kin.moved()
            elif act[0] == "kill":
                kin.set_alive(act[1], False)
            else:
                net.blocker = _CutOdd()
            env.run(until=env.now + gap + 1e-3)
        env.run(until=env.now + 5.0)
        views = [None if t is None else list(t.current(env.now).items()) for t in tables]
        c = net.counters
        sides.append((_plain(got), _plain(views), dict(c.sent), dict(c.bytes_sent),
                      dict(c.delivered), dict(c.dropped)))
    assert sides[0][0] == sides[1][0]
    assert sides[0][1:] == sides[1][1:]


#: coordinates, with some a range (100 u) or an ulp off it apart
COORD = st.one_of(st.floats(0.0, 150.0), st.sampled_from(
    [0.0, 100.0, 100.00000000000001, 99.99999999999999, 57.735026918962575, 0.1]))


@settings(max_examples=100, deadline=None)
@given(pos=st.lists(st.tuples(*[COORD] * 3), min_size=8, max_size=8), far=st.floats(1.0, 1e4),
       model=st.sampled_from(["unit_disk", "log_distance"]))
def test_a_large_swarms_range_check_in_floats_equals_the_arrays(pos, far, model):
    """``_in_range`` of a large swarm under a threshold: the floats of ``distances_from``."""
    from duavnet.kinematics import DENSE_LIMIT

    extra = [(1e3 + far * k, 0.0, 0.0) for k in range(DENSE_LIMIT)]  # a large swarm
    m = len(pos) + len(extra)
    kin = Kinematics(np.array(pos + extra, dtype=float), np.full(m, 1e-6), np.full(m, 1.0),
                     np.zeros(m), np.full(m, 0.005), 0.0, 0.0, 100.0, np.random.default_rng(0))
    cfg = ChannelConfig(range=100.0, range_model=model, shadowing_db=0.0)
    net = Network(simpy.Environment(), kin, make_channel(cfg, np.random.default_rng(1)), m)
    assert net.channel.range.threshold is not None
    for src in range(len(pos)):
        ids = [j for j in range(m) if j != src]
        want = net.channel.range.received(kin.distances_from(src, ids)).tolist()
        assert net._in_range(src, None, ids, None) == want
