"""The flock means of many groups of beacons, summed layer by layer (issue 17).

:func:`~duavnet.protocols.steering.flock_means_rows` of a large swarm's late
step: some 8200 FLOCK plans of up to 80 neighbours each at 10 000 dUAVs. All
their positions stacked at once (5.5 MB, joined through an 18 MB array of
buffers) and laid out padded as ``(K_max, G, 3)`` (15 MB) evicted the swarm's
long-lived state from the cache; here a layer is at most ``G x 3`` floats
(200 KB). tests/test_s17_flock_layers.py compares the floats with
:func:`~duavnet.protocols.steering.flock_mean`, bit for bit.

Pure functions. Positions in u.
"""

from __future__ import annotations

from collections.abc import Iterator
from itertools import chain
from typing import Any

import numpy as np

_F64 = np.dtype(np.float64)


def byte_layers(by_length: list[list[Any]], lengths: list[int],
                sizes: list[int]) -> Iterator[np.ndarray]:
    """The layers of groups of beacons, longest first, from their ``raw`` bytes, flat.

    Layer ``k`` is row ``k`` of every group with more than ``k`` rows, one
    join of their bytes (the same floats: ``raw`` is ``pos.tobytes()`` of a
    float64 3-vector). ``by_length`` is runs of ``sizes[i]`` groups of
    ``lengths[i]`` rows (decreasing); a ``zip`` of a run's lists gives their
    row ``k`` at its ``k``-th step. A beacon without its bytes (None) raises
    TypeError at its layer's join.
    """
    live = []  # a zip per run, longest first: the runs that are done are popped off the end
    start = 0
    for size in sizes:
        live.append(zip(*by_length[start:start + size], strict=True))  # (never run out)
        start += size
    join = b"".join
    for k in range(lengths[0]):
        while lengths[len(live) - 1] <= k:
            live.pop()
        # (a list comprehension: reading a slot so costs half of map(attrgetter("raw")))
        yield np.frombuffer(join([b.raw for b in chain.from_iterable(map(next, live))]), _F64)


def layered_means(lists: list[list[Any]], counts: np.ndarray) -> np.ndarray:
    """The mean position of every group of beacons, their rows summed layer by layer.

    The groups are taken longest first, so those with a row ``k`` are a
    prefix of them: layer ``k`` (:func:`byte_layers`) is added to their sums
    (``3 G`` floats from ``+0.0``) one layer after the other, elementwise. So
    each group's sum is its rows added one after the other from ``+0.0``, as
    ``np.add.reduce`` along the first axis sums them in ``flock_mean``; the
    division by the count is the same.

    Args:
        lists: ``G`` non-empty lists of beacons (with ``raw``).
        counts: Their lengths, shape ``(G,)``.

    Returns:
        Shape ``(G, 3)``: the mean of each group (u).

    Raises:
        TypeError: A beacon has no bytes (``raw`` None).
    """
    n_groups = len(lists)
    order = np.argsort(-counts, kind="stable")  # longest first
    counts = counts[order]
    by_length = [lists[g] for g in order.tolist()]
    of_length = np.bincount(counts)
    # active[k]: how many groups have a row k (more than k rows), a prefix of by_length
    active = (n_groups - np.cumsum(of_length)[:-1]).tolist()
    lengths = np.flatnonzero(of_length)[::-1]
    sums = np.zeros(3 * n_groups)  # group by_length[g]'s at 3 g .. 3 g + 3
    for n, layer in zip(active, byte_layers(by_length, lengths.tolist(),
                                            of_length[lengths].tolist()), strict=True):
        sums[:3 * n] += layer
    rows = sums.reshape(-1, 3)
    rows /= counts.astype(float)[:, None]
    mean = np.empty_like(rows)
    mean[order] = rows
    return mean
