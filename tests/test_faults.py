"""Scheduled faults: configuration errors, the runtime schedule, and end-to-end runs."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import simpy
from conftest import make_kin

from duavnet.channels.base import Channel
from duavnet.channels.latency import FixedLatency
from duavnet.channels.loss import NoLoss
from duavnet.channels.range import UnitDisk
from duavnet.cli import main
from duavnet.config import ChannelConfig, build_config, load_config, to_toml
from duavnet.errors import ConfigError, UnknownNameError
from duavnet.faults import Fault, FaultSchedule, parse_faults
from duavnet.network import Network

LAT = 0.05

# --------------------------------------------------------------------------- parsing

KILL = {"kind": "kill", "at": 200.0, "node": 3}
CUT = {"kind": "cut_link", "at": 50.0, "until": 120.0, "nodes": [1, 2]}
JAM = {"kind": "jam", "at": 100.0, "until": 400.0, "center": [250.0, 100.0, 250.0],
       "radius": 120.0}


def test_parse_issue_example():
    faults = parse_faults([KILL, CUT, JAM], 20)
    assert faults == (
        Fault("kill", 200.0, node=3),
        Fault("cut_link", 50.0, 120.0, nodes=(1, 2)),
        Fault("jam", 100.0, 400.0, center=(250.0, 100.0, 250.0), radius=120.0),
    )
    assert faults[0].until == math.inf
    assert faults[1].active(50.0) and faults[1].active(119.9) and not faults[1].active(120.0)


@pytest.mark.parametrize("item,key,value", [
    ({**KILL, "node": 20}, "faults[0].node", "20"),
    ({**KILL, "node": -1}, "faults[0].node", "-1"),
    ({**KILL, "node": 2.5}, "faults[0].node", "2.5"),
    ({**CUT, "nodes": [1, 25]}, "faults[0].nodes", "25"),
    ({**CUT, "nodes": [4, 4]}, "faults[0].nodes", "[4, 4]"),
    ({**CUT, "nodes": [4]}, "faults[0].nodes", "[4]"),
    ({**CUT, "until": 10.0}, "faults[0].until", "10.0"),
    ({**JAM, "until": 99.0}, "faults[0].until", "99.0"),
    ({**JAM, "center": [1.0, math.nan, 2.0]}, "faults[0].center", "nan"),
    ({**JAM, "center": [1.0, math.inf, 2.0]}, "faults[0].center", "inf"),
    ({**JAM, "center": [1.0, 2.0]}, "faults[0].center", "[1.0, 2.0]"),
    ({**JAM, "radius": 0.0}, "faults[0].radius", "0.0"),
    ({**JAM, "radius": math.inf}, "faults[0].radius", "inf"),
    ({**KILL, "at": -1.0}, "faults[0].at", "-1.0"),
    ({**KILL, "at": "soon"}, "faults[0].at", "'soon'"),
    ({"kind": "kill", "node": 1}, "faults[0].at", "None"),
])
def test_parse_errors_name_key_and_value(item, key, value):
    with pytest.raises(ConfigError) as e:
        parse_faults([item], 20)
    assert e.value.key == key
    msg = str(e.value)
    assert msg.startswith(key) and value in msg


def test_unknown_kind_did_you_mean():
    with pytest.raises(UnknownNameError) as e:
        parse_faults([KILL, {**JAM, "kind": "jamm"}], 20)
    assert e.value.key == "faults[1].kind"
    assert "'jamm'" in str(e.value) and "did you mean 'jam'" in str(e.value)


def test_missing_kind_says_it_is_missing():
    item = {k: v for k, v in KILL.items() if k != "kind"}
    with pytest.raises(ConfigError) as e:
        parse_faults([item], 20)
    assert e.value.key == "faults[0].kind"
    msg = str(e.value)
    assert "every [[faults]] table needs one" in msg and "'kill'" in msg
    assert "'at'" in msg  # what the table does have


def test_unknown_field_did_you_mean():
    bad = dict(JAM)
    bad["radious"] = bad.pop("radius")
    with pytest.raises(UnknownNameError) as e:
        parse_faults([bad], 20)
    assert e.value.key == "faults[0].radious" and "did you mean 'radius'" in str(e.value)
    with pytest.raises(UnknownNameError) as e:  # a field of another kind, not its default
        parse_faults([{**KILL, "until": 300.0}], 20)
    assert e.value.key == "faults[0].until"


def test_faults_round_trip_through_config(tmp_path):
    cfg = build_config({"faults": [KILL, CUT, JAM, {"kind": "jam", "at": 1.0,
                                                     "center": [0, 0, 0], "radius": 5}]})
    assert len(cfg.faults) == 4 and cfg.faults[3].until == math.inf
    again = cfg.replace(**{"sim.seed": 3})  # through to_dict, every field written
    assert again.faults == cfg.faults
    f = tmp_path / "c.toml"
    f.write_text(to_toml(cfg))
    assert load_config(f).faults == cfg.faults


def test_bad_fault_in_config_exits_2(tmp_path, capsys):
    f = tmp_path / "bad.toml"
    f.write_text("[swarm]\nn_duavs = 5\n[[faults]]\nkind = 'kill'\nat = 3.0\nnode = 7\n")
    assert main(["run", "--config", str(f)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("duavnet: error: faults[0].node: got 7")
    assert len(err.strip().splitlines()) == 1
    f.write_text("[[faults]]\nkind = 'kil'\nat = 3.0\nnode = 1\n")
    assert main(["run", "--config", str(f)]) == 2
    assert "did you mean 'kill'" in capsys.readouterr().err


# --------------------------------------------------------------------------- runtime helpers

class World:
    """Network + kinematics + fault schedule, with a delivery log and an event log."""

    def __init__(self, positions, faults, comm_range: float = 100.0) -> None:
        self.env = simpy.Environment()
        self.kin = make_kin(positions, vmax=1e6)
        cfg = ChannelConfig(range=comm_range, latency=LAT)
        rng = np.random.default_rng(0)
        channel = Channel(UnitDisk(cfg, rng), FixedLatency(cfg, rng), NoLoss(cfg, rng))
        self.events: list[tuple[float, str, dict]] = []
        self.killed: list[tuple[float, int]] = []
        self.fs = FaultSchedule(self.env, parse_faults(faults, len(positions)),
                                kill=self._kill, event=self._event)
        self.net = Network(self.env, self.kin, channel, len(positions), blocker=self.fs)
        # (delivery time, src, dst, kind, sent_at, src_pos, dst_pos)
        self.log: list[tuple] = []
        for j in range(len(positions)):
            self.net.attach(j, self._handler(j))
        self.fs.start()

    def _kill(self, node: int) -> None:
        self.killed.append((self.env.now, node))
        self.kin.set_alive(node, False)

    def _event(self, kind: str, detail: dict) -> None:
        self.events.append((self.env.now, kind, detail))

    def _handler(self, j: int):
        def h(msg) -> None:
            pos = self.kin.pos
            self.log.append((self.env.now, msg.src, j, msg.kind, msg.sent_at,
                             pos[msg.src].copy(), pos[j].copy()))
        return h

    def move_all(self, positions) -> None:
        self.kin.anchor[:] = positions
        self.kin.step(self.kin.t, 0.0, np.zeros((self.kin.m, 3)))

    def beacons(self, times, kind=None) -> None:
        """Every node broadcasts at each of ``times``."""
        def proc():
            for t in times:
                yield self.env.timeout(t - self.env.now)
                for i in range(self.kin.m):
                    self.net.broadcast(i, kind or f"B{i}", {})
        self.env.process(proc())


# --------------------------------------------------------------------------- jamming

def test_jam_blocks_inside_sphere_and_flow_resumes():
    # node 1 sits inside the sphere; nodes 0, 2, 3 are outside
    pos = [(0, 0, 0), (50, 0, 0), (0, 50, 0), (50, 50, 0)]
    jam = {"kind": "jam", "at": 10.0, "until": 20.0, "center": [50, 0, 0], "radius": 10.0}
    w = World(pos, [jam])
    sends = [0.1 + 0.5 * k for k in range(60)]  # 0.1 .. 29.6
    w.beacons(sends)
    w.env.run()
    in_window = [t for t in sends if 10.0 <= t + LAT < 20.0]
    involving_1 = [r for r in w.log if 1 in (r[1], r[2])]
    assert not [r for r in involving_1 if 10.0 <= r[0] < 20.0]
    assert [r for r in involving_1 if r[0] < 10.0]
    assert [r for r in involving_1 if r[0] >= 20.0]  # flows again after the end
    # others keep talking during the jam
    assert len([r for r in w.log if 10.0 <= r[0] < 20.0]) == 6 * len(in_window)
    # 1 -> 3 others and 3 others -> 1 per round in the window
    assert w.net.counters.dropped_by_cause() == {"jammed": 6 * len(in_window)}
    assert len(w.log) == 12 * len(sends) - 6 * len(in_window)
    assert [(t, k, d["fault"]) for t, k, d in w.events] == [
        (10.0, "fault_start", "jam"), (20.0, "fault_end", "jam")]
    assert w.events[0][2]["center"] == [50.0, 0.0, 0.0] and w.events[0][2]["radius"] == 10.0
    assert w.events[0][2]["crossing"] is True  # the default, stated in the trace


def _segment_hits(a, b, c, r):
    u = b - a
    uu = float(u @ u)
    s = 0.0 if uu == 0 else min(1.0, max(0.0, float((c - a) @ u) / uu))
    return np.linalg.norm(a + s * u - c) <= r


@pytest.mark.parametrize("crossing", [False, True])
def test_no_message_crosses_an_active_sphere_random(crossing):
    rng = np.random.default_rng(5)
    n, box = 12, 150.0
    jams = []
    for _ in range(4):
        at = float(rng.uniform(0, 30))
        jams.append({"kind": "jam", "at": at, "until": at + float(rng.uniform(2, 15)),
                     "center": rng.uniform(0, box, 3).tolist(),
                     "radius": float(rng.uniform(20, 50)), "crossing": crossing})
    faults = parse_faults(jams, n)
    w = World(rng.uniform(0, box, (n, 3)), jams)
    positions: dict[int, np.ndarray] = {}

    def mobility():
        for step in range(40):
            p = rng.uniform(0, box, (n, 3))
            w.move_all(p)
            positions[step] = w.kin.pos.copy()
            yield w.env.timeout(1.0)

    sends: list[tuple[float, int]] = []

    def talk():
        for step in range(40):
            for i in range(n):
                t = step + float(rng.uniform(0.1, 0.9))
                sends.append((t, i))
        sends.sort()
        for t, i in sends:
            yield w.env.timeout(t - w.env.now)
            w.net.broadcast(i, "B", {})

    w.env.process(mobility())
    w.env.process(talk())
    w.env.run()

    def jammed(t, a, b):
        return any(f.active(t) and (np.linalg.norm(a - np.array(f.center)) <= f.radius
                                    or np.linalg.norm(b - np.array(f.center)) <= f.radius
                                    or (crossing and _segment_hits(a, b, np.array(f.center),
                                                                   f.radius)))
                   for f in faults)

    for t, _, _, _, _, ps, pd in w.log:  # nothing delivered across an active sphere
        assert not jammed(t, ps, pd)
    # and nothing else was blocked: the deliveries are exactly the in-range, unjammed pairs
    expected = set()
    n_jammed = 0
    for t, i in sends:
        p = positions[int(t)]
        for j in range(n):
            if j != i and np.linalg.norm(p[i] - p[j]) <= 100.0:
                if jammed(t + LAT, p[i], p[j]):
                    n_jammed += 1
                else:
                    expected.add((round(t + LAT, 9), i, j))
    got = {(round(r[0], 9), r[1], r[2]) for r in w.log}
    assert got == expected
    assert n_jammed > 100
    assert w.net.counters.dropped_by_cause() == {"jammed": n_jammed}


def test_jam_sphere_is_closed_ball_and_interval_half_open():
    jam = {"kind": "jam", "at": 5.0, "until": 8.0, "center": [0, 0, 0], "radius": 10.0}
    w = World([(0, 0, 0), (1, 0, 0)], [jam])
    inside, edge, out = np.array([3.0, 0, 0]), np.array([0, 10.0, 0]), np.array([0, 10.001, 0])
    seen = {}

    def probe():
        for t in (4.999, 5.0, 7.999, 8.0):
            yield w.env.timeout(t - w.env.now)
            seen[t] = (w.fs.blocked(0, 1, t, inside, out), w.fs.blocked(0, 1, t, out, edge),
                       w.fs.blocked(0, 1, t, out, out))

    w.env.process(probe())
    w.env.run()
    assert seen == {4.999: (None, None, None), 5.0: ("jammed", "jammed", None),
                    7.999: ("jammed", "jammed", None), 8.0: (None, None, None)}


# --------------------------------------------------------------------------- link cuts

def test_cut_link_both_directions_only_while_active():
    pos = [(0, 0, 0), (30, 0, 0), (0, 30, 0)]
    cuts = [{"kind": "cut_link", "at": 5.0, "until": 15.0, "nodes": [0, 1]},
            {"kind": "cut_link", "at": 10.0, "until": 25.0, "nodes": [1, 0]}]  # overlaps
    w = World(pos, cuts)
    sends = [0.3 + k for k in range(35)]

    def unicasts():
        for t in sends:
            yield w.env.timeout(t + 0.2 - w.env.now)
            for i in range(3):
                for j in range(3):
                    if i != j:
                        w.net.unicast(i, j, "U", {})

    w.beacons(sends, kind="B")
    w.env.process(unicasts())
    w.env.run()
    for t, src, dst, *_ in w.log:
        assert not ({src, dst} == {0, 1} and 5.0 <= t < 25.0)
    pair = [r for r in w.log if {r[1], r[2]} == {0, 1}]
    before = [r for r in pair if r[0] < 5.0]
    after = [r for r in pair if r[0] >= 25.0]
    # both directions, both kinds, before and after
    assert {(r[1], r[3]) for r in before} == {(0, "B"), (1, "B"), (0, "U"), (1, "U")}
    assert {(r[1], r[3]) for r in after} == {(0, "B"), (1, "B"), (0, "U"), (1, "U")}
    rounds_cut = sum(1 for t in sends if 5.0 <= t + LAT < 25.0) + sum(
        1 for t in sends if 5.0 <= t + 0.2 + LAT < 25.0)
    assert w.net.counters.dropped_by_cause() == {"cut": 2 * rounds_cut}
    assert len([r for r in w.log if 0 in (r[1], r[2]) and 2 in (r[1], r[2])]) == 4 * len(sends)
    assert [(t, k, d["index"]) for t, k, d in w.events] == [
        (5.0, "fault_start", 0), (10.0, "fault_start", 1), (15.0, "fault_end", 0),
        (25.0, "fault_end", 1)]
    assert w.events[0][2]["nodes"] == [0, 1]
    assert w.fs.active_cuts == frozenset()


def test_open_ended_cut_never_ends():
    w = World([(0, 0, 0), (10, 0, 0)], [{"kind": "cut_link", "at": 2.0, "nodes": [0, 1]}])
    w.beacons([1.0, 3.0, 500.0])
    w.env.run()
    assert [r[0] for r in w.log] == [1.0 + LAT, 1.0 + LAT]
    assert [k for _, k, _ in w.events] == ["fault_start"]
    assert w.fs.active_cuts == {(0, 1)}


# --------------------------------------------------------------------------- kill

def test_killed_node_sends_and_receives_nothing_after_t():
    pos = [(0, 0, 0), (30, 0, 0), (0, 30, 0), (30, 30, 0)]
    w = World(pos, [{"kind": "kill", "at": 10.0, "node": 2}])
    sends = [0.5 + k for k in range(20)]
    w.beacons(sends)

    def in_flight():  # a unicast to 2 that is in the air when it dies
        yield w.env.timeout(10.0 - LAT / 2)
        w.net.unicast(0, 2, "LATE", {})
        w.net.unicast(2, 0, "LATE2", {})

    w.env.process(in_flight())
    w.env.run()
    assert w.killed == [(10.0, 2)]
    assert [(t, k, d["fault"], d["node"]) for t, k, d in w.events] == [
        (10.0, "fault_start", "kill", 2)]
    from_2 = [r for r in w.log if r[1] == 2]
    to_2 = [r for r in w.log if r[2] == 2]
    assert from_2 and to_2
    assert max(r[4] for r in from_2) < 10.0  # sent before t only
    assert max(r[0] for r in to_2) < 10.0  # received before t only
    c = w.net.counters
    assert c.sent["B2"] == 10  # 0.5 .. 9.5
    assert c.sent["B0"] == 20
    assert c.dropped[("LATE", "dead")] == 1
    assert c.delivered["LATE2"] == 1  # sent just before death: already in the air
    # after t, 2 is not even a candidate receiver of broadcasts
    assert sum(v for (k, _), v in c.dropped.items() if k.startswith("B")) == 0


def test_start_twice_is_an_error():
    w = World([(0, 0, 0)], [])
    with pytest.raises(RuntimeError):
        w.fs.start()


# --------------------------------------------------------------------------- end to end

def _cluster_csv(tmp_path, n=8):
    rng = np.random.default_rng(1)
    pts = np.array([100.0, 30.0, 250.0]) + rng.uniform(-30, 30, (n, 3))
    f = tmp_path / "pos.csv"
    np.savetxt(f, pts, delimiter=",")
    return f, pts


def _record_traffic(sim, victim: int) -> tuple[list[float], list[tuple[float, int, int]]]:
    """Times the victim sent something, and every reception (time, src, dst), as they happen."""
    net = sim.network
    sent_by_victim: list[float] = []
    received: list[tuple[float, int, int]] = []

    def wrap_send(name):
        orig = getattr(net, name)

        def f(src, *a, **k):
            before = sum(net.counters.sent.values())
            orig(src, *a, **k)
            if src == victim and sum(net.counters.sent.values()) > before:
                sent_by_victim.append(sim.env.now)
        setattr(net, name, f)

    wrap_send("broadcast")
    wrap_send("unicast")
    for j in range(sim.n):
        h = net.handlers[j]

        def g(msg, h=h, j=j):
            received.append((sim.env.now, msg.src, j))
            h(msg)
        net.handlers[j] = g
    return sent_by_victim, received


def test_simulation_kill_neighbours_forget_within_timeout(tmp_path):
    from duavnet.simulation import Simulation

    csv, _ = _cluster_csv(tmp_path)
    t_kill, victim = 15.0, 3
    cfg = build_config({
        "swarm": {"n_duavs": 8, "deployment": "file", "deployment_file": str(csv),
                  "wobble_radius": 0.0},
        "sim": {"max_time": 40.0},
        "faults": [{"kind": "kill", "at": t_kill, "node": victim},
                   {"kind": "jam", "at": 25.0, "until": 30.0, "center": [100.0, 30.0, 250.0],
                    "radius": 400.0}],
    })
    sim = Simulation(cfg)
    timeout = cfg.protocol.neighbor_timeout * cfg.protocol.beacon_interval
    sent_by_victim, received = _record_traffic(sim, victim)
    checks = {}

    def checker():
        yield sim.env.timeout(t_kill - 0.01)
        checks["before"] = [victim in sim.nodes[i].neighbors() for i in range(sim.n)
                            if i != victim]
        yield sim.env.timeout(0.01 + timeout + cfg.channel.latency + 1e-6)
        checks["after"] = [victim in sim.nodes[i].neighbors() for i in range(sim.n)
                           if i != victim]

    sim.env.process(checker())
    rec = sim.run()
    assert rec["end_time"] >= 25.0
    assert sum(checks["before"]) >= 3  # it was somebody's neighbour
    assert not any(checks["after"])  # and nobody's once the timeout has passed
    assert sent_by_victim and max(sent_by_victim) < t_kill
    assert not [r for r in received if r[2] == victim and r[0] >= t_kill]
    assert not [r for r in received if 25.0 <= r[0] < 30.0]  # the jam covers everyone
    assert [r for r in received if r[0] >= 30.0]  # and flow resumes
    assert rec["dropped_jammed"] > 0
    kinds = [(t, k) for t, k, _, _ in sim.events if k.startswith("fault") or k == "killed"]
    assert (t_kill, "fault_start") in kinds and (t_kill, "killed") in kinds
    assert (25.0, "fault_start") in kinds and (30.0, "fault_end") in kinds


def test_cli_run_with_faults_counts_drops_by_cause(tmp_path, capsys):
    csv, _ = _cluster_csv(tmp_path)
    f = tmp_path / "faults.toml"
    f.write_text(f"""
