"""Scenario runs for the property tests: a stormy phase, then calm until quiescence.

The invariant monitor (``sim.check_invariants``) runs throughout.

Stormy phase (``0 <= t < storm``): the configured loss model (Bernoulli or
Gilbert-Elliott), latency jitter, kills, link cuts, and motion (every dUAV
drifts at a constant velocity of its own). At ``storm`` the test switches the
world calm: loss off, fixed latency, every dUAV stops. Faults all lie inside
the stormy phase. Then the run continues until no protocol state changed for a
while and no control message awaits its ARQ acknowledgement.

The scenario is a plain dict (drawn by hypothesis in the tests) so a failing
example prints as something one can paste back.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
from cluster_helpers import StaticRun, static_config
from hypothesis import strategies as st
from khopca_oracle import UpdateLog, replay

from duavnet.channels.latency import FixedLatency
from duavnet.channels.loss import NoLoss
from duavnet.invariants import InvariantMonitor
from duavnet.protocols.base import MissionBehaviour


class Drift(MissionBehaviour):
    """Mission stub: a constant velocity per dUAV (set by the test), nothing else."""

    name = "drift"

    def __init__(self, node, protocol, velocity: np.ndarray) -> None:
        super().__init__(node, protocol)
        self.velocity = velocity

    def force(self, now: float) -> np.ndarray:
        return self.velocity


@st.composite
def scenarios(draw, max_n: int = 14, protocol: str | None = None, storm_max: float = 40.0):
    """A small swarm, a stormy phase of loss/jitter/faults/motion, and its parameters."""
    n = draw(st.integers(2, max_n))
    loss = draw(st.sampled_from(["none", "bernoulli", "bernoulli", "gilbert_elliott"]))
    sc: dict[str, Any] = dict(
        n=n,
        protocol=protocol or draw(st.sampled_from(["balanced", "balanced", "khopca"])),
        size=draw(st.sampled_from([50.0, 50.0, 120.0, 200.0])),
        n_branches=draw(st.integers(1, 4)),
        seed=draw(st.integers(0, 2**20)),
        khopca_max=draw(st.sampled_from([0, 0, 6])),
        timeout=draw(st.sampled_from([3.0, 6.0])),
        loss=loss,
        loss_p=draw(st.sampled_from([0.1, 0.3, 0.5])) if loss == "bernoulli" else 0.0,
        jitter=draw(st.sampled_from([0.0, 0.0, 0.2, 0.4])),
        speed=draw(st.sampled_from([0.0, 0.0, 0.5, 1.5])),
        storm=draw(st.floats(10.0, storm_max)),
    )
    faults = []
    storm = sc["storm"]
    for _ in range(draw(st.integers(0, 3))):
        a = draw(st.integers(0, n - 1))
        b = draw(st.integers(0, n - 1).filter(lambda x, a=a: x != a))
        at = draw(st.floats(1.0, storm - 1.0))
        until = draw(st.floats(at + 0.5, storm))
        faults.append({"kind": "cut_link", "at": at, "until": until, "nodes": [a, b]})
    for _ in range(draw(st.integers(0, min(2, n - 1)))):
        faults.append({"kind": "kill", "at": draw(st.floats(1.0, storm)),
                       "node": draw(st.integers(0, n - 1))})
    sc["faults"] = faults
    return sc


def config(sc: dict[str, Any]):
    """The run configuration of a scenario."""
    channel: dict[str, Any] = {"loss": sc["loss"]}
    if sc["loss"] == "bernoulli":
        channel["loss_p"] = sc["loss_p"]
    elif sc["loss"] == "gilbert_elliott":  # bursts of ~3 messages, ~9 % lost overall
        channel.update(ge_p_good_to_bad=0.05, ge_p_bad_to_good=0.33, ge_loss_bad=0.7)
    if sc["jitter"] > 0:
        channel.update(latency_model="distance", jitter="uniform", jitter_scale=sc["jitter"])
    cfg = static_config(sc["n"], size=sc["size"], n_branches=sc["n_branches"], seed=sc["seed"],
                        protocol={"name": sc["protocol"], "khopca_max": sc["khopca_max"],
                                  "neighbor_timeout": sc["timeout"], "repair_branches": True},
                        channel=channel, faults=sc["faults"])
    cfg = replace(cfg, sim=replace(cfg.sim, check_invariants=True))
    if sc["speed"] > 0:
        cfg = replace(cfg, swarm=replace(cfg.swarm, speed=sc["speed"]))
    return cfg


class ChaosRun(StaticRun):
    """A :class:`StaticRun` with drifting dUAVs, an oracle log and a calm switch."""

    def __init__(self, sc: dict[str, Any], cfg=None) -> None:
        self.sc = sc
        cfg = cfg if cfg is not None else config(sc)
        super().__init__(cfg)
        sim = self.sim
        self.log = UpdateLog.attach(sim)
        if sc["speed"] > 0:
            rng = np.random.default_rng(sc["seed"])  # the test's own stream, not the run's
            for node in sim.nodes:
                v = rng.normal(size=3)
                v *= sc["speed"] / np.linalg.norm(v)
                node.mission = Drift(node, node.protocol, v)

    def calm(self) -> None:
        """Loss off, fixed latency, every UAV stopped."""
        sim = self.sim
        ch = sim.network.channel
        self._stormy = (ch.loss, ch.latency, sim.kin.vmax.copy())
        ch.loss = NoLoss(self.cfg.channel, sim.random.channel)
        ch.latency = FixedLatency(self.cfg.channel, sim.random.channel)
        sim.kin.vmax[:] = 0.0

    def storm_again(self) -> None:
        """Back to the configured loss, latency and speeds (after :meth:`calm`)."""
        sim = self.sim
        ch = sim.network.channel
        ch.loss, ch.latency, vmax = self._stormy
        sim.kin.vmax[:] = vmax

    def quiesce(self, start: float) -> float:
        """Run until quiescence (counted from ``start``); returns the time reached."""
        cfg = self.cfg
        pc = cfg.protocol
        quiet = 3 * pc.neighbor_timeout * pc.beacon_interval + 10
        return self.run_to_quiescence(start, quiet=quiet, limit=start + 6 * cfg.khopca_max + 400)

    def storm_then_calm(self) -> float:
        """Run the stormy phase, calm the world, run to quiescence; returns the time reached."""
        storm = self.sc["storm"]
        self.run_until(storm)
        self.calm()
        return self.quiesce(storm + 1.0)

    def structural_violations(self) -> list[tuple[float, int, str, str]]:
        """The invariant monitor's structural violations so far (``sim.check_invariants``)."""
        mon = next(o for o in self.sim.observers if isinstance(o, InvariantMonitor))
        return [e for e in mon.log if e[2] != "balance"]

    def oracle(self):
        """The oracle's replay of this run's updates."""
        return replay(self.log, self.sim.n, self.cfg.khopca_max,
                      balanced=self.cfg.protocol.name == "balanced")
