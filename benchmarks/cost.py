"""Costs in event-cost units: host-independent ratios for a shared machine (issue 17).

Absolute times differ by host (and by load), so the targets are ratios: the CPU
time of a simulated tick divided by the CPU time of one SimPy process event
measured in the same process (:func:`event_cost`: 200 processes each doing
``yield env.timeout(1)``, best of 3). CPU time (``process_time``) is used on
both sides, so time the process spends waiting for a core does not count.

Side by side with an older version (``--python`` of another venv, e.g. a
``git worktree`` of the baseline commit)::

    .venv/bin/python -m benchmarks.cost --python /tmp/base/.venv/bin/python --seeds 7

runs every seed in a fresh interpreter of each version, alternating, and prints
the median event-costs per tick of both and their ratio.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path


def event_cost(n_procs: int = 200, ticks: int = 50, repeats: int = 3) -> float:
    """CPU seconds of one SimPy process event (best of ``repeats``).

    Each of ``n_procs`` processes yields ``env.timeout(1)`` ``ticks`` times;
    the cost is the CPU time of ``env.run()`` divided by the number of
    timeouts processed.
    """
    import simpy

    best = float("inf")
    for _ in range(repeats):
        env = simpy.Environment()

        def proc(env: simpy.Environment = env):  # noqa: ANN202 - SimPy generator
            for _ in range(ticks):
                yield env.timeout(1)

        for _ in range(n_procs):
            env.process(proc())
        c0 = time.process_time()
        env.run()
        best = min(best, (time.process_time() - c0) / (n_procs * ticks))
    return best


def mission_cost(overrides: list[list], repeats: int = 2) -> dict:
    """One mission (fastest of ``repeats``) in this process, with the event cost around it.

    ``cpu_s`` and ``ec_per_tick`` include building the world (as ``simulation.run``
    does); ``build_cpu_s`` is that part alone, and ``ec_per_tick_run`` the run
    without it (what a long mission converges to; it matters for huge swarms
    run for a few ticks).
    """
    from duavnet.config import build_config
    from duavnet.simulation import Simulation

    cfg = build_config({}, [tuple(o) for o in overrides])
    ec = event_cost()
    cpus, walls, builds = [], [], []
    rec: dict = {}
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        sim = Simulation(cfg)
        c1 = time.process_time()
        rec = sim.run()
        cpus.append(time.process_time() - c0)
        builds.append(c1 - c0)
        walls.append(time.perf_counter() - t0)
        del sim
    ec = min(ec, event_cost())
    import resource

    ticks = float(rec["end_time"])
    best = min(range(repeats), key=cpus.__getitem__)
    cpu, build = cpus[best], builds[best]
    return {"cpu_s": cpu, "wall_s": walls[best], "ticks": ticks, "event_cost_s": ec,
            "ec_per_tick": cpu / ticks / ec, "build_cpu_s": build,
            "ec_per_tick_run": (cpu - build) / ticks / ec, "events": rec["events"],
            "rss_peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
            "duavnet": str(Path(sys.modules["duavnet"].__file__).parent.parent)}


def _worker(spec: str) -> None:
    d = json.loads(spec)
    print(json.dumps(mission_cost(d["overrides"], d.get("repeats", 2))))


def side_by_side(pythons: dict[str, str], overrides: list[list], seeds: int,
                 repeats: int = 2, together: bool = False) -> dict[str, list[dict]]:
    """Per version, the :func:`mission_cost` of every seed, each in a fresh interpreter.

    The versions alternate seed by seed; with ``together`` the versions' runs
    of a seed run at the same time (one process each), which on a machine
    crowded by other work shares out the same conditions to both.
    """
    out: dict[str, list[dict]] = {k: [] for k in pythons}
    for s in range(seeds):
        spec = json.dumps({"overrides": [*overrides, ["sim.seed", s]], "repeats": repeats})
        procs = {}
        for name, py in pythons.items():
            procs[name] = subprocess.Popen(
                [py, str(Path(__file__).resolve()), "--worker", spec],
                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd="/tmp")
            if not together:
                procs[name].wait()
        for name, p in procs.items():
            stdout, stderr = p.communicate()
            if p.returncode != 0:
                raise RuntimeError(stderr[-3000:])
            out[name].append(json.loads(stdout.strip().splitlines()[-1]))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--worker")
    ap.add_argument("--python", help="the other version's interpreter (baseline)")
    ap.add_argument("--seeds", type=int, default=7)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--together", action="store_true",
                    help="run the versions' workers of a seed at the same time")
    ap.add_argument("--json", type=Path, help="also write every run's figures here")
    args = ap.parse_args(argv)
    if args.worker:
        _worker(args.worker)
        return 0
    overrides = []
    for item in args.set:
        k, v = item.split("=", 1)
        overrides.append([k, json.loads(v)])
    pythons = {"this": sys.executable}
    if args.python:  # absolute, not resolved: the workers run in /tmp, and a venv's
        # python is a symlink that must stay the venv's
        pythons = {"baseline": os.path.abspath(args.python), **pythons}
    res = side_by_side(pythons, overrides, args.seeds, args.repeats, args.together)
    if args.json:
        args.json.write_text(json.dumps({"overrides": overrides, "runs": res}, indent=1))
    med, med_run = {}, {}
    for name, runs in res.items():
        trees = sorted({r["duavnet"] for r in runs})
        print(f"{name:9s} = {pythons[name]} (duavnet from {', '.join(trees)})")
    for name, runs in res.items():
        med[name] = statistics.median(r["ec_per_tick"] for r in runs)
        med_run[name] = statistics.median(r["ec_per_tick_run"] for r in runs)
        print(f"{name:9s} event-costs/tick median {med[name]:9.1f}  per seed "
              + " ".join(f"{r['ec_per_tick']:.0f}" for r in runs)
              + f"  (without building the world {med_run[name]:.1f};"
              f" event cost {statistics.median(r['event_cost_s'] for r in runs) * 1e6:.2f} us,"
              f" CPU/tick {statistics.median(r['cpu_s'] / r['ticks'] for r in runs) * 1e3:.3f} ms,"
              f" build CPU {statistics.median(r['build_cpu_s'] for r in runs):.2f} s,"
              f" wall {statistics.median(r['wall_s'] for r in runs):.1f} s,"
              f" peak RSS {max(r['rss_peak_mb'] for r in runs):.0f} MB)")
    if "baseline" in med:
        print(f"ratio this/baseline: {med['this'] / med['baseline']:.3f}"
              f" (without building: {med_run['this'] / med_run['baseline']:.3f})")
    return 0


if __name__ == "__main__":
    # No sys.path change: a worker started with another version's interpreter must
    # import that version's duavnet (its editable install), not this tree's.
    sys.exit(main())
