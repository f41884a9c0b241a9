"""Static-world harness for the clustering tests (no movement, hover mission stub)."""

from __future__ import annotations

import math
from typing import Any

import networkx as nx
import numpy as np

from duavnet.cluster_invariants import check_invariants
from duavnet.clusters import ClusterObserver, node_states
from duavnet.config import Config, build_config
from duavnet.protocols.base import ClusteringProtocol, MissionBehaviour
from duavnet.simulation import Simulation


class Frozen(ClusteringProtocol):
    """A clustering that never changes (its state is set by the test)."""

    name = "frozen"

    def on_update(self, now, neighbors):
        pass

    def on_message(self, msg):
        pass


class Hover(MissionBehaviour):
    """Mission stub: no force, no messages (the clustering runs alone)."""

    name = "hover"

    def force(self, now: float) -> np.ndarray:
        return np.zeros(3)


def static_config(n: int, *, size: float = 50.0, n_branches: int = 3, seed: int = 0,
                  protocol: dict[str, Any] | None = None, channel: dict[str, Any] | None = None,
                  faults: list[dict[str, Any]] | None = None, max_time: float = 100000.0,
                  stable_window: float = 50.0) -> Config:
    """dUAVs uniform in a cube of edge ``size`` that never move; mUAV parked likewise."""
    data: dict[str, Any] = {
        "zone": {"size": [size, size, size]},
        "swarm": {"n_duavs": n, "n_branches": n_branches, "speed": 1e-9, "wobble_radius": 0.0,
                  "deployment": "uniform"},
        "muav": {"speed": 1e-9, "wobble_radius": 0.0},
        "sim": {"seed": seed, "max_time": max_time, "stable_window": stable_window},
        "protocol": dict(protocol or {}),
        "channel": dict(channel or {}),
    }
    if faults:
        data["faults"] = faults
    return build_config(data)


class StaticRun:
    """A Simulation driven step by step (as ``Simulation.run`` starts it), missions stubbed."""

    def __init__(self, cfg: Config) -> None:
        self.cfg = cfg
        self.sim = sim = Simulation(cfg)
        for node in sim.nodes:
            node.set_mission(Hover(node, node.protocol))
        sim.start()
        self.observer = next(o for o in sim.observers if isinstance(o, ClusterObserver))

    @property
    def now(self) -> float:
        return float(self.sim.env.now)

    def run_until(self, t: float) -> None:
        if t > self.now:
            self.sim.env.run(until=t)

    def protocols(self) -> list[Any]:
        return [node.protocol for node in self.sim.nodes]

    def busy(self) -> bool:
        """Control messages still waiting for their ARQ acknowledgement."""
        return any(node.alive and p.arq.pending for node, p in
                   zip(self.sim.nodes, self.protocols(), strict=True))

    def last_change(self) -> float:
        return max((p.changed_at for p in self.protocols()), default=0.0)

    def run_to_quiescence(self, start: float, quiet: float, limit: float,
                          chunk: float = 5.0) -> float:
        """Run until no public state changed for ``quiet`` ticks and no ARQ is pending.

        The quiet stretch counts from ``start`` at the earliest (a fault just
        before ``start`` takes a neighbour timeout to be noticed). Returns the
        time reached; raises AssertionError if ``limit`` is hit first.
        """
        self.run_until(start)
        while True:
            if self.now - max(self.last_change(), start) >= quiet and not self.busy():
                return self.now
            if self.now >= limit:
                raise AssertionError(
                    f"no quiescence by t={self.now}: last change at {self.last_change()}")
            self.run_until(min(limit, self.now + chunk))

    def states(self):
        return node_states(self.sim)

    def invariants(self, chains: bool = True) -> list[str]:
        cfg = self.cfg
        n_b = cfg.swarm.n_branches if chains else None  # the baseline has no n_B limit
        return check_invariants(self.states(), n_b, cfg.khopca_max, chains)

    def graph(self) -> nx.Graph:
        """The true communication graph of the alive dUAVs (unit disk, no active cut)."""
        sim = self.sim
        pos = sim.kin.pos[: sim.n]
        alive = [i for i in range(sim.n) if sim.nodes[i].alive]
        g = nx.Graph()
        g.add_nodes_from(alive)
        cuts = sim.fault_schedule.active_cuts if sim.fault_schedule is not None else frozenset()
        r = self.cfg.channel.range
        for a in alive:
            for b in alive:
                if a < b and np.linalg.norm(pos[a] - pos[b]) <= r and (a, b) not in cuts:
                    g.add_edge(a, b)
        return g

    def record(self) -> dict[str, Any]:
        return self.observer.record()


