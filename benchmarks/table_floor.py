"""The floor of the neighbour-table work per tick, in the data model duavnet uses (issue 17).

Every dUAV keeps its neighbours' last BEACONs in a dict (id -> Beacon). Whatever
else a tick costs, each BEACON is one Beacon object that reaches ``D``
receivers, each receiver merges what it received into its dict, and each
reader goes over its entries at least twice (the KHOPCA weights, the flock
positions). This benchmark does only that, with no protocol, mobility or
event loop: one Beacon per node and tick, appended as one shared pair to each
of ``D`` random receivers' pending lists, merged by ``dict.update``, then one
pass for the largest weight and one list of the positions per node, every
node in a random order (the beacon phases are random, so are the receivers'
ids: neighbours in space are not neighbours in memory).

It prints the CPU per tick and per table entry, and what share of a tick's
budget that is for a mission of ``--ticks-per-mission`` ticks in
``--minutes`` minutes (the issue-17 target: 10 000 dUAVs in 30 minutes)::

    .venv/bin/python -m benchmarks.table_floor
    .venv/bin/python -m benchmarks.table_floor --case 10000,30 --ticks-per-mission 6000
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from duavnet.messages import Beacon

#: (dUAVs, receivers per BEACON): a 1000- and a 10 000-dUAV swarm early (mean
#: degree 6-8) and late (about 30, when the dUAVs outside clusters have flocked).
CASES = ((1000, 6), (1000, 32), (10000, 8), (10000, 30))


def floor_per_tick(n: int, degree: int, ticks: int, seed: int = 0) -> float:
    """CPU seconds of one tick of the bare table work (mean of ``ticks`` after two warm ones)."""
    rng = np.random.default_rng(seed)
    receivers = [rng.choice(n, degree, replace=False).tolist() for _ in range(n)]
    pending: list[list[tuple[int, Beacon]]] = [[] for _ in range(n)]
    tables: list[dict[int, Beacon]] = [{} for _ in range(n)]
    pos = rng.random((n, 3))
    order = rng.permutation(n).tolist()

    def tick(t: float) -> None:
        rows = list(pos.copy())
        for s in order:
            item = (s, Beacon(s, rows[s], 1, "UAV", -1, 0, True, t + 0.05, None))
            for r in receivers[s]:
                pending[r].append(item)
        for r in order:
            got, table = pending[r], tables[r]
            table.update(got)
            got.clear()
            top = 0
            for b in table.values():
                if b.w_k > top:
                    top = b.w_k
            _ = [b.pos for b in table.values()]

    tick(0.0)
    tick(1.0)
    c0 = time.process_time()
    for k in range(ticks):
        tick(2.0 + k)
    return (time.process_time() - c0) / ticks


def add_budget_arguments(ap: argparse.ArgumentParser) -> None:
    """The mission's CPU budget options (``--minutes``, ``--ticks-per-mission``) of a floor."""
    ap.add_argument("--minutes", type=float, default=30.0, help="the mission's CPU budget")
    ap.add_argument("--ticks-per-mission", type=float, default=6000.0,
                    help="simulated ticks of the mission (a 1000-dUAV mission lasts about 6000)")


def print_budget(args: argparse.Namespace) -> float:
    """Print the budget line of :func:`add_budget_arguments`' options; the budget per tick (s)."""
    budget = 60.0 * args.minutes / args.ticks_per_mission
    print(f"budget per tick: {1000 * budget:.0f} ms ({args.minutes:g} min / "
          f"{args.ticks_per_mission:g} ticks)")
    return budget


def main(argv: list[str] | None = None) -> int:
    """Print one row per case."""
    ap = argparse.ArgumentParser(prog="benchmarks.table_floor", description=__doc__.split("\n")[0])
    ap.add_argument("--case", action="append", metavar="N,D",
                    help="dUAVs and receivers per BEACON (repeatable; default: four cases)")
    ap.add_argument("--ticks", type=int, default=5, help="measured ticks per case")
    add_budget_arguments(ap)
    args = ap.parse_args(argv)
    cases = [tuple(int(x) for x in c.split(",")) for c in args.case] if args.case else CASES
    budget = print_budget(args)
    print(f"{'dUAVs':>6} {'degree':>6} {'ms/tick':>8} {'ns/entry':>9} {'of budget':>10}")
    for n, d in cases:
        c = floor_per_tick(n, d, args.ticks)
        print(f"{n:>6} {d:>6} {1000 * c:>8.1f} {1e9 * c / (n * d):>9.0f} {100 * c / budget:>9.0f}%")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
