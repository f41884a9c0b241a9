"""Beacon-only workload, written three ways (duavnet, wsnsimpy 1.0.1, minimal SimPy).

Workload: ``n`` nodes uniform in a square of side ``sqrt(n * pi * r^2 / degree)``
(z = 0), unit-disk range ``r`` = 100, so the mean degree is about ``degree`` = 12
(a little less, because of the border). Every node sends one beacon per tick
for ``ticks`` ticks, starting at a random phase in [0, 1) tick drawn from a
seeded numpy Generator. Every reception stores a :class:`duavnet.messages.Beacon`
record under the sender's id in the receiver's neighbour table.

All three implementations use one SimPy process per node for the sending side
(a loop ``timeout(phase)``, then ``broadcast; timeout(1)``), the same positions,
phases and payload, and count deliveries the same way: one increment of a
shared counter in the reception callback. Every delivery succeeds (no loss, no
faults, static positions), so every implementation must count exactly
``ticks * sum(degree)``, which :func:`expected_deliveries` computes independently
from a k-d tree.

Each ``run_*`` function returns ``(setup_s, run_s, run_cpu_s, deliveries)``:
wall time to build the simulation, wall and CPU time of the event loop, and
the delivery count.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import simpy
from scipy.spatial import cKDTree

from duavnet.messages import Beacon

RANGE = 100.0
#: Latency of a beacon in duavnet and the SimPy baseline (tick); wsnsimpy uses
#: its own hard-wired propagation delay ``dist / 1e6``.
LATENCY = 0.05


@dataclass(frozen=True)
class Workload:
    """Positions and phases of one beacon workload.

    Attributes:
        n: Number of nodes.
        ticks: Beacons per node.
        side: Square side (u).
        pos: Positions, shape ``(n, 3)`` (u), z = 0.
        phase: First beacon time of each node (tick).
        seed: Seed of the Generator that drew them.
    """

    n: int
    ticks: int
    side: float
    pos: np.ndarray
    phase: np.ndarray
    seed: int


def make_workload(n: int, seed: int = 1, ticks: int = 10, degree: float = 12.0) -> Workload:
    """Draw the node positions and beacon phases."""
    rng = np.random.Generator(np.random.PCG64(seed))
    side = math.sqrt(n * math.pi * RANGE**2 / degree)
    xy = rng.uniform(0.0, side, (n, 2))
    pos = np.column_stack([xy, np.zeros(n)])
    phase = rng.uniform(0.0, 1.0, n)
    return Workload(n, ticks, side, pos, phase, seed)


def neighbour_lists(w: Workload) -> list[list[int]]:
    """Ids within ``RANGE`` of each node (ascending, self excluded)."""
    tree = cKDTree(w.pos)
    out = []
    for i, lst in enumerate(tree.query_ball_point(w.pos, RANGE)):
        out.append(sorted(j for j in lst if j != i))
    return out


def expected_deliveries(w: Workload) -> tuple[int, float]:
    """Deliveries every implementation must count, and the mean degree."""
    pairs = cKDTree(w.pos).query_pairs(RANGE, output_type="ndarray")
    return 2 * len(pairs) * w.ticks, 2 * len(pairs) / w.n


def _payload(i: int, pos: np.ndarray) -> dict:
    # the fields a duavnet BEACON carries (protocols/base.py beacon_fields + position)
    return {"pos": pos, "w_k": 0, "role": "UAV", "cluster": -1, "w_b": 0, "accept": False}


# --------------------------------------------------------------------- duavnet
def _network(w: Workload, env: simpy.Environment) -> tuple[Any, Any]:
    """Static kinematics at the workload's positions and a Network with its channel on env."""
    from duavnet.channels import make_channel
    from duavnet.config import ChannelConfig
    from duavnet.kinematics import Kinematics
    from duavnet.network import Network
    from duavnet.rng import RunRandom

    n = w.n
    rr = RunRandom(w.seed)
    kin = Kinematics(
        positions=w.pos, eps=np.full(n, 40.0), vmax=np.full(n, 0.8),
        wobble_radius=np.zeros(n), wobble_frequency=np.full(n, 0.005),
        body_radius=0.0, separation_c=0.0, horizon=float(w.ticks + 1), rng=rr.wobble,
    )
    channel = make_channel(ChannelConfig(range=RANGE, latency=LATENCY), rr.channel)
    return kin, Network(env, kin, channel, n)


