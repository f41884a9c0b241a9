"""The spec of every key of a study definition: its tables, as :mod:`duavnet.schema` specs.

:mod:`duavnet.study.parse` checks a definition against these tables; what is
checked across keys (a sweep's points, its checks' ``at``, ``compare``, the plan's
size) stays there. Each table's keys are the constants of
:mod:`duavnet.study.constants`, in their order.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from duavnet.errors import ConfigError
from duavnet.schema import ANY, BOOL, STR, Kind, Spec, Table, checked, finite, optional
from duavnet.study.constants import (
    CHECK_KEYS,
    EXPECTATIONS,
    MAX_RUNS,
    PAPER_KEYS,
    POINT_KEYS,
    STUDY_KEYS,
    STUDY_KINDS,
    SWEEP_KEYS,
)


def study_int(lo: int, hi: int = 2**63 - 1) -> Kind:
    """An integer in ``[lo, hi]`` (the message gives ``hi`` only to a value beyond it)."""
    def convert(key: str, v: Any) -> Any:
        if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
            raise ConfigError(key, v, f"an integer in [{lo}, {hi}]"
                              if isinstance(v, int) and v > hi else f"an integer >= {lo}")
        return v
    return Kind(f"an integer >= {lo}", convert)


#: A finite number (a check's ``at`` and ``from``).
NUMBER = checked("a number", finite, float)
#: The shape of each table and array (what a message says it must be).
TABLE = checked("a table", lambda v: isinstance(v, Mapping))
BASE = checked("a configuration table", lambda v: isinstance(v, Mapping))
PAPER = checked("a table (claim, figure, checks)", lambda v: isinstance(v, Mapping))
SWEEPS = checked("an array of tables [[sweeps]]", lambda v: isinstance(v, list))
POINT = checked("a table with x, label, set", lambda v: isinstance(v, Mapping))
VALUES = checked("a non-empty list", lambda v: isinstance(v, list) and bool(v))
POINTS = checked("a non-empty array of tables",
                 lambda v: isinstance(v, list) and bool(v))
_NAMES = checked("a list of record field names",
                 lambda v: isinstance(v, list) and all(isinstance(f, str) for f in v))
_POSITIVE_TIME = optional(checked("a number > 0 (tick)", lambda v: finite(v) and v > 0))


def _table(keys: tuple[str, ...], specs: dict[str, Spec]) -> Table:
    """The study :class:`~duavnet.schema.Table` of ``keys`` (in their order), one spec each."""
    if set(specs) != set(keys):  # pragma: no cover - a spec missing or extra is a bug
        raise ValueError(f"study keys without a spec or specs without a key: "
                         f"{sorted(set(specs) ^ set(keys))}")
    return Table({k: specs[k] for k in keys}, sep=" ", study_style=True)


#: The top level of a study file.
TOP_TABLE = _table(("study", "base", "sweeps"), {
    "study": Spec(ANY, "The study's own keys", "table", default={}),
    "base": Spec(ANY, "The configuration every point starts from", "table", default={}),
    "sweeps": Spec(ANY, "The sweeps, each a set of points", "tables", default=[]),
})
#: The ``[study]`` table (its name is checked by :func:`check_name`).
STUDY_TABLE = _table(STUDY_KEYS, {
    "name": Spec(ANY, "Names the results and report folders; default the file name", "name"),
    "description": Spec(STR, "What the study asks", "text", default=""),
    "kind": Spec(ANY, "Selects the report's extra sections", "name", choices=STUDY_KINDS,
                 default="generic"),
    "seed": Spec(study_int(0), "Root of every run's sim.seed", "1", default=0),
    "runs": Spec(study_int(1, MAX_RUNS), "Runs per point", "count", default=10),
    "base_runs": Spec(study_int(0, MAX_RUNS), "Runs of the base point; 0 is runs", "count",
                      default=0),
    "max_time": Spec(_POSITIVE_TIME, "Per-run time limit, sim.max_time of every point", "tick"),
    "fields": Spec(_NAMES, "Record fields the report shows", "name",
                   default=["success", "mission_time"]),
    "include_base": Spec(BOOL, "Run the base configuration as a point", "bool", default=True),
    "note": Spec(STR, "A note the report shows", "text", default=""),
})
#: One ``[[sweeps]]`` table; ``values``, ``points`` and ``set`` are checked where they are used.
SWEEP_TABLE = _table(SWEEP_KEYS, {
    "name": Spec(ANY, "Names the sweep and its figure; default the key", "name"),
    "label": Spec(optional(STR), "The x axis label; default the key", "text"),
    "unit": Spec(STR, "The unit of x", "text", default=""),
    "key": Spec(STR, "The swept configuration key (with values)", "key", default=""),
    "values": Spec(ANY, "The key's values, one point each", "list"),
    "points": Spec(ANY, "Points of several keys, [[sweeps.points]]", "tables"),
    "set": Spec(ANY, "Overrides every point of the sweep gets", "table", default={}),
    "baseline_x": Spec(ANY, "The x of the base point, shown as the sweep's first", "x"),
    "paper": Spec(ANY, "The paper's claim and its trend checks", "table", default={}),
    "verdict": Spec(optional(BOOL), "Give a resilience verdict; default with kind resilience",
                    "bool"),
    "log_x": Spec(BOOL, "A log x axis", "bool", default=False),
    "note": Spec(STR, "A note the report shows", "text", default=""),
    "compare": Spec(checked("the name of another sweep (a string)",
                            lambda v: isinstance(v, str)),
                    "Another sweep the report compares this one with", "name", default=""),
})
#: One ``[[sweeps.points]]`` table.
POINT_TABLE = _table(POINT_KEYS, {
    "x": Spec(ANY, "The point's x; default its index", "x"),
    "label": Spec(optional(STR), "The point's label; default sweep=x", "text"),
    "set": Spec(ANY, "The point's overrides", "table", default={}),
})
#: A sweep's ``paper`` table.
PAPER_TABLE = _table(PAPER_KEYS, {
    "claim": Spec(optional(STR), "What the paper says", "text"),
    "figure": Spec(optional(STR), "The paper's figure", "text"),
    "checks": Spec(checked("an array of tables {metric = ..., expect = ...}",
                           lambda v: isinstance(v, list)), "Trend checks", "tables", default=[]),
})
#: One trend check; ``at`` is checked with ``expect`` (:func:`_check_at`).
CHECK_TABLE = _table(CHECK_KEYS, {
    "metric": Spec(checked("the name of a record field, e.g. 'mission_time'",
                           lambda v: isinstance(v, str) and bool(v)), "The checked field",
                   "name"),
    "expect": Spec(ANY, "The expected trend", "name", choices=EXPECTATIONS,
                   required=f"one of {list(EXPECTATIONS)}"),
    "at": Spec(ANY, "The x beyond which the mission fails (fails_above, fails_below)", "x"),
    "from": Spec(optional(NUMBER), "The x from which the trend is checked", "x"),
})
