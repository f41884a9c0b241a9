"""Fast paths of the message path against their plain references, bit for bit.

- ``Network._deliver`` decides a sure reception without ``_cause``
  (the plain reference, :func:`_deliver_plain` below, always asks it);
- a node's beacon loop schedules its wake-ups with
  ``CountingEnvironment.call_in_second_lane`` (the entry ``call_later`` makes);
- the CH sends its ROTATION payload as a dict (``Node.send_data``).
"""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from run_helpers import differing_keys

from duavnet.config import build_config
from duavnet.network import Network
from duavnet.node import Node
from duavnet.simulation import CountingEnvironment, Simulation


def _deliver_plain(self, msg, dst=-1, lost=False):
    """``Network._deliver`` without its fast path: every unicast asks ``_cause``."""
    if dst < 0:
        dst = msg.dst
    cause = self._cause(msg, dst, lost)
    if cause is not None:
        self.counters.dropped[(msg.kind, cause)] += 1
        return
    self.counters.delivered[msg.kind] += 1
    handler = self.handlers[dst]
    if handler is not None:
        handler(msg)


def _run(seed: int, extra: list | None = None):
    sim = Simulation(build_config({}, [("sim.seed", seed), ("sim.max_time", 120.0)]
                                  + (extra or [])), keep_events=True)
    rec = sim.run()
    return sim, rec


@pytest.mark.parametrize("extra", [[], [("channel.range_model", "log_distance")],
                                   [("channel.loss", "bernoulli"), ("channel.loss_p", 0.2)]])
def test_deliver_equals_the_plain_delivery(monkeypatch, extra):
    fast, rec_fast = _run(3, extra)
    monkeypatch.setattr(Network, "_deliver", _deliver_plain)
    plain, rec_plain = _run(3, extra)
    assert differing_keys(rec_fast, rec_plain) == ["wall_time_s"]
    assert fast.events == plain.events
    cf, cp = fast.network.counters, plain.network.counters
    assert (cf.delivered, cf.dropped) == (cp.delivered, cp.dropped)
    assert sum(cf.delivered.values()) > 0


def test_deliver_takes_the_fast_path_and_can_tell_it_apart(monkeypatch):
    """The fast path runs in a default mission (else this file would test nothing)."""
    calls = {"cause": 0, "deliver": 0}
    cause = Network._cause

    def counted(self, msg, dst, lost):
        calls["cause"] += 1
        return cause(self, msg, dst, lost)

    deliver = Network._deliver

    def counted_deliver(self, msg, dst=-1, lost=False):
        calls["deliver"] += 1
        return deliver(self, msg, dst, lost)

    monkeypatch.setattr(Network, "_cause", counted)
    monkeypatch.setattr(Network, "_deliver", counted_deliver)
    _run(1)
    assert calls["deliver"] > 100 and calls["cause"] < calls["deliver"] // 2


@settings(max_examples=60, deadline=None)
@given(st.floats(0.0, 10.0), st.sampled_from([0.5, 1.0, 0.1]))
def test_call_in_second_lane_is_call_later(now, delay):
    entries = []
    for fast in (False, True):
        env = CountingEnvironment()
        env.use_second_lane(delay)
        env._now = now

        def fn(_arg):
            return None

        if fast:
            env.call_in_second_lane(fn, "a")
        else:
            env.call_later(delay, fn, "a")
        (entry,) = env._lane2
        entries.append(entry)
    assert entries[0][:2] == entries[1][:2] and entries[0][3:] != () and math.isfinite(
        entries[0][0])
    assert entries[0][4] == entries[1][4] == "a"


def test_the_lanes_never_share_a_delay():
    env = CountingEnvironment()
    env.use_second_lane(1.0)
    env.use_lane(1.0)  # the second lane's delay: ignored, its callbacks go to that lane
    assert math.isnan(env.lane_delay) and env.second_lane_delay == 1.0
    env.call_later(1.0, lambda _a: None, None)
    assert len(env._lane2) == 1 and not env._lane


def test_beacon_loop_uses_the_second_lane_and_keeps_the_run(monkeypatch):
    sim, rec = _run(2)
    assert all(node._beacon_in_lane for node in sim.nodes)
    start = Node._beacon_start

    def plain_start(self, event):  # every wake-up through call_later
        start(self, event)
        self._beacon_in_lane = False

    monkeypatch.setattr(Node, "_beacon_start", plain_start)
    sim2, rec2 = _run(2)
    assert not any(node._beacon_in_lane for node in sim2.nodes)
    assert differing_keys(rec, rec2) == ["wall_time_s"]
    assert sim.events == sim2.events


def test_send_data_is_send():
    sims = []
    for data in (False, True):
        sim = Simulation(build_config({}, [("sim.seed", 0), ("sim.max_time", 2.0)]))
        node = sim.nodes[0]
        sent = []
        sim.network.unicast = lambda src, dst, kind, d, sent=sent: sent.append((src, dst, kind, d))
        if data:
            node.send_data(3, "ROTATION", {"frac": 0.5, "k": (1.0, 0.0, 0.0)})
        else:
            node.send(3, "ROTATION", frac=0.5, k=(1.0, 0.0, 0.0))
        node.alive = False
        node.send_data(3, "ROTATION", {}) if data else node.send(3, "ROTATION")
        sims.append(sent)
    assert sims[0] == sims[1] and len(sims[0]) == 1
