"""Clustering convergence time and message overhead under Bernoulli loss.

Two scenarios, each for loss p in {0, 0.1, 0.2}, ``--seeds`` seeds, and each
neighbour timeout in ``--timeouts`` (beacon intervals; 3 is the SPEC default):

- ``mission``: the default configuration (20 dUAVs, side deployment, the paper
  mission moving them), run until the mUAV leaves the zone;
- ``static``: 20 dUAVs that never move, all within range of each other (a
  50 u cube), run for 400 ticks: the clustering alone on a connected swarm.

Printed per row: runs that converged (``convergence_time`` finite), the median
and maximum convergence time, the mean number of messages sent per run by kind
(ARQ_ACK included; BEACON separately) and, for the static scenario, per 100 ticks.

Usage: ``python benchmarks/clustering_loss.py [--seeds 10] [--timeouts 3 6] [--jobs 2]``
"""

from __future__ import annotations

import argparse
import math
import statistics
from concurrent.futures import ProcessPoolExecutor

from duavnet.config import build_config
from duavnet.simulation import Simulation

KINDS = ("JOIN_REQ", "JOIN_ACK", "JOIN_NACK", "CM", "BM_A", "BM_D", "LEAVE", "ARQ_ACK")
LOSSES = (0.0, 0.1, 0.2)


def config(scenario: str, loss: float, timeout: float, seed: int):
    data = {
        "channel": {"loss": "bernoulli" if loss else "none", "loss_p": loss},
        "protocol": {"neighbor_timeout": timeout},
        "sim": {"seed": seed},
    }
    if scenario == "static":
        data["zone"] = {"size": [50.0, 50.0, 50.0]}
        data["swarm"] = {"speed": 1e-9, "wobble_radius": 0.0, "deployment": "uniform"}
        data["muav"] = {"speed": 1e-9, "wobble_radius": 0.0}
        data["sim"]["max_time"] = 400.0
    return build_config(data)


def one(args: tuple[str, float, float, int]) -> dict:
    scenario, loss, timeout, seed = args
    rec = Simulation(config(scenario, loss, timeout, seed)).run()
    out = {k: rec[k] for k in ("convergence_time", "end_time", "success", "clusters_end",
                               "clusterless_end", "rebalance_events", "balance_violations")}
    for k in KINDS + ("BEACON",):
        out[k] = rec.get(f"sent_{k}", 0)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--timeouts", type=float, nargs="+", default=[3.0, 6.0])
    ap.add_argument("--scenarios", nargs="+", default=["mission", "static"])
    ap.add_argument("--jobs", type=int, default=2)
    a = ap.parse_args()
    grid = [(s, p, t, seed) for s in a.scenarios for t in a.timeouts for p in LOSSES
            for seed in range(a.seeds)]
    with ProcessPoolExecutor(a.jobs) as ex:
        results = list(ex.map(one, grid))
    rows: dict[tuple[str, float, float], list[dict]] = {}
    for key, r in zip(grid, results, strict=True):
        rows.setdefault(key[:3], []).append(r)
    head = (f"{'scenario':8} {'nt':>3} {'loss':>4} {'conv':>5} {'t_med':>6} {'t_max':>6} "
            f"{'rebal':>5} {'end':>6} " + " ".join(f"{k:>9}" for k in KINDS) + f" {'BEACON':>7}")
    print(head)
    for (s, p, t), rs in rows.items():
        conv = [r["convergence_time"] for r in rs if math.isfinite(r["convergence_time"])]
        med = statistics.median(conv) if conv else math.nan
        mx = max(conv) if conv else math.nan
        mean = {k: statistics.mean(r[k] for r in rs) for k in KINDS + ("BEACON",)}
        end = statistics.mean(r["end_time"] for r in rs)
        reb = statistics.mean(r["rebalance_events"] for r in rs)
        print(f"{s:8} {t:3.0f} {p:4.1f} {len(conv):2d}/{len(rs):<2d} {med:6.0f} {mx:6.0f} "
              f"{reb:5.1f} {end:6.0f} " + " ".join(f"{mean[k]:9.0f}" for k in KINDS)
              + f" {mean['BEACON']:7.0f}")


if __name__ == "__main__":
    main()
