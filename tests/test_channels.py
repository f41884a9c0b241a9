"""Channel models: registry conformance, statistics against closed forms, network timing."""

from __future__ import annotations

import math

import numpy as np
import pytest
import simpy
from conftest import make_kin

from duavnet.channels import LATENCY_MODELS, LOSS_MODELS, RANGE_MODELS, make_channel
from duavnet.channels.base import Channel
from duavnet.channels.latency import DistanceLatency, FixedLatency
from duavnet.channels.loss import BernoulliLoss, GilbertElliottLoss, NoLoss
from duavnet.channels.range import LogDistance, UnitDisk
from duavnet.config import ChannelConfig, build_config
from duavnet.errors import UnknownNameError
from duavnet.kinematics import Kinematics
from duavnet.network import Network

# --------------------------------------------------------------------------- helpers

#: Parameter sets every model must handle (defaults, and non-degenerate settings).
VARIANTS = [
    ChannelConfig(),
    ChannelConfig(loss_p=0.3, ge_p_good_to_bad=0.2, ge_p_bad_to_good=0.3, ge_loss_good=0.1,
                  ge_loss_bad=0.9, jitter="normal", jitter_scale=0.2, propagation_speed=50.0,
                  shadowing_db=6.0),
    ChannelConfig(loss_p=1.0, jitter="uniform", jitter_scale=0.1, shadowing_db=0.0),
    ChannelConfig(loss_p=0.05, jitter="exponential", jitter_scale=0.1, pathloss_exponent=2.0,
                  range=40.0, latency=0.0),
]


def _phi(x: float) -> float:
    """Standard normal CDF (independent of scipy)."""
    return 0.5 * (1.0 + math.erf(x / math.sqrt(2.0)))


def move(kin: Kinematics, i: int, p) -> None:
    """Teleport UAV ``i`` to ``p`` (through the public step, with dt = 0)."""
    kin.anchor[i] = np.asarray(p, dtype=float)
    kin.step(kin.t, 0.0, np.zeros((kin.m, 3)))


class Recorder:
    """Handler recording ``(time, src, kind)`` of every delivery at one node."""

    def __init__(self, env: simpy.Environment) -> None:
        self.env = env
        self.got: list[tuple[float, int, str, float]] = []

    def __call__(self, msg) -> None:
        self.got.append((self.env.now, msg.src, msg.kind, msg.sent_at))


def net_for(positions, channel: Channel):
    env = simpy.Environment()
    kin = make_kin(positions)
    net = Network(env, kin, channel, len(positions))
    recs = [Recorder(env) for _ in positions]
    for i, r in enumerate(recs):
        net.attach(i, r)
    return env, kin, net, recs


# --------------------------------------------------------------------------- conformance

def _cases(registry):
    return [pytest.param(name, k, id=f"{name}-v{k}") for name in registry.names()
            for k in range(len(VARIANTS))]


@pytest.mark.parametrize("registry", [RANGE_MODELS, LATENCY_MODELS, LOSS_MODELS],
                         ids=["range", "latency", "loss"])
def test_registry_names_and_did_you_mean(registry):
    assert len(registry) >= 2
    for name in registry.names():
        cls = registry.get(name)
        assert cls.name == name
        wrong = name + name[-1]
        with pytest.raises(UnknownNameError) as e:
            registry.get(wrong)
        assert e.value.key == registry.key
        assert e.value.value == wrong
        assert f"did you mean {name!r}" in str(e.value)


def test_misspelt_model_name_in_config():
    with pytest.raises(UnknownNameError) as e:
        build_config({"channel": {"loss": "gilbert_eliott"}})
    assert "channel.loss" in str(e.value) and "did you mean 'gilbert_elliott'" in str(e.value)
    with pytest.raises(UnknownNameError) as e:
        build_config({"channel": {"range_model": "log_distanse"}})
    assert "did you mean 'log_distance'" in str(e.value)
    with pytest.raises(UnknownNameError) as e:
        build_config({"channel": {"latency_model": "distanse"}})
    assert "did you mean 'distance'" in str(e.value)


@pytest.mark.parametrize("name,k", _cases(RANGE_MODELS))
def test_range_conformance(name, k):
    cfg = VARIANTS[k]
    cls = RANGE_MODELS.get(name)
    a, b = cls(cfg, np.random.default_rng(7)), cls(cfg, np.random.default_rng(7))
    assert math.isfinite(a.max_range) and a.max_range >= cfg.range * (1 - 1e-12)
    d = np.linspace(0.0, 3.0 * a.max_range, 3001)
    ra = [a.received(d) for _ in range(5)]
    rb = [b.received(d) for _ in range(5)]
    for x, y in zip(ra, rb, strict=True):
        assert x.dtype == bool and x.shape == d.shape
        np.testing.assert_array_equal(x, y)  # same seed, same pattern
        assert not x[d > a.max_range].any()  # nothing beyond max_range
        assert x[0]  # distance 0 is always heard
        assert x[d <= 0.5 * cfg.range].mean() > 0.9
    assert a.received(np.zeros(0)).shape == (0,)


