"""Studies: parameter sweeps over many runs, on local processes or a Dask cluster.

A study is a TOML definition (see ``studies/*.toml`` and ``docs/model.md``,
section "Studies and reports"): a base configuration, sweeps (a key with a list
of values, or an explicit list of override sets), runs per point, a study seed
and the record fields of interest. :func:`load_study` turns it into a plan of
points; :func:`run_study` runs every (point, run) pair once and appends each
finished run to a Parquet dataset (one file per run, written atomically), so a
killed study loses only the runs in flight and ``--resume`` continues it.

The seed of a run is a pure function of the study seed, the point's
configuration hash and the run index, so results do not depend on the number of
workers, on the scheduler or on the order in which runs finish.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import platform
import re
import subprocess
import sys
import time
import traceback
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from duavnet.atomic import atomic_write, atomic_write_bytes
from duavnet.errors import ConfigError, StudyError, shown
from duavnet.registry import suggest

#: Keys allowed in a study file's ``[study]`` table.
STUDY_KEYS = ("name", "description", "kind", "seed", "runs", "base_runs", "max_time",
              "fields", "include_base", "note")
#: Keys allowed in one ``[[sweeps]]`` table.
SWEEP_KEYS = ("name", "label", "unit", "key", "values", "points", "set", "baseline_x", "paper",
              "verdict", "log_x", "note", "compare")
#: Keys allowed in one ``[[sweeps.points]]`` table.
POINT_KEYS = ("x", "label", "set")
#: Study kinds; the kind selects the report's extra sections.
STUDY_KINDS = ("generic", "paper", "resilience", "ablation")
#: Keys allowed in one ``[sweeps.paper]`` table.
PAPER_KEYS = ("claim", "figure", "checks")
#: Keys allowed in one of its ``checks``.
CHECK_KEYS = ("metric", "expect", "at", "from")
#: Trend expectations of a check (rules in :func:`duavnet.report.check_trend`).
EXPECTATIONS = ("increasing", "decreasing", "flat", "decreasing_saturating", "fails_above",
                "fails_below")
#: Expectations about the success rate, with a threshold ``at``.
FAIL_EXPECTATIONS = ("fails_above", "fails_below")
#: Suffix of a record field divided by ``swarm.n_duavs`` (per-dUAV overhead).
PER_DUAV = "_per_duav"

MANIFEST = "manifest.json"
#: Most runs in one study's plan (each is a file in ``OUT/runs``; the plan is built whole).
MAX_RUNS = 1_000_000
#: Lock file of a results directory while a study writes to it (holds who writes).
LOCK_FILE = ".duavnet-lock"
RUNS_DIR = "runs"
RESULTS_FILE = "results.parquet"
_RUN_FILE = re.compile(r"^([0-9a-f]{16})-r(\d{5})\.parquet$")
#: A study or sweep name: it names a folder (``results/NAME``, ``reports/NAME``) and a file
#: (``figures/NAME.png``), so no path separator, no ``..``, no leading dot or dash.
_SAFE_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.+=-]{0,79}")


# --------------------------------------------------------------------------- definition
@dataclass(frozen=True)
class Point:
    """One parameter point: a configuration run ``runs`` times with different seeds.

    Attributes:
        id: The configuration hash of the point (``Config.config_hash()``).
        index: Position in the study's plan (first appearance).
        label: Human-readable name, e.g. ``swarm.n_duavs=30``.
        overrides: Dotted ``(key, value)`` pairs applied to the base data.
    """

    id: str
    index: int
    label: str
    overrides: tuple[tuple[str, Any], ...]


@dataclass(frozen=True)
class Sweep:
    """One sweep: an ordered list of points along one parameter or condition.

    Attributes:
        name: Short identifier (``n_duavs``).
        label: Axis label (``number of dUAVs``).
        unit: Unit of the swept parameter (``u``, ``tick`` or ``""``).
        key: The swept dotted key, or ``""`` for an explicit point list.
        xs: The x value of each point (numbers, strings or booleans).
        point_ids: The point id (configuration hash) of each x.
        paper: The paper's claim for this sweep (``claim``, ``figure``, ``checks``).
        verdict: Whether the report writes a resilience verdict for this sweep.
        log_x: Plot the x axis logarithmically.
        note: Free text shown in the report.
        compare: Name of another sweep of the study whose points the report
            compares with this sweep's, x value by x value (``""``: none).
    """

    name: str
    label: str
    unit: str
    key: str
    xs: tuple[Any, ...]
    point_ids: tuple[str, ...]
    paper: dict[str, Any] = field(default_factory=dict)
    verdict: bool = False
    log_x: bool = False
    note: str = ""
    compare: str = ""


@dataclass(frozen=True)
class Study:
    """A validated study definition with its plan of points.

    Attributes:
        name: Study name (``paper``).
        description: One paragraph shown in the report.
        kind: ``generic``, ``paper``, ``resilience`` or ``ablation``.
        source: Where the definition came from (file path).
        seed: Study seed; every run seed derives from it.
        runs: Runs per point.
        base_runs: Runs of the base point (at least ``runs``), for its distribution.
        max_time: Per-run ``sim.max_time`` (tick), or None to keep the base value.
        fields: Record fields of interest (report tables).
        base: Base configuration data (nested, as in a config file).
        base_point: Id of the point of the unmodified base, or ``""``.
        points: Every point, in plan order.
        sweeps: The sweeps.
        note: Free text shown in the report.
    """

    name: str
    description: str
    kind: str
    source: str
    seed: int
    runs: int
    max_time: float | None
    fields: tuple[str, ...]
    base: dict[str, Any]
    base_point: str
    points: tuple[Point, ...]
    sweeps: tuple[Sweep, ...]
    note: str = ""
    base_runs: int = 0

    def runs_of(self, point_id: str) -> int:
        """Runs planned for a point: ``runs``, or ``max(runs, base_runs)`` for the base."""
        return max(self.runs, self.base_runs) if point_id == self.base_point else self.runs

    @property
    def total_runs(self) -> int:
        """Runs in the whole plan."""
        return sum(self.runs_of(p.id) for p in self.points)

    def point(self, point_id: str) -> Point:
        """The point with this id."""
        for p in self.points:
            if p.id == point_id:
                return p
        raise KeyError(point_id)

    def base_pairs(self) -> list[tuple[str, Any]]:
        """Overrides every point gets before its own (the study's ``max_time``)."""
        return [] if self.max_time is None else [("sim.max_time", self.max_time)]

    def config(self, point: Point, seed: int | None = None) -> Any:
        """The validated :class:`~duavnet.config.Config` of a point (optionally seeded)."""
        from duavnet.config import build_config

        pairs = [*self.base_pairs(), *point.overrides]
        if seed is not None:
            pairs.append(("sim.seed", seed))
        return build_config(self.base, pairs)

    def tasks(self) -> Iterator[RunTask]:
        """Every (point, run) of the plan, run-major so partial studies stay balanced."""
        base_pairs = self.base_pairs()
        for r in range(max(self.runs, self.base_runs)):
            for p in self.points:
                if r >= self.runs_of(p.id):
                    continue
                yield RunTask(self.name, p.id, p.index, p.label, r,
                              run_seed(self.seed, p.id, r), self.base,
                              tuple([*base_pairs, *p.overrides]))

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready description (stored in the manifest, read by the report)."""
        from duavnet.config import build_config

        base_cfg = build_config(self.base, self.base_pairs())
        return {
            "name": self.name, "description": self.description, "kind": self.kind,
            "source": self.source, "seed": self.seed, "runs": self.runs,
            "base_runs": self.runs_of(self.base_point) if self.base_point else 0,
            "max_time": self.max_time, "fields": list(self.fields), "note": self.note,
            "base": self.base, "base_point": self.base_point,
            "base_config": base_cfg.to_dict(), "base_config_hash": base_cfg.config_hash(),
            "points": [{"id": p.id, "index": p.index, "label": p.label,
                        "overrides": [[k, v] for k, v in p.overrides]} for p in self.points],
            "sweeps": [{"name": s.name, "label": s.label, "unit": s.unit, "key": s.key,
                        "xs": list(s.xs), "point_ids": list(s.point_ids), "paper": s.paper,
                        "verdict": s.verdict, "log_x": s.log_x, "note": s.note,
                        "compare": s.compare}
                       for s in self.sweeps],
        }


@dataclass(frozen=True)
class RunTask:
    """Everything a worker needs for one run (picklable, no Config object).

    Attributes:
        study: Study name.
        point: Point id.
        point_index: Point position in the plan.
        point_label: Point label.
        run_index: Run index within the point (0-based).
        seed: The run's ``sim.seed``.
        base: Base configuration data.
        overrides: Dotted overrides of the point (``sim.seed`` is added by the worker).
    """

    study: str
    point: str
    point_index: int
    point_label: str
    run_index: int
    seed: int
    base: dict[str, Any]
    overrides: tuple[tuple[str, Any], ...]

    @property
    def file_name(self) -> str:
        """Name of the run's Parquet file in ``OUT/runs``."""
        return run_file_name(self.point, self.run_index)


def run_file_name(point_id: str, run_index: int) -> str:
    """File name of one stored run: ``<point id>-r<run index>.parquet``."""
    return f"{point_id}-r{run_index:05d}.parquet"


def run_seed(study_seed: int, point_id: str, run_index: int) -> int:
    """Seed of one run, independent of workers and completion order.

    ``SeedSequence([study_seed, int(point_id, 16), run_index])`` hashes the three
    numbers into one well-mixed 63-bit integer (fits a Parquet int64).

    Args:
        study_seed: The study's seed.
        point_id: The point's configuration hash (16 hex digits).
        run_index: Run index within the point.

    Returns:
        A seed >= 0 for ``sim.seed``.
    """
    import numpy as np

    ss = np.random.SeedSequence([int(study_seed), int(point_id, 16), int(run_index)])
    return int(ss.generate_state(1, dtype=np.uint64)[0] >> np.uint64(1))


def shipped_studies() -> dict[str, Path]:
    """Names and paths of the study definitions shipped in ``duavnet.studies``."""
    from importlib import resources

    try:
        root = resources.files("duavnet.studies")
    except ModuleNotFoundError:  # pragma: no cover - broken install
        return {}
    out: dict[str, Path] = {}
    for entry in root.iterdir():
        if entry.name.endswith(".toml"):
            out[entry.name[:-5]] = Path(str(entry))
    return dict(sorted(out.items()))


def resolve_study(name_or_file: str) -> Path:
    """Find a study definition by shipped name or by path.

    Args:
        name_or_file: ``paper`` or ``path/to/study.toml``.

    Returns:
        The definition's path.

    Raises:
        StudyError: No such file or name (with a "did you mean" hint).
    """
    p = Path(name_or_file)
    if p.is_dir():
        raise StudyError(f"study: got {name_or_file!r}, expected a study name or a TOML file "
                         "(it is a directory)")
    if p.suffix == ".toml" or os.sep in name_or_file or "/" in name_or_file:
        if not p.is_file():
            raise StudyError(f"study file {name_or_file!r} not found")
        return p
    shipped = shipped_studies()
    if name_or_file in shipped:
        return shipped[name_or_file]
    for candidate in (p, p.with_name(p.name + ".toml")):
        if candidate.is_file():
            return candidate
    hint = suggest(name_or_file, list(shipped))
    raise StudyError(f"unknown study {name_or_file!r}, expected a file or one of "
                     f"{list(shipped)}" + (f" ({hint})" if hint else ""))


def _n(count: int, word: str, plural: str = "") -> str:
    """``1 run``, ``2 runs``: a count with its noun in the right number."""
    return f"{count} {word if count == 1 else plural or word + 's'}"


def check_name(where: str, name: Any) -> str:
    """A study or sweep name that is safe as a file and folder name, or a StudyError.

    Args:
        where: What the name is, for the message (``"study.toml [study] name"``).
        name: The name as given.

    Returns:
        ``name``.

    Raises:
        StudyError: Not a string of 1 to 80 letters, digits and ``_ . + = -``
            starting with a letter, digit or ``_``, or with ``..`` in it.
    """
    if not isinstance(name, str) or not _SAFE_NAME.fullmatch(name) or ".." in name:
        raise StudyError(f"{where}: got {name!r}, expected a name of 1 to 80 letters, digits "
                         "and _ . + = - that starts with a letter, digit or _ and has no '..' "
                         "(it names files and folders)")
    return name


def _check_keys(where: str, table: Mapping[str, Any], allowed: Iterable[str]) -> None:
    allowed = list(allowed)
    for k in table:
        if k not in allowed:
            hint = suggest(k, allowed)
            raise StudyError(f"{where}: unknown key {k!r}, expected one of {allowed}"
                             + (f" ({hint})" if hint else ""))


def _flatten(where: str, table: Any, prefix: str = "") -> list[tuple[str, Any]]:
    """Dotted pairs of a ``set`` table; nested tables and quoted dotted keys both work."""
    if not isinstance(table, Mapping):
        raise StudyError(f"{where}: 'set' must be a table of key = value overrides")
    out: list[tuple[str, Any]] = []
    for k, v in table.items():
        key = f"{prefix}{k}"
        if key == "faults":
            out.append((key, list(v) if isinstance(v, (list, tuple)) else v))
        elif isinstance(v, Mapping):
            out.extend(_flatten(where, v, key + "."))
        else:
            out.append((key, v))
    return out


def label_value(v: Any) -> str:
    """How an x value is named in point labels and matched across sweeps (``compare``).

    ``50.0`` is ``50``, booleans are ``true`` / ``false``.
    """
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float) and v.is_integer():
        return str(int(v)) if abs(v) < 1e15 else repr(v)
    return str(v)


