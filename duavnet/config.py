"""Run configuration: frozen dataclasses with the paper's defaults.

Public keys are dotted ``section.field`` names (``swarm.n_branches``). A
configuration is built from defaults, then a TOML file, then ``--set`` overrides;
every value is type-checked and range-checked at this public edge, so the
simulation trusts it inside. See ``docs/model.md`` for the reason of every
default.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import sys
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from duavnet.errors import ConfigError, UnknownNameError
from duavnet.registry import suggest

# --------------------------------------------------------------------------- bounds
# What the model can run. The checks of each section below say what a value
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


def _in_bounds(key: str, value: Any, lo: float, hi: float) -> None:
    """A non-zero ``value`` (every coordinate of a point) must lie in ``[lo, hi]``."""
    for v in value if isinstance(value, tuple) else (value,):
        if v != 0 and not lo <= v <= hi:
            raise ConfigError(key, value, f"0 or a value in {_bound_text(lo, hi)}"
                              if lo > 0 and _zero_allowed(key) else
                              f"a value in {_bound_text(lo, hi)}",
                              "the bound of what a run can do; see docs/model.md, "
                              "\"Bounds of the configuration\"")


def _zero_allowed(key: str) -> bool:
    """Whether the section's own check lets ``key`` be 0 (so the message offers it)."""
    section, name = key.split(".")
    if section not in SECTIONS:  # a fault's field: its own check decides
        return False
    try:
        SECTIONS[section](**{name: type(getattr(SECTIONS[section](), name))(0)})
    except (ConfigError, TypeError, ValueError):
        return False
    return True


def check_bounds(cfg: Config) -> None:
    """Check every key of :data:`BOUNDS`, the wobble table size and the faults' numbers.

    Raises:
        ConfigError: The first key out of its bound.
    """
    for key, (lo, hi) in BOUNDS.items():
        _in_bounds(key, cfg.get(key), lo, hi)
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


#: Largest configuration file, and largest deployment file (bytes).
CONFIG_FILE_MAX = 1 << 20
DEPLOYMENT_FILE_MAX = 1 << 24


def read_regular(path: str | Path, cap: int) -> bytes:
    """The content of a regular file of at most ``cap`` bytes.

    The file is opened without blocking and checked before it is read, so a
    FIFO, a device such as ``/dev/zero`` or a huge file is refused at once
    instead of blocking or filling the memory.

    Args:
        path: The file.
        cap: Most bytes accepted.

    Returns:
        The bytes.

    Raises:
        OSError: The file cannot be opened (its ``strerror`` says why), or is a directory.
        ValueError: It is not a regular file, or it is larger than ``cap``
            (the message says which).
    """
    import os
    import stat

    fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    try:
        mode = os.fstat(fd).st_mode
        if stat.S_ISDIR(mode):
            raise IsADirectoryError(21, "Is a directory", str(path))
        if not stat.S_ISREG(mode):
            raise ValueError("it is not a regular file (a FIFO, device or socket)")
        chunks: list[bytes] = []
        size = 0
        while size <= cap:
            chunk = os.read(fd, min(1 << 20, cap + 1 - size))
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
        if size > cap:
            raise ValueError(f"it is larger than {cap // 1024} KiB")
        return b"".join(chunks)
    finally:
        os.close(fd)


class _Nested:
    """How a value too deep or too long to print shows in a message."""

    def __init__(self, n: int = 0) -> None:
        self.n = n

    def __repr__(self) -> str:
        return f"a list of {self.n} items" if self.n else "a value nested deeper"


def _check(key: str, value: Any, ok: bool, expected: str) -> None:
    if not ok:
        raise ConfigError(key, value, expected)


def _one_of(key: str, value: str, choices: Iterable[str]) -> None:
    """``value`` must be one of ``choices``; a misspelt one gets a "did you mean"."""
    choices = list(choices)
    if value not in choices:
        raise UnknownNameError(key, value, f"one of {choices}", suggest(value, choices))


def _point_or_empty(key: str, value: tuple[float, ...]) -> None:
    _check(key, value, len(value) in (0, 3), "[] or three coordinates [x, y, z]")


def _positive(section: str, obj: Any, *names: str) -> None:
    for n in names:
        v = getattr(obj, n)
        _check(f"{section}.{n}", v, math.isfinite(v) and v > 0, "a number > 0")


def _non_negative(section: str, obj: Any, *names: str) -> None:
    for n in names:
        v = getattr(obj, n)
        _check(f"{section}.{n}", v, math.isfinite(v) and v >= 0, "a number >= 0")


def _probability(section: str, obj: Any, *names: str) -> None:
    for n in names:
        v = getattr(obj, n)
        _check(f"{section}.{n}", v, 0.0 <= v <= 1.0, "a probability in [0, 1]")


