"""The field spec of every configuration key: type, rules or choices, bound, unit and doc.

:data:`SPECS` is the one table of what each ``section.field`` key takes (see
:mod:`duavnet.schema`); the sections of :mod:`duavnet.config` check their fields
with :func:`check_section`, :func:`check_bounds` applies the bounds once the whole
configuration is built, and :data:`BOUNDS` is the bounds alone. The reason of every
bound is in docs/model.md, "Bounds of the configuration"; of every default, in the
section of its key.
"""

from __future__ import annotations

import math
from dataclasses import fields
from typing import TYPE_CHECKING, Any

from duavnet.bounds import (
    INT_MAX,
    INTRUDERS_MAX,
    LENGTH_MAX,
    N_MAX,
    PERIOD_MIN,
    TIME_MAX,
    TINY,
    WEIGHT_MAX,
    WOBBLE_TABLE_MAX,
)
from duavnet.errors import ConfigError
from duavnet.schema import (
    ANGLE,
    BOOL,
    FLOAT,
    FRACTION,
    INT,
    NON_NEGATIVE,
    NUMBERS,
    NUMBERS3,
    POINT_OR_EMPTY,
    POINTS,
    POSITIVE,
    PROBABILITY,
    STR,
    Rule,
    Spec,
    at_least,
)

if TYPE_CHECKING:
    from duavnet.config import Config

#: Values of ``swarm.deployment``.
DEPLOYMENTS = ("side", "uniform", "ring", "file")
#: Values of ``channel.jitter``.
JITTERS = ("none", "uniform", "exponential", "normal")
#: Values of ``mission.escort_axis``.
ESCORT_AXES = ("muav", "escort")
#: Values of ``mission.escort_formation``.
ESCORT_FORMATIONS = ("enclose", "cap")
#: Values of ``mission.search``.
SEARCH_MODES = ("hover", "guard")
#: Values of ``swarm.avoidance``.
AVOIDANCES = ("separation", "steer")
#: Values of ``muav.border_margin``.
BORDER_MARGINS = ("threshold", "wind")
#: Values of ``mission.assignment``.
ASSIGNMENTS = ("decentralised", "centralised")
#: Values of ``monitor.source``.
MONITOR_SOURCES = ("global", "sensed")

_L = (TINY, LENGTH_MAX)      # a length
_T = (TINY, TIME_MAX)        # a delay or an age
_P = (PERIOD_MIN, TIME_MAX)  # the period of a repeating process
_W = (TINY, WEIGHT_MAX)      # a weight or factor
_PR = (TINY, 1.0)            # a probability or fraction
_X = (0.0, LENGTH_MAX)       # each coordinate of a point


def _length(doc: str, rule: Rule = POSITIVE, bound: tuple[float, float] = _L) -> Spec:
    return Spec(FLOAT, doc, "u", (rule,), bound=bound)


def _time(doc: str, rule: Rule = POSITIVE, bound: tuple[float, float] = _T) -> Spec:
    return Spec(FLOAT, doc, "tick", (rule,), bound=bound)


def _number(doc: str, unit: str, rule: Rule, bound: tuple[float, float]) -> Spec:
    return Spec(FLOAT, doc, unit, (rule,), bound=bound)


def _prob(doc: str) -> Spec:
    return Spec(FLOAT, doc, "1", (PROBABILITY,), bound=_PR)


def _point(doc: str) -> Spec:
    return Spec(NUMBERS, doc, "u", (POINT_OR_EMPTY,), bound=_X)


def _flag(doc: str) -> Spec:
    return Spec(BOOL, doc, "bool")


def _name(doc: str, choices: tuple[str, ...] = (), plugin: str = "") -> Spec:
    return Spec(STR, doc, "name", choices=choices, plugin=plugin)


def _count(doc: str, least: int, bound: tuple[int, int], expected: str = "") -> Spec:
    return Spec(INT, doc, "count", (at_least(least, expected),), bound=bound)


