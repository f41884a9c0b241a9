"""Link-break detection under beacon loss: false breaks vs detection delay.

One directed link, beacons every ``protocol.beacon_interval`` = 1 tick with a
random phase, each lost with probability ``p`` (Bernoulli, as
``channel.loss = "bernoulli"``), read by the real
:class:`duavnet.neighbors.NeighborTable` at the receiver's own update times
(every tick, another random phase), as the protocols read it. For each
neighbour timeout ``k`` (beacon intervals) and loss ``p``:

- ``false/1000``: false link breaks per 1000 ticks of a link that is up (the
  neighbour drops out of the table although it never left): a run of lost
  beacons long enough to expire the entry. About ``1000 (1 - p) p^k``.
- ``delay``: mean time from the moment the neighbour really leaves (goes out
  of range) to the first update that no longer lists it (tick). About
  ``k - p / (1 - p)``: the entry expires ``k`` after the last reception, and
  with loss that reception is on average ``p / (1 - p)`` beacons older.

Usage: ``python benchmarks/link_breaks.py [--ticks 200000] [--trials 2000]``
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from duavnet.messages import Beacon
from duavnet.neighbors import NeighborTable
from duavnet.rng import RunRandom

TIMEOUTS = (3, 4, 5, 6, 7, 8)
LOSSES = (0.0, 0.1, 0.2, 0.3, 0.5)
_POS = np.zeros(3)


def _beacon(t: float) -> Beacon:
    return Beacon(1, _POS, 0, "UAV", -1, 0, False, t)


def false_breaks(k: int, p: float, ticks: int, rng: np.random.Generator) -> float:
    """False breaks per 1000 ticks of a link that stays up for ``ticks`` ticks."""
    table = NeighborTable(float(k))
    send_phase, read_phase = rng.uniform(0.0, 1.0, 2)
    lost = rng.random(ticks) < p
    table.heard(_beacon(send_phase))  # the link is known at the start
    present, breaks = True, 0
    for i in range(ticks):
        if not lost[i]:
            table.heard(_beacon(i + send_phase))
        now = i + read_phase + (1.0 if read_phase < send_phase else 0.0)
        here = 1 in table.current(now)
        if present and not here:
            breaks += 1
        present = here
    return 1000.0 * breaks / ticks


def detection_delay(k: int, p: float, trials: int, rng: np.random.Generator) -> float:
    """Mean time from a real departure to the first update without the neighbour (tick)."""
    total = 0.0
    warm = 4 * k + 20
    for _ in range(trials):
        table = NeighborTable(float(k))
        send_phase, read_phase, leave = rng.uniform(0.0, 1.0, 3)
        leave += warm
        lost = rng.random(warm + 1) < p
        for i in range(warm + 1):
            t = i + send_phase
            if t < leave and not lost[i]:
                table.heard(_beacon(t))
        j = math.ceil(leave - read_phase)
        while 1 in table.current(j + read_phase):
            j += 1
        total += j + read_phase - leave
    return total / trials


def main() -> None:
    """Print the table (markdown)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ticks", type=int, default=200_000)
    ap.add_argument("--trials", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=22)
    args = ap.parse_args()
    rng = RunRandom(args.seed).channel
    print("| timeout k | " + " | ".join(f"p = {p}: false/1000, delay" for p in LOSSES) + " |")
    print("|---|" + "---|" * len(LOSSES))
    for k in TIMEOUTS:
        cells = [f"{false_breaks(k, p, args.ticks, rng):.3g}, "
                 f"{detection_delay(k, p, args.trials, rng):.2f}" for p in LOSSES]
        print(f"| {k} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