@dataclass(frozen=True)
class ZoneConfig:
    """Flight zone, the box ``[0,Lx]x[0,Ly]x[0,Lz]``.

    Attributes:
        size: Box edge lengths (u). A single number means a cube.
    """

    size: tuple[float, float, float] = (500.0, 500.0, 500.0)

    def __post_init__(self) -> None:
        _check("zone.size", self.size, len(self.size) == 3, "three lengths [Lx, Ly, Lz]")
        _check("zone.size", self.size, all(s > 0 for s in self.size), "lengths > 0")

    def point_or_centre(self, point: tuple[float, ...]) -> tuple[float, ...]:
        """``point``, or the zone centre when it is empty (the optional points' default) (u)."""
        return tuple(point) if point else tuple(s / 2 for s in self.size)

    def outside(self, point: Iterable[float]) -> str:
        """Why ``point`` is not within the zone, border included (``""`` if it is).

        The first coordinate outside, e.g. ``"x = 600.0 is outside [0, 500.0]"``.
        """
        for axis, c, side in zip("xyz", point, self.size, strict=False):
            if not 0.0 <= c <= side:
                return f"{axis} = {c} is outside [0, {side}]"
        return ""

    def check_inside(self, key: str, point: tuple[float, ...]) -> None:
        """Raise a ConfigError for ``key`` unless ``point`` is within the zone, border included."""
        why = self.outside(point)
        if why:
            raise ConfigError(key, point, f"a point within the zone, border included "
                                          f"(zone.size = {list(self.size)}): {why}")


@dataclass(frozen=True)
class SwarmConfig:
    """The defense UAVs.

    Attributes:
        n_duavs: Number of dUAVs.
        n_branches: n_B, maximum children of a cluster head.
        eps_d: Collision threshold of a dUAV (u).
        wobble_radius: dUAV wobble amplitude R (u).
        wobble_frequency: Wobble noise frequency (1/tick).
        speed: dUAV top speed (u/tick).
        body_radius: UAV body radius for contact counting (u).
        separation_c: Constant c added to separation forces (u).
        deployment: Deployment name: ``side``, ``uniform``, ``ring`` or ``file``.
        side_fraction: Slab depth of the ``side`` deployment as a fraction of Ly.
        deployment_file: CSV/NPY file with one ``x,y,z`` row per dUAV (``file``),
            each coordinate finite and within the zone, border included. A
            relative path in a configuration file is relative to that file's
            folder, elsewhere (``--set``) to the working directory.
    """

    n_duavs: int = 20
    n_branches: int = 3
    eps_d: float = 40.0
    wobble_radius: float = 50.0
    wobble_frequency: float = 0.005
    speed: float = 0.8
    body_radius: float = 10.0
    separation_c: float = 0.0
    deployment: str = "side"
    side_fraction: float = 0.1
    deployment_file: str = ""

    def __post_init__(self) -> None:
        _check("swarm.n_duavs", self.n_duavs, self.n_duavs >= 1, "an integer >= 1")
        _check("swarm.n_branches", self.n_branches, self.n_branches >= 1, "an integer >= 1")
        _positive("swarm", self, "eps_d", "speed", "wobble_frequency")
        _non_negative("swarm", self, "wobble_radius", "body_radius", "separation_c")
        _check(
            "swarm.side_fraction", self.side_fraction, 0 < self.side_fraction <= 1,
            "a fraction in (0, 1]",
        )
        _one_of("swarm.deployment", self.deployment, ["side", "uniform", "ring", "file"])
        if self.deployment == "file" and not self.deployment_file:
            raise ConfigError(
                "swarm.deployment_file", self.deployment_file,
                "a path when swarm.deployment = 'file'",
            )


@dataclass(frozen=True)
class MuavConfig:
    """The malicious UAV.

    Attributes:
        eps_m: Collision threshold of the mUAV (u).
        wobble_radius: mUAV wobble amplitude (u).
        wobble_frequency: Wobble noise frequency (1/tick).
        speed: mUAV top speed (u/tick).
        behaviour: Registered behaviour name (``resister``, ``drifter``, ``evader``,
            ``goal_seeker``).
        sense_range: Distance at which ``resister`` and ``evader`` notice dUAVs (u).
        goal: Target point of ``resister`` and ``goal_seeker``; empty means the zone
            centre (u).
        goal_weight: Weight of the pull to ``goal`` (``resister``, ``goal_seeker``).
        avoid_range: ``resister`` never heads toward a dUAV nearer than this (u).
        start: Start anchor; empty means the zone centre (u).
        count: Number of intruders (mUAVs), each with this behaviour; 1 is the
            paper's single mUAV (docs/model.md, "Several intruders").
        starts: Start anchor of every intruder, ``[[x, y, z], ...]`` of length
            ``count``; empty: intruder 0 at ``start``, the others drawn
            uniformly in the zone at least ``max(wobble_radius, eps_m)`` from
            every face (u).
    """

    eps_m: float = 60.0
    wobble_radius: float = 150.0
    wobble_frequency: float = 0.005
    speed: float = 0.75
    behaviour: str = "resister"
    sense_range: float = 150.0
    goal: tuple[float, ...] = ()
    goal_weight: float = 0.5
    avoid_range: float = 100.0
    start: tuple[float, ...] = ()
    count: int = 1
    starts: tuple[tuple[float, ...], ...] = ()

    def __post_init__(self) -> None:
        _positive("muav", self, "eps_m", "speed", "wobble_frequency", "sense_range",
                  "avoid_range")
        _non_negative("muav", self, "wobble_radius", "goal_weight")
        for name in ("goal", "start"):
            _point_or_empty(f"muav.{name}", getattr(self, name))
        _check("muav.count", self.count, self.count >= 1, "an integer >= 1")
        starts = [list(p) for p in self.starts]
        _check("muav.starts", starts, not self.starts or len(self.starts) == self.count,
               f"[] or a list of muav.count = {self.count} points [x, y, z] "
               f"({len(self.starts)} given)")
        _check("muav.starts", starts, all(len(p) == 3 for p in self.starts),
               "a list of points of three coordinates [[x, y, z], ...]")