def _compare_name(where: str, v: Any) -> str:
    if not isinstance(v, str):
        raise StudyError(f"{where}: compare: got {v!r}, expected the name of another sweep "
                         "(a string)")
    return v


def _check_compares(source: str, sweeps: list[Sweep]) -> None:
    """Each ``compare`` names another sweep with the same unit (and key) and a shared x value."""
    by_name = {s.name: s for s in sweeps}
    for s in sweeps:
        if not s.compare:
            continue
        where = f"{source} sweep {s.name!r}: compare"
        other = by_name.get(s.compare)
        if other is None or other is s:
            others = [n for n in by_name if n != s.name]
            if not others:
                raise StudyError(f"{where}: got {s.compare!r}, expected the name of another "
                                 "sweep, but the study has no other sweep")
            hint = suggest(s.compare, others)
            raise StudyError(f"{where}: got {s.compare!r}, expected the name of another sweep "
                             f"of this study (one of {others})" + (f" ({hint})" if hint else ""))
        if other.unit != s.unit:
            raise StudyError(f"{where}: sweep {s.compare!r} is in unit {other.unit!r}, this "
                             f"sweep in {s.unit!r}; expected sweeps of one unit")
        if s.key and other.key and s.key != other.key:
            raise StudyError(f"{where}: sweep {s.compare!r} sweeps {other.key}, this sweep "
                             f"{s.key}; expected sweeps of one key")
        if not set(map(label_value, s.xs)) & set(map(label_value, other.xs)):
            raise StudyError(f"{where}: sweep {s.compare!r} has none of this sweep's x values "
                             f"{list(s.xs)} (it has {list(other.xs)}); nothing to compare")


def _int(where: str, v: Any, lo: int, hi: int = 2**63 - 1) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
        raise StudyError(f"{where}: got {shown(v)}, expected an integer in [{lo}, {hi}]"
                         if isinstance(v, int) and v > hi else
                         f"{where}: got {shown(v)}, expected an integer >= {lo}")
    return v


def _finite(v: int | float) -> bool:
    """Whether ``v`` is a finite float (an int too large for a float is not)."""
    try:
        return math.isfinite(v)
    except OverflowError:
        return False


def _number(where: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not _finite(v):
        raise StudyError(f"{where}: got {shown(v)}, expected a number")
    return float(v)


def _numeric_xs(xs: Iterable[Any]) -> bool:
    return all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in xs)


#: Why a study does not take ``sim.seed`` from its definition.
_SEED_RULE = ("every run gets its own sim.seed from [study] seed, the point and the run index; "
              "for other seeds change [study] seed, for more of them give more runs")


def _no_seed(where: str, pairs: Iterable[tuple[str, Any]]) -> None:
    """Reject ``sim.seed`` among a point's overrides: the study sets it per run."""
    for k, _ in pairs:
        if k == "sim.seed":
            raise StudyError(f"{where}: got key 'sim.seed', expected a configuration key other "
                             f"than sim.seed ({_SEED_RULE})")


def _parse_paper(where: str, paper: Any) -> tuple[dict[str, Any], list[tuple[str, str]]]:
    """Validate a sweep's ``paper`` table (claim, figure, checks).

    Args:
        where: The sweep, for messages.
        paper: The table as written.

    Returns:
        The table (JSON-ready) and the ``(where, metric)`` of every check, whose
        names are checked against the record fields once the points are built.

    Raises:
        StudyError: Unknown keys, a check without ``metric`` or ``expect``, an
            unknown expectation (with a "did you mean"), ``at`` missing for
            ``fails_above`` / ``fails_below`` or given for another expectation,
            ``at`` / ``from`` not a number.
    """
    if not isinstance(paper, Mapping):
        raise StudyError(f"{where}: 'paper' must be a table (claim, figure, checks)")
    _check_keys(f"{where} paper", paper, PAPER_KEYS)
    for k in ("claim", "figure"):
        if k in paper and not isinstance(paper[k], str):
            raise StudyError(f"{where} paper {k}: got {paper[k]!r}, expected a string")
    checks = paper.get("checks", [])
    if not isinstance(checks, list):
        raise StudyError(f"{where} paper checks: got {checks!r}, expected an array of tables "
                         "{metric = ..., expect = ...}")
    metrics: list[tuple[str, str]] = []
    for j, c in enumerate(checks):
        cw = f"{where} paper checks[{j}]"
        if not isinstance(c, Mapping):
            raise StudyError(f"{cw}: got {c!r}, expected a table {{metric = ..., expect = ...}}")
        _check_keys(cw, c, CHECK_KEYS)
        if "expect" not in c:
            raise StudyError(f"{cw} expect: missing, expected one of {list(EXPECTATIONS)}")
        expect = c["expect"]
        if expect not in EXPECTATIONS:
            hint = suggest(str(expect), EXPECTATIONS)
            raise StudyError(f"{cw} expect: got {expect!r}, expected one of {list(EXPECTATIONS)}"
                             + (f" ({hint})" if hint else ""))
        metric = c.get("metric")
        if not isinstance(metric, str) or not metric:
            raise StudyError(f"{cw} metric: got {metric!r}, expected the name of a record field, "
                             "e.g. 'mission_time'")
        if expect in FAIL_EXPECTATIONS:
            if "at" not in c:
                raise StudyError(f"{cw} at: missing, expected the x value beyond which the "
                                 f"mission fails ({expect!r} needs it)")
            _number(f"{cw} at", c["at"])
            if metric != "success":
                raise StudyError(f"{cw} metric: got {metric!r}, expected 'success' ({expect!r} "
                                 "tests the success rate)")
        elif "at" in c:
            raise StudyError(f"{cw} at: got {c['at']!r}, expected no 'at' with expect = "
                             f"{expect!r} (only {' and '.join(FAIL_EXPECTATIONS)} use it)")
        if "from" in c:
            _number(f"{cw} from", c["from"])
        metrics.append((f"{cw} metric", metric))
    return json.loads(json.dumps(paper)), metrics