@pytest.mark.parametrize("name,k", _cases(LATENCY_MODELS))
def test_latency_conformance(name, k):
    cfg = VARIANTS[k]
    cls = LATENCY_MODELS.get(name)
    a, b = cls(cfg, np.random.default_rng(7)), cls(cfg, np.random.default_rng(7))
    d = np.linspace(0.0, 300.0, 1001)
    da = [a.delay(d) for _ in range(5)]
    db = [b.delay(d) for _ in range(5)]
    for x, y in zip(da, db, strict=True):
        assert x.shape == d.shape and np.issubdtype(x.dtype, np.floating)
        assert np.isfinite(x).all() and (x >= 0).all()
        np.testing.assert_array_equal(x, y)
    if a.constant:
        allv = np.concatenate(da)
        assert (allv == allv[0]).all()
    assert a.delay(np.zeros(0)).shape == (0,)


@pytest.mark.parametrize("name,k", _cases(LOSS_MODELS))
def test_loss_conformance(name, k):
    cfg = VARIANTS[k]
    cls = LOSS_MODELS.get(name)
    a, b = cls(cfg, np.random.default_rng(7)), cls(cfg, np.random.default_rng(7))
    plan = np.random.default_rng(99)
    for step in range(300):
        src = int(plan.integers(0, 30))
        dst = np.flatnonzero(plan.random(30) < 0.3)
        dst = dst[dst != src]
        x = a.lost(src, dst, float(step))
        y = b.lost(src, dst, float(step))
        assert x.dtype == bool and x.shape == dst.shape
        np.testing.assert_array_equal(x, y)
    assert a.lost(0, np.zeros(0, dtype=np.int64), 0.0).shape == (0,)


def test_make_channel_builds_named_models():
    ch = make_channel(ChannelConfig(range_model="log_distance", latency_model="distance",
                                    loss="gilbert_elliott"), np.random.default_rng(0))
    assert isinstance(ch.range, LogDistance)
    assert isinstance(ch.latency, DistanceLatency)
    assert isinstance(ch.loss, GilbertElliottLoss)


# --------------------------------------------------------------------------- loss statistics

def test_bernoulli_loss_rate_model():
    p = 0.3
    m = BernoulliLoss(ChannelConfig(loss="bernoulli", loss_p=p), np.random.default_rng(1))
    dst = np.arange(1, 51)
    x = np.concatenate([m.lost(0, dst, 0.0) for _ in range(4000)])
    n = x.size
    assert abs(x.mean() - p) < 4 * math.sqrt(p * (1 - p) / n)


def test_bernoulli_delivered_fraction_through_network():
    p = 0.2
    cfg = ChannelConfig(loss="bernoulli", loss_p=p)
    rng = np.random.default_rng(3)
    ch = Channel(UnitDisk(cfg, rng), FixedLatency(cfg, rng), BernoulliLoss(cfg, rng))
    positions = [(0, 0, 0)] + [(4.0 * i, 5.0, 0) for i in range(1, 21)]
    env, _, net, recs = net_for(positions, ch)

    def sender():
        for _ in range(2000):
            net.broadcast(0, "X", {})
            yield env.timeout(1.0)

    env.process(sender())
    env.run()
    n = 2000 * 20
    got = sum(len(r.got) for r in recs[1:])
    assert got == net.counters.delivered["X"]
    assert net.counters.dropped[("X", "lost")] == n - got
    assert abs(got / n - (1 - p)) < 4 * math.sqrt(p * (1 - p) / n)


def _bursts(x: np.ndarray) -> np.ndarray:
    """Lengths of runs of True, without a run cut off by the end of the stream."""
    d = np.diff(np.r_[0, x.astype(np.int8), 0])
    starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
    keep = ends < len(x)
    return (ends - starts)[keep]


def _ge_rate_sd(p_gb, p_bg, lg, lb, n):
    """Standard deviation of the loss-rate estimate over ``n`` messages of one chain."""
    pb = p_gb / (p_gb + p_bg)
    pg = 1 - pb
    lam = 1 - p_gb - p_bg
    rate = pg * lg + pb * lb
    var = rate * (1 - rate) + 2 * (lb - lg) ** 2 * pb * pg * lam / (1 - lam)
    return rate, math.sqrt(var / n)


