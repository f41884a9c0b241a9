"""The floor of a vectorised beacon round, beside the per-node data model (issue 17).

``benchmarks.table_floor`` measures the least that duavnet's data model costs
per tick: one Beacon per node into ``D`` receivers' dicts, two passes over
each table. This benchmark measures what a *different* model would cost, one
that duavnet does not have: every dUAV beacons at the same instant of a round
(no random phase, SPEC section 5 fixes one per UAV) and the neighbour tables
are arrays over all directed links, so that a round is a handful of numpy
calls whatever the number of dUAVs. Per round it does:

1. the directed links within range (a k-d tree of the positions);
2. one loss draw per directed link (``--loss``, Bernoulli);
3. the merge of the heard links into the table (a sorted array of link keys
   ``receiver * N + sender`` with the time last heard, merged as two
   sorted runs by a stable sort), and the expiry of links not heard for
   ``--timeout`` rounds;
4. per receiver the largest neighbour weight (what KHOPCA reads) and the
   mean neighbour position (what the flock step reads), by ``reduceat``;
5. one bare Python pass over the nodes (``for i in range(N)`` reading a
   float and an int): the floor of *any* per-node Python decision.

The positions are uniform in a cube sized for the mean degree asked for, and
move a little each round. It prints the CPU per round of steps 1-4 and of
step 5 and their share of the issue-17 budget::

    .venv/bin/python -m benchmarks.round_floor
    .venv/bin/python -m benchmarks.round_floor --case 10000,30 --ticks-per-mission 16000
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np
from scipy.spatial import cKDTree

from benchmarks.table_floor import add_budget_arguments, print_budget

#: (dUAVs, mean degree), as in ``benchmarks.table_floor``.
CASES = ((1000, 6), (1000, 32), (10000, 8), (10000, 30))


def merge_links(keys: np.ndarray, heard: np.ndarray, new: np.ndarray, t: float,
                timeout: float) -> tuple[np.ndarray, np.ndarray]:
    """Merge the links heard at ``t`` into a table of links and drop the expired ones.

    Args:
        keys: The table's link keys (``receiver * N + sender``), sorted, each once.
        heard: Time each link was last heard (tick), aligned with ``keys``.
        new: The keys of the links heard at ``t``, any order, each once.
        t: Now (tick).
        timeout: A link not heard for longer than this expires (tick).

    Returns:
        The new ``(keys, heard)``: sorted, each link once, its latest time.
    """
    new = np.sort(new)
    both = np.concatenate((keys, new))             # two sorted runs
    order = np.argsort(both, kind="stable")        # a merge: the new one last
    both = both[order]
    times = np.concatenate((heard, np.full(new.size, t)))[order]
    last = np.ones(both.size, bool)
    last[:-1] = both[1:] != both[:-1]
    fresh = last & (t - times <= timeout)
    return both[fresh], times[fresh]


def round_floor(n: int, degree: float, rounds: int, loss: float = 0.0,
                timeout: float = 6.0, seed: int = 0) -> tuple[float, float, float]:
    """CPU seconds of one vectorised round and of one bare per-node pass; the mean degree.

    Returns:
        (array steps 1-4 per round, step 5 per round, measured mean degree).
    """
    rng = np.random.default_rng(seed)
    rng_range = 250.0  # u, the default channel.range
    side = (n * 4.0 / 3.0 * math.pi * rng_range ** 3 / degree) ** (1.0 / 3.0)
    pos = rng.random((n, 3)) * side
    weight = rng.integers(0, 10, n).astype(np.float64)
    keys = np.empty(0, np.int64)
    heard = np.empty(0, np.float64)
    tree_entries = []

    def array_round(t: float) -> tuple[np.ndarray, np.ndarray]:
        nonlocal keys, heard
        pairs = cKDTree(pos).query_pairs(rng_range, output_type="ndarray")
        r = np.concatenate((pairs[:, 0], pairs[:, 1]))
        s = np.concatenate((pairs[:, 1], pairs[:, 0]))
        if loss > 0.0:
            kept = rng.random(r.size) >= loss
            r, s = r[kept], s[kept]
        keys, heard = merge_links(keys, heard, r.astype(np.int64) * n + s, t, timeout)
        recv, send = keys // n, keys % n
        starts = np.flatnonzero(np.r_[True, recv[1:] != recv[:-1]])
        top = np.maximum.reduceat(weight[send], starts) if keys.size else np.empty(0)
        count = np.diff(np.r_[starts, keys.size])
        mean = np.add.reduceat(pos[send], starts, axis=0) / count[:, None] if keys.size else pos[:0]
        tree_entries.append(keys.size)
        return top, mean

    def node_pass(top: np.ndarray) -> int:
        best = top.tolist()
        changed = 0
        for i in range(len(best)):
            if best[i] > 4.0:
                changed += 1
        return changed

    for t in (0.0, 1.0):
        array_round(t)
    a = b = 0.0
    for k in range(rounds):
        pos += rng.normal(0.0, 0.8, pos.shape)
        c0 = time.process_time()
        top, _ = array_round(2.0 + k)
        c1 = time.process_time()
        node_pass(top)
        c2 = time.process_time()
        a += c1 - c0
        b += c2 - c1
    return a / rounds, b / rounds, float(np.mean(tree_entries[2:])) / n


def main(argv: list[str] | None = None) -> int:
    """Print one row per case."""
    ap = argparse.ArgumentParser(prog="benchmarks.round_floor", description=__doc__.split("\n")[0])
    ap.add_argument("--case", action="append", metavar="N,D",
                    help="dUAVs and mean degree (repeatable; default: four cases)")
    ap.add_argument("--rounds", type=int, default=5, help="measured rounds per case")
    ap.add_argument("--loss", type=float, default=0.0, help="loss probability per directed link")
    add_budget_arguments(ap)
    args = ap.parse_args(argv)
    cases = [tuple(float(x) for x in c.split(",")) for c in args.case] if args.case else CASES
    budget = print_budget(args)
    print(f"{'dUAVs':>6} {'degree':>6} {'arrays ms':>10} {'ns/entry':>9} {'node pass ms':>13} "
          f"{'of budget':>10}")
    for n, d in cases:
        a, b, deg = round_floor(int(n), d, args.rounds, loss=args.loss)
        print(f"{int(n):>6} {deg:>6.1f} {1000 * a:>10.1f} {1e9 * a / (n * deg):>9.0f} "
              f"{1000 * b:>13.2f} {100 * (a + b) / budget:>9.0f}%")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
