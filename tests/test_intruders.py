"""Several intruders (muav.count > 1): the assignment protocol, the baseline, the world.

The protocol tests drive :class:`duavnet.protocols.assignment.Assigner` through a
small fake network (a graph, optional Bernoulli loss) with fixed positions, so
the expected assignment is computed independently (greedy matching by brute
force) and every claim, relay, loss and timeout is the real code's.
"""

from __future__ import annotations

import itertools
import math
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from duavnet.cli import main
from duavnet.config import build_config, load_config
from duavnet.messages import Message
from duavnet.protocols.assignment import (
    CLAIM_FWD,
    Assigner,
    Claim,
    central_assignment,
    choose,
)
from duavnet.rng import RunRandom
from duavnet.simulation import run


# --------------------------------------------------------------------------- references
def greedy_matching(cost: dict[tuple[int, int], float]) -> dict[int, int]:
    """Independent reference: repeatedly take the cheapest (cost, ch) pair left."""
    chs = {c for c, _ in cost}
    intr = {j for _, j in cost}
    out: dict[int, int] = {}
    while chs and intr:
        c, j = min(((c, j) for (c, j) in cost if c in chs and j in intr),
                   key=lambda p: (cost[p], p[0], p[1]))
        out[c] = j
        chs.discard(c)
        intr.discard(j)
    return out


def rounds_of_choose(cost: dict[tuple[int, int], float], margin: float,
                     max_rounds: int = 50) -> tuple[dict[int, int], int]:
    """Synchronous rounds in which every CH hears every other CH's last claim."""
    chs = sorted({c for c, _ in cost})
    intr = sorted({j for _, j in cost})
    cur: dict[int, int | None] = dict.fromkeys(chs)
    for r in range(1, max_rounds + 1):
        claims = [Claim(c, j, cost[c, j], r, 0.0) for c, j in cur.items() if j is not None]
        new = {c: choose(c, {j: cost[c, j] for j in intr}, claims, cur[c], margin) for c in chs}
        if new == cur:
            return new, r  # type: ignore[return-value]
        cur = new
    raise AssertionError("no fixed point")


costs_st = st.integers(1, 6).flatmap(lambda c: st.integers(1, 5).flatmap(
    lambda i: st.lists(st.integers(1, 400), min_size=c * i, max_size=c * i).map(
        lambda v: {(a, b): float(v[a * i + b]) for a in range(c) for b in range(i)})))


@settings(max_examples=150, deadline=None)
@given(costs_st)
def test_with_every_claim_heard_choose_settles_on_the_greedy_matching(cost):
    chs = {c for c, _ in cost}
    intr = {j for _, j in cost}
    got, rounds = rounds_of_choose(cost, margin=0.0)
    ref = greedy_matching(cost)
    for c, j in ref.items():  # the matched CHs hold the greedy matching
        assert got[c] == j
    assert rounds <= min(len(chs), len(intr)) + 2
    held = [got[c] for c in ref]
    assert len(set(held)) == len(held)  # no two clusters on one intruder while one is free
    if len(chs) >= len(intr):
        assert set(got.values()) == intr  # every intruder has a cluster
    # with the hysteresis the fixed point still covers every intruder (enough clusters)
    got_h, _ = rounds_of_choose(cost, margin=0.1)
    if len(chs) >= len(intr):
        assert set(got_h.values()) == intr
    else:
        assert len(set(got_h.values())) == len(chs)


def test_choose_ties_go_to_the_lower_id_and_an_escort_is_kept():
    costs = {0: 100.0, 1: 100.0}
    # CH 5 and CH 3 both at 100 from intruder 0: the lower id (3) takes it
    assert choose(5, costs, [Claim(3, 0, 100.0, 1, 0.0)]) == 1
    assert choose(3, costs, [Claim(5, 0, 100.0, 1, 0.0)]) == 0
    # a free current intruder is kept within the margin, left beyond it
    assert choose(1, {0: 100.0, 1: 105.0}, [], current=1) == 1
    assert choose(1, {0: 100.0, 1: 120.0}, [], current=1) == 0
    assert choose(1, {0: 100.0, 1: 120.0}, [], current=1, margin=math.inf) == 1
    # taken against it: it leaves even an escort
    assert choose(1, {0: 100.0, 1: 50.0}, [Claim(2, 1, 10.0, 1, 0.0)], current=1,
                  margin=math.inf) == 0
    assert choose(1, {}, []) is None