def _beacon_loop(w: Workload, env: simpy.Environment, net: Any, pos: np.ndarray, t0: float,
                 finish: Callable[[], Any] = lambda: None) -> tuple[float, float, float, Any]:
    """Every node beacons once per tick from its phase on; run env to the end.

    Returns:
        Set-up time since ``t0`` (s, up to the started senders), wall and CPU
        time of the run (s, ``finish()`` included) and what ``finish`` returns.
    """
    ticks = w.ticks

    def sender(i: int, phase: float):
        yield env.timeout(phase)
        for k in range(ticks):
            net.broadcast(i, "BEACON", _payload(i, pos[i].copy()))
            if k < ticks - 1:
                yield env.timeout(1.0)

    for i in range(w.n):
        env.process(sender(i, float(w.phase[i])))
    t1 = time.perf_counter()
    c1 = time.process_time()
    env.run()
    extra = finish()
    c2 = time.process_time()
    t2 = time.perf_counter()
    return t1 - t0, t2 - t1, c2 - c1, extra


def run_duavnet(w: Workload) -> tuple[float, float, float, int]:
    """duavnet: Kinematics + make_channel + Network + one NeighborTable per node."""
    from duavnet.neighbors import NeighborTable

    t0 = time.perf_counter()
    env = simpy.Environment()
    kin, net = _network(w, env)
    tables = [NeighborTable(3.0) for _ in range(w.n)]
    count = [0]

    def make_handler(table: NeighborTable):
        heard = table.heard

        def handler(msg) -> None:
            d = msg.data
            heard(Beacon(msg.src, d["pos"], d["w_k"], d["role"], d["cluster"], d["w_b"],
                         d["accept"], env.now))
            count[0] += 1
        return handler

    for i in range(w.n):
        net.attach(i, make_handler(tables[i]))
    setup, wall, cpu, _ = _beacon_loop(w, env, net, kin.pos, t0)
    assert net.counters.delivered["BEACON"] == count[0], "network counter disagrees"
    assert not net.counters.dropped, f"unexpected drops {net.counters.dropped}"
    return setup, wall, cpu, count[0]


def run_duavnet_tables(w: Workload) -> tuple[float, float, float, int]:
    """duavnet as a mission runs it: BEACONs go straight into the neighbour tables.

    As :func:`run_duavnet`, but each node's table is attached to the network
    (what :class:`duavnet.node.Node` does): a BEACON is stored as one shared
    :class:`~duavnet.messages.Beacon` record in every receiver's table with no
    per-reception callback, on duavnet's :class:`~duavnet.simulation.CountingEnvironment`.
    Positions never change, so every BEACON may be received ahead
    (``Network.lazy_before`` is +inf: no mobility step comes); the tables are
    read at the end inside the timed loop, which stores every pending
    reception. Deliveries are counted by the network's counters, and every
    table must then hold a record of each of its neighbours, the last it sent.
    """
    from duavnet.neighbors import NeighborTable
    from duavnet.simulation import CountingEnvironment

    t0 = time.perf_counter()
    env = CountingEnvironment()
    kin, net = _network(w, env)
    net.lazy_before = math.inf
    tables = [NeighborTable(3.0) for _ in range(w.n)]
    for i in range(w.n):
        net.attach(i, lambda _msg: None, table=tables[i])
    # the tables are read inside the timed run: reading stores every pending reception
    setup, wall, cpu, held = _beacon_loop(
        w, env, net, kin.pos, t0,
        finish=lambda: sum(len(tab.current(env.now + 1.0)) for tab in tables))
    assert not net.counters.dropped, f"unexpected drops {net.counters.dropped}"
    assert held == sum(len(x) for x in neighbour_lists(w)), "a table misses a neighbour"
    return setup, wall, cpu, net.counters.delivered["BEACON"]