[swarm]
n_duavs = 8
deployment = "file"
deployment_file = "{csv}"
[channel]
range_model = "log_distance"
loss = "bernoulli"
loss_p = 0.1
latency = 0.9
[sim]
max_time = 40.0
seed = 2

[[faults]]
kind = "kill"
at = 15.0
node = 3

[[faults]]
kind = "cut_link"
at = 0.0
until = 30.0
nodes = [0, 1]

[[faults]]
kind = "jam"
at = 5.0
until = 10.0
center = [100.0, 30.0, 250.0]
radius = 60.0
""")
    assert main(["run", "--config", str(f), "--json"]) == 0
    rec = json.loads(capsys.readouterr().out)
    causes = ("lost", "out_of_range", "jammed", "dead", "cut")
    for c in causes:
        assert rec[f"dropped_{c}"] > 0, c
    assert sum(rec[f"dropped_{c}"] for c in causes) == rec["messages_dropped"]
    # the same run without faults has no fault drops
    assert main(["run", "--config", str(f), "--json", "--set", "faults=[]"]) == 0
    clean = json.loads(capsys.readouterr().out)
    assert clean["dropped_jammed"] == clean["dropped_dead"] == clean["dropped_cut"] == 0
    assert clean["dropped_lost"] > 0 and clean["dropped_out_of_range"] > 0
    # summary prints the causes
    assert main(["run", "--config", str(f)]) == 0
    out = capsys.readouterr().out
    assert "jammed" in out and "dead" in out and "cut" in out


def _blocker_with_jam(crossing):
    import simpy as _simpy

    from duavnet.faults import FaultSchedule as _FS
    from duavnet.faults import parse_faults as _pf

    env = _simpy.Environment()
    faults = _pf([{"kind": "jam", "at": 0.0, "center": [0.0, 0.0, 0.0], "radius": 10.0,
                   "crossing": crossing}], 4)
    fs = _FS(env, faults, kill=lambda i: None, event=lambda k, d: None)
    fs.start()
    env.run(until=0.5)
    return fs


def test_crossing_jam_blocks_a_path_through_the_sphere():
    import numpy as _np

    a, b = _np.array([-50.0, 1.0, 0.0]), _np.array([50.0, 1.0, 0.0])  # both outside
    assert _blocker_with_jam(True).blocked(0, 1, 0.5, a, b) == "jammed"
    assert _blocker_with_jam(False).blocked(0, 1, 0.5, a, b) is None
    # a path that passes beside the sphere is not jammed either way
    c, d = _np.array([-50.0, 11.0, 0.0]), _np.array([50.0, 11.0, 0.0])
    assert _blocker_with_jam(True).blocked(0, 1, 0.5, c, d) is None
    # a segment that points at the sphere but ends before it is not jammed
    e, f = _np.array([-50.0, 0.0, 0.0]), _np.array([-20.0, 0.0, 0.0])
    assert _blocker_with_jam(True).blocked(0, 1, 0.5, e, f) is None


def test_crossing_must_be_bool():
    from duavnet.errors import ConfigError as _CE
    from duavnet.faults import parse_faults as _pf

    with pytest.raises(_CE) as e:
        _pf([{"kind": "jam", "at": 0.0, "center": [0, 0, 0], "radius": 5.0, "crossing": 1}], 3)
    assert "crossing" in str(e.value)
