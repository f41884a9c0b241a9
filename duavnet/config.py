"""Run configuration: frozen dataclasses with the paper's defaults.

Public keys are dotted ``section.field`` names (``swarm.n_branches``). A
configuration is built from defaults, then a TOML file, then ``--set`` overrides;
every value is type-checked and range-checked at this public edge, so the
simulation trusts it inside. See ``docs/model.md`` for the reason of every
default.

Split by concept: :mod:`duavnet.config_spec` (the spec of every key: type, rules,
choices, bound, unit, doc; see :mod:`duavnet.schema`), :mod:`duavnet.bounds` (the
limits the bounds are made of), :mod:`duavnet.config_keys` (key lookup with did-you-mean),
:mod:`duavnet.config_text` (files, TOML, ``--set``, presets, TOML output). Their
public names are importable from here as well.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

# The bounds and the configuration text were split out of this module; their public
# names stay importable from duavnet.config (each module's __all__).
from duavnet.bounds import *  # noqa: F403
from duavnet.bounds import DEPTH_MAX, _Nested, check_plain
from duavnet.config_keys import _check, keys_of, section_hint, split_key
from duavnet.config_spec import (  # noqa: F401 - the choice lists and BOUNDS are public here
    ASSIGNMENTS,
    BOUNDS,
    ESCORT_FORMATIONS,
    MONITOR_SOURCES,
    SEARCH_MODES,
    SPECS,
    check_bounds,
    check_section,
)
from duavnet.config_text import *  # noqa: F403
from duavnet.config_text import _relative_to_file, _with_preset, parse_override, read_toml
from duavnet.errors import NO_VALUE, ConfigError, UnknownKeyError
from duavnet.plugins import check_plugin_names


@dataclass(frozen=True)
class ZoneConfig:
    """Flight zone, the box ``[0,Lx]x[0,Ly]x[0,Lz]``.

    Attributes:
        size: Box edge lengths (u). A single number means a cube.
    """

    size: tuple[float, float, float] = (500.0, 500.0, 500.0)

    def __post_init__(self) -> None:
        check_section("zone", self)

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
        avoidance: How a dUAV avoids colliding with an intruder: ``steer``
            (default, revision 3: besides the separation force, its velocity
            never points toward an intruder nearer than ``eps_d``) or
            ``separation`` (the separation force alone, revision 2).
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
    avoidance: str = "steer"

    def __post_init__(self) -> None:
        check_section("swarm", self)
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
        border_margin: How far from a face ``resister`` stops its own outward
            motion: ``wind`` (default, revision 3: ``max(wobble_radius, eps_m)``,
            and a face that near closes its directions, so a formation behind
            it boxes it in) or ``threshold`` (``eps_m``, revision 2).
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
    border_margin: str = "wind"

    def __post_init__(self) -> None:
        check_section("muav", self)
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
        check_section("channel", self)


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
        check_section("protocol", self)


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
        check_section("mission", self)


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
        check_section("monitor", self)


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
        check_section("sim", self)
        _check("sim.dt", self.dt, self.dt <= self.max_time,
               f"a step no longer than sim.max_time = {self.max_time} (else the run has "
               f"no mobility step)")


#: Keys added after the single-intruder model was frozen (several intruders,
#: docs/model.md): :meth:`Config.to_dict` and so the config hash leave them out
#: while at their defaults.
LATE_KEYS = ("muav.count", "muav.starts", "mission.assignment", "mission.assign_interval",
             "mission.assign_hops", "mission.assign_timeout")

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
        check_plugin_names(self)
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


def all_keys() -> list[str]:
    """Every public dotted configuration key."""
    return keys_of(SECTIONS)


def _split_key(key: str, value: Any = NO_VALUE) -> tuple[str, str]:
    """Split a dotted key; an unknown one raises with the value it was given."""
    return split_key(SECTIONS, key, value)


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
            raise UnknownKeyError(section, content, f"a section in {sorted(SECTIONS)}",
                                  section_hint(SECTIONS, section, content))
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
        kwargs: dict[str, Any] = {}
        for name, value in values[section].items():
            key = f"{section}.{name}"
            _split_key(key, value)
            kwargs[name] = SPECS[key].kind.coerce(key, value)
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
        data = read_toml(Path(path))
        _relative_to_file(data, Path(path))
    if preset is not None:
        data = _with_preset(preset, data)
    pairs = [parse_override(o) for o in overrides]
    if seed is not None:
        pairs.append(("sim.seed", seed))
    return build_config(data, pairs)