@dataclass(frozen=True)
class ChannelConfig:
    """Radio channel: range, latency and loss models, each chosen by name.

    Attributes:
        range: Communication range (u): the unit-disk radius, or the 50 % range
            of ``log_distance``.
        range_model: Registered range model name.
        pathloss_exponent: Path-loss exponent of ``log_distance``.
        shadowing_db: Log-normal shadowing standard deviation of ``log_distance`` (dB).
        latency: Base latency of every message (tick).
        latency_model: Registered latency model name.
        propagation_speed: Distance term speed (u/tick); 0 disables the term.
        jitter: Jitter distribution: ``none``, ``uniform``, ``exponential``, ``normal``.
        jitter_scale: Jitter scale (tick): width, mean or standard deviation.
        loss: Registered loss model name (``none``, ``bernoulli``, ``gilbert_elliott``).
        loss_p: Loss probability of ``bernoulli``.
        ge_p_good_to_bad: Gilbert-Elliott transition probability good -> bad per message.
        ge_p_bad_to_good: Gilbert-Elliott transition probability bad -> good per message.
        ge_loss_good: Loss probability in the good state.
        ge_loss_bad: Loss probability in the bad state.
    """

    range: float = 100.0
    range_model: str = "unit_disk"
    pathloss_exponent: float = 3.0
    shadowing_db: float = 4.0
    latency: float = 0.05
    latency_model: str = "fixed"
    propagation_speed: float = 0.0
    jitter: str = "none"
    jitter_scale: float = 0.0
    loss: str = "none"
    loss_p: float = 0.0
    ge_p_good_to_bad: float = 0.01
    ge_p_bad_to_good: float = 0.2
    ge_loss_good: float = 0.0
    ge_loss_bad: float = 1.0

    def __post_init__(self) -> None:
        _positive("channel", self, "range", "pathloss_exponent")
        _non_negative("channel", self, "latency", "propagation_speed", "jitter_scale",
                      "shadowing_db")
        _probability("channel", self, "loss_p", "ge_p_good_to_bad", "ge_p_bad_to_good",
                     "ge_loss_good", "ge_loss_bad")
        _one_of("channel.jitter", self.jitter, ["none", "uniform", "exponential", "normal"])


@dataclass(frozen=True)
class ProtocolConfig:
    """Clustering protocol (KHOPCA + balanced clustering).

    Attributes:
        name: Registered protocol name (``balanced``; ``khopca`` is the baseline).
        khopca_max: KHOPCA MAX weight; 0 means ``2 * swarm.n_duavs``.
        beacon_interval: Beacon and protocol update period (tick).
        neighbor_timeout: Neighbour expiry, in beacon intervals.
        join_timeout: Wait for a JOIN answer before retrying (tick).
        rebalance: Run the CH's re-balancing (Algorithm 5); off for ablation.
        retransmit_interval: Hop-by-hop ARQ of the tree's control messages
            (JOIN_ACK, CM, BM_A, BM_D, LEAVE): an unacknowledged message is
            re-sent every this many ticks, for at most ``(neighbor_timeout + 1)
            * beacon_interval`` ticks; 0 turns ARQ (and its ARQ_ACKs) off (tick).
        repair_branches: A CH with fewer than ``n_B`` branches moves a member
            in its range that is two or more hops down to a new branch; off by
            default (a guard-search mission that succeeds without it fails
            with it, docs/model.md).
    """

    name: str = "balanced"
    khopca_max: int = 0
    beacon_interval: float = 1.0
    neighbor_timeout: float = 6.0
    join_timeout: float = 2.0
    rebalance: bool = True
    retransmit_interval: float = 0.5
    repair_branches: bool = False

    def __post_init__(self) -> None:
        _check("protocol.khopca_max", self.khopca_max, self.khopca_max >= 0,
               "an integer >= 0 (0 = 2 * n_duavs)")
        _check("protocol.khopca_max", self.khopca_max, self.khopca_max != 1,
               "0 (= 2 * n_duavs) or an integer >= 2 (MAX must exceed MIN + 1)")
        _positive("protocol", self, "beacon_interval", "neighbor_timeout", "join_timeout")
        _non_negative("protocol", self, "retransmit_interval")