def _check_paper_xs(where: str, paper: Mapping[str, Any], xs: list[Any]) -> None:
    """``at`` and ``from`` compare x values with a number: the sweep's must be numbers."""
    if _numeric_xs(xs):
        return
    for j, c in enumerate(paper.get("checks", [])):
        for k in ("at", "from"):
            if k in c:
                raise StudyError(f"{where} paper checks[{j}] {k}: got {c[k]!r}, but the sweep's "
                                 f"x values {xs} are not all numbers; expected a sweep with "
                                 "numeric x values to compare with")


def record_fields(cfg: Any) -> dict[str, Any]:
    """The fields of a run record of ``cfg``, each with its value before the run starts.

    A run record has the same keys whatever happens in the run (see
    :mod:`duavnet.record`): the simulation's own fields, every observer's,
    and per registered message kind and drop cause. They are read from a
    :class:`~duavnet.simulation.Simulation` that is built but not run.

    Args:
        cfg: A validated configuration.

    Returns:
        Field name to value (NaN where a run would define it).
    """
    from duavnet.record import build_record
    from duavnet.simulation import Simulation

    return build_record(Simulation(cfg))


class _FieldNames:
    """The record field names a study definition may name (``fields``, check metrics).

    Valid: every field of a record, and ``<numeric field>_per_duav`` (the
    report divides by ``swarm.n_duavs``). A per-kind field (``sent_<KIND>``,
    ``delivered_<KIND>``, ``bytes_<KIND>``, ``dropped_<KIND>_<cause>``) of a
    kind that is not registered and not close to a registered one is let
    through: a protocol may send kinds it never registered, and only the runs
    tell (the report says so if none of them has it).
    """

    _KIND = re.compile(r"[A-Z][A-Z0-9_]*")

    def __init__(self, rec: Mapping[str, Any]) -> None:
        from duavnet.network import DROP_CAUSES

        self.names = set(rec)
        self.names |= {k + PER_DUAV for k, v in rec.items()
                       if isinstance(v, (int, float)) and not isinstance(v, bool)}
        self.kinds = sorted(k[5:] for k in rec if k.startswith("sent_"))
        self.causes = tuple(DROP_CAUSES)

    def _kind(self, name: str) -> str | None:
        base = name[:-len(PER_DUAV)] if name.endswith(PER_DUAV) else name
        kind = None
        for prefix in ("sent_", "delivered_", "bytes_"):
            if base.startswith(prefix):
                kind = base[len(prefix):]
        if base.startswith("dropped_"):
            for c in self.causes:
                if base.endswith("_" + c):
                    kind = base[len("dropped_"):-len(c) - 1]
        return kind if kind and self._KIND.fullmatch(kind) else None

    def check(self, where: str, name: Any) -> None:
        """Raise a :class:`StudyError` with a "did you mean" unless ``name`` can be a field."""
        if isinstance(name, str) and name in self.names:
            return
        if isinstance(name, str):
            kind = self._kind(name)
            if kind is not None and not suggest(kind, self.kinds):
                return
        hint = suggest(str(name), sorted(self.names))
        raise StudyError(f"{where}: got {name!r}, expected the name of a run record field (a key "
                         f"of 'duavnet run --json') or of one with the suffix {PER_DUAV} (divided "
                         "by swarm.n_duavs)" + (f" ({hint})" if hint else ""))


def _field_names(cfg: Any) -> _FieldNames | None:
    """The field names of the records of ``cfg`` (a point of the study).

    If no simulation can be built from it (e.g. a missing deployment file,
    which its runs will record as their error), those of the default
    configuration: record keys do not depend on the configuration's values.
    None if neither builds.
    """
    from duavnet.config import build_config

    for make in (lambda: cfg, lambda: build_config({}, [])):
        try:
            return _FieldNames(record_fields(make()))
        except Exception:  # noqa: BLE001 - the runs will record what is wrong
            continue
    return None  # pragma: no cover - the default configuration always builds


def parse_study(data: Mapping[str, Any], source: str = "<study>",
                runs: int | None = None, max_time: float | None = None,
                base_runs: int | None = None) -> Study:
    """Validate a study definition and build its plan.

    Every point's configuration is built (and so validated) here, before any
    run starts, and so are the names the report will look up: ``fields`` and
    the metrics of ``checks`` must be run record fields (see
    :func:`record_fields`), and ``expect`` one of :data:`EXPECTATIONS`.

    Args:
        data: The parsed TOML.
        source: File name for messages.
        runs: Override of ``study.runs`` (``--runs``); without ``base_runs``
            it also replaces ``study.base_runs`` (N runs at every point).
        max_time: Override of ``study.max_time`` (``--max-time``, tick).
        base_runs: Override of ``study.base_runs`` (``--base-runs``).

    Returns:
        The study.

    Raises:
        StudyError: Unknown or malformed keys, bad values, invalid configurations,
            ``sim.seed`` among the overrides or in ``[base]`` (the study seeds
            every run), unknown field or metric names, unknown expectations.
    """
    from duavnet.config import build_config

    _check_keys(source, data, ("study", "base", "sweeps"))
    meta = data.get("study", {})
    if not isinstance(meta, Mapping):
        raise StudyError(f"{source}: [study] must be a table")
    _check_keys(f"{source} [study]", meta, STUDY_KEYS)
    name = check_name(f"{source} [study] name" if "name" in meta else
                      f"{source} [study] name (not given, so the file name)",
                      meta.get("name", Path(source).stem))
    kind = meta.get("kind", "generic")
    if kind not in STUDY_KINDS:
        hint = suggest(str(kind), list(STUDY_KINDS))
        raise StudyError(f"{source} [study] kind: got {kind!r}, expected one of "
                         f"{list(STUDY_KINDS)}" + (f" ({hint})" if hint else ""))
    seed = _int(f"{source} [study] seed", meta.get("seed", 0), 0)
    n_runs = _int("--runs" if runs is not None else f"{source} [study] runs",
                  runs if runs is not None else meta.get("runs", 10), 1, MAX_RUNS)
    # --runs N means N at every point, the base too, unless --base-runs says otherwise
    n_base = (_int("--base-runs", base_runs, 1, MAX_RUNS) if base_runs is not None
              else 0 if runs is not None
              else _int(f"{source} [study] base_runs", meta.get("base_runs", 0), 0, MAX_RUNS))
    mt = max_time if max_time is not None else meta.get("max_time")
    if mt is not None and (isinstance(mt, bool) or not isinstance(mt, (int, float))
                           or not _finite(mt) or mt <= 0):
        raise StudyError(f"{source} [study] max_time: got {shown(mt)}, expected a number > 0 "
                         "(tick)")
    fields_ = meta.get("fields", ["success", "mission_time"])
    if not isinstance(fields_, list) or not all(isinstance(f, str) for f in fields_):
        raise StudyError(f"{source} [study] fields: expected a list of record field names")
    base = data.get("base", {})
    if not isinstance(base, Mapping):
        raise StudyError(f"{source}: [base] must be a configuration table")
    base = json.loads(json.dumps(base))  # plain, picklable, JSON-ready
    if isinstance(base.get("sim"), Mapping) and "seed" in base["sim"]:
        raise StudyError(f"{source} [base] sim.seed: got {base['sim']['seed']!r}, expected no "
                         f"sim.seed in a study's base ({_SEED_RULE})")
    base_pairs = [] if mt is None else [("sim.max_time", float(mt))]

    points: dict[str, Point] = {}
    configs: list[Any] = []
    names_to_check: list[tuple[str, Any]] = []

    def add_point(where: str, label: str, pairs: list[tuple[str, Any]]) -> str:
        _no_seed(where, pairs)
        try:
            cfg = build_config(base, [*base_pairs, *pairs])
        except ConfigError as e:
            raise StudyError(f"{where}: {e}") from None
        pid = cfg.config_hash()
        if pid not in points:
            points[pid] = Point(pid, len(points), label, tuple(pairs))
            configs.append(cfg)
        return pid

    base_point = ""
    if meta.get("include_base", True):
        base_point = add_point(f"{source} [base]", "base", [])

    raw_sweeps = data.get("sweeps", [])
    if not isinstance(raw_sweeps, list):
        raise StudyError(f"{source}: sweeps must be an array of tables [[sweeps]]")
    sweeps: list[Sweep] = []
    names: set[str] = set()
    for i, sw in enumerate(raw_sweeps):
        where = f"{source} sweeps[{i}]"
        if not isinstance(sw, Mapping):
            raise StudyError(f"{where}: expected a table")
        _check_keys(where, sw, SWEEP_KEYS)
        sname = check_name(f"{where} name", sw.get("name", sw.get("key", f"sweep{i}")))
        where = f"{source} sweep {sname!r}"
        if sname in names:
            raise StudyError(f"{where}: duplicate sweep name")
        names.add(sname)
        common = _flatten(where, sw.get("set", {}))
        xs: list[Any] = []
        pids: list[str] = []
        key = str(sw.get("key", ""))
        if key == "sim.seed":
            raise StudyError(f"{where} key: got 'sim.seed', expected another configuration key "
                             f"(sweeping sim.seed means nothing: {_SEED_RULE})")
        if ("values" in sw) == ("points" in sw):
            raise StudyError(f"{where}: give either key + values or points")
        if "values" in sw:
            if not key:
                raise StudyError(f"{where}: 'values' needs a 'key' (dotted config key)")
            values = sw["values"]
            if not isinstance(values, list) or not values:
                raise StudyError(f"{where}: 'values' must be a non-empty list")
            for v in values:
                # with the sweep's own settings the value alone would not tell the point
                label = f"{key}={label_value(v)}"
                if common:
                    label = f"{sname}: {label}"
                pids.append(add_point(f"{where} value {v!r}", label, [*common, (key, v)]))
                xs.append(v)
        else:
            raw_points = sw["points"]
            if not isinstance(raw_points, list) or not raw_points:
                raise StudyError(f"{where}: 'points' must be a non-empty array of tables")
            for j, pt in enumerate(raw_points):
                pw = f"{where} point {j}"
                if not isinstance(pt, Mapping):
                    raise StudyError(f"{pw}: expected a table with x, label, set")
                _check_keys(pw, pt, POINT_KEYS)
                x = pt.get("x", j)
                label = str(pt.get("label", f"{sname}={label_value(x)}"))
                pids.append(add_point(pw, label, [*common, *_flatten(pw, pt.get("set", {}))]))
                xs.append(x)
        if "baseline_x" in sw:
            if not base_point:
                raise StudyError(f"{where}: baseline_x needs the base point (include_base = true)")
            xs.insert(0, sw["baseline_x"])
            pids.insert(0, base_point)
        paper, metrics = _parse_paper(where, sw.get("paper", {}))
        _check_paper_xs(where, paper, xs)
        names_to_check.extend(metrics)
        sweeps.append(Sweep(
            name=sname, label=str(sw.get("label", key or sname)), unit=str(sw.get("unit", "")),
            key=key, xs=tuple(xs), point_ids=tuple(pids), paper=paper,
            verdict=bool(sw.get("verdict", kind == "resilience")),
            log_x=bool(sw.get("log_x", False)), note=str(sw.get("note", "")),
            compare=_compare_name(where, sw.get("compare", "")),
        ))
    _check_compares(source, sweeps)
    if not points:
        raise StudyError(f"{source}: the study has no points (no sweeps and include_base = false)")
    total = len(points) * n_runs + max(0, n_base - n_runs) * bool(base_point)
    if total > MAX_RUNS:
        what = "--runs" if runs is not None else f"{source} [study] runs"
        raise StudyError(f"{what}: got {n_runs}, expected a plan of at most {MAX_RUNS} runs "
                         f"({len(points)} points x {n_runs} runs = {total}; one file per run "
                         "is stored, and the plan is held in memory)")
    names_to_check[:0] = [(f"{source} [study] fields", f) for f in fields_]
    field_names = _field_names(configs[0])
    if field_names is not None:
        for where, field_name in names_to_check:
            field_names.check(where, field_name)
    return Study(
        name=name, description=str(meta.get("description", "")), kind=str(kind), source=source,
        seed=seed, runs=n_runs, max_time=None if mt is None else float(mt),
        fields=tuple(fields_), base=base, base_point=base_point,
        points=tuple(points.values()), sweeps=tuple(sweeps), note=str(meta.get("note", "")),
        base_runs=n_base if base_point else 0,
    )