# -------------------------------------------------------------------- wsnsimpy
def run_wsnsimpy(w: Workload, setup: str = "add_node") -> tuple[float, float, float, int]:
    """wsnsimpy 1.0.1: ``Simulator`` (timescale 0), ``Node`` subclass, ``send(BROADCAST_ADDR)``.

    The plain :class:`wsnsimpy.Node` is used (not ``LayeredNode``): its ``send``
    delivers to every node within ``tx_range`` after the propagation delay, with
    no MAC, collisions or bit errors, which is the loss-free workload.

    Args:
        w: The workload.
        setup: ``"add_node"`` builds the network with ``Simulator.add_node``, as
            wsnsimpy intends; it keeps every node's full list of (distance, node)
            sorted with a linear search per insertion, O(N^3) in all (about a
            minute at N = 1000). ``"direct"`` builds the very same lists with one
            sort per node (see :func:`direct_neighbor_lists`), so that repeats of
            the event loop, the figure compared, do not each pay that minute.
    """
    import wsnsimpy.wsnsimpy as wsp

    t0 = time.perf_counter()
    count = [0]
    ticks = w.ticks

    class BeaconNode(wsp.Node):
        tx_range = RANGE

        def init(self) -> None:
            self.table: dict[int, Beacon] = {}

        def run(self):
            yield self.timeout(self.phase)
            for k in range(ticks):
                self.send(wsp.BROADCAST_ADDR, **_payload(self.id, np.array(self.pos + (0.0,))))
                if k < ticks - 1:
                    yield self.timeout(1.0)

        def on_receive(self, sender, pos, w_k, role, cluster, w_b, accept) -> None:
            self.table[sender] = Beacon(sender, pos, w_k, role, cluster, w_b, accept, self.now)
            count[0] += 1

    sim = wsp.Simulator(until=w.ticks + 1, timescale=0, seed=w.seed)
    for i in range(w.n):
        xy = (float(w.pos[i, 0]), float(w.pos[i, 1]))
        if setup == "add_node":
            node = sim.add_node(BeaconNode, xy)
        else:
            node = BeaconNode(sim, len(sim.nodes), xy)
            sim.nodes.append(node)
        node.logging = False
        node.phase = float(w.phase[i])
    if setup != "add_node":
        direct_neighbor_lists(sim)
    t1 = time.perf_counter()
    c1 = time.process_time()
    sim.run()
    c2 = time.process_time()
    t2 = time.perf_counter()
    return t1 - t0, t2 - t1, c2 - c1, count[0]


def direct_neighbor_lists(sim) -> None:
    """Give every wsnsimpy node the list ``Simulator.add_node`` would have built.

    That list is ``sorted((distance(n.pos, me.pos), n) for n in others)`` with
    wsnsimpy's own ``distance``; building it once per node gives the same list.
    """
    import wsnsimpy.wsnsimpy as wsp

    nodes = sim.nodes
    for me in nodes:
        lst = [(wsp.distance(n.pos, me.pos), n) for n in nodes if n is not me]
        lst.sort()
        me.neighbor_distance_list = lst


def check_direct_setup(w: Workload) -> bool:
    """True if :func:`direct_neighbor_lists` equals ``add_node``'s lists on ``w``."""
    import wsnsimpy.wsnsimpy as wsp

    a = wsp.Simulator(until=1, timescale=0)
    b = wsp.Simulator(until=1, timescale=0)
    for i in range(w.n):
        xy = (float(w.pos[i, 0]), float(w.pos[i, 1]))
        a.add_node(wsp.Node, xy)
        b.nodes.append(wsp.Node(b, i, xy))
    direct_neighbor_lists(b)
    return all(
        [(d, n.id) for d, n in p.neighbor_distance_list]
        == [(d, n.id) for d, n in q.neighbor_distance_list]
        for p, q in zip(a.nodes, b.nodes, strict=True)
    )


# -------------------------------------------------------------- minimal SimPy
def run_simpy(w: Workload) -> tuple[float, float, float, int]:
    """Minimal SimPy: precomputed neighbour lists, one timeout + one callback per delivery."""
    t0 = time.perf_counter()
    env = simpy.Environment()
    nbrs = neighbour_lists(w)
    tables: list[dict[int, Beacon]] = [{} for _ in range(w.n)]
    count = [0]
    ticks = w.ticks
    pos = w.pos

    def receive(dst: int, src: int, d: dict) -> None:
        tables[dst][src] = Beacon(src, d["pos"], d["w_k"], d["role"], d["cluster"], d["w_b"],
                                  d["accept"], env.now)
        count[0] += 1

    def sender(i: int, phase: float):
        yield env.timeout(phase)
        mine = nbrs[i]
        for k in range(ticks):
            d = _payload(i, pos[i].copy())
            for j in mine:
                ev = env.timeout(LATENCY)
                ev.callbacks.append(lambda _e, j=j, d=d: receive(j, i, d))
            if k < ticks - 1:
                yield env.timeout(1.0)

    for i in range(w.n):
        env.process(sender(i, float(w.phase[i])))
    t1 = time.perf_counter()
    c1 = time.process_time()
    env.run()
    c2 = time.process_time()
    t2 = time.perf_counter()
    return t1 - t0, t2 - t1, c2 - c1, count[0]


IMPLEMENTATIONS = {"duavnet": run_duavnet_tables, "duavnet (callback)": run_duavnet,
                   "wsnsimpy": run_wsnsimpy, "simpy": run_simpy}
