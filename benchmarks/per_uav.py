"""CPU per dUAV and tick against the swarm's size at a constant density (issue 17).

At a constant density (zone ``500 (n/20)^(1/3)`` u) the work per dUAV and
tick is about the same at any size: the same degree, the same messages.
Its CPU is not: above some 2000 dUAVs the run's long-lived state (tables,
nodes, beacons) no longer fits the last-level cache beside each step's
temporaries, and the cost per dUAV-tick climbs (session 17: 9.2 us at
1000-2000 dUAVs, 11.6 at 3000, 14.5 at 5000, about 19.5 at 10 000; callgrind
with a simulated 32 MB cache counted 13.6 misses per dUAV-tick at 1000 and
163 at 10 000, for 1.23x the instructions). This benchmark prints that curve:
each size runs in a fresh process (its memory alone), untimed to ``--start``,
then timed to ``--end``, beside the event cost of that process::

    .venv/bin/python -m benchmarks.per_uav
    .venv/bin/python -m benchmarks.per_uav --sizes 1000,10000 --start 100 --end 200

Its sizes run one after the other; the 10 000-dUAV window takes about a
minute. The numbers are CPU time, so another memory-heavy program on the host
moves them.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys


def _worker(n: int, seed: int, start: float, end: float) -> dict:
    """One size's window and the event cost, in this process."""
    from benchmarks.cost import event_cost
    from benchmarks.late import window

    ec = event_cost()
    got = window(n, seed, start, end)
    got["event_cost_us"] = 1e6 * ec
    return got


def main(argv: list[str] | None = None) -> int:
    """Run every size in its own process and print one table."""
    ap = argparse.ArgumentParser(prog="benchmarks.per_uav", description=__doc__.split("\n")[0])
    ap.add_argument("--worker", help=argparse.SUPPRESS)
    ap.add_argument("--sizes", default="1000,2000,3000,5000,10000",
                    help="dUAV counts, comma-separated (default: %(default)s)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--start", type=float, default=100.0, help="untimed run-up (tick)")
    ap.add_argument("--end", type=float, default=300.0, help="end of the timed window (tick)")
    args = ap.parse_args(argv)
    if args.worker:
        n, seed, start, end = json.loads(args.worker)
        print(json.dumps(_worker(n, seed, start, end)))
        return 0
    try:
        sizes = [int(s) for s in args.sizes.split(",")]
    except ValueError:
        print(f"--sizes {args.sizes!r}: expected dUAV counts separated by commas, e.g. 1000,5000",
              file=sys.stderr)
        return 2
    if not sizes or min(sizes) < 1 or not 0.0 < args.start < args.end:
        print("--sizes must be positive counts and 0 < --start < --end", file=sys.stderr)
        return 2
    print(f"seed {args.seed}, window t = {args.start:g} .. {args.end:g}, constant density")
    print(f"{'dUAVs':>7} {'ms/tick':>9} {'us/dUAV-tick':>13} {'ec/dUAV-tick':>13} {'x first':>8}")
    first = None
    for n in sizes:
        spec = json.dumps([n, args.seed, args.start, args.end])
        out = subprocess.run([sys.executable, "-m", "benchmarks.per_uav", "--worker", spec],
                             capture_output=True, text=True, check=True)
        r = json.loads(out.stdout.strip().splitlines()[-1])
        per = 1000.0 * r["cpu_ms_per_tick"] / n  # us per dUAV-tick
        ec = per / r["event_cost_us"]
        first = ec if first is None else first
        print(f"{n:>7} {r['cpu_ms_per_tick']:>9.1f} {per:>13.2f} {ec:>13.2f} {ec / first:>8.2f}",
              flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