def load_study(name_or_file: str, runs: int | None = None,
               max_time: float | None = None, base_runs: int | None = None) -> Study:
    """Load and validate a study by shipped name or file path.

    Args:
        name_or_file: ``paper``, ``resilience``, ``ablation`` or a TOML path.
        runs: Override of the runs per point.
        max_time: Override of the per-run time limit (tick).
        base_runs: Override of the runs of the base point.

    Returns:
        The study.

    Raises:
        StudyError: Unknown study, unreadable or invalid file.
    """
    path = resolve_study(name_or_file)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8-sig"))  # a BOM is tolerated
    except OSError as e:
        raise StudyError(f"cannot read study file {str(path)!r}: {e.strerror}") from None
    except UnicodeDecodeError as e:
        raise StudyError(f"study file {str(path)!r} is not UTF-8 text (byte offset "
                         f"{e.start})") from None
    except tomllib.TOMLDecodeError as e:
        raise StudyError(f"study file {str(path)!r} is not valid TOML: {e}") from None
    except (ValueError, RecursionError):  # an int of > 4300 digits; nesting
        raise StudyError(f"study file {str(path)!r} is not valid TOML of plain values (a "
                         "number too large or tables nested too deep)") from None
    return parse_study(data, source=str(path), runs=runs, max_time=max_time,
                       base_runs=base_runs)


# --------------------------------------------------------------------------- one run
def _plain(v: Any) -> Any:
    """A value Parquet can store in a flat column."""
    if hasattr(v, "item") and not isinstance(v, (list, tuple, dict)):
        try:
            v = v.item()
        except (AttributeError, ValueError):
            pass
    if isinstance(v, (list, tuple, dict)):
        return json.dumps(v)
    return v


def execute_run(task: RunTask) -> dict[str, Any]:
    """Run one (point, run) and return its result row; never raises for a failing run.

    This is the function the worker processes (or Dask workers) execute, so it
    is a top-level, import-safe function.

    Args:
        task: The run.

    Returns:
        The run record plus study columns (``study``, ``point``, ``point_index``,
        ``point_label``, ``run_index``, ``status``, ``error``). A run that
        raised has ``status = "error"``, ``success = False`` and the error text.
    """
    from duavnet.config import build_config
    from duavnet.simulation import run

    row: dict[str, Any] = {
        "study": task.study, "point": task.point, "point_index": task.point_index,
        "point_label": task.point_label, "run_index": task.run_index, "seed": task.seed,
    }
    t0 = time.perf_counter()
    try:
        cfg = build_config(task.base, [*task.overrides, ("sim.seed", task.seed)])
        rec = run(cfg)
    except Exception as e:  # noqa: BLE001 - a failing run is data, not a crash
        tb = traceback.extract_tb(e.__traceback__)
        where = f" at {Path(tb[-1].filename).name}:{tb[-1].lineno}" if tb else ""
        row.update(status="error", error=f"{type(e).__name__}: {e}{where}", success=False,
                   config_hash=task.point, wall_time_s=time.perf_counter() - t0)
        return row
    if rec.get("config_hash", task.point) != task.point:
        row.update(status="error", success=False, config_hash=task.point,
                   wall_time_s=time.perf_counter() - t0,
                   error=f"StudyError: the worker's configuration hash {rec['config_hash']} "
                         f"differs from the planner's {task.point} (different duavnet "
                         f"version on the worker?)")
        return row
    row.update(status="ok", error="")
    for k, v in rec.items():
        row.setdefault(k, _plain(v))
    return row


# --------------------------------------------------------------------------- storage
def write_row(runs_dir: Path, row: dict[str, Any]) -> Path:
    """Store one finished run as ``runs/<point>-r<run>.parquet`` (temp file + rename)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    path = runs_dir / run_file_name(row["point"], int(row["run_index"]))
    atomic_write(path, lambda tmp: pq.write_table(pa.Table.from_pylist([row]), tmp), fsync=True)
    return path


def stored_runs(out: str | Path) -> dict[tuple[str, int], Path]:
    """Runs already stored in a results directory, keyed by (point id, run index)."""
    runs_dir = Path(out) / RUNS_DIR
    found: dict[tuple[str, int], Path] = {}
    if runs_dir.is_dir():
        for f in runs_dir.iterdir():
            m = _RUN_FILE.match(f.name)
            if m:
                found[(m.group(1), int(m.group(2)))] = f
    return found


def read_manifest(out: str | Path) -> dict[str, Any]:
    """The manifest of a results directory.

    Raises:
        StudyError: The directory is not a study results directory.
    """
    path = Path(out) / MANIFEST
    if Path(out).exists() and not Path(out).is_dir():
        raise StudyError(f"{str(out)!r} is not a study results directory (it is a file)")
    try:
        manifest = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise StudyError(f"{str(out)!r} is not a study results directory "
                         f"(no {MANIFEST}; run 'duavnet study' first)") from None
    except (OSError, ValueError) as e:  # UnicodeDecodeError, JSONDecodeError
        raise StudyError(f"cannot read {str(path)!r}: {e}") from None
    except RecursionError:
        raise StudyError(f"cannot read {str(path)!r}: nested too deep to be a manifest") from None
    study = manifest.get("study") if isinstance(manifest, dict) else None
    if not isinstance(study, dict) or not isinstance(study.get("name"), str):
        raise StudyError(f"{str(path)!r} is not a duavnet study manifest "
                         "(expected a JSON object with a 'study' table naming the study)")
    check_name(f"{str(path)!r} study name", study["name"])
    _check_manifest(str(path), manifest)
    return manifest


def _check_manifest(where: str, manifest: dict[str, Any]) -> None:
    """The shape :func:`run_study` writes: the tables and lists the report and resume read.

    Raises:
        StudyError: Naming the manifest and the first entry that is not as written.
    """
    study = manifest["study"]

    def bad(what: str, expected: str) -> StudyError:
        return StudyError(f"{where!r} is a malformed study manifest: {what} is not {expected} "
                          "(edited by hand, or written by another program?)")

    for key, kind, expected in (("sessions", list, "a list"), ("created", str, "a string")):
        if key in manifest and not isinstance(manifest[key], kind):
            raise bad(key, expected)
    if not all(isinstance(s, dict) for s in manifest.get("sessions", [])):
        raise bad("an entry of sessions", "a table")
    for key, kind, expected in (("points", list, "a list"), ("sweeps", list, "a list"),
                                ("base_config", dict, "a table"), ("base", dict, "a table"),
                                ("fields", list, "a list"), ("base_point", str, "a string")):
        if key in study and not isinstance(study[key], kind):
            raise bad(f"study.{key}", expected)
    for i, p in enumerate(study.get("points", [])):
        if not (isinstance(p, dict) and isinstance(p.get("id"), str)
                and isinstance(p.get("index"), int) and isinstance(p.get("label"), str)
                and isinstance(p.get("overrides"), list)
                and all(isinstance(o, list) and len(o) == 2 for o in p["overrides"])):
            raise bad(f"study.points[{i}]", "a table of id, index, label and overrides")
    for i, sw in enumerate(study.get("sweeps", [])):
        if not isinstance(sw, dict):
            raise bad(f"study.sweeps[{i}]", "a table")
        check_name(f"{where!r} sweep name", sw.get("name"))
        ids, xs = sw.get("point_ids"), sw.get("xs")
        if not (isinstance(ids, list) and all(isinstance(x, str) for x in ids)
                and isinstance(xs, list) and len(xs) == len(ids)):
            raise bad(f"study.sweeps[{i}]", "a table with point_ids and xs of one length")


def read_run(path: Path, columns: list[str] | None = None) -> Any:
    """One stored run file as a pyarrow Table.

    Raises:
        StudyError: The file is not a readable Parquet file (it is left in place).
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    try:
        return pq.read_table(path, columns=columns)
    except (OSError, pa.ArrowException) as e:
        raise _bad_run(path, e) from None