def khopca_expected(g: nx.Graph, heads: set[int], max_w: int, min_w: int = 0) -> dict[int, int]:
    """KHOPCA fixed point: MAX minus the hop distance to the nearest CH, floored at MIN."""
    dist = nx.multi_source_dijkstra_path_length(g, heads) if heads else {}
    return {v: max(min_w, max_w - dist[v]) if v in dist else min_w for v in g.nodes}


def finite(x: float) -> bool:
    return isinstance(x, (int, float)) and math.isfinite(x)


class FakeNode:
    """A NodeAPI stand-in recording what a protocol sends (no channel, no simulation)."""

    def __init__(self, node_id: int, cfg: Config, pos=(0.0, 0.0, 0.0)) -> None:
        import simpy

        self.id = node_id
        self.cfg = cfg
        self.env = simpy.Environment()
        self.rng = np.random.default_rng(0)
        self.alive = True
        self._pos = np.asarray(pos, dtype=float)
        self.sent: list[tuple[int, str, dict[str, Any]]] = []
        self.events: list[tuple[str, dict[str, Any]]] = []

    @property
    def now(self) -> float:
        return float(self.env.now)

    @property
    def position(self) -> np.ndarray:
        return self._pos

    def neighbors(self):
        return {}

    def send(self, dst: int, kind: str, **data: Any) -> None:
        self.sent.append((dst, kind, dict(data)))

    def broadcast(self, kind: str, **data: Any) -> None:
        self.sent.append((-1, kind, dict(data)))

    def event(self, kind: str, **detail: Any) -> None:
        self.events.append((kind, detail))

    def muav_estimate(self):
        return np.zeros(3), None, 0.0

    def take(self, kind: str | None = None) -> list[tuple[int, str, dict[str, Any]]]:
        """Sent messages (of one kind), clearing the log."""
        out = [m for m in self.sent if kind is None or m[1] == kind]
        self.sent = [m for m in self.sent if not (kind is None or m[1] == kind)]
        return out


def beacon(node_id: int, *, pos=(0.0, 0.0, 0.0), w_k: int = 0, role: str = "UAV",
           cluster: int = -1, w_b: int = 0, accept: bool = False, heard_at: float = 0.0):
    from duavnet.messages import Beacon

    return Beacon(node_id, np.asarray(pos, dtype=float), w_k, role, cluster, w_b, accept,
                  heard_at)


def message(kind: str, src: int, dst: int, **data: Any):
    """A received message; ``data`` is its payload (``t`` included, as the protocols send it)."""
    from duavnet.messages import Message

    return Message(kind, src, dst, data, float(data.get("t", 0.0)), 0)


def frozen_sim(*overrides: str, n: int = 4) -> tuple[Simulation, list[Frozen]]:
    """A world of ``n`` dUAVs in one range whose protocols are :class:`Frozen` (set by hand)."""
    from duavnet.config import load_config

    sim = Simulation(load_config(overrides=[f"swarm.n_duavs={n}", "channel.range=1000",
                                            *overrides]))
    protos = []
    for node in sim.nodes:
        p = Frozen(node)
        node.set_protocol(p)
        protos.append(p)
    return sim, protos


def place(sim: Simulation, i: int, pos: Any) -> None:
    """Put UAV ``i`` at ``pos`` (its anchor follows) and drop the cached geometry."""
    sim.kin.pos[i] = pos
    sim.kin.anchor[i] = np.asarray(pos, float) - sim.kin.offset[i]
    sim.kin.moved()


def set_muav(sim: Simulation, pos: Any, prev: Any = None, t: float = 0.0) -> None:
    """Put the mUAV at ``pos`` and make it the monitor's latest sample (``prev`` one tick back)."""
    place(sim, sim.n, pos)
    sim.monitor.latest = (t, np.asarray(pos, float))
    sim.monitor.previous = None if prev is None else (t - 1.0, np.asarray(prev, float))
