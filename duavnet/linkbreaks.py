"""Link-break detection under beacon loss: false breaks and detection delay of a timeout.

A neighbour-table entry counts while its last beacon is at most
``protocol.neighbor_timeout`` = k beacon intervals old (``NeighborTable``).
Beacons come every interval (1 tick), each lost with probability p
(Bernoulli, as ``channel.loss = "bernoulli"``); the receiver reads its table
once per tick at its own phase. For a timeout k:

- a **false break** is a read that no longer lists a neighbour that never
  left: its last k beacons were all lost, right after one that arrived. Per
  read this has probability ``(1 - p) p^k``, so ``1000 (1 - p) p^k`` false
  breaks per 1000 ticks of a link that stays up (:func:`false_breaks_expected`);
- the **detection delay** is the time from a neighbour's real departure to
  the first read without it: the entry expires k after the last reception,
  which under loss is on average ``p / (1 - p)`` intervals older than the last
  beacon sent, so ``k - p / (1 - p)`` ticks (:func:`detection_delay_expected`;
  exact up to terms of order ``p^k``).

:func:`false_breaks` and :func:`detection_delay` measure both on the real
``NeighborTable`` (``benchmarks/link_breaks.py`` prints them); the closed
forms agree with them within sampling error (docs/model.md, "Loss and the
neighbour timeout").
"""

from __future__ import annotations

import math

import numpy as np

from duavnet.messages import Beacon
from duavnet.neighbors import NeighborTable

_POS = np.zeros(3)


def _beacon(t: float) -> Beacon:
    return Beacon(1, _POS, 0, "UAV", -1, 0, False, t)


def false_breaks_expected(k: float, p: float) -> float:
    """Expected false link breaks per 1000 ticks of a link that stays up: ``1000 (1-p) p^k``.

    For a whole k. For ``k = m + f`` (0 < f < 1) a link whose read phase
    trails its beacons by less than f needs m + 1 lost beacons, else m; over a
    random phase ``1000 (1 - p) ((1 - f) p^m + f p^(m+1))``.

    Args:
        k: Neighbour timeout (beacon intervals).
        p: Beacon loss probability (0-1).
    """
    m = math.floor(k)
    f = k - m
    return 1000.0 * (1.0 - p) * ((1.0 - f) * p ** m + f * p ** (m + 1))


def detection_delay_expected(k: float, p: float) -> float:
    """Expected time from a real departure to the first read without the neighbour (tick).

    ``k - p / (1 - p)``; infinite at ``p = 1`` (no beacon ever arrives, the
    link is never up).

    Args:
        k: Neighbour timeout (beacon intervals).
        p: Beacon loss probability (0-1).
    """
    return math.inf if p >= 1.0 else k - p / (1.0 - p)


def false_breaks(k: int, p: float, ticks: int, rng: np.random.Generator) -> float:
    """False breaks per 1000 ticks of a link that stays up for ``ticks`` ticks (measured)."""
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
    """Mean time from a real departure to the first read without the neighbour (tick, measured)."""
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