def _bad_run(path: Path, e: Exception) -> StudyError:
    reason = str(e).rsplit(": ", 1)[-1]  # pyarrow repeats the path before the reason
    return StudyError(f"stored run {str(path)!r} is not a readable Parquet file ({reason}); "
                      "move it away, then --resume runs it again")


def load_results(out: str | Path) -> Any:
    """All stored runs of a results directory as one pandas DataFrame.

    Files are read one by one and concatenated, so runs with different record
    columns (an open set) keep all their columns. Rows are sorted by the
    manifest's point order, then run index.

    Args:
        out: The results directory.

    Returns:
        The DataFrame (empty if no run is stored).
    """
    import pandas as pd

    manifest = read_manifest(out)
    files = sorted(stored_runs(out).values())
    frames = [read_run(f).to_pandas() for f in files]
    if not frames:
        return pd.DataFrame(columns=["point", "run_index", "status"])
    df = pd.concat(frames, ignore_index=True, sort=False)
    order = {p["id"]: p["index"] for p in manifest.get("study", {}).get("points", [])}
    df["point_index"] = df["point"].map(order).fillna(len(order)).astype(int)
    return df.sort_values(["point_index", "run_index"], kind="stable").reset_index(drop=True)


def _git_commit() -> str:
    """Short commit of the duavnet source tree, ``+N uncommitted`` if dirty, or ``""``."""
    here = Path(__file__).resolve().parent
    try:
        p = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                           text=True, timeout=5, cwd=here)
        if p.returncode != 0:
            return ""
        d = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                           capture_output=True, text=True, timeout=5, cwd=here)
    except (OSError, subprocess.SubprocessError):
        return ""
    dirty = len(d.stdout.splitlines()) if d.returncode == 0 else 0
    return p.stdout.strip() + (f" +{dirty} uncommitted" if dirty else "")


# --------------------------------------------------------------------------- progress
def _fmt_duration(s: float) -> str:
    if not math.isfinite(s):
        return "?"
    s = int(round(s))
    if s >= 3600:
        return f"{s // 3600}h{s % 3600 // 60:02d}m"
    if s >= 60:
        return f"{s // 60}m{s % 60:02d}s"
    return f"{s}s"


class Progress:
    """A one-line progress display: runs done, errors, success so far, time left.

    On a terminal the line is redrawn in place; otherwise a line is printed
    every 5 % of the runs or every 30 s.

    Args:
        name: Study name.
        total: Runs in the plan.
        done: Runs already stored (resume).
        stream: Output stream (stderr), or None for silence.
    """

    def __init__(self, name: str, total: int, done: int, stream: TextIO | None) -> None:
        self.name, self.total, self.done, self.stream = name, total, done, stream
        self.start_done = done
        self.errors = 0
        self.successes = 0
        self.ok = 0
        self.t0 = time.monotonic()
        self._last = 0.0
        self._tty = bool(stream is not None and getattr(stream, "isatty", lambda: False)())
        self._step = max(1, total // 20)

    def line(self) -> str:
        """The current progress text."""
        elapsed = time.monotonic() - self.t0
        new = self.done - self.start_done
        left = (self.total - self.done) * elapsed / new if new else math.inf
        succ = f", success {100 * self.successes / self.ok:.0f} %" if self.ok else ""
        return (f"study {self.name}: {self.done}/{self.total} runs, {_n(self.errors, 'error')}"
                f"{succ}, {_fmt_duration(elapsed)} elapsed, {_fmt_duration(left)} left")

    def update(self, row: dict[str, Any]) -> None:
        """Count one finished run and maybe redraw."""
        self.done += 1
        if row.get("status") == "error":
            self.errors += 1
        else:
            self.ok += 1
            self.successes += bool(row.get("success"))
        if self.stream is None:
            return
        now = time.monotonic()
        if self._tty:
            if now - self._last > 0.2 or self.done == self.total:
                self.stream.write("\r" + self.line().ljust(100))
                self.stream.flush()
                self._last = now
        elif (self.done % self._step == 0 or now - self._last > 30 or self.done == self.total):
            self.stream.write(self.line() + "\n")
            self.stream.flush()
            self._last = now

    def close(self) -> None:
        """Finish the in-place line."""
        if self.stream is not None and self._tty:
            self.stream.write("\r" + self.line().ljust(100) + "\n")
            self.stream.flush()


# --------------------------------------------------------------------------- executors
class _Infrastructure(StudyError):
    """A worker or the scheduler failed (not a run): the study stops, --resume continues."""


class _StopRequest:
    """The SIGINT or SIGTERM that asked the running study to stop (``signum`` 0: none yet).

    The signal handler of :func:`_stop_on_signals` sets it and raises
    :class:`Interrupted`; the run loops also check it after every stored run
    (and while they wait), because a handler that runs inside a finalizer
    (``__del__``, e.g. of pyarrow's ParquetWriter) has its exception ignored
    by Python, and the study would otherwise run to completion.
    """

    def __init__(self) -> None:
        self.signum = 0

    def check(self) -> None:
        """Raise :class:`Interrupted` if a stop signal arrived."""
        if self.signum:
            raise Interrupted(self.signum)


_STOP = _StopRequest()


def _run_inline(tasks: list[RunTask], sink: Callable[[dict[str, Any]], None]) -> None:
    for t in tasks:
        _STOP.check()
        sink(execute_run(t))


#: Seconds between two checks, by a worker process, that the study process still lives.
_PARENT_POLL_S = 1.0


def _exit_with_parent() -> None:
    """Worker initializer: end this worker process as soon as the study process dies.

    A SIGKILL of the study leaves no chance to stop its workers, and an idle
    worker waits on its task queue forever (it holds the queue's write end
    itself, so it never sees an end of file). A daemon thread waits on the
    parent's sentinel (a pipe the parent holds open, ready when it dies; see
    :func:`multiprocessing.parent_process`), or polls :func:`os.getppid` where
    there is none, and then ends the process at once.
    """
    import multiprocessing
    import threading

    parent = multiprocessing.parent_process()
    sentinel = getattr(parent, "sentinel", None)
    ppid = os.getppid()

    def watch() -> None:
        if sentinel is not None:
            from multiprocessing.connection import wait

            wait([sentinel])
        else:  # pragma: no cover - every start method of CPython >= 3.8 passes one
            while os.getppid() == ppid:
                time.sleep(_PARENT_POLL_S)
        os._exit(1)

    threading.Thread(target=watch, name="duavnet-parent-watch", daemon=True).start()


def _run_pool(tasks: list[RunTask], sink: Callable[[dict[str, Any]], None],
              workers: int) -> None:
    import multiprocessing
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    ctx = multiprocessing.get_context("spawn")
    pending = iter(tasks)
    window = 2 * workers
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx,
                             initializer=_exit_with_parent) as pool:
        inflight: dict[Any, RunTask] = {}
        try:
            while True:
                while len(inflight) < window:
                    t = next(pending, None)
                    if t is None:
                        break
                    inflight[pool.submit(execute_run, t)] = t
                if not inflight:
                    break
                done, _ = wait(inflight, timeout=0.5, return_when=FIRST_COMPLETED)
                _STOP.check()
                for f in done:
                    t = inflight.pop(f)
                    try:
                        row = f.result()
                    except Exception as e:  # worker died: not a run failure
                        raise _Infrastructure(
                            f"worker process failed during point {t.point_label!r} run "
                            f"{t.run_index}: {type(e).__name__}: {e}") from None
                    sink(row)
        except BaseException:
            for f in inflight:
                f.cancel()
            _stop_workers(pool)
            raise


def _stop_workers(pool: Any) -> None:
    """Stop a process pool at once: cancel what is queued, terminate the running workers.

    Used when the study stops early (an interrupt, SIGTERM, a worker failure):
    the runs in flight are lost (``--resume`` runs them again) and no worker
    process is left behind to finish them for nobody.
    """
    procs = list((getattr(pool, "_processes", None) or {}).values())
    terminate = getattr(pool, "terminate_workers", None)  # Python >= 3.14
    if terminate is not None:
        terminate()
    else:
        pool.shutdown(wait=False, cancel_futures=True)
    for proc in procs:
        if proc.is_alive():
            proc.terminate()
    for proc in procs:
        proc.join(timeout=5)


def _dask_client(address: str) -> Any:
    try:
        from dask.distributed import Client
    except ImportError:
        raise StudyError("--scheduler needs dask.distributed, which is not installed "
                         "(pip install 'duavnet[distributed]')") from None
    try:
        return Client(address, timeout="5s")
    except (OSError, TimeoutError, ValueError) as e:
        raise StudyError(f"cannot connect to the Dask scheduler {address!r}: {e}") from None