#: ``section.field`` -> its spec, in the order of the sections' fields.
SPECS: dict[str, Spec] = {
    "zone.size": Spec(NUMBERS3, "Edge lengths [Lx, Ly, Lz] of the flight zone; one number is a "
                      "cube", "u", (Rule(lambda v: len(v) == 3, "three lengths [Lx, Ly, Lz]"),
                                    Rule(lambda v: all(s > 0 for s in v), "lengths > 0")),
                      bound=(1.0, LENGTH_MAX)),
    # ---------------------------------------------------------------- swarm
    "swarm.n_duavs": _count("Number of dUAVs", 1, (1, N_MAX)),
    "swarm.n_branches": _count("n_B, most children of a cluster head", 1, (1, N_MAX)),
    "swarm.eps_d": _length("Collision threshold of a dUAV"),
    "swarm.wobble_radius": _length("Wobble amplitude R of a dUAV", NON_NEGATIVE),
    "swarm.wobble_frequency": _number("Wobble noise frequency of a dUAV", "1/tick", POSITIVE,
                                      _PR),
    "swarm.speed": _number("Top speed of a dUAV", "u/tick", POSITIVE, _L),
    "swarm.body_radius": _length("UAV body radius for contact counting", NON_NEGATIVE),
    "swarm.separation_c": _length("Constant c added to separation forces", NON_NEGATIVE),
    "swarm.deployment": _name("Where the dUAVs start", DEPLOYMENTS),
    "swarm.side_fraction": Spec(FLOAT, "Slab depth of the side deployment, a fraction of Ly", "1",
                                (FRACTION,), bound=_PR),
    "swarm.deployment_file": Spec(STR, "CSV/NPY file of one x,y,z row per dUAV (deployment = "
                                  "'file')", "path"),
    "swarm.avoidance": _name("How a dUAV avoids an intruder: separation, or also steer clear "
                             "inside eps_d", AVOIDANCES),
    # ---------------------------------------------------------------- muav
    "muav.eps_m": _length("Collision threshold of the mUAV"),
    "muav.wobble_radius": _length("Wobble amplitude of the mUAV", NON_NEGATIVE),
    "muav.wobble_frequency": _number("Wobble noise frequency of the mUAV", "1/tick", POSITIVE,
                                     _PR),
    "muav.speed": _number("Top speed of the mUAV", "u/tick", POSITIVE, _L),
    "muav.behaviour": _name("Registered behaviour of the mUAV", plugin="muav.BEHAVIOURS"),
    "muav.sense_range": _length("Distance at which resister and evader notice dUAVs"),
    "muav.goal": _point("Target point of resister and goal_seeker; [] is the zone centre"),
    "muav.goal_weight": _number("Weight of the pull to muav.goal", "1", NON_NEGATIVE, _W),
    "muav.avoid_range": _length("A resister never heads toward a dUAV nearer than this"),
    "muav.start": _point("Start anchor of the mUAV; [] is the zone centre"),
    "muav.count": _count("Number of intruders, each with muav.behaviour", 1, (1, INTRUDERS_MAX)),
    "muav.starts": Spec(POINTS, "Start anchor of every intruder, [] or muav.count points", "u"),
    "muav.border_margin": _name("A resister's own outward motion stops within eps_m or its "
                                "wind's reach of a face", BORDER_MARGINS),
    # ---------------------------------------------------------------- channel
    "channel.range": _length("Communication range: unit-disk radius, or log_distance's 50 % "
                             "range"),
    "channel.range_model": _name("Registered range model", plugin="RANGE_MODELS"),
    "channel.pathloss_exponent": _number("Path-loss exponent of log_distance", "1", POSITIVE,
                                         (0.1, 10.0)),
    "channel.shadowing_db": _number("Log-normal shadowing deviation of log_distance", "dB",
                                    NON_NEGATIVE, (TINY, 100.0)),
    "channel.latency": _time("Base latency of every message", NON_NEGATIVE),
    "channel.latency_model": _name("Registered latency model", plugin="LATENCY_MODELS"),
    "channel.propagation_speed": _number("Speed of the distance term of the latency; 0 is off",
                                         "u/tick", NON_NEGATIVE, (TINY, 1e12)),
    "channel.jitter": _name("Jitter distribution of the latency", JITTERS),
    "channel.jitter_scale": _time("Jitter width, mean or deviation", NON_NEGATIVE),
    "channel.loss": _name("Registered loss model", plugin="LOSS_MODELS"),
    "channel.loss_p": _prob("Loss probability of bernoulli"),
    "channel.ge_p_good_to_bad": _prob("Gilbert-Elliott good -> bad probability per message"),
    "channel.ge_p_bad_to_good": _prob("Gilbert-Elliott bad -> good probability per message"),
    "channel.ge_loss_good": _prob("Gilbert-Elliott loss probability in the good state"),
    "channel.ge_loss_bad": _prob("Gilbert-Elliott loss probability in the bad state"),
    # ---------------------------------------------------------------- protocol
    "protocol.name": _name("Registered clustering protocol", plugin="PROTOCOLS"),
    "protocol.khopca_max": Spec(INT, "KHOPCA MAX weight; 0 is 2 * swarm.n_duavs", "count", (
        Rule(lambda v: v >= 0, "an integer >= 0 (0 = 2 * n_duavs)"),
        Rule(lambda v: v != 1, "0 (= 2 * n_duavs) or an integer >= 2 (MAX must exceed MIN + 1)"),
    ), bound=(2, 1_000_000)),
    "protocol.beacon_interval": _time("Beacon and protocol update period", bound=_P),
    "protocol.neighbor_timeout": _number("Neighbour expiry", "beacon intervals", POSITIVE, _W),
    "protocol.join_timeout": _time("Wait for a JOIN answer before retrying", bound=_P),
    "protocol.rebalance": _flag("Run the cluster head's re-balancing (Algorithm 5)"),
    "protocol.retransmit_interval": _time("Re-send period of the tree's unacknowledged control "
                                          "messages; 0 turns ARQ off", NON_NEGATIVE, _P),
    "protocol.repair_branches": _flag("A CH short of n_B branches moves a deep member to a new "
                                      "one"),
    # ---------------------------------------------------------------- mission
    "mission.name": _name("Registered mission behaviour", plugin="MISSIONS"),
    "mission.beta": Spec(FLOAT, "Enclosing angle during chase", "rad", (ANGLE,),
                         bound=(TINY, math.pi)),
    "mission.beta_escort": Spec(FLOAT, "Enclosing angle during escort", "rad", (ANGLE,),
                                bound=(TINY, math.pi)),
    "mission.formation_interval": _time("Period of a CH's ROTATION messages", bound=_P),
    "mission.formation_timeout": _time("Age after which a member without ROTATION follows its "
                                       "parent"),
    "mission.prediction": _flag("Use the mUAV movement prediction in the chase (Algorithm 6)"),
    "mission.prediction_factor": _number("Extrapolation factor of the two-sample prediction", "1",
                                         NON_NEGATIVE, _W),
    "mission.w0": _number("Weight of the prediction force v_p", "1", NON_NEGATIVE, _W),
    "mission.w1": _number("Weight of the heading force n", "1", NON_NEGATIVE, _W),
    "mission.escort_push": _number("s: an escorting CH steers to mUAV - e * s * eps_m", "1",
                                   NON_NEGATIVE, _W),
    "mission.escort_detour": _flag("An escorting CH in front of the mUAV goes round it"),
    "mission.escort_axis": _name("Formation axis during escort (with escort_formation = 'cap')",
                                 ESCORT_AXES),
    "mission.escort_formation": _name("The members' escort targets", ESCORT_FORMATIONS),
    "mission.escort_radius": _length("Radius of the enclose cap"),
    "mission.clusterless_chase": _flag("A dUAV in no cluster of two or more chases alone"),
    "mission.enclosure_radius": _length("dUAVs this near the mUAV count for the enclosure"),
    "mission.standoff": _length("Distance from the mUAV a lone parent-less dUAV flies to; 0 "
                                "hovers", NON_NEGATIVE),
    "mission.search": _name("What a CH that knows no sighting does", SEARCH_MODES),
    "mission.guard_point": _point("The point a guard CH holds; [] is the zone centre"),
    "mission.assignment": _name("How clusters are assigned to intruders", ASSIGNMENTS),
    "mission.assign_interval": _time("Period of a CH's CLAIM and of the centralised assignment",
                                     bound=_P),
    "mission.assign_hops": _count("Hops a CLAIM travels", 1, (1, 1000)),
    "mission.assign_timeout": _time("Age after which a heard CLAIM is forgotten"),
    # ---------------------------------------------------------------- monitor
    "monitor.interval": _time("Period of monitor samples", bound=_P),
    "monitor.noise": _length("Deviation of the Gaussian position noise per axis", NON_NEGATIVE),
    "monitor.delay": _time("Age of the position reported", NON_NEGATIVE),
    "monitor.source": _name("Who gets the samples: every dUAV, or the dUAVs that sense the "
                            "mUAV", MONITOR_SOURCES),
    "monitor.sense_range": _length("On-board sensing range of source = 'sensed'"),
    # ---------------------------------------------------------------- sim
    "sim.dt": _time("Mobility step, at most sim.max_time", bound=_P),
    "sim.max_time": _time("Time limit; reaching it is a failure", bound=_P),
    "sim.seed": Spec(INT, "Root seed of the run", "1", (at_least(0),), bound=(1, INT_MAX)),
    "sim.stable_window": _time("Time a cluster must be stable to count as converged"),
    "sim.trace_every": Spec(INT, "Trace sampling period", "steps", (at_least(1),),
                            bound=(1, 1_000_000_000)),
    "sim.check_invariants": _flag("Run the invariant monitor"),
}