#: Values of ``mission.escort_formation``.
ESCORT_FORMATIONS = ("enclose", "cap")
#: Values of ``mission.search``.
SEARCH_MODES = ("hover", "guard")
#: Values of ``mission.assignment``.
ASSIGNMENTS = ("decentralised", "centralised")


@dataclass(frozen=True)
class MissionConfig:
    """Formation, chase and escort (paper sections 6-8).

    Attributes:
        name: Registered mission behaviour name (``paper``, the behaviour of
            the paper's sections 6-8; a plugin registers another in
            :data:`duavnet.protocols.MISSIONS`).
        beta: Enclosing angle during chase (rad).
        beta_escort: Enclosing angle during escort (rad).
        formation_interval: Period of the CH's ROTATION messages (tick).
        formation_timeout: Age after which a member without ROTATION follows its
            parent (tick).
        prediction: Use mUAV movement prediction in the chase (Algorithm 6).
        prediction_factor: Extrapolation factor of the two-sample prediction.
        w0: Weight of the prediction force ``v_p``.
        w1: Weight of the heading force ``n``.
        escort_push: s, the CH steers to ``mUAV - e * s * eps_m`` in escort.
        escort_detour: An escorting CH still in front of the mUAV goes round it
            (at ``eps_m + eps_d``) instead of pushing it the wrong way.
        escort_axis: Formation axis k during escort: ``muav`` (``unit(mUAV - CH)``,
            as in chase) or ``escort`` (the fixed escort direction e, a rigid net).
            Only with ``escort_formation = "cap"``.
        escort_formation: The members' escort targets: ``enclose`` (a cap of radius
            ``escort_radius`` around the mUAV whose pole is the CH's push point
            ``mUAV - e * escort_push * eps_m``, open on the exit side) or ``cap``
            (the chase cap with the CH at its pole, SPEC 8).
        escort_radius: Radius of the ``enclose`` cap (u).
        clusterless_chase: A dUAV in no cluster of two or more (a CH without
            branches) chases the mUAV alone (SPEC 9 as first written); by default it
            stands aside and flocks like a parent-less UAV (SPEC 13).
        enclosure_radius: dUAVs within this distance of the mUAV count for the
            recorded enclosure (u).
        standoff: A parent-less dUAV that hears no neighbour flies to this
            distance from the mUAV, where the chasing clusters are, to find one;
            0: it hovers (SPEC 9 as first written) (u).
        search: What a CH that knows no mUAV sighting does (only with
            ``monitor.source = "sensed"``): ``hover`` (stay, the default) or
            ``guard`` (fly to ``guard_point`` at top speed and hold there).
        guard_point: The point a ``guard`` CH holds; empty means the zone centre (u).
        assignment: How clusters are assigned to intruders when ``muav.count > 1``:
            ``decentralised`` (every CH chooses from what it knows and announces
            it in CLAIM messages) or ``centralised`` (an out-of-band optimal
            assignment, the baseline).
        assign_interval: Period of a CH's CLAIM, and of the centralised
            assignment (tick).
        assign_hops: Hops a CLAIM travels (the CH's broadcast, then relays).
        assign_timeout: Age after which a heard CLAIM is forgotten (tick).
    """

    name: str = "paper"
    beta: float = math.pi / 2
    beta_escort: float = 3 * math.pi / 4
    formation_interval: float = 1.0
    formation_timeout: float = 5.0
    prediction: bool = True
    prediction_factor: float = 20.0
    w0: float = 1.0
    w1: float = 1.0
    escort_push: float = 0.7
    escort_detour: bool = True
    escort_axis: str = "muav"
    escort_formation: str = "enclose"
    escort_radius: float = 70.0
    clusterless_chase: bool = False
    enclosure_radius: float = 100.0
    standoff: float = 200.0
    search: str = "hover"
    guard_point: tuple[float, ...] = ()
    assignment: str = "decentralised"
    assign_interval: float = 5.0
    assign_hops: int = 3
    assign_timeout: float = 15.0

    def __post_init__(self) -> None:
        _one_of("mission.assignment", self.assignment, ASSIGNMENTS)
        _positive("mission", self, "assign_interval", "assign_timeout")
        _check("mission.assign_hops", self.assign_hops, self.assign_hops >= 1,
               "an integer >= 1")
        _one_of("mission.escort_axis", self.escort_axis, ["muav", "escort"])
        _one_of("mission.escort_formation", self.escort_formation, ESCORT_FORMATIONS)
        _positive("mission", self, "escort_radius", "enclosure_radius")
        _non_negative("mission", self, "standoff")
        _one_of("mission.search", self.search, SEARCH_MODES)
        _point_or_empty("mission.guard_point", self.guard_point)
        for n in ("beta", "beta_escort"):
            v = getattr(self, n)
            _check(f"mission.{n}", v, 0 < v <= math.pi, "an angle in (0, pi]")
        _positive("mission", self, "formation_interval", "formation_timeout")
        _non_negative("mission", self, "prediction_factor", "w0", "w1", "escort_push")