def _run_dask(tasks: list[RunTask], sink: Callable[[dict[str, Any]], None],
              address: str) -> None:
    from dask.distributed import as_completed

    client = _dask_client(address)
    futures: dict[Any, RunTask] = {}
    try:
        threads = sum(client.nthreads().values()) or 1
        pending = iter(tasks)
        ac = as_completed()

        def submit_next() -> None:
            t = next(pending, None)
            if t is not None:
                f = client.submit(execute_run, t, pure=False)
                futures[f] = t
                ac.add(f)

        for _ in range(2 * threads):
            submit_next()
        for f in ac:
            t = futures.pop(f)
            try:
                row = f.result()
            except Exception as e:
                raise _Infrastructure(
                    f"Dask task for point {t.point_label!r} run {t.run_index} failed: "
                    f"{type(e).__name__}: {e}") from None
            sink(row)
            submit_next()
    finally:
        if futures:
            client.cancel(list(futures))
        client.close()


# --------------------------------------------------------------------------- the study
@dataclass
class StudyOutcome:
    """Summary of one :func:`run_study` call.

    Attributes:
        out: Results directory.
        total: Runs in the plan.
        skipped: Runs already stored and not run again.
        ran: Runs executed in this call.
        errors: Runs of this call that raised.
        wall_s: Wall time of this call (s).
    """

    out: Path
    total: int
    skipped: int
    ran: int
    errors: int
    wall_s: float


def _check_scheduler(address: str) -> None:
    """Reject a ``--scheduler`` that cannot be a Dask address (before any output)."""
    if "://" not in address and not re.search(r":\d+$", address):
        raise StudyError(f"--scheduler: got {address!r}, expected an address like "
                         "tcp://HOST:PORT")


def check_workers(workers: int, scheduler: str | None = None) -> None:
    """Reject a bad ``--workers`` or ``--scheduler`` (also for ``--dry-run``).

    Raises:
        StudyError: ``workers`` < 1, or ``scheduler`` is not a Dask address.
    """
    if workers < 1:
        raise StudyError(f"--workers: got {workers}, expected an integer >= 1")
    if scheduler:
        _check_scheduler(scheduler)
        from duavnet.extras import require

        require("dask.distributed", "--scheduler")  # one line, before any output


def _stored_counts(stored: Iterable[tuple[str, int]], base_point: str) -> tuple[int, int]:
    """Runs per point that stored runs need: (other points, base point), from the run indices."""
    other = max((r + 1 for pid, r in stored if pid != base_point), default=0)
    base = max((r + 1 for pid, r in stored if pid == base_point), default=0)
    return other, base


def resume_plan(out: str | Path, study: Study, runs: int | None = None,
                base_runs: int | None = None,
                max_time: float | None = None) -> tuple[dict[str, Any], list[str]]:
    """The plan a ``--resume`` continues: the one stored in ``out``, or extended by the options.

    Rules (``duavnet study --help``): without ``--runs`` / ``--base-runs`` /
    ``--max-time`` the stored values are kept, whatever the definition says
    now; a larger ``--runs`` / ``--base-runs`` extends the plan (the new runs
    get the seeds the seed rule gives them); a smaller one is accepted only
    while it keeps every stored run (it shortens an unfinished plan) and is
    refused if stored runs would fall outside it; ``--max-time`` must equal
    the stored time limit (another limit makes other points). A manifest whose
    plan has fewer runs than are stored (as an older duavnet wrote after a
    smaller ``--runs``) is raised to cover them.

    Args:
        out: The results directory (with a manifest).
        study: The study as loaded with the command-line options.
        runs: ``--runs``, or None.
        base_runs: ``--base-runs``, or None.
        max_time: ``--max-time``, or None.

    Returns:
        ``{"runs", "base_runs", "max_time"}`` to load the study with, and notes
        for the user (what the plan is and why).

    Raises:
        StudyError: An option would hide stored runs or change the time limit.
    """
    prev = read_manifest(out)["study"]
    given = {"runs": runs, "base_runs": base_runs, "max_time": max_time}
    if prev.get("name") != study.name or prev.get("seed", study.seed) != study.seed:
        return given, []  # not this study's results: check_out says so
    where = str(out)
    bp = str(prev.get("base_point", ""))
    need, need_base = _stored_counts(stored_runs(out), bp)
    notes: list[str] = []
    p_runs = int(prev.get("runs", study.runs))
    p_base = int(prev.get("base_runs", 0) or 0)
    if need > p_runs or need_base > max(p_runs, p_base):
        notes.append(f"{where!r} holds more runs than its manifest plans ({_n(p_runs, 'run')} per "
                     "point); the plan is raised to cover every stored run")
        p_runs, p_base = max(p_runs, need), max(p_base, need_base)
    if runs is None:
        runs = p_runs
        if runs != study.runs:
            notes.append(f"continuing the stored plan of {_n(runs, 'run')} per point (the "
                         f"definition says {study.runs}; --runs N extends it)")
    elif runs < need:
        raise StudyError(f"--runs: got {runs}, expected at least {need}: {where!r} holds runs up "
                         f"to run index {need - 1} of a point, which a plan of {_n(runs, 'run')} "
                         "per point would hide (omit --runs to continue the stored plan of "
                         f"{p_runs})")
    elif runs != p_runs:
        notes.append(f"the plan changes from {p_runs} to {_n(runs, 'run')} per point"
                     + (" (new runs are appended)" if runs > p_runs else
                        " (no stored run is beyond it)"))
    if not bp or not study.base_point:
        base_runs = None
    elif base_runs is None:
        base_runs = p_base or None
        if p_base > runs and p_base != study.runs_of(study.base_point):
            notes.append(f"continuing the stored plan of {_n(p_base, 'run')} of the base point "
                         f"(the definition gives {study.runs_of(study.base_point)}; --base-runs "
                         "N extends it)")
    elif max(runs, base_runs) < need_base:
        raise StudyError(f"--base-runs: got {base_runs}, expected at least {need_base}: "
                         f"{where!r} holds {_n(need_base, 'run')} of the base point, which a "
                         f"plan of {max(runs, base_runs)} would hide (omit --base-runs to "
                         "continue the stored plan)")
    p_mt = prev.get("max_time")
    if max_time is None:
        max_time = p_mt
        if p_mt != study.max_time and p_mt is not None:
            now = "none" if study.max_time is None else label_value(study.max_time)
            notes.append(f"continuing with the stored per-run max_time {label_value(p_mt)} (the "
                         f"definition says {now})")
    elif p_mt is None or float(max_time) != float(p_mt):
        stored_mt = "none (the base's sim.max_time)" if p_mt is None else label_value(p_mt)
        raise StudyError(f"--max-time: got {label_value(max_time)}, expected {stored_mt} as "
                         f"stored in {where!r} (another time limit makes other points, whose runs "
                         "cannot be mixed with these); omit --max-time to continue, or choose "
                         "another --out")
    return {"runs": runs, "base_runs": base_runs, "max_time": max_time}, notes


def check_out(study: Study, out: str | Path, *, workers: int = 1, scheduler: str | None = None,
              resume: bool = False) -> dict[str, Any]:
    """Check, before anything is written, that ``study`` may store its runs in ``out``.

    Args:
        study: The study about to run.
        out: Its results directory.
        workers: ``--workers``.
        scheduler: ``--scheduler``.
        resume: ``--resume``.

    Returns:
        The manifest already in ``out`` (empty if there is none).

    Raises:
        StudyError: Bad ``--workers`` or ``--scheduler``; ``out`` is a file, a
            non-empty directory that is not a results directory, holds another
            study (other name, other seed, other time limit, or runs of points
            this study does not have), holds runs and ``resume`` is false, or
            holds runs beyond the study's plan (a smaller ``runs`` would hide
            them). Nothing is changed.
    """
    check_workers(workers, scheduler)
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise StudyError(f"--out: got {str(out)!r}, expected a results directory (it is a file)")
    old: dict[str, Any] = {}
    if (out / MANIFEST).exists():
        old = read_manifest(out)
        prev = old["study"]
        if prev["name"] != study.name:
            raise StudyError(f"{str(out)!r} holds results of study {prev['name']!r}, not "
                             f"{study.name!r}; choose another --out")
        if "seed" in prev and prev["seed"] != study.seed:
            raise StudyError(f"[study] seed: got {study.seed}, expected {prev['seed']} as stored "
                             f"in {str(out)!r} (runs with another seed cannot be mixed); "
                             "choose another --out")
        if "max_time" in prev and prev["max_time"] != study.max_time:
            then = "none" if prev["max_time"] is None else label_value(prev["max_time"])
            now = "none" if study.max_time is None else label_value(study.max_time)
            raise StudyError(f"[study] max_time: got {now}, expected {then} as stored in "
                             f"{str(out)!r} (runs with another time limit cannot be mixed); "
                             "choose another --out")
    elif out.is_dir():
        others = sorted(e.name for e in out.iterdir() if e.name not in (RUNS_DIR, LOCK_FILE))
        if others:
            raise StudyError(f"--out: got {str(out)!r}, expected a new or empty directory or a "
                             f"study results directory (it holds {len(others)} other entries, "
                             f"e.g. {others[0]!r}, and no {MANIFEST})")
    stored = stored_runs(out)
    if stored and not resume:
        raise StudyError(f"{str(out)!r} already holds {len(stored)} stored runs; use --resume "
                         f"to continue the study or choose another --out")
    ids = {p.id for p in study.points}
    foreign = sorted({pid for pid, _ in stored if pid not in ids})
    if foreign:
        raise StudyError(f"{str(out)!r} holds runs of {len(foreign)} point(s) this study does not "
                         f"have (e.g. {foreign[0]!r}): {_why_points_differ(study, old)}; choose "
                         "another --out")
    beyond = sorted((r, pid) for pid, r in stored if r >= study.runs_of(pid))
    if beyond:
        r, pid = beyond[-1]
        raise StudyError(f"{str(out)!r} holds {_n(len(beyond), 'stored run')} beyond this plan of "
                         f"{_n(study.runs_of(pid), 'run')} for point {study.point(pid).label!r} "
                         f"(up to run index {r}), which it would hide; plan at least {r + 1} "
                         "runs (--runs / --base-runs), or choose another --out")
    if stored:
        import pyarrow as pa
        import pyarrow.parquet as pq

        for key, f in sorted(stored.items()):  # two columns only: cheap, fails before any run
            try:
                t = pq.read_table(f, columns=["point", "run_index"])
                got = (t.column("point")[0].as_py(), t.column("run_index")[0].as_py())
            except (OSError, pa.ArrowException, KeyError, IndexError) as e:
                raise _bad_run(f, e) from None
            if t.num_rows != 1 or got != key:
                raise StudyError(f"stored run {str(f)!r} holds {_n(t.num_rows, 'row')}, point "
                                 f"{got[0]!r} run {got[1]!r}, not the point {key[0]!r} run "
                                 f"{key[1]} its name says (copied or renamed?); move it away, "
                                 "then --resume runs it again")
    return old