#: ``key: (lo, hi)``: a non-zero value must lie in ``[lo, hi]`` (each coordinate of a point
#: key, which is a position: no lower bound); zero, where a key's rules allow it, means "off"
#: or "none". The bounds of :data:`SPECS`; docs/model.md gives the reasons.
BOUNDS: dict[str, tuple[float, float]] = {k: s.bound for k, s in SPECS.items()
                                          if s.bound is not None}


def check_section(section: str, obj: Any) -> None:
    """Check every field of configuration section ``obj`` against its spec (not its bound).

    Args:
        section: The section's name (``"swarm"``).
        obj: The section's dataclass instance.

    Raises:
        ConfigError: The first field whose value breaks a rule or is not a choice.
    """
    for f in fields(obj):
        key = f"{section}.{f.name}"
        SPECS[key].check_value(key, getattr(obj, f.name))


def check_bounds(cfg: Config) -> None:
    """Check every bound of :data:`SPECS`, the wobble table size and the faults' numbers.

    Raises:
        ConfigError: The first key out of its bound.
    """
    from duavnet.faults import check_fault_bounds

    for key, spec in SPECS.items():
        section, name = key.split(".")
        spec.check_bound(key, getattr(getattr(cfg, section), name))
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
    check_fault_bounds(cfg.faults)