def test_central_assignment_is_optimal_and_covers_every_intruder():
    rng = np.random.default_rng(5)
    for c, i in [(2, 3), (3, 3), (5, 2), (4, 1), (1, 4)]:
        cost = rng.uniform(1.0, 100.0, (c, i))
        got = central_assignment(cost)
        assert len(got) == c and all(0 <= j < i for j in got)
        if c <= i:  # distinct intruders, least total cost (brute force)
            assert len(set(got)) == c
            best = min(sum(cost[r, p[r]] for r in range(c))
                       for p in itertools.permutations(range(i), c))
            assert sum(cost[r, got[r]] for r in range(c)) == pytest.approx(best)
        else:
            assert set(got) == set(range(i))


# --------------------------------------------------------------------------- fake network
class FakeNet:
    """Broadcast to the graph neighbours of the sender, each reception lost with ``loss``."""

    def __init__(self, edges: dict[int, list[int]], loss: float = 0.0, seed: int = 0) -> None:
        self.edges = edges
        self.loss = loss
        self.rng = np.random.default_rng(seed)
        self.queue: list[tuple[int, Message]] = []
        self.sent: dict[str, int] = {}
        self.nodes: dict[int, SimpleNamespace] = {}

    def broadcast(self, src: int, kind: str, data: dict) -> None:
        self.sent[kind] = self.sent.get(kind, 0) + 1
        for dst in self.edges.get(src, []):
            if self.loss == 0.0 or self.rng.random() >= self.loss:
                self.queue.append((dst, Message(kind, src, -1, dict(data), 0.0)))

    def flush(self) -> None:
        while self.queue:
            dst, msg = self.queue.pop(0)
            node = self.nodes[dst]
            if node.alive:
                node.assign.on_message(msg)


def fake_world(positions: dict[int, tuple[float, float, float]], heads: set[int],
               intruders: list[tuple[float, float, float]], edges: dict[int, list[int]],
               loss: float = 0.0, **mission: float):
    cfg = build_config({"muav": {"count": max(2, len(intruders))}, "mission": mission})
    clock = SimpleNamespace(now=0.0)
    monitors = [SimpleNamespace(gone=False, estimate=lambda p=p: (np.array(p, float), None, 0.0))
                for p in intruders]
    world = SimpleNamespace(monitors=monitors)
    net = FakeNet(edges, loss)
    for i, x in positions.items():
        node = SimpleNamespace(id=i, cfg=cfg, alive=True, position=np.array(x, float),
                               sim=SimpleNamespace(intruders=world), env=None, events=[])
        node.now = 0.0
        node.broadcast = lambda kind, _i=i, **d: net.broadcast(_i, kind, d)
        node.event = lambda kind, _n=node, **d: _n.events.append((kind, d))
        proto = SimpleNamespace(role="CH" if i in heads else "DUAV",
                                branches={100 + i: 1} if i in heads else {})
        mission = SimpleNamespace(node=node, protocol=proto, intruder=0, phase="chase",
                                  restart_chase=lambda now: None)
        node.assign = Assigner(mission)
        node.mission = mission
        net.nodes[i] = node
    return net, clock


def step_all(net: FakeNet, t: float) -> None:
    for node in net.nodes.values():
        node.now = t
    for node in net.nodes.values():
        if node.alive:
            node.assign.step(t)
        net.flush()


def holders(net: FakeNet) -> dict[int, int]:
    return {i: n.mission.intruder for i, n in net.nodes.items()
            if n.alive and n.assign.leads() and n.assign.chosen}


def line_world(loss: float = 0.0, hops: int = 4):
    """Heads 0, 3, 6 on a line of 7 dUAVs (100 u apart), relays between them."""
    pos = {i: (100.0 * i, 0.0, 0.0) for i in range(7)}
    edges = {i: [j for j in (i - 1, i + 1) if 0 <= j < 7] for i in range(7)}
    intruders = [(100.0, 50.0, 0.0), (250.0, 300.0, 0.0), (600.0, 400.0, 0.0)]
    return fake_world(pos, {0, 3, 6}, intruders, edges, loss, assign_hops=hops,
                      assign_interval=5.0, assign_timeout=15.0)


