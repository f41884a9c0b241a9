"""Bounds of the configuration: how far each numeric key may go, and raw-value limits.

:data:`BOUNDS` holds one ``(lo, hi)`` range per numeric key; :func:`check_bounds`
applies it (and the wobble table and fault limits) to a built configuration,
:func:`check_plain` rejects a raw value no key can take before anything converts
it. The reason of every bound is in docs/model.md, "Bounds of the configuration".
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

from duavnet.errors import ConfigError

if TYPE_CHECKING:
    from duavnet.config import Config

__all__ = [
    "BOUNDS", "DEPTH_MAX", "INT_MAX", "INTRUDERS_MAX", "LENGTH_MAX", "LIST_MAX", "N_MAX",
    "PERIOD_MIN", "STR_MAX", "TIME_MAX", "TINY", "WEIGHT_MAX", "WOBBLE_TABLE_MAX",
    "check_bounds", "check_plain",
]

# What the model can run. The checks of each section (duavnet.config) say what a value
# means (a length > 0, a probability); these bounds say how far it may go, so a
# value that passes never hangs, exhausts memory or overflows a run. The reason
# of every bound is in docs/model.md, section "Bounds of the configuration".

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

#: ``key: (lo, hi)``: a non-zero value must lie in ``[lo, hi]`` (each coordinate of a point
#: key, which is a position: no lower bound); zero, where a section allows it, means "off"
#: or "none". One place for every
#: numeric key; :func:`check_bounds` applies it, docs/model.md gives the reasons.
BOUNDS: dict[str, tuple[float, float]] = {
    "zone.size": (1.0, LENGTH_MAX),
    "swarm.n_duavs": (1, N_MAX),
    "swarm.n_branches": (1, N_MAX),
    "swarm.eps_d": (TINY, LENGTH_MAX),
    "swarm.wobble_radius": (TINY, LENGTH_MAX),
    "swarm.wobble_frequency": (TINY, 1.0),
    "swarm.speed": (TINY, LENGTH_MAX),
    "swarm.body_radius": (TINY, LENGTH_MAX),
    "swarm.separation_c": (TINY, LENGTH_MAX),
    "swarm.side_fraction": (TINY, 1.0),
    "muav.eps_m": (TINY, LENGTH_MAX),
    "muav.wobble_radius": (TINY, LENGTH_MAX),
    "muav.wobble_frequency": (TINY, 1.0),
    "muav.speed": (TINY, LENGTH_MAX),
    "muav.sense_range": (TINY, LENGTH_MAX),
    "muav.goal": (0.0, LENGTH_MAX),
    "muav.goal_weight": (TINY, WEIGHT_MAX),
    "muav.avoid_range": (TINY, LENGTH_MAX),
    "muav.start": (0.0, LENGTH_MAX),
    "muav.count": (1, INTRUDERS_MAX),
    "channel.range": (TINY, LENGTH_MAX),
    "channel.pathloss_exponent": (0.1, 10.0),
    "channel.shadowing_db": (TINY, 100.0),
    "channel.latency": (TINY, TIME_MAX),
    "channel.propagation_speed": (TINY, 1e12),
    "channel.jitter_scale": (TINY, TIME_MAX),
    "channel.loss_p": (TINY, 1.0),
    "channel.ge_p_good_to_bad": (TINY, 1.0),
    "channel.ge_p_bad_to_good": (TINY, 1.0),
    "channel.ge_loss_good": (TINY, 1.0),
    "channel.ge_loss_bad": (TINY, 1.0),
    "protocol.khopca_max": (2, 1_000_000),
    "protocol.beacon_interval": (PERIOD_MIN, TIME_MAX),
    "protocol.neighbor_timeout": (TINY, WEIGHT_MAX),
    "protocol.join_timeout": (PERIOD_MIN, TIME_MAX),
    "protocol.retransmit_interval": (PERIOD_MIN, TIME_MAX),
    "mission.beta": (TINY, math.pi),
    "mission.beta_escort": (TINY, math.pi),
    "mission.formation_interval": (PERIOD_MIN, TIME_MAX),
    "mission.formation_timeout": (TINY, TIME_MAX),
    "mission.prediction_factor": (TINY, WEIGHT_MAX),
    "mission.w0": (TINY, WEIGHT_MAX),
    "mission.w1": (TINY, WEIGHT_MAX),
    "mission.escort_push": (TINY, WEIGHT_MAX),
    "mission.escort_radius": (TINY, LENGTH_MAX),
    "mission.enclosure_radius": (TINY, LENGTH_MAX),
    "mission.standoff": (TINY, LENGTH_MAX),
    "mission.guard_point": (0.0, LENGTH_MAX),
    "mission.assign_interval": (PERIOD_MIN, TIME_MAX),
    "mission.assign_timeout": (TINY, TIME_MAX),
    "mission.assign_hops": (1, 1000),
    "monitor.interval": (PERIOD_MIN, TIME_MAX),
    "monitor.noise": (TINY, LENGTH_MAX),
    "monitor.delay": (TINY, TIME_MAX),
    "monitor.sense_range": (TINY, LENGTH_MAX),
    "sim.dt": (PERIOD_MIN, TIME_MAX),
    "sim.max_time": (PERIOD_MIN, TIME_MAX),
    "sim.seed": (1, INT_MAX),
    "sim.stable_window": (TINY, TIME_MAX),
    "sim.trace_every": (1, 1_000_000_000),
}


def _bound_text(lo: float, hi: float) -> str:
    """``[1e-09, 1e+07]`` for real bounds, ``[1, 10000]`` for integer ones."""
    if isinstance(lo, float) or isinstance(hi, float):
        return f"[{lo:g}, {hi:g}]"
    return f"[{lo}, {hi}]"


def _in_bounds(key: str, value: Any, lo: float, hi: float, section: Any = None) -> None:
    """A non-zero ``value`` (every coordinate of a point) must lie in ``[lo, hi]``.

    ``section`` is the configuration section that holds ``key`` (None for a fault's field).
    """
    for v in value if isinstance(value, tuple) else (value,):
        if v != 0 and not lo <= v <= hi:
            raise ConfigError(key, value, f"0 or a value in {_bound_text(lo, hi)}"
                              if lo > 0 and _zero_allowed(section, key) else
                              f"a value in {_bound_text(lo, hi)}",
                              "the bound of what a run can do; see docs/model.md, "
                              "\"Bounds of the configuration\"")


def _zero_allowed(section: Any, key: str) -> bool:
    """Whether the section's own check lets ``key`` be 0 (so the message offers it)."""
    if not dataclasses.is_dataclass(section):  # a fault's field: its own check decides
        return False
    cls, name = type(section), key.split(".")[1]
    try:
        cls(**{name: type(getattr(cls(), name))(0)})
    except (ConfigError, TypeError, ValueError):
        return False
    return True


def check_bounds(cfg: Config) -> None:
    """Check every key of :data:`BOUNDS`, the wobble table size and the faults' numbers.

    Raises:
        ConfigError: The first key out of its bound.
    """
    for key, (lo, hi) in BOUNDS.items():
        section, name = key.split(".")
        _in_bounds(key, getattr(getattr(cfg, section), name), lo, hi, getattr(cfg, section))
    n, t = cfg.swarm.n_duavs, cfg.sim.max_time
    freq = max(cfg.swarm.wobble_frequency, cfg.muav.wobble_frequency)
    m = n + cfg.muav.count  # every UAV has its wobble noise
    table = 8 * 3 * m * (t * freq + 4)
    if table > WOBBLE_TABLE_MAX:
        most = (WOBBLE_TABLE_MAX / (24 * m) - 4) / freq
        raise ConfigError("sim.max_time", t, f"at most {most:.6g} with swarm.n_duavs = {n} "
                          f"and a wobble_frequency of {freq:g} (the wobble noise table "
                          f"would take {table / 2**20:.0f} MiB, more than "
                          f"{WOBBLE_TABLE_MAX // 2**20} MiB)")
    for i, f in enumerate(cfg.faults):
        _in_bounds(f"faults[{i}].at", f.at, TINY, TIME_MAX)
        if math.isfinite(f.until):
            _in_bounds(f"faults[{i}].until", f.until, TINY, TIME_MAX)
        if f.kind == "jam":
            _in_bounds(f"faults[{i}].radius", f.radius, TINY, LENGTH_MAX)
            for c in f.center:
                if abs(c) > LENGTH_MAX:
                    raise ConfigError(f"faults[{i}].center", list(f.center),
                                      f"coordinates in [-{LENGTH_MAX:g}, {LENGTH_MAX:g}]")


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