#: Values of ``monitor.source``.
MONITOR_SOURCES = ("global", "sensed")


@dataclass(frozen=True)
class MonitorConfig:
    """Monitoring system feeding the dUAVs the mUAV position.

    Attributes:
        interval: Period of monitor samples (tick).
        noise: Standard deviation of Gaussian position noise per axis (u).
        delay: Age of the position reported (tick).
        source: ``global`` (the paper's: every dUAV gets every sample, out of
            band) or ``sensed`` (only dUAVs within ``sense_range`` of the mUAV
            get a sample; the others learn the freshest sighting from the
            BEACONs of their neighbours, through the lossy network).
        sense_range: On-board sensing range of ``sensed`` (u).
    """

    interval: float = 1.0
    noise: float = 0.0
    delay: float = 0.0
    source: str = "global"
    sense_range: float = 200.0

    def __post_init__(self) -> None:
        _positive("monitor", self, "interval", "sense_range")
        _non_negative("monitor", self, "noise", "delay")
        _one_of("monitor.source", self.source, MONITOR_SOURCES)


@dataclass(frozen=True)
class SimConfig:
    """Simulation control.

    Attributes:
        dt: Mobility step (tick), at most ``max_time``.
        max_time: Time limit; reaching it means failure (tick).
        seed: Root seed of the run.
        stable_window: Time a cluster must be stable to count as converged (tick).
        trace_every: Trace sampling period, in mobility steps.
        check_invariants: Run the invariant monitor (:mod:`duavnet.invariants`);
            on by default (it costs about 1.4 % per tick).
    """

    dt: float = 1.0
    max_time: float = 20000.0
    seed: int = 0
    stable_window: float = 50.0
    trace_every: int = 1
    check_invariants: bool = True

    def __post_init__(self) -> None:
        _positive("sim", self, "dt", "max_time", "stable_window")
        _check("sim.seed", self.seed, self.seed >= 0, "an integer >= 0")
        _check("sim.trace_every", self.trace_every, self.trace_every >= 1, "an integer >= 1")
        _check("sim.dt", self.dt, self.dt <= self.max_time,
               f"a step no longer than sim.max_time = {self.max_time} (else the run has "
               f"no mobility step)")


#: Keys added after the single-intruder model was frozen (several intruders,
#: docs/model.md): :meth:`Config.to_dict` and so the config hash leave them out
#: while at their defaults.
LATE_KEYS = ("muav.count", "muav.starts", "mission.assignment", "mission.assign_interval",
             "mission.assign_hops", "mission.assign_timeout")
#: Keys whose value is a list of points ``[[x, y, z], ...]``.
POINT_LIST_KEYS = ("muav.starts",)

SECTIONS: dict[str, type] = {
    "zone": ZoneConfig,
    "swarm": SwarmConfig,
    "muav": MuavConfig,
    "channel": ChannelConfig,
    "protocol": ProtocolConfig,
    "mission": MissionConfig,
    "monitor": MonitorConfig,
    "sim": SimConfig,
}


