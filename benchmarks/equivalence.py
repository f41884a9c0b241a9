"""Behaviour fingerprints, to check that a speed-up changes nothing observable.

``python -m benchmarks.equivalence save before.json`` on the old code, then
``python -m benchmarks.equivalence check before.json`` on the new code. Each
scenario records every delivery in order (time, receiver, sender, kind), the
counters with their key order, the random streams' states after the run, the
results of neighbour queries, and (for missions) the whole run record except
the wall time.
"""

from __future__ import annotations

import hashlib
import json
import sys

import numpy as np
import simpy


def _digest(obj) -> str:
    return hashlib.sha256(json.dumps(obj, default=repr).encode()).hexdigest()[:16]


def _counters(net) -> list:
    c = net.counters
    return [list(c.sent.items()), list(c.bytes_sent.items()), list(c.delivered.items()),
            [[list(k), v] for k, v in c.dropped.items()]]


def scenario_network(n: int, seed: int, loss_p: float, kill: bool, move: bool) -> dict:
    """Broadcasts and unicasts on a lossy channel with moving and dying nodes."""
    from duavnet.channels import make_channel
    from duavnet.config import ChannelConfig
    from duavnet.kinematics import Kinematics
    from duavnet.network import Network
    from duavnet.rng import RunRandom

    rr = RunRandom(seed)
    rng = rr.deployment
    side = float(np.sqrt(n * np.pi * 100.0**2 / 12.0))
    pos = np.column_stack([rng.uniform(0, side, (n, 2)), rng.uniform(0, 50, n)])
    env = simpy.Environment()
    kin = Kinematics(pos, np.full(n, 20.0), np.full(n, 2.0), np.full(n, 30.0 if move else 0.0),
                     np.full(n, 0.05), 5.0, 0.0, 30.0, rr.wobble)
    ch = make_channel(ChannelConfig(loss="bernoulli" if loss_p else "none", loss_p=loss_p,
                                    latency=0.05), rr.channel)
    net = Network(env, kin, ch, n)
    log: list = []
    for i in range(n):
        net.attach(i, lambda msg, i=i: log.append((round(env.now, 9), i, msg.src, msg.kind)))
    prng = rr.protocol
    within_log: list = []

    def talker(i: int):
        yield env.timeout(float(prng.uniform(0, 1)))
        for _ in range(8):
            net.broadcast(i, "BEACON", {})
            if prng.random() < 0.3:
                net.unicast(i, int(prng.integers(0, n)), "CM", {})
            yield env.timeout(1.0)

    def mover():
        for _ in range(10):
            yield env.timeout(1.0)
            desired = prng.normal(0, 1, (n, 3))
            kin.step(env.now, 1.0, desired)
            if kill:
                kin.set_alive(int(prng.integers(0, n)), False)
            for q in range(0, n, max(1, n // 17)):
                idx, d = kin.within(q, 100.0, limit=n - 3)
                within_log.append((idx.tolist(), d.tolist()))
                i2, j2, d2 = kin.pairs_within(40.0)
                within_log.append((i2.tolist()[:50], j2.tolist()[:50], d2.tolist()[:50]))

    for i in range(n):
        env.process(talker(i))
    env.process(mover())
    env.run()
    return {
        "deliveries": _digest(log), "n_deliveries": len(log), "counters": _counters(net),
        "within": _digest(within_log), "collisions": kin.collisions,
        "pos": _digest(kin.pos.tolist()),
        "rng": _digest([rr[s].bit_generator.state for s in ("channel", "protocol", "wobble")]),
    }


def scenario_mission(overrides: list) -> dict:
    """A whole mission: the record except wall time, plus the event list."""
    from duavnet.config import build_config
    from duavnet.simulation import Simulation

    sim = Simulation(build_config({}, overrides))
    rec = sim.run()
    rec.pop("wall_time_s", None)
    # the number of SimPy events is an implementation figure: speed-ups batch or drop events
    rec.pop("events", None)
    return {"record": _digest(sorted(rec.items(), key=lambda kv: kv[0])),
            "events": _digest(sim.events), "pos": _digest(sim.kin.pos.tolist()),
            "end_time": rec.get("end_time")}


def scenarios() -> dict:
    """Every scenario's fingerprint, by name."""
    out = {}
    for n in (30, 200, 600):
        for loss_p, kill, move in ((0.0, False, False), (0.25, True, True)):
            name = f"net n={n} loss={loss_p} kill={kill} move={move}"
            out[name] = scenario_network(n, 7, loss_p, kill, move)
    for ov in ([("sim.seed", 0)], [("sim.seed", 3)],
               [("sim.seed", 1), ("channel.loss", "bernoulli"), ("channel.loss_p", 0.2)],
               [("sim.seed", 4), ("faults", [
                   {"kind": "kill", "at": 50.0, "node": 3},
                   {"kind": "cut_link", "at": 10.0, "until": 400.0, "nodes": [1, 2]},
                   {"kind": "jam", "at": 100.0, "until": 300.0, "center": [250.0, 50.0, 250.0],
                    "radius": 150.0}])],
               [("sim.seed", 2), ("swarm.n_duavs", 300), ("zone.size", [1091.0] * 3),
                ("sim.max_time", 60.0)]):
        out[f"mission {ov}"] = scenario_mission(ov)
    return out


def main(argv: list[str]) -> int:
    if len(argv) != 2 or argv[0] not in ("save", "check"):
        print("usage: python -m benchmarks.equivalence save|check FILE")
        return 2
    got = scenarios()
    if argv[0] == "save":
        with open(argv[1], "w") as f:
            json.dump(got, f, indent=1)
        print(f"saved {len(got)} scenarios")
        return 0
    with open(argv[1]) as f:
        want = json.load(f)
    bad = [k for k in want if json.loads(json.dumps(got.get(k))) != want[k]]
    for k in bad:
        print("DIFFERS:", k, "\n  want", want[k], "\n  got ", got.get(k))
    print(f"{len(want) - len(bad)}/{len(want)} scenarios identical")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