def reference(net: FakeNet) -> dict[int, int]:
    mons = next(iter(net.nodes.values())).sim.intruders.monitors
    cost = {(i, j): float(np.linalg.norm(n.position - m.estimate()[0]))
            for i, n in net.nodes.items() if n.alive and n.assign.leads()
            for j, m in enumerate(mons) if not m.gone}
    return greedy_matching(cost)


def test_the_protocol_spreads_neighbouring_clusters_over_the_intruders():
    net, _ = line_world()
    # every CH alone would chase its nearest intruder: 0 and 3 both intruder 0 or 1
    near = {i: min(range(3), key=lambda j: np.linalg.norm(
        net.nodes[i].position - np.array(net.nodes[i].sim.intruders.monitors[j].estimate()[0])))
        for i in (0, 3, 6)}
    assert len(set(near.values())) < 3
    for t in range(0, 40, 5):
        step_all(net, float(t))
    got = holders(net)
    assert got == reference(net)
    assert len(set(got.values())) == 3  # no two clusters on one intruder
    assert net.sent[CLAIM_FWD] > 0  # the claims crossed the relays


def test_with_too_few_hops_the_far_clusters_do_not_hear_each_other():
    net, _ = line_world(hops=1)  # a claim reaches the CH's neighbours only: no CH hears another
    for t in range(0, 40, 5):
        step_all(net, float(t))
    got = holders(net)
    assert all(not n.assign.claims or i not in (0, 3, 6) for i, n in net.nodes.items())
    assert got == {i: choose(i, net.nodes[i].assign.costs(), []) for i in (0, 3, 6)}


def test_the_assignment_converges_again_after_a_ch_is_killed():
    net, _ = line_world()
    for t in range(0, 40, 5):
        step_all(net, float(t))
    before = holders(net)
    assert before == reference(net)
    victim = next(c for c, j in before.items() if j == before[0] or c == 0)
    net.nodes[victim].alive = False
    freed = before[victim]
    converged_at = None
    for t in range(40, 120, 5):
        step_all(net, float(t))
        if converged_at is None and holders(net) == reference(net):
            converged_at = t
    after = holders(net)
    assert after == reference(net)  # the greedy matching of the survivors
    assert freed in after.values()  # the killed CH's intruder was taken over
    # forgotten after assign_timeout (15), then taken at the next claim round
    assert converged_at is not None and converged_at <= 40 + 15 + 2 * 5


def test_under_loss_the_assignment_holds_mostly_and_recovers():
    # one 3-hop path between neighbouring CHs: a claim crosses it with 0.7^3 = 0.34, so a
    # CH forgets its neighbour's claim (no copy in 3 rounds) in 0.66^3 = 29 % of rounds
    net, _ = line_world(loss=0.3)
    ok = 0
    for t in range(0, 400, 5):
        step_all(net, float(t))
        ok += t >= 50 and holders(net) == reference(net)
    assert ok / len(range(50, 400, 5)) >= 0.6
    net.loss = 0.0
    for t in range(400, 420, 5):
        step_all(net, float(t))
    assert holders(net) == reference(net)


# --------------------------------------------------------------------------- whole runs
def strip(rec: dict, *keys: str) -> dict:
    return {k: v for k, v in rec.items() if k not in ("wall_time_s", *keys)}


def same(a: dict, b: dict) -> bool:
    nan = [k for k in a if a[k] != a[k]]
    return a.keys() == b.keys() and all(a[k] == b[k] or k in nan and b[k] != b[k] for k in a)


def test_one_intruder_given_explicitly_is_the_single_intruder_model():
    base = ["sim.max_time=120", "swarm.n_duavs=8"]
    default = run(load_config(overrides=base, seed=4))
    explicit = run(load_config(overrides=[*base, "muav.count=1"], seed=4))
    assert same(strip(default), strip(explicit))  # the hash too: count = 1 is the default
    for extra in (["mission.assignment=centralised", "mission.assign_hops=9"],
                  ["muav.starts=[[250.0, 250.0, 250.0]]"]):
        other = run(load_config(overrides=[*base, *extra], seed=4))
        assert same(strip(default, "config_hash"), strip(other, "config_hash"))
    assert not any(k.startswith(("intruders", "escort_time_", "assign")) or "CLAIM" in k
                   for k in default)