@dataclass(frozen=True)
class Config:
    """A complete, validated run configuration."""

    zone: ZoneConfig = field(default_factory=ZoneConfig)
    swarm: SwarmConfig = field(default_factory=SwarmConfig)
    muav: MuavConfig = field(default_factory=MuavConfig)
    channel: ChannelConfig = field(default_factory=ChannelConfig)
    protocol: ProtocolConfig = field(default_factory=ProtocolConfig)
    mission: MissionConfig = field(default_factory=MissionConfig)
    monitor: MonitorConfig = field(default_factory=MonitorConfig)
    sim: SimConfig = field(default_factory=SimConfig)
    faults: tuple[Any, ...] = ()

    def __post_init__(self) -> None:
        _validate_names(self)
        zone = self.zone
        zone.check_inside("muav.start", self.muav.start)
        zone.check_inside("muav.goal", self.muav.goal)
        for i, p in enumerate(self.muav.starts):
            zone.check_inside(f"muav.starts[{i}]", p)
        if self.muav.count > 1 and self.monitor.source != "global":
            raise ConfigError("muav.count", self.muav.count,
                              "1 with monitor.source = 'sensed' (a BEACON relays the "
                              "sighting of one intruder); set monitor.source = 'global'")
        zone.check_inside("mission.guard_point", self.mission.guard_point)
        check_bounds(self)

    @property
    def khopca_max(self) -> int:
        """Effective KHOPCA MAX (``protocol.khopca_max`` or ``2 * n_duavs``)."""
        return self.protocol.khopca_max or 2 * self.swarm.n_duavs

    def to_dict(self) -> dict[str, Any]:
        """Plain nested dict (tuples as lists), suitable for JSON/TOML.

        The keys of :data:`LATE_KEYS` are left out while at their defaults, so
        that a configuration that does not use them has the dict, hash and
        trace metadata it had before they existed; :meth:`full_dict` has them all.
        """
        d = self.full_dict()
        for key in LATE_KEYS:
            section, name = key.split(".")
            if getattr(getattr(self, section), name) == getattr(SECTIONS[section](), name):
                del d[section][name]
        return d

    def full_dict(self) -> dict[str, Any]:
        """Every key, as :meth:`to_dict` (for ``config show``)."""
        d = dataclasses.asdict(self)
        return json.loads(json.dumps(d))

    def config_hash(self) -> str:
        """Stable 16-hex-digit hash of everything except ``sim.seed``.

        Runs of one parameter point with different seeds share the hash. With
        ``swarm.deployment = "file"`` the hash covers the positions read from
        ``swarm.deployment_file`` (a digest of them), not the spelling of its
        path: the same file under another path gives the same hash, another
        content another hash. The file is read once per configuration (see
        :func:`duavnet.deployment.file_positions`); if it cannot be read or is
        invalid, the hash covers the path instead (a run of that configuration
        fails with the file's error, so no record carries that hash).
        """
        d = self.to_dict()
        d["sim"].pop("seed", None)
        if self.swarm.deployment == "file":
            from duavnet.deployment import positions_digest

            try:
                d["swarm"]["deployment_file"] = positions_digest(self)
            except ConfigError:
                d["swarm"]["deployment_file"] = "unreadable:" + self.swarm.deployment_file
        blob = json.dumps(d, sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(blob.encode()).hexdigest()[:16]

    def replace(self, **overrides: Any) -> Config:
        """Return a copy with dotted-key overrides applied (validated)."""
        return build_config(self.to_dict(), overrides.items())

    def get(self, key: str) -> Any:
        """Value of a dotted key, e.g. ``cfg.get("swarm.n_duavs")``."""
        section, name = _split_key(key)
        return getattr(getattr(self, section), name)


def _validate_names(cfg: Config) -> None:
    """Check plugin names against their registries (imports lazily)."""
    from duavnet.channels import LATENCY_MODELS, LOSS_MODELS, RANGE_MODELS
    from duavnet.muav import BEHAVIOURS
    from duavnet.protocols import MISSIONS, PROTOCOLS

    PROTOCOLS.get(cfg.protocol.name)
    MISSIONS.get(cfg.mission.name)
    BEHAVIOURS.get(cfg.muav.behaviour)
    RANGE_MODELS.get(cfg.channel.range_model)
    LATENCY_MODELS.get(cfg.channel.latency_model)
    LOSS_MODELS.get(cfg.channel.loss)


_NO_VALUE = object()


def all_keys() -> list[str]:
    """Every public dotted configuration key."""
    return [f"{s}.{f.name}" for s, cls in SECTIONS.items() for f in fields(cls)]


def _split_key(key: str, value: Any = _NO_VALUE) -> tuple[str, str]:
    """Split a dotted key; an unknown one raises with the value it was given."""
    shown = key if value is _NO_VALUE else _UnknownKey(key, value)
    if key.startswith("faults[") or key.startswith("faults."):
        raise UnknownNameError(key, shown, "a key section.name",
                               "faults are set as a whole: [[faults]] tables in a --config "
                               "file, or --set 'faults=[{kind = \"kill\", at = 5, node = 3}]'")
    if "." not in key:
        raise UnknownNameError(key, shown, "a dotted key section.name", suggest(key, all_keys()))
    section, name = key.split(".", 1)
    if section not in SECTIONS:
        raise UnknownNameError(key, shown, f"a key in one of {sorted(SECTIONS)}",
                               suggest(key, all_keys()))
    names = [f.name for f in fields(SECTIONS[section])]
    if not name:  # "swarm.": no name to match, so list them instead of guessing one
        raise UnknownNameError(key, shown, f"a key of [{section}]: one of {names}")
    if name not in names:
        raise UnknownNameError(key, shown, f"a key of [{section}]", suggest(key, all_keys()))
    return section, name


def _section_hint(name: str, content: Any) -> str:
    """The hint for an unknown top-level name ``name`` of a configuration file."""
    if name == "study" or name == "sweeps":
        return "this looks like a study definition: run it with `duavnet study FILE`"
    if not isinstance(content, Mapping):  # a key written outside its [section]
        owners = [f"{s}.{name}" for s, cls in SECTIONS.items()
                  if name in {f.name for f in fields(cls)}]
        if owners:
            return f"did you mean {owners[0]!r}? write it under [{owners[0].split('.')[0]}]"
        hint = suggest(name, all_keys())
        if hint:
            return hint
    return suggest(name, sorted(SECTIONS))


class _UnknownKey:
    """How an unknown key and its value show in an error: ``unknown key (= 3)``."""

    def __init__(self, key: str, value: Any) -> None:
        self.key, self.value = key, value

    def __repr__(self) -> str:
        return f"unknown key ({self.key} = {self.value!r})"


def _coerce(key: str, value: Any, default: Any) -> Any:
    """Coerce ``value`` to the type of ``default``, or raise ConfigError."""
    if isinstance(default, bool):
        if isinstance(value, bool):
            return value
        raise ConfigError(key, value, "true or false")
    if isinstance(default, int):
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        if isinstance(value, float) and value.is_integer() and abs(value) <= INT_MAX:
            return int(value)
        raise ConfigError(key, value, "an integer")
    if isinstance(default, float):
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            v = _finite(key, value)
            return v
        raise ConfigError(key, value, "a number")
    if isinstance(default, str):
        if isinstance(value, str):
            return value
        raise ConfigError(key, value, "a string")
    if key in POINT_LIST_KEYS:
        if isinstance(value, (list, tuple)) and all(
            isinstance(p, (list, tuple)) and all(
                isinstance(v, (int, float)) and not isinstance(v, bool) for v in p)
            for p in value
        ):
            return tuple(tuple(_finite(key, v) for v in p) for p in value)
        raise ConfigError(key, value, "a list of points [[x, y, z], ...]")
    if isinstance(default, tuple):
        if isinstance(value, (int, float)) and not isinstance(value, bool) and len(default) == 3:
            return (_finite(key, value),) * 3
        if isinstance(value, (list, tuple)) and all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in value
        ):
            return tuple(_finite(key, v) for v in value)
        raise ConfigError(key, value, "a list of numbers")
    raise ConfigError(key, value, f"a value like {default!r}")  # pragma: no cover


