"""What the network counts: transmissions, receptions and drops, by kind and cause.

:class:`~duavnet.network.Network` counts every message here (one increment or
more per message, so the counters are cheap dicts: :class:`Tally`).
"""

from __future__ import annotations

from collections import Counter

#: Drop causes, in the order they are checked at delivery.
DROP_CAUSES = ("dead", "cut", "jammed", "out_of_range", "lost")


class Tally(Counter):
    """A :class:`~collections.Counter` whose item assignment is dict's own.

    ``Counter`` defines ``__delitem__`` in Python, which makes every ``c[k] += 1``
    go through a Python-level slot (about 150 ns instead of 70 ns); counting
    messages is done per message. Unlike a ``Counter``, deleting a missing key
    raises ``KeyError`` (no counter of the network is ever deleted from).
    """

    __slots__ = ()
    __setitem__ = dict.__setitem__
    __delitem__ = dict.__delitem__


class NetworkCounters:
    """Message counters of one run.

    Attributes:
        sent: Transmissions by kind (a broadcast counts once).
        bytes_sent: Bytes transmitted by kind.
        delivered: Successful receptions by kind.
        dropped: Failed intended receptions by ``(kind, cause)``.
    """

    def __init__(self) -> None:
        self.sent: Counter[str] = Tally()
        self.bytes_sent: Counter[str] = Tally()
        self.delivered: Counter[str] = Tally()
        self.dropped: Counter[tuple[str, str]] = Tally()

    def dropped_by_cause(self) -> Counter[str]:
        """Drops summed over kinds."""
        out: Counter[str] = Counter()
        for (_, cause), n in self.dropped.items():
            out[cause] += n
        return out