def test_new_keys_at_their_defaults_leave_the_hash_and_dict_alone():
    cfg = load_config()
    assert "count" not in cfg.to_dict()["muav"] and "assignment" not in cfg.to_dict()["mission"]
    assert cfg.full_dict()["muav"]["count"] == 1
    assert load_config(overrides=["muav.count=1"]).config_hash() == cfg.config_hash()
    assert load_config(overrides=["muav.count=2"]).config_hash() != cfg.config_hash()


def test_intruder_streams_are_the_single_mUAV_streams_for_intruder_0_and_independent():
    r = RunRandom(11)
    assert r.intruder(0, "muav") is r.muav and r.intruder(0, "monitor") is r.monitor
    a = RunRandom(11).intruder(2, "start").random(3)
    assert np.array_equal(a, RunRandom(11).intruder(2, "start").random(3))
    assert not np.array_equal(a, RunRandom(11).intruder(1, "start").random(3))
    assert not np.array_equal(a, RunRandom(12).intruder(2, "start").random(3))


def moved_out(count: int, out: list[int], max_time: float = 30.0) -> dict:
    """A run whose intruders ``out`` are moved 1000 u outside the zone before it starts."""
    from duavnet.simulation import Simulation

    cfg = load_config(overrides=["swarm.n_duavs=4", f"sim.max_time={max_time}",
                                 f"muav.count={count}"], seed=1)
    sim = Simulation(cfg)
    for j in out:
        sim.kin.anchor[sim.n + j, 0] -= 1000.0
        sim.kin.pos[sim.n + j, 0] -= 1000.0
    sim.kin.moved()
    return sim.run()


def test_success_needs_every_intruder_out_and_times_are_per_intruder():
    rec = moved_out(2, [0, 1])
    assert rec["success"] and rec["intruders"] == 2 and rec["intruders_escorted"] == 2
    assert rec["escort_time_0"] == rec["escort_time_1"] == rec["mission_time"] == 1.0
    rec = moved_out(3, [0, 2])
    assert not rec["success"] and rec["intruders_escorted"] == 2
    assert rec["escort_time_0"] == rec["escort_time_2"] == 1.0
    assert rec["escort_time_1"] != rec["escort_time_1"] and rec["end_time"] == 30.0


@pytest.mark.parametrize("assignment", ["decentralised", "centralised"])
def test_a_short_multi_intruder_run_records_its_assignment(assignment):
    rec = run(load_config(overrides=["muav.count=3", "swarm.n_duavs=12", "sim.max_time=150",
                                     f"mission.assignment={assignment}"], seed=2))
    assert rec["intruders"] == 3
    assert {f"escort_time_{j}" for j in range(3)} <= rec.keys()
    assert 0.0 <= rec["assign_coverage"] <= 1.0 or rec["assign_coverage"] != rec["assign_coverage"]
    sent = rec.get("sent_CLAIM", 0) + rec.get("sent_CLAIM_FWD", 0)
    assert rec["assign_messages"] == sent
    assert (sent > 0) == (assignment == "decentralised")
    again = run(load_config(overrides=["muav.count=3", "swarm.n_duavs=12", "sim.max_time=150",
                                       f"mission.assignment={assignment}"], seed=2))
    assert same(strip(rec), strip(again))  # deterministic


def test_drawn_starts_are_inside_the_margin():
    from duavnet.intruders import intruder_starts, start_margin

    cfg = load_config(overrides=["muav.count=4"])
    s = intruder_starts(cfg, RunRandom(3))
    assert s.shape == (4, 3) and np.array_equal(s[0], [250.0, 250.0, 250.0])
    m = start_margin(cfg)
    assert (s[1:] >= m).all() and (s[1:] <= 500.0 - m).all()
    assert np.array_equal(s, intruder_starts(cfg, RunRandom(3)))