def _finite(key: str, value: int | float) -> float:
    """``value`` as a finite float, or a ConfigError (``inf``, ``nan``, an int too large)."""
    try:
        v = float(value)
    except OverflowError:
        v = math.inf
    if not math.isfinite(v):
        raise ConfigError(key, value, "a finite number")
    return v


def parse_value(text: str) -> Any:
    """Parse a ``--set`` value: a TOML literal if it is one, else a bare string.

    Args:
        text: The text right of ``=``.

    Returns:
        The parsed value (int, float, bool, list or str).
    """
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except (tomllib.TOMLDecodeError, ValueError):  # ValueError: an int of > 4300 digits
        return text
    except RecursionError:
        return _Nested()


def parse_override(item: str) -> tuple[str, Any]:
    """Split ``key=value`` into the key and its parsed value."""
    key, eq, text = item.partition("=")
    if not eq or not key.strip():
        raise ConfigError("--set", item, "key=value, e.g. swarm.n_duavs=30")
    key, text = key.strip(), text.strip()
    if key == "faults":  # a TOML array of inline tables, nothing else makes sense
        try:
            return key, tomllib.loads(f"v = {text}")["v"]
        except (tomllib.TOMLDecodeError, ValueError, RecursionError) as e:
            raise ConfigError("faults", text, 'a TOML array of inline tables, e.g. '
                              '[{kind="kill", at=200.0, node=3}]',
                              str(e) if isinstance(e, tomllib.TOMLDecodeError) else
                              "nested too deep or a number too large") from None
    return key, parse_value(text)


def build_config(
    data: Mapping[str, Any] | None = None,
    overrides: Iterable[tuple[str, Any]] = (),
) -> Config:
    """Build a validated :class:`Config` from nested data plus dotted overrides.

    Args:
        data: Nested mapping as read from TOML (``{"swarm": {"n_duavs": 30}}``)
            with an optional ``faults`` array of tables.
        overrides: ``(dotted_key, value)`` pairs applied after ``data``.

    Returns:
        The configuration.

    Raises:
        ConfigError: Unknown key, wrong type or value out of range.
    """
    from duavnet.faults import parse_faults

    data = dict(data or {})
    raw_faults = data.pop("faults", [])
    values: dict[str, dict[str, Any]] = {s: {} for s in SECTIONS}
    for section, content in data.items():
        if section not in SECTIONS:
            raise UnknownNameError(section, section, f"a section in {sorted(SECTIONS)}",
                                   _section_hint(section, content))
        if not isinstance(content, Mapping):
            raise ConfigError(section, content, "a table of keys")
        for name, value in content.items():
            check_plain(f"{section}.{name}", value)
            values[section][name] = value
    for key, value in overrides:
        if isinstance(value, _Nested):
            raise ConfigError(key, value, f"a value nested at most {DEPTH_MAX - 1} deep")
        if key == "faults":
            raw_faults = value
            continue
        section, name = _split_key(key, value)
        check_plain(key, value)
        values[section][name] = value
    sections: dict[str, Any] = {}
    for section, cls in SECTIONS.items():
        defaults = cls()
        kwargs: dict[str, Any] = {}
        for name, value in values[section].items():
            _split_key(f"{section}.{name}", value)
            kwargs[name] = _coerce(f"{section}.{name}", value, getattr(defaults, name))
        sections[section] = cls(**kwargs)
    if not isinstance(raw_faults, (list, tuple)):
        raise ConfigError("faults", raw_faults, "an array of tables [[faults]]")
    check_plain("faults", raw_faults)
    faults = parse_faults(list(raw_faults), sections["swarm"].n_duavs)
    return Config(**sections, faults=faults)