def test_gilbert_elliott_single_link_closed_forms():
    p_gb, p_bg = 0.05, 0.25
    cfg = ChannelConfig(loss="gilbert_elliott", ge_p_good_to_bad=p_gb, ge_p_bad_to_good=p_bg,
                        ge_loss_good=0.0, ge_loss_bad=1.0)
    m = GilbertElliottLoss(cfg, np.random.default_rng(11))
    n = 60_000
    one = np.array([5])
    x = np.fromiter((m.lost(2, one, 0.0)[0] for _ in range(n)), dtype=bool, count=n)
    rate, sd = _ge_rate_sd(p_gb, p_bg, 0.0, 1.0, n)
    assert rate == pytest.approx(1 / 6)
    assert abs(x.mean() - rate) < 4 * sd
    b = _bursts(x)
    mean_burst = 1 / p_bg
    burst_sd = math.sqrt((1 - p_bg) / p_bg**2 / len(b))
    assert abs(b.mean() - mean_burst) < 4 * burst_sd
    # bursty, unlike Bernoulli at the same rate (mean run 1/(1-rate) = 1.2)
    assert b.mean() > 3.0


def test_gilbert_elliott_broadcast_vectorised_per_link():
    p_gb, p_bg = 0.02, 0.1
    cfg = ChannelConfig(loss="gilbert_elliott", ge_p_good_to_bad=p_gb, ge_p_bad_to_good=p_bg,
                        ge_loss_good=0.0, ge_loss_bad=1.0)
    m = GilbertElliottLoss(cfg, np.random.default_rng(12))
    dst = np.arange(1, 101)
    steps = 3000
    x = np.stack([m.lost(0, dst, 0.0) for _ in range(steps)])  # (messages, links)
    rate, sd1 = _ge_rate_sd(p_gb, p_bg, 0.0, 1.0, steps)
    sd = sd1 / math.sqrt(len(dst))  # links are independent chains
    assert abs(x.mean() - rate) < 4 * sd
    b = np.concatenate([_bursts(x[:, j]) for j in range(len(dst))])
    assert abs(b.mean() - 1 / p_bg) < 4 * math.sqrt((1 - p_bg) / p_bg**2 / len(b))


def test_gilbert_elliott_partial_loss_rate():
    p_gb, p_bg, lg, lb = 0.1, 0.3, 0.05, 0.7
    cfg = ChannelConfig(loss="gilbert_elliott", ge_p_good_to_bad=p_gb, ge_p_bad_to_good=p_bg,
                        ge_loss_good=lg, ge_loss_bad=lb)
    m = GilbertElliottLoss(cfg, np.random.default_rng(13))
    dst = np.arange(1, 51)
    steps = 2000
    x = np.stack([m.lost(7, dst, 0.0) for _ in range(steps)])
    rate, sd1 = _ge_rate_sd(p_gb, p_bg, lg, lb, steps)
    assert rate == pytest.approx(0.75 * 0.05 + 0.25 * 0.7)
    assert abs(x.mean() - rate) < 4 * sd1 / math.sqrt(len(dst))


def test_gilbert_elliott_starts_in_stationary_distribution():
    p_gb, p_bg = 0.05, 0.2
    cfg = ChannelConfig(loss="gilbert_elliott", ge_p_good_to_bad=p_gb, ge_p_bad_to_good=p_bg,
                        ge_loss_good=0.0, ge_loss_bad=1.0)
    m = GilbertElliottLoss(cfg, np.random.default_rng(14))
    n = 40_000
    first = m.lost(0, np.arange(1, n + 1), 0.0)  # the first message of n fresh links
    pi_bad = p_gb / (p_gb + p_bg)
    assert abs(first.mean() - pi_bad) < 4 * math.sqrt(pi_bad * (1 - pi_bad) / n)


def test_gilbert_elliott_state_is_per_directed_link():
    # p_gb = p_bg = 1: each link alternates lost / delivered on its own messages only
    cfg = ChannelConfig(loss="gilbert_elliott", ge_p_good_to_bad=1.0, ge_p_bad_to_good=1.0,
                        ge_loss_good=0.0, ge_loss_bad=1.0)
    m = GilbertElliottLoss(cfg, np.random.default_rng(15))
    plan = np.random.default_rng(0)
    seq: dict[tuple[int, int], list[bool]] = {}
    for _ in range(400):
        src = int(plan.integers(0, 4))
        dst = np.array([j for j in range(4) if j != src and plan.random() < 0.5], dtype=int)
        out = m.lost(src, dst, 0.0)
        for j, lost in zip(dst, out, strict=True):
            seq.setdefault((src, int(j)), []).append(bool(lost))
    assert len(seq) == 12  # both directions of every pair are separate links
    firsts = []
    for s in seq.values():
        assert len(s) > 20
        assert all(s[i] != s[i + 1] for i in range(len(s) - 1))
        firsts.append(s[0])
    assert any(firsts) and not all(firsts)  # random (stationary) start per link