def _lock_holder(path: Path) -> str:
    """What the lock file says about the study that holds it."""
    try:
        info = json.loads(path.read_text(encoding="utf-8"))
        return (f"pid {info['pid']} on {info['host']} since {info['since']} "
                f"({info['command']})")
    except (OSError, ValueError, KeyError, TypeError):
        return "another process"


@contextlib.contextmanager
def lock_out(out: Path) -> Iterator[None]:
    """Hold an exclusive lock on the results directory ``out`` (which exists) while inside.

    An advisory ``flock`` on ``out/.duavnet-lock``, which also records the
    holder (pid, host, start time, command). The system releases it when the
    holder ends, however it ends, so a killed study never leaves ``out``
    locked. Where ``fcntl`` does not exist (Windows) no lock is taken.

    Raises:
        StudyError: Another process holds the lock (the message names it).
    """
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        yield
        return
    path = out / LOCK_FILE
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as e:
        raise StudyError(f"--out: got {str(out)!r}, expected a writable directory (cannot "
                         f"create {str(path)!r}: {e.strerror or e})") from None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            raise StudyError(f"--out: {str(out)!r} is in use by another study: "
                             f"{_lock_holder(path)}; wait until it ends or choose another "
                             "--out") from None
        info = {"pid": os.getpid(), "host": platform.node(),
                "since": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                "command": " ".join(["duavnet", *sys.argv[1:]])[:300]}
        os.ftruncate(fd, 0)
        os.write(fd, json.dumps(info).encode())
        yield
    finally:
        os.close(fd)  # releases the lock


def _config_keys(cfg: Mapping[str, Any]) -> set[str]:
    """The dotted keys of a configuration in its stored (``Config.to_dict``) form."""
    return {f"{sec}.{k}" for sec, body in cfg.items() if isinstance(body, Mapping) for k in body}


def _why_points_differ(study: Study, old: Mapping[str, Any]) -> str:
    """Why stored point ids are not this study's: its definition, or duavnet's configuration keys.

    Point ids are configuration hashes over every key, so a duavnet that has
    keys the stored runs' configuration lacked (or lacks keys it had) gives
    every point another id.
    """
    then = old.get("study", {}).get("base_config")
    if isinstance(then, Mapping):
        now = _config_keys(study.to_dict()["base_config"])
        added, gone = sorted(now - _config_keys(then)), sorted(_config_keys(then) - now)
        if added or gone:
            what = ", ".join([*(f"new {k}" for k in added), *(f"no {k}" for k in gone)][:4])
            version = old.get("git_commit") or old.get("duavnet_version") or "another version"
            return (f"they ran with {version}, whose configuration keys differ from this "
                    f"duavnet's ({what}), which changes every point's configuration hash")
    return "the study definition changed since they ran"


def _make_dir(path: Path, out: Path) -> None:
    """Create ``path`` (``out`` or a directory in it), or say which ``--out`` cannot be."""
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise StudyError(f"--out: got {str(out)!r}, expected a directory that can be created "
                         f"({e.strerror or e})") from None


def run_study(
    study: Study,
    out: str | Path,
    workers: int = 1,
    scheduler: str | None = None,
    resume: bool = False,
    retry_failed: bool = False,
    progress: TextIO | None = None,
    on_result: Callable[[dict[str, Any]], None] | None = None,
) -> StudyOutcome:
    """Run every (point, run) of a study not yet stored, storing each as it finishes.

    Args:
        study: The study.
        out: Results directory (created; holds ``manifest.json`` and ``runs/``).
        workers: Local worker processes; 1 runs in this process.
        scheduler: Dask scheduler address (``tcp://host:port``); overrides ``workers``.
        resume: Continue a study in ``out``; without it a non-empty ``out`` is an error.
        retry_failed: With ``resume``, run again the runs stored as failed.
        progress: Stream for the progress line (``sys.stderr``), or None.
        on_result: Called with each stored row (after it is on disk).

    Returns:
        The outcome.

    Raises:
        StudyError: ``out`` holds another study or results without ``resume``;
            a worker or the scheduler failed (finished runs stay stored).
    """
    out = Path(out)
    if not (out / MANIFEST).is_file():  # refuse a folder of other files before the lock file
        check_out(study, out, workers=workers, scheduler=scheduler, resume=resume)
    _make_dir(out, out)
    with lock_out(out):
        # again under the lock: another study may have written here meanwhile
        old = check_out(study, out, workers=workers, scheduler=scheduler, resume=resume)
        return _run_locked(study, out, old, workers, scheduler, retry_failed, progress,
                           on_result)


def _run_locked(study: Study, out: Path, old: dict[str, Any], workers: int,
                scheduler: str | None, retry_failed: bool, progress: TextIO | None,
                on_result: Callable[[dict[str, Any]], None] | None) -> StudyOutcome:
    """:func:`run_study` once ``out`` is checked and locked."""
    runs_dir = out / RUNS_DIR
    stored = stored_runs(out)
    _make_dir(runs_dir, out)
    for f in runs_dir.glob(".tmp-*"):  # half-written files of a killed study
        f.unlink(missing_ok=True)

    if retry_failed and stored:
        for key, f in list(stored.items()):
            if read_run(f, columns=["status"]).column("status")[0].as_py() == "error":
                del stored[key]
    all_tasks = list(study.tasks())
    todo = [t for t in all_tasks if (t.point, t.run_index) not in stored]
    done_before = len(all_tasks) - len(todo)

    now = time.strftime("%Y-%m-%dT%H:%M:%S%z")
    sessions = list(old.get("sessions", []))
    session = {"started": now, "workers": workers, "scheduler": scheduler or "",
               "runs_planned": len(todo), "runs_done": 0, "errors": 0, "wall_s": 0.0}
    sessions.append(session)
    manifest = {
        "format": 1, "study": study.to_dict(), "created": old.get("created", now),
        "duavnet_version": _version(), "git_commit": _git_commit(),
        "python": platform.python_version(), "platform": platform.platform(),
        "cpu_count": os.cpu_count(), "sessions": sessions,
    }

    def save_manifest() -> None:
        atomic_write_bytes(out / MANIFEST,
                           json.dumps(manifest, indent=1, default=str).encode(), fsync=True)

    save_manifest()
    from duavnet.progress import study_progress

    # a live bar on a terminal, else a line every 5 % (Progress)
    prog = (study_progress(study.name, len(all_tasks), done_before, progress)
            or Progress(study.name, len(all_tasks), done_before, progress))
    t0 = time.monotonic()
    errors = 0
    loads: list[float] = []

    def sink(row: dict[str, Any]) -> None:
        nonlocal errors
        write_row(runs_dir, row)
        if hasattr(os, "getloadavg"):
            loads.append(os.getloadavg()[0])
        errors += row.get("status") == "error"
        session["runs_done"] += 1
        session["errors"] = errors
        prog.update(row)
        if on_result is not None:
            on_result(row)
        _STOP.check()  # the run is stored: now a stop signal may end the study

    try:
        if not todo:
            pass
        elif scheduler:
            _run_dask(todo, sink, scheduler)
        elif workers == 1:
            _run_inline(todo, sink)
        else:
            _run_pool(todo, sink, workers)
    finally:
        prog.close()
        session["wall_s"] = round(time.monotonic() - t0, 3)
        if loads:
            session["load_avg"] = round(sum(loads) / len(loads), 2)
        session["finished"] = time.strftime("%Y-%m-%dT%H:%M:%S%z")
        session["complete"] = session["runs_done"] == len(todo)
        save_manifest()
    if len(stored_runs(out)) >= len(all_tasks):
        consolidate(out)
    return StudyOutcome(out, len(all_tasks), done_before, session["runs_done"], errors,
                        session["wall_s"])


def consolidate(out: str | Path) -> Path:
    """Write ``results.parquet``: every stored run in one file, in plan order."""
    import io

    df = load_results(out)
    buf = io.BytesIO()
    df.to_parquet(buf, index=False)
    path = Path(out) / RESULTS_FILE
    atomic_write_bytes(path, buf.getvalue(), fsync=True)
    return path


def _version() -> str:
    from duavnet import __version__

    return __version__


# --------------------------------------------------------------------------- CLI
class Interrupted(KeyboardInterrupt):
    """A study stopped by SIGINT or SIGTERM; the message says what is stored and how to go on.

    The command line prints it as ``duavnet: <message>`` and exits with
    ``128 + signum`` (130 for SIGINT, 143 for SIGTERM).

    Args:
        signum: The signal that stopped the study.
        message: What to tell the user (empty while the study is still unwinding).
    """

    def __init__(self, signum: int, message: str = "") -> None:
        super().__init__(message)
        self.signum = signum