def load_config(
    path: str | Path | None = None,
    overrides: Iterable[str] = (),
    seed: int | None = None,
    preset: str | None = None,
) -> Config:
    """Load a configuration from an optional TOML file and ``key=value`` overrides.

    A relative ``swarm.deployment_file`` written in the TOML file is relative
    to the folder of that file (it is stored as an absolute path, so that
    ``config show`` output loads from anywhere); one given as an override
    (``--set``) is relative to the working directory.

    Args:
        path: TOML file, or None for the defaults.
        overrides: ``key=value`` strings, applied in order.
        seed: If given, overrides ``sim.seed``.
        preset: Name of a preset (:mod:`duavnet.presets`) applied first, under
            the file and the overrides.

    Returns:
        The validated configuration.

    Raises:
        ConfigError: On any invalid input, including a malformed or missing file.
    """
    data: dict[str, Any] = {}
    if path is not None:
        p = Path(path)
        try:
            text = read_regular(p, CONFIG_FILE_MAX).decode("utf-8-sig")
        except OSError as e:
            raise ConfigError("--config", str(path), "a readable TOML file",
                              e.strerror or "") from None
        except UnicodeDecodeError as e:
            raise ConfigError("--config", str(path), "a UTF-8 encoded TOML file",
                              f"byte {e.object[e.start]:#04x} at offset {e.start} "
                              "is not UTF-8") from None
        except ValueError as e:  # not a regular file, or too large
            raise ConfigError("--config", str(path), "a readable TOML file", str(e)) from None
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as e:
            raise ConfigError("--config", str(path), "valid TOML", str(e)) from None
        except (ValueError, RecursionError):  # an int of > 4300 digits; nesting
            raise ConfigError("--config", str(path), "valid TOML of plain values",
                              "a number too large or tables nested too deep") from None
        _relative_to_file(data, p)
    if preset is not None:
        data = _with_preset(preset, data)
    pairs = [parse_override(o) for o in overrides]
    if seed is not None:
        pairs.append(("sim.seed", seed))
    return build_config(data, pairs)


def _with_preset(name: str, data: dict[str, Any]) -> dict[str, Any]:
    """Nested ``data`` laid over the overrides of preset ``name``."""
    from duavnet.presets import preset_overrides

    out: dict[str, Any] = {}
    for key, value in preset_overrides(name):
        section, field_name = key.split(".", 1)
        out.setdefault(section, {})[field_name] = value
    for section, content in data.items():
        if isinstance(content, Mapping) and isinstance(out.get(section), dict):
            out[section] = {**out[section], **content}
        else:
            out[section] = content
    return out


#: Keys whose relative path in a configuration file is relative to that file's folder.
PATH_KEYS = ("swarm.deployment_file",)


def _relative_to_file(data: dict[str, Any], path: Path) -> None:
    """Make the relative :data:`PATH_KEYS` of TOML ``data`` relative to ``path``'s folder."""
    for key in PATH_KEYS:
        section, name = key.split(".")
        table = data.get(section)
        if not isinstance(table, dict):
            continue
        value = table.get(name)
        if isinstance(value, str) and value and not Path(value).is_absolute():
            table[name] = str(path.parent.absolute() / value)


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(v)  # pragma: no cover


def to_toml(cfg: Config) -> str:
    """Render the full effective configuration as TOML (round-trips via load)."""
    d = cfg.full_dict()
    out: list[str] = [f"# duavnet configuration, hash {cfg.config_hash()}"]
    for section in SECTIONS:
        out.append(f"\n[{section}]")
        for k, v in d[section].items():
            out.append(f"{k} = {_toml_value(v)}")
    for fault in d["faults"]:
        out.append("\n[[faults]]")
        for k, v in fault.items():
            if v is None or v == [] or v == ():
                continue
            out.append(f"{k} = {_toml_value(v)}")
    return "\n".join(out) + "\n"