def test_no_loss_loses_nothing():
    m = NoLoss(ChannelConfig(), np.random.default_rng(0))
    assert not m.lost(0, np.arange(1, 1000), 0.0).any()


# --------------------------------------------------------------------------- range statistics

def test_log_distance_reception_matches_phi():
    r50, n_exp, sigma = 100.0, 3.0, 4.0
    cfg = ChannelConfig(range=r50, range_model="log_distance", pathloss_exponent=n_exp,
                        shadowing_db=sigma)
    m = LogDistance(cfg, np.random.default_rng(21))
    n = 20_000
    for d in (20.0, 60.0, 100.0, 140.0, 200.0, 250.0):
        expected = _phi(10 * n_exp * math.log10(r50 / d) / sigma)
        got = m.received(np.full(n, d)).mean()
        tol = 4 * math.sqrt(expected * (1 - expected) / n) + 1e-3
        assert abs(got - expected) < tol, (d, got, expected)


def test_log_distance_max_range_and_degenerate_sigma():
    cfg = ChannelConfig(range=100.0, range_model="log_distance", pathloss_exponent=3.0,
                        shadowing_db=4.0)
    m = LogDistance(cfg, np.random.default_rng(0))
    # P(max_range) = 1e-3 by construction
    assert _phi(30 * math.log10(100.0 / m.max_range) / 4.0) == pytest.approx(1e-3, rel=1e-6)
    assert m.max_range == pytest.approx(258.24, abs=0.01)
    assert m.probability(np.array([m.max_range * 1.0001]))[0] == 0.0
    flat = LogDistance(ChannelConfig(range=100.0, shadowing_db=0.0), np.random.default_rng(0))
    d = np.linspace(0, 200, 2001)
    np.testing.assert_array_equal(flat.received(d), d <= 100.0)
    assert flat.max_range == 100.0


# --------------------------------------------------------------------------- latency

def test_distance_latency_jitter_distributions():
    base, speed, s = 0.05, 100.0, 0.2
    d = np.full(50_000, 30.0)
    det = base + 30.0 / speed
    for jitter, mean, lo, hi in (("none", 0.0, 0.0, 0.0), ("uniform", s / 2, 0.0, s),
                                 ("exponential", s, 0.0, np.inf)):
        m = DistanceLatency(ChannelConfig(latency=base, propagation_speed=speed, jitter=jitter,
                                          jitter_scale=s), np.random.default_rng(5))
        x = m.delay(d) - det
        assert x.min() >= lo - 1e-12 and x.max() <= hi + 1e-12
        assert abs(x.mean() - mean) < 0.01
        assert m.constant is False  # propagation term
    # truncated normal with zero deterministic part: half-normal, mean s*sqrt(2/pi)
    m = DistanceLatency(ChannelConfig(latency=0.0, jitter="normal", jitter_scale=s),
                        np.random.default_rng(6))
    x = m.delay(np.zeros(50_000))
    assert x.min() >= 0.0
    assert abs(x.mean() - s * math.sqrt(2 / math.pi)) < 0.005
    assert m.constant is False
    # constant only without distance term and jitter
    assert DistanceLatency(ChannelConfig(), np.random.default_rng(0)).constant is True
    assert DistanceLatency(ChannelConfig(jitter="uniform", jitter_scale=0.0),
                           np.random.default_rng(0)).constant is True


