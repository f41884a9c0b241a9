"""CPU per tick of a late window of a large mission, side by side with another version (issue 17).

Most of a large mission is its late phase: the dUAVs outside clusters have
flocked together and the mean degree has risen from about 7 to about 30
(1000 dUAVs: by t = 1800), so the cost of a tick is dominated by the work per
neighbour entry. A run from t = 0 says little about it. This benchmark runs
the mission untimed to ``--start``, then times ``--start`` .. ``--end`` (CPU,
``process_time``) and prints the CPU per tick with the events of the loop,
which must be the same for both versions. With ``--python`` the other
version's worker runs at the same time, so both see the same load::

    .venv/bin/python -m benchmarks.late --python ../base/.venv/bin/python
    .venv/bin/python -m benchmarks.late --n 1000 --start 1800 --end 2000 --seed 0

The run-up to t = 1800 at 1000 dUAVs takes about 100 s of CPU.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path
from typing import Any


def build(n: int, seed: int, at: float) -> Any:
    """Run ``n`` dUAVs (zone ``500 (n/20)^(1/3)`` u, seed ``seed``) untimed to ``at``; the run."""
    from duavnet.config import build_config
    from duavnet.simulation import Simulation

    z = round(500 * (n / 20) ** (1 / 3), 3)
    cfg = build_config({}, [("swarm.n_duavs", n), ("zone.size", [z, z, z]),
                            ("sim.max_time", 20000.0), ("sim.seed", seed)])
    try:
        sim = Simulation(cfg, keep_events=False)
    except TypeError:  # a version from before the event tally
        sim = Simulation(cfg)
    sim.start()
    sim.env.run(until=at)
    return sim


def window(n: int, seed: int, start: float, end: float) -> dict:
    """Run ``n`` dUAVs untimed to ``start`` (:func:`build`); time ``start .. end``."""
    sim = build(n, seed, start)
    c0 = time.process_time()
    sim.env.run(until=end)
    cpu = time.process_time() - c0
    return {"cpu_ms_per_tick": 1000.0 * cpu / (end - start),
            "events": sim.env.events_processed, "done": bool(sim._done.triggered),
            "duavnet": str(Path(sys.modules["duavnet"].__file__).parent.parent)}


def main(argv: list[str] | None = None) -> int:
    """Time the window in one worker per version, at the same time, and print a table."""
    ap = argparse.ArgumentParser(prog="benchmarks.late", description=__doc__.split("\n")[0])
    ap.add_argument("--worker", help=argparse.SUPPRESS)
    ap.add_argument("--python", help="the other version's interpreter (baseline)")
    ap.add_argument("--n", type=int, default=1000, help="dUAVs")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--start", type=float, default=1800.0, help="untimed run-up (tick)")
    ap.add_argument("--end", type=float, default=2000.0, help="end of the timed window (tick)")
    args = ap.parse_args(argv)
    if args.worker:
        print(json.dumps(window(**json.loads(args.worker))))
        return 0
    # imported here, not at the top: a worker runs this file as a script, with no
    # ``benchmarks`` package on its path (it must import its own interpreter's duavnet)
    from benchmarks.versions import interpreters, ratio_line

    if not args.start < args.end:
        print(f"--start {args.start:g} must be before --end {args.end:g}", file=sys.stderr)
        return 2
    spec = json.dumps({"n": args.n, "seed": args.seed, "start": args.start, "end": args.end})
    pythons = interpreters(args.python)
    script = str(Path(__file__).resolve())
    # run as a script, a worker has benchmarks/ on sys.path, not this tree: it imports its
    # own interpreter's duavnet (as benchmarks/cost.py's workers do)
    procs = {name: subprocess.Popen([py, script, "--worker", spec], stdout=subprocess.PIPE,
                                    text=True)
             for name, py in pythons.items()}
    rows = {}
    for name, proc in procs.items():
        out, _ = proc.communicate()
        if proc.returncode != 0:
            print(f"{name}: the worker failed (exit {proc.returncode})", file=sys.stderr)
            return 1
        rows[name] = json.loads(out.strip().splitlines()[-1])
    print(f"{args.n} dUAVs, seed {args.seed}, window t = {args.start:g} .. {args.end:g}")
    for name, r in rows.items():
        print(f"{name:<9} {r['cpu_ms_per_tick']:>9.2f} ms CPU/tick  events {r['events']}  "
              f"(duavnet from {r['duavnet']})")
    ratio = ratio_line(rows, "cpu_ms_per_tick")
    if ratio:
        print(ratio)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