@contextlib.contextmanager
def _stop_on_signals() -> Iterator[None]:
    """While inside, SIGINT and SIGTERM stop the study: :class:`Interrupted` with the signal.

    Both handlers are installed explicitly, also where SIGINT was inherited as
    ignored (a study started with ``&`` from a script), and both take one path:
    the runs stored so far stay, the worker processes are stopped, the manifest
    records the session. The handler records the signal in :data:`_STOP`,
    which the run loops check, and raises; further signals during the clean-up
    are ignored (SIGKILL still ends the process). The previous handlers are
    restored on the way out.
    """
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():  # pragma: no cover
        yield
        return

    def on_signal(signum: int, frame: Any) -> None:
        if _STOP.signum:
            return
        _STOP.signum = signum
        raise Interrupted(signum)

    _STOP.signum = 0
    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        _STOP.signum = 0


def _plan_text(study: Study) -> str:
    """``33 points x 1 run (base point 100) = 132 runs``."""
    extra = (f" (base point {study.runs_of(study.base_point)})"
             if study.base_point and study.runs_of(study.base_point) > study.runs else "")
    return (f"{_n(len(study.points), 'point')} x {_n(study.runs, 'run')}{extra} = "
            f"{_n(study.total_runs, 'run')}")


def _max_time_text(study: Study) -> str:
    """The per-run time limit of the plan, and the sweeps that set their own."""
    from duavnet.config import build_config

    if study.max_time is not None:
        text = label_value(study.max_time)
    else:
        text = f"{label_value(build_config(study.base, []).sim.max_time)} (from the base)"
    swept = []
    for s in study.sweeps:
        vals = [dict(study.point(pid).overrides).get("sim.max_time") for pid in s.point_ids]
        if any(v is not None for v in vals):
            swept.append(f"sweep {s.name!r}: "
                         + ", ".join("base" if v is None else label_value(v) for v in vals))
    return text + (f", except where swept ({'; '.join(swept)})" if swept else "")


def _n_stored(study: Study, out: Path) -> int:
    """How many runs of ``study``'s points are stored in ``out``."""
    ids = {p.id for p in study.points}
    return sum(pid in ids for pid, _ in stored_runs(out))


def _continue_command(args: Any, out: Path) -> str:
    import shlex

    return f"duavnet study {shlex.quote(args.study)} --out {shlex.quote(str(out))} --resume"


def cmd_study(args: Any) -> int:
    """``duavnet study``."""
    if args.list or not args.study:
        for name, path in shipped_studies().items():
            print(f"{name:12s} {path}")
        return 0
    if args.retry_failed and not args.resume:
        raise StudyError("--retry-failed: expected together with --resume (it re-runs the "
                         "failed runs of a stored study)")
    check_workers(args.workers, args.scheduler)
    study = load_study(args.study, runs=args.runs, max_time=args.max_time,
                       base_runs=args.base_runs)
    out = Path(args.out) if args.out else Path("results") / study.name
    given = {"runs": args.runs, "base_runs": args.base_runs, "max_time": args.max_time}
    if args.resume and (out / MANIFEST).is_file():
        plan, notes = resume_plan(out, study, **given)
        if plan != given:
            study = load_study(args.study, **plan)
        for note in notes:
            print(f"study {study.name}: {note}", file=sys.stderr)
    from duavnet.estimate import estimate_text

    stored_keys = set(stored_runs(out)) if args.resume else set()
    workers = 1 if args.scheduler else args.workers  # a cluster's size is not known yet
    if args.dry_run:
        n_stored = _n_stored(study, out) if args.resume else 0
        print(f"study {study.name} ({study.kind}) from {study.source}: {_plan_text(study)}, "
              f"per-run max_time {_max_time_text(study)}"
              + (f"; {n_stored} already stored in {out}" if n_stored else ""))
        print(f"  {estimate_text(study, workers, stored_keys)}")
        for s in study.sweeps:
            xs = ", ".join(label_value(x) for x in s.xs)
            print(f"  sweep {s.name}: {s.label} = [{xs}]")
        return 0
    where = args.scheduler or (f"{args.workers} local worker processes" if args.workers > 1
                               else "this process")
    check_out(study, out, workers=args.workers, scheduler=args.scheduler, resume=args.resume)
    if (out / LOCK_FILE).is_file():  # say it before the plan line, not after it
        with lock_out(out):
            pass
    _make_dir(out, out)
    print(f"study {study.name}: {_plan_text(study)} on {where} -> {out}; "
          f"{estimate_text(study, workers, stored_keys)}", file=sys.stderr)
    try:
        with _stop_on_signals():
            res = run_study(study, out, workers=args.workers, scheduler=args.scheduler,
                            resume=args.resume, retry_failed=args.retry_failed,
                            progress=None if args.quiet else sys.stderr)
    except KeyboardInterrupt as e:
        import signal

        signum = getattr(e, "signum", signal.SIGINT)
        n = _n_stored(study, out)
        raise Interrupted(signum, f"interrupted ({signal.Signals(signum).name}): {n} of "
                                  f"{_n(study.total_runs, 'run')} stored in {out}; "
                                  f"'{_continue_command(args, out)}' continues the study") from None
    except OSError as e:  # a full disk, a folder made read-only, a removed --out
        where = e.filename or out
        raise StudyError(f"cannot write {str(where)!r}: {e.strerror or e}; the "
                         f"{_n_stored(study, out)} of {_n(study.total_runs, 'run')} stored in "
                         f"{out} are intact; when it can be written, "
                         f"'{_continue_command(args, out)}' continues the study") from None
    print(f"study {study.name}: {_n(res.ran, 'run')} in {_fmt_duration(res.wall_s)} "
          f"({res.wall_s:.1f} s wall), {_n(res.errors, 'error')}, {res.skipped} already stored; "
          f"results in {out}  (next: duavnet report {out})")
    return 0


def cmd_report(args: Any) -> int:
    """``duavnet report``."""
    from duavnet.report import check_default_out, write_report

    manifest = read_manifest(args.results)
    out = Path(args.out) if args.out else Path("reports") / manifest["study"]["name"]
    if not args.out and not args.force:
        check_default_out(manifest, args.results, out)
    paths = write_report(args.results, out, force=args.force)
    print(f"report written: {paths['md']} and {paths['html']} "
          f"({_n(paths['figures'], 'figure')})")
    return 0


def _default_workers() -> int:
    return max(1, os.cpu_count() or 1)


_STUDY_EPILOG = """\
--resume continues the study stored in --out (default results/NAME):
  * without --runs / --base-runs / --max-time it continues the stored plan
    (runs per point, base point runs, max_time), whatever the definition's
    values are now;
  * a larger --runs or --base-runs extends the plan: the new runs are appended
    with the seeds the seed rule gives them (the stored ones are kept);
  * a smaller one may shorten a plan that is not finished, but never below the
    runs already stored: a --runs that would hide stored runs is an error;
  * --max-time must equal the stored time limit (another limit makes other
    points); to change it, choose another --out.
SIGINT (Ctrl-C) and SIGTERM stop a study the same way: the runs stored so far
stay, the worker processes stop, the exit status is 130 or 143, and --resume
continues it.
"""

_REPORT_EPILOG = """\
Without --out the report goes to reports/NAME. If that directory already holds
a report written from other results (another study run, e.g. the committed
report) or one that does not say where it came from, the command stops instead
of replacing it: give --out DIR, or --force to replace it. An explicit --out is
written if it holds no report files or a report duavnet wrote (its figures of
an older report are replaced, other files kept); report files that duavnet did
not write (a report.md without its first line "<!-- duavnet report of ... -->")
are replaced only with --force, and their figures are never removed.
"""


def add_commands(sub: Any) -> None:
    """Add ``study`` and ``report`` to the ``duavnet`` subcommand parsers."""
    import argparse

    p = sub.add_parser("study", help="run a parameter study (sweeps x runs) and store results",
                       epilog=_STUDY_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("study", nargs="?", metavar="NAME_OR_FILE",
                   help="shipped study name (see --list) or a TOML file")
    p.add_argument("--runs", type=int, metavar="N",
                   help="runs at every point, the base point too unless --base-runs is given "
                        "(overrides the study; with --resume see below)")
    p.add_argument("--workers", type=int, metavar="N", default=_default_workers(),
                   help="local worker processes (default: CPU count; 1 = in this process)")
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                   help="run on a Dask distributed cluster (needs duavnet[distributed])")
    p.add_argument("--out", metavar="DIR", help="results directory (default results/NAME)")
    p.add_argument("--resume", action="store_true",
                   help="continue the stored study in --out: skip stored runs, keep its plan")
    p.add_argument("--retry-failed", action="store_true",
                   help="with --resume, run again the runs stored with errors")
    p.add_argument("--base-runs", type=int, metavar="N",
                   help="runs of the base (default) point, at least --runs (overrides the study)")
    p.add_argument("--max-time", type=float, metavar="TICKS",
                   help="per-run sim.max_time (overrides the study)")
    p.add_argument("--dry-run", action="store_true", help="print the plan, run nothing")
    p.add_argument("--list", action="store_true", help="list the shipped studies")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.set_defaults(func=cmd_study)

    p = sub.add_parser("report", help="write report.md + report.html from study results",
                       epilog=_REPORT_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("results", metavar="RESULTS_DIR", help="a study results directory")
    p.add_argument("--out", metavar="DIR", help="output directory (default reports/NAME)")
    p.add_argument("--force", action="store_true",
                   help="replace the report in the default reports/NAME even if it was written "
                        "from other results, or report files duavnet did not write in --out")
    p.set_defaults(func=cmd_report)


__all__ = [
    "Point", "Progress", "RunTask", "Study", "StudyOutcome", "Sweep",
    "Interrupted", "add_commands", "check_out", "check_workers", "execute_run", "label_value",
    "load_results", "load_study", "parse_study", "read_manifest", "record_fields",
    "resolve_study", "resume_plan", "run_seed", "run_study", "shipped_studies",
]
