"""Invariant monitor over many missions, and its cost per tick.

``python -m benchmarks.invariants --runs 100 --jobs 2 [--set KEY=VALUE ...]``
runs seeds ``0..runs-1`` with ``sim.check_invariants = true`` and prints the
structural violation episodes (each with its time, node and invariant), the
quiet-time balance checks and how many failed, and the CHs found short of
``n_B`` branches. ``--cost K`` also times ``K`` seeds with the monitor off and
on (CPU time of the process, interleaved, fastest of ``--repeat``) and prints
the cost per tick.
"""

from __future__ import annotations

import argparse
import time
from collections import Counter
from concurrent.futures import ProcessPoolExecutor
from typing import Any

from duavnet.config import load_config


def _one(args: tuple[int, tuple[str, ...]]) -> dict[str, Any]:
    from duavnet.simulation import Simulation

    seed, sets = args
    cfg = load_config(overrides=[*sets, "sim.check_invariants=true"], seed=seed)
    sim = Simulation(cfg)
    rec = sim.run()
    mon = next(o for o in sim.observers if type(o).__name__ == "InvariantMonitor")
    return {"seed": seed, "end": rec["end_time"], "success": rec["success"],
            "log": [e for e in mon.log if e[2] != "balance"],
            "balance": [e for e in mon.log if e[2] == "balance"],
            "quiet_checks": rec["quiet_checks"], "quiet_violations": rec["quiet_violations"],
            "quiet_short_ch": rec["quiet_short_ch"]}


def _timed(args: tuple[int, tuple[str, ...], bool]) -> tuple[float, float]:
    from duavnet.simulation import Simulation

    seed, sets, on = args
    cfg = load_config(overrides=[*sets, f"sim.check_invariants={str(on).lower()}"], seed=seed)
    sim = Simulation(cfg)
    t0 = time.process_time()
    rec = sim.run()
    return time.process_time() - t0, rec["end_time"] / cfg.sim.dt


def main(argv: list[str] | None = None) -> int:
    """Run the missions and print the summary (exit 1 if a structural violation was seen)."""
    ap = argparse.ArgumentParser(prog="python -m benchmarks.invariants", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=100)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--cost", type=int, default=0, metavar="K",
                    help="also time K seeds with the monitor off and on")
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args(argv)
    sets = tuple(a.set)
    seeds = range(a.first_seed, a.first_seed + a.runs)
    t0 = time.perf_counter()
    rows = []
    with ProcessPoolExecutor(a.jobs) as ex:
        for r in ex.map(_one, [(s, sets) for s in seeds]):
            rows.append(r)
            for t, node, inv, detail in r["log"]:
                print(f"seed {r['seed']:4d} t={t:9.3f} node {node:3d} {inv}: {detail}", flush=True)
    by_inv = Counter(e[2] for r in rows for e in r["log"])
    n_viol = sum(len(r["log"]) for r in rows)
    print(f"{len(rows)} runs ({' '.join(sets) or 'defaults'}), {time.perf_counter() - t0:.0f} s: "
          f"{n_viol} structural violation episodes in {sum(1 for r in rows if r['log'])} runs "
          f"{dict(by_inv)}; quiet checks {sum(r['quiet_checks'] for r in rows)}, failed "
          f"{sum(r['quiet_violations'] for r in rows)} (in "
          f"{sum(1 for r in rows if r['quiet_violations'])} runs), with a CH short of n_B "
          f"{sum(r['quiet_short_ch'] for r in rows)}; success {sum(r['success'] for r in rows)}"
          f"/{len(rows)}; ticks simulated {sum(r['end'] for r in rows):.0f}")
    for r in rows:
        for t, _, _, detail in r["balance"][:2]:
            print(f"  balance seed {r['seed']} t={t:.1f}: {detail}")
    if a.cost:
        jobs = [(s, sets, on) for s in range(a.cost) for _ in range(a.repeat)
                for on in (False, True)]
        res: dict[tuple[int, bool], float] = {}
        ticks: dict[int, float] = {}
        with ProcessPoolExecutor(1) as ex:  # one at a time: the timings do not compete
            for (s, _, on), (cpu, nt) in zip(jobs, ex.map(_timed, jobs), strict=True):
                res[(s, on)] = min(res.get((s, on), float("inf")), cpu)
                ticks[s] = nt
        off = sum(res[(s, False)] for s in range(a.cost))
        on = sum(res[(s, True)] for s in range(a.cost))
        nt = sum(ticks.values())
        print(f"cost: {a.cost} seeds x {a.repeat} (fastest, CPU time): off "
              f"{1e3 * off / nt:.3f} ms/tick, on {1e3 * on / nt:.3f} ms/tick, "
              f"+{100 * (on / off - 1):.1f} %")
    return 1 if n_viol else 0


if __name__ == "__main__":
    raise SystemExit(main())
