"""Bounds of the configuration: the limits of what a run can do, and raw-value limits.

The constants here are the limits the keys' bounds are made of (each key's
``(lo, hi)`` is in its spec, :data:`duavnet.config_spec.SPECS`, which applies
them); :func:`check_plain` rejects a raw value no key can take before anything
converts it. The reason of every bound is in docs/model.md, "Bounds of the
configuration".
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from duavnet.errors import ConfigError

__all__ = [
    "DEPTH_MAX", "INT_MAX", "INTRUDERS_MAX", "LENGTH_MAX", "LIST_MAX", "N_MAX",
    "PERIOD_MIN", "STR_MAX", "TIME_MAX", "TINY", "WEIGHT_MAX", "WOBBLE_TABLE_MAX",
    "check_plain",
]

# What the model can run. The rules of each key's spec say what a value means (a
# length > 0, a probability); its bound, made of these limits, says how far it may
# go, so a value that passes never hangs, exhausts memory or overflows a run. The
# reason of every bound is in docs/model.md, section "Bounds of the configuration".

#: Largest length: zone edges, coordinates, distances, ranges, noise (u).
LENGTH_MAX = 1e7
#: Largest time: sim.max_time and every delay, timeout or period (tick).
TIME_MAX = 1e7
#: Shortest period of a repeating process: beacons, samples, steps, retries (tick).
PERIOD_MIN = 1e-3
#: Smallest non-zero magnitude of a real value (in its key's unit).
TINY = 1e-9
#: Largest swarm, and most branches of a cluster head.
N_MAX = 10_000
#: Most intruders (``muav.count``).
INTRUDERS_MAX = 1000
#: Largest dimensionless weight or factor.
WEIGHT_MAX = 1e6
#: Largest wobble noise table, ``8 * 3 * (n_duavs + muav.count) * (max_time * frequency + 4)``
#: (bytes).
WOBBLE_TABLE_MAX = 1 << 29
#: Deepest nesting of a value (a fault table's ``center`` list is 3 deep).
DEPTH_MAX = 4
#: Largest integer (a seed must fit the int64 of records and traces).
INT_MAX = 2**63 - 1
#: Longest string (a path or a name) and longest list (characters, items).
STR_MAX = 4096
LIST_MAX = 10_000


def check_plain(key: str, value: Any) -> None:
    """Reject a raw value no key can take, before anything converts it.

    Deeper than :data:`DEPTH_MAX`, an integer beyond :data:`INT_MAX`, a
    string or list longer than :data:`STR_MAX` / :data:`LIST_MAX`: each would
    otherwise overflow a float, exhaust the stack or memory, or flood a message.

    Raises:
        ConfigError: Naming ``key`` and what is wrong.
    """
    stack: list[tuple[Any, int]] = [(value, 1)]
    while stack:
        v, depth = stack.pop()
        if isinstance(v, bool):
            continue
        if isinstance(v, int) and abs(v) > INT_MAX:
            raise ConfigError(key, v, f"an integer of magnitude at most 2**63 - 1 "
                                      f"(this one has {v.bit_length()} bits)")
        if isinstance(v, str) and len(v) > STR_MAX:
            raise ConfigError(key, v, f"a string of at most {STR_MAX} characters "
                                      f"({len(v)} given)")
        if isinstance(v, (list, tuple, Mapping)):
            if depth >= DEPTH_MAX:
                raise ConfigError(key, _Nested(), f"a value nested at most {DEPTH_MAX - 1} "
                                                  "deep")
            if len(v) > LIST_MAX:
                raise ConfigError(key, _Nested(len(v)), f"at most {LIST_MAX} items")
            items = v.values() if isinstance(v, Mapping) else v
            stack.extend((x, depth + 1) for x in items)


class _Nested:
    """How a value too deep or too long to print shows in a message."""

    def __init__(self, n: int = 0) -> None:
        self.n = n

    def __repr__(self) -> str:
        return f"a list of {self.n} items" if self.n else "a value nested deeper"