@pytest.mark.parametrize("jitter", ["none", "uniform", "normal"])
def test_latency_honoured_to_the_event(jitter):
    base, speed = 0.05, 100.0
    cfg = ChannelConfig(latency_model="distance", latency=base, propagation_speed=speed,
                        jitter=jitter, jitter_scale=0.3)
    positions = [(0, 0, 0), (30, 0, 0), (0, 80, 0), (0, 0, 55)]
    ch = Channel(UnitDisk(cfg, np.random.default_rng(1)),
                 DistanceLatency(cfg, np.random.default_rng(42)),
                 NoLoss(cfg, np.random.default_rng(1)))
    twin = DistanceLatency(cfg, np.random.default_rng(42))  # same stream, same draws
    env, kin, net, recs = net_for(positions, ch)
    expected: dict[int, list[float]] = {1: [], 2: [], 3: []}
    dist = {j: float(np.linalg.norm(np.asarray(positions[j], float))) for j in (1, 2, 3)}

    def sender():
        for t in (0.0, 1.3, 2.7):
            yield env.timeout(t - env.now)
            net.broadcast(0, "B", {})
            delays = twin.delay(np.array([dist[1], dist[2], dist[3]]))
            for j, dl in zip((1, 2, 3), delays, strict=True):
                expected[j].append(t + dl)
                assert dl >= (0.0 if jitter == "normal" else base + dist[j] / speed)
            net.unicast(0, 2, "U", {})
            dl = twin.delay(np.array([dist[2]]))[0]
            expected[2].append(t + dl)

    env.process(sender())
    env.run()
    for j in (1, 2, 3):
        got = sorted(t for t, *_ in recs[j].got)
        assert got == pytest.approx(sorted(expected[j]), abs=1e-12)
    if jitter == "none":  # exactly base + d / speed, computed by hand
        for t, _, _, sent in recs[1].got:
            assert t == pytest.approx(sent + 0.05 + 0.3, abs=1e-12)


def test_fixed_latency_broadcast_one_event():
    cfg = ChannelConfig(latency=0.25)
    rng = np.random.default_rng(0)
    ch = Channel(UnitDisk(cfg, rng), FixedLatency(cfg, rng), NoLoss(cfg, rng))
    env, _, net, recs = net_for([(0, 0, 0), (10, 0, 0), (0, 90, 0)], ch)

    def s():
        yield env.timeout(0.5)
        net.broadcast(0, "B", {})

    env.process(s())
    env.run()
    assert [t for t, *_ in recs[1].got] == [0.75]
    assert [t for t, *_ in recs[2].got] == [0.75]


# --------------------------------------------------------------------------- range through network

def test_unit_disk_nothing_delivered_beyond_range():
    cfg = ChannelConfig(range=100.0)
    rng = np.random.default_rng(0)
    ch = Channel(UnitDisk(cfg, rng), FixedLatency(cfg, rng), NoLoss(cfg, rng))
    xs = [0.0, 50.0, 99.9, 100.0, 100.1, 150.0, 400.0]
    env, kin, net, recs = net_for([(x, 0, 0) for x in xs], ch)

    def s():
        net.broadcast(0, "B", {})
        for j in range(1, len(xs)):
            net.unicast(0, j, "U", {})
        yield env.timeout(0.01)
        move(kin, 2, (100.5, 0, 0))  # leaves range while the messages are in flight
        yield env.timeout(1.0)

    env.process(s())
    env.run()
    got = {j: [k for _, _, k, _ in recs[j].got] for j in range(1, len(xs))}
    assert got == {1: ["B", "U"], 2: [], 3: ["B", "U"], 4: [], 5: [], 6: []}
    drops = net.counters.dropped
    assert drops[("B", "out_of_range")] == 1  # node 2 after moving
    assert drops[("U", "out_of_range")] == 4  # 2, 4, 5, 6
    assert net.counters.delivered["B"] == 2 and net.counters.delivered["U"] == 2


def test_log_distance_nothing_beyond_max_range_through_network():
    cfg = ChannelConfig(range=50.0, range_model="log_distance", shadowing_db=8.0,
                        pathloss_exponent=2.0)
    rng = np.random.default_rng(4)
    rm = LogDistance(cfg, rng)
    mr = rm.max_range
    ch = Channel(rm, FixedLatency(cfg, rng), NoLoss(cfg, rng))
    xs = [0.0, 20.0, 50.0, 0.9 * mr, 1.001 * mr, 1.5 * mr]
    env, _, net, recs = net_for([(x, 0, 0) for x in xs], ch)

    def s():
        for _ in range(3000):
            net.broadcast(0, "B", {})
            for j in (4, 5):
                net.unicast(0, j, "U", {})
            yield env.timeout(1.0)

    env.process(s())
    env.run()
    n = [len(recs[j].got) for j in range(1, len(xs))]
    assert n[3] == n[4] == 0  # beyond max_range: never
    for j, d in ((0, 20.0), (1, 50.0)):  # within: Phi(20 log10(50 / d) / 8) of 3000
        p = _phi(20 * math.log10(50.0 / d) / 8.0)
        assert abs(n[j] - 3000 * p) < 4 * math.sqrt(3000 * p * (1 - p))
    assert net.counters.dropped[("U", "out_of_range")] == 6000
