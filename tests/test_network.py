"""Network: timed delivery, range at delivery, counters, Bernoulli loss statistics."""

from __future__ import annotations

import numpy as np
import simpy

from duavnet.channels import make_channel
from duavnet.config import ChannelConfig
from duavnet.kinematics import Kinematics
from duavnet.network import Network


def world(pos, **channel):
    pos = np.asarray(pos, dtype=float)
    m = len(pos)
    kin = Kinematics(pos, np.full(m, 1e-6), np.full(m, 1.0), np.zeros(m), np.full(m, 0.005),
                     0.0, 0.0, 100.0, np.random.default_rng(0))
    env = simpy.Environment()
    cfg = ChannelConfig(**channel)
    net = Network(env, kin, make_channel(cfg, np.random.default_rng(1)), m)
    got: list[tuple[float, int, str]] = []
    for i in range(m):
        net.attach(i, lambda msg, i=i: got.append((env.now, i, msg.kind)))
    return env, kin, net, got


def test_unicast_delivered_at_send_time_plus_latency():
    env, _, net, got = world([[0, 0, 0], [50, 0, 0]], latency=0.3)
    env.run(until=1.0)
    net.unicast(0, 1, "CM", {})
    env.run(until=5.0)
    assert got == [(1.3, 1, "CM")]
    assert net.counters.sent["CM"] == 1
    assert net.counters.delivered["CM"] == 1


def test_nothing_delivered_beyond_range():
    env, _, net, got = world([[0, 0, 0], [99, 0, 0], [101, 0, 0], [0, 150, 0]], range=100.0)
    net.broadcast(0, "BEACON", {})
    net.unicast(0, 2, "CM", {})
    env.run(until=1.0)
    assert {g[1] for g in got} == {1}
    assert net.counters.dropped[("CM", "out_of_range")] == 1


def test_range_checked_at_delivery_time():
    env, kin, net, got = world([[0, 0, 0], [90, 0, 0]], range=100.0, latency=0.5)
    net.unicast(0, 1, "CM", {})
    kin.pos[1] = [150.0, 0, 0]  # moves away while the message is in flight
    env.run(until=1.0)
    assert got == []
    assert net.counters.dropped[("CM", "out_of_range")] == 1


def test_dead_receiver_counted():
    env, kin, net, got = world([[0, 0, 0], [10, 0, 0]])
    net.unicast(0, 1, "CM", {})
    kin.set_alive(1, False)
    env.run(until=1.0)
    assert got == []
    assert net.counters.dropped[("CM", "dead")] == 1


def test_dead_sender_sends_nothing():
    env, kin, net, got = world([[0, 0, 0], [10, 0, 0]])
    kin.set_alive(0, False)
    net.broadcast(0, "BEACON", {})
    env.run(until=1.0)
    assert got == [] and net.counters.sent["BEACON"] == 0


def test_bernoulli_delivered_fraction_binomial():
    p, n = 0.3, 20_000
    env, _, net, got = world([[0, 0, 0], [10, 0, 0]], loss="bernoulli", loss_p=p)
    for _ in range(n):
        net.unicast(0, 1, "CM", {})
    env.run(until=1.0)
    frac = len(got) / n
    sigma = np.sqrt(p * (1 - p) / n)
    assert abs(frac - (1 - p)) < 4 * sigma
    assert net.counters.dropped[("CM", "lost")] == n - len(got)