@pytest.mark.parametrize("sets, needles", [
    (["muav.count=0"], ["muav.count", "got 0", "an integer >= 1"]),
    (["muav.count=2", "muav.starts=[[1.0, 2.0, 3.0]]"], ["muav.starts", "muav.count = 2",
                                                         "1 given"]),
    (["muav.count=2", "muav.starts=[[1.0, 2.0, 3.0], [1.0, 2.0]]"], ["muav.starts",
                                                                     "three coordinates"]),
    (["muav.count=2", "muav.starts=[[1.0, 2.0, 3.0], [900.0, 2.0, 3.0]]"], ["muav.starts[1]",
                                                                            "within the zone"]),
    (["muav.starts=7"], ["muav.starts", "a list of points"]),
    (["mission.assignment=central"], ["mission.assignment", "did you mean 'centralised'?"]),
    (["muav.count=3", "monitor.source=sensed"], ["muav.count", "monitor.source = 'global'"]),
])
def test_bad_intruder_input_is_one_line(capsys, sets, needles):
    argv = ["run", "--set", "sim.max_time=5"]
    for s in sets:
        argv += ["--set", s]
    try:
        rc = main(argv)
    except SystemExit as e:
        rc = e.code
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "Traceback" not in err
    for n in needles:
        assert n in err, err


# --------------------------------------------------------------------------- replay, snapshot
def test_replay_and_snapshot_show_every_intruder_and_its_clusters(tmp_path):
    import pyarrow.parquet as pq

    from duavnet.replay import ROLE_MUAV, load_trace, replay_payload
    from duavnet.snapshot import assignment_lines, write_snapshot

    tr = tmp_path / "t.parquet"
    run(load_config(overrides=["muav.count=3", "swarm.n_duavs=10", "sim.max_time=40"], seed=2),
        trace=tr)
    data = load_trace(tr)
    n = 10
    assert data.n_intruders == 3 and data.pos.shape[1:] == (n + 3, 3)
    assert (data.role[:, n:] == ROLE_MUAV).all()
    # the assignment drawn is the trace's: CH rows with an intruder, read independently
    rows = pq.read_table(tr).to_pandas()
    last = rows[rows["t"] == rows["t"].max()]
    want = sorted((int(r.id), int(r.intruder)) for r in last.itertuples()
                  if r.role == "CH" and r.intruder >= 0)
    assert want and sorted(assignment_lines(data, data.n_frames - 1)) == want
    payload = replay_payload(data)
    assert payload["m"] == n + 3 and "intruder" in payload
    out = write_snapshot(tr, "30", tmp_path / "s.png")
    assert out.stat().st_size > 0
    one = tmp_path / "one.parquet"
    run(load_config(overrides=["swarm.n_duavs=10", "sim.max_time=20"], seed=2), trace=one)
    d1 = load_trace(one)
    assert d1.n_intruders == 1 and d1.intruder is None
    assert "intruder" not in pq.read_schema(one).names
    assert "m" not in replay_payload(d1) and "intruder" not in replay_payload(d1)


def test_intruder_verdicts_pool_the_counts_and_name_the_significant_difference():
    import pandas as pd

    from duavnet.intruder_verdicts import verdicts

    def rows(assignment, count, wins, n, cov):
        return [dict(n_duavs=20, loss=0.0, count=count, assignment=assignment,
                     success=i < wins, mission_time=1000.0, assign_coverage=cov,
                     assign_doubled=0.0, assign_messages=200.0, end_time=1000.0)
                for i in range(n)]

    df = pd.DataFrame(rows("decentralised", 1, 10, 10, float("nan"))
                      + rows("decentralised", 2, 1, 10, 0.5) + rows("centralised", 2, 9, 10, 1.0))
    out = verdicts(df)
    # 1/10 vs 9/10: Fisher p = 0.0011 (independently: sum of hypergeometric tails)
    assert "1/10 vs centralised 9/10" in out[0] and "p = 0.001" in out[0]
    assert "significantly less successful" in out[0] and "50 % vs 100 %" in out[0]
    assert "with 1 intruder 10/10, with 2 intruders 10/20" in out[-2]
    assert "falls significantly" in out[-2]
    assert "0.010 CLAIM/CLAIM_FWD transmissions per dUAV and tick" in out[-1]
