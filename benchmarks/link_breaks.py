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

The measurement and its closed forms are in :mod:`duavnet.linkbreaks` (the
resilience report uses the closed forms).

Usage: ``python benchmarks/link_breaks.py [--ticks 200000] [--trials 2000]``
"""

from __future__ import annotations

import argparse

from duavnet.linkbreaks import detection_delay, false_breaks
from duavnet.rng import RunRandom

TIMEOUTS = (3, 4, 5, 6, 7, 8)
LOSSES = (0.0, 0.1, 0.2, 0.3, 0.5)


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
