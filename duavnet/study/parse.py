"""Reading and checking a study definition (TOML) into a :class:`Study`."""

from __future__ import annotations

import json
import re
import sys
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from duavnet.errors import ConfigError, StudyError
from duavnet.registry import suggest
from duavnet.schema import MissingError
from duavnet.study.constants import (
    _SAFE_NAME,
    FAIL_EXPECTATIONS,
    MAX_RUNS,
    PER_DUAV,
)
from duavnet.study.definition import Point, Study, Sweep, resolve_study
from duavnet.study.spec import (
    BASE,
    CHECK_TABLE,
    NUMBER,
    PAPER,
    PAPER_TABLE,
    POINT,
    POINT_TABLE,
    POINTS,
    STUDY_TABLE,
    SWEEP_TABLE,
    SWEEPS,
    TABLE,
    TOP_TABLE,
    VALUES,
    study_int,
)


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


def _flatten(where: str, table: Any, prefix: str = "") -> list[tuple[str, Any]]:
    """Dotted pairs of a ``set`` table; nested tables and quoted dotted keys both work.

    Raises:
        ConfigError: ``table`` is not a table (``where set``).
    """
    if not isinstance(table, Mapping):
        raise ConfigError(f"{where} set", table, "a table of key = value overrides")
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


def _check_compares(source: str, sweeps: list[Sweep]) -> None:
    """Each ``compare`` names another sweep with the same unit (and key) and a shared x value."""
    by_name = {s.name: s for s in sweeps}
    for s in sweeps:
        if not s.compare:
            continue
        where = f"{source} sweep {s.name!r} compare"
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
        ConfigError: Unknown keys, a check without ``metric`` or ``expect``, an
            unknown expectation (with a "did you mean"), ``at`` missing for
            ``fails_above`` / ``fails_below`` or given for another expectation,
            ``at`` / ``from`` not a number.
    """
    paper = PAPER.coerce(f"{where} paper", paper)
    checks = PAPER_TABLE.validate(f"{where} paper", paper)["checks"]
    metrics: list[tuple[str, str]] = []
    for j, c in enumerate(checks):
        cw = f"{where} paper checks[{j}]"
        if not isinstance(c, Mapping):
            raise ConfigError(cw, c, "a table {metric = ..., expect = ...}")
        v = CHECK_TABLE.validate(cw, c)
        _check_at(cw, c, v["expect"], v["metric"])
        metrics.append((f"{cw} metric", v["metric"]))
    return json.loads(json.dumps(paper)), metrics


def _check_at(cw: str, check: Mapping[str, Any], expect: str, metric: str) -> None:
    """``at``: a number with :data:`FAIL_EXPECTATIONS` (of the success rate), else absent."""
    if expect in FAIL_EXPECTATIONS:
        if "at" not in check:
            raise MissingError(f"{cw} at", "the x value beyond which the mission fails",
                               f"{expect!r} needs it")
        NUMBER.coerce(f"{cw} at", check["at"])
        if metric != "success":
            raise ConfigError(f"{cw} metric", metric, f"'success' ({expect!r} tests the "
                              "success rate)")
    elif "at" in check:
        raise ConfigError(f"{cw} at", check["at"], f"no 'at' with expect = {expect!r} (only "
                          f"{' and '.join(FAIL_EXPECTATIONS)} use it)")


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


@dataclass(frozen=True)
class _Meta:
    """The checked ``[study]`` table, with the command line's overrides applied."""

    name: str
    kind: str
    seed: int
    runs: int
    base_runs: int
    max_time: float | int | None
    fields: list[str]
    include_base: bool
    description: str
    note: str


def _parse_meta(source: str, data: Mapping[str, Any], runs: int | None,
                max_time: float | None, base_runs: int | None) -> _Meta:
    """Check the file's top-level keys and its ``[study]`` table (see :func:`parse_study`)."""
    TOP_TABLE.check_keys(source, data)
    meta = TABLE.coerce(f"{source} [study]", data.get("study", {}))
    v = STUDY_TABLE.validate(f"{source} [study]", meta)
    name = check_name(f"{source} [study] name" if "name" in meta else
                      f"{source} [study] name (not given, so the file name)",
                      meta.get("name", Path(source).stem))
    specs = STUDY_TABLE.fields
    n_runs = v["runs"] if runs is None else specs["runs"].check("--runs", runs)
    # --runs N means N at every point, the base too, unless --base-runs says otherwise
    n_base = (study_int(1, MAX_RUNS).coerce("--base-runs", base_runs) if base_runs is not None
              else 0 if runs is not None else v["base_runs"])
    mt = v["max_time"] if max_time is None else specs["max_time"].check("--max-time", max_time)
    return _Meta(name, v["kind"], v["seed"], n_runs, n_base, mt, v["fields"], v["include_base"],
                 v["description"], v["note"])


def _parse_base(source: str, data: Mapping[str, Any]) -> dict[str, Any]:
    """The ``[base]`` configuration table as plain, picklable, JSON-ready data."""
    base = BASE.coerce(f"{source} [base]", data.get("base", {}))
    base = json.loads(json.dumps(base))
    if isinstance(base.get("sim"), Mapping) and "seed" in base["sim"]:
        raise StudyError(f"{source} [base] sim.seed: got {base['sim']['seed']!r}, expected no "
                         f"sim.seed in a study's base ({_SEED_RULE})")
    return base


class _Points:
    """The study's distinct points, in the order they are first named.

    Args:
        base: The ``[base]`` configuration table.
        base_pairs: Overrides every point gets first (``sim.max_time``).
    """

    def __init__(self, base: dict[str, Any], base_pairs: list[tuple[str, Any]]) -> None:
        self.base, self.base_pairs = base, base_pairs
        self.points: dict[str, Point] = {}
        self.configs: list[Any] = []

    def add(self, where: str, label: str, pairs: list[tuple[str, Any]]) -> str:
        """Build (and so validate) the point's configuration; its id, the config hash."""
        from duavnet.config import build_config

        _no_seed(where, pairs)
        try:
            cfg = build_config(self.base, [*self.base_pairs, *pairs])
        except ConfigError as e:
            raise StudyError(f"{where}: {e}") from None
        pid = cfg.config_hash()
        if pid not in self.points:
            self.points[pid] = Point(pid, len(self.points), label, tuple(pairs))
            self.configs.append(cfg)
        return pid


def _value_points(where: str, sname: str, key: str, sw: Mapping[str, Any],
                  common: list[tuple[str, Any]], points: _Points) -> tuple[list, list[str]]:
    """A sweep's ``key`` + ``values`` points: the xs and the point ids."""
    if not key:
        raise StudyError(f"{where}: 'values' needs a 'key' (dotted config key)")
    values = VALUES.coerce(f"{where} values", sw["values"])
    xs: list[Any] = []
    pids: list[str] = []
    for v in values:
        # with the sweep's own settings the value alone would not tell the point
        label = f"{key}={label_value(v)}"
        if common:
            label = f"{sname}: {label}"
        pids.append(points.add(f"{where} value {v!r}", label, [*common, (key, v)]))
        xs.append(v)
    return xs, pids


def _table_points(where: str, sname: str, sw: Mapping[str, Any],
                  common: list[tuple[str, Any]], points: _Points) -> tuple[list, list[str]]:
    """A sweep's ``[[sweeps.points]]``: the xs and the point ids."""
    raw_points = POINTS.coerce(f"{where} points", sw["points"])
    xs: list[Any] = []
    pids: list[str] = []
    for j, pt in enumerate(raw_points):
        pw = f"{where} point {j}"
        v = POINT_TABLE.validate(pw, POINT.coerce(pw, pt))
        x = pt.get("x", j)
        label = v["label"] if v["label"] is not None else f"{sname}={label_value(x)}"
        pids.append(points.add(pw, label, [*common, *_flatten(pw, v["set"])]))
        xs.append(x)
    return xs, pids


def _parse_sweep(source: str, i: int, sw: Any, kind: str, names: set[str], points: _Points,
                 base_point: str) -> tuple[Sweep, list[tuple[str, Any]]]:
    """Sweep ``i``: the sweep and the metric names its ``paper`` table uses."""
    where = f"{source} sweeps[{i}]"
    sw = TABLE.coerce(where, sw)
    SWEEP_TABLE.check_keys(where, sw)
    sname = check_name(f"{where} name", sw.get("name", sw.get("key", f"sweep{i}")))
    where = f"{source} sweep {sname!r}"
    if sname in names:
        raise StudyError(f"{where}: duplicate sweep name")
    names.add(sname)
    v = SWEEP_TABLE.validate(where, sw)
    common = _flatten(where, v["set"])
    key = v["key"]
    if key == "sim.seed":
        raise StudyError(f"{where} key: got 'sim.seed', expected another configuration key "
                         f"(sweeping sim.seed means nothing: {_SEED_RULE})")
    if ("values" in sw) == ("points" in sw):
        raise StudyError(f"{where}: give either key + values or points")
    if "values" in sw:
        xs, pids = _value_points(where, sname, key, sw, common, points)
    else:
        xs, pids = _table_points(where, sname, sw, common, points)
    if "baseline_x" in sw:
        if not base_point:
            raise StudyError(f"{where}: baseline_x needs the base point (include_base = true)")
        xs.insert(0, sw["baseline_x"])
        pids.insert(0, base_point)
    paper, metrics = _parse_paper(where, v["paper"])
    _check_paper_xs(where, paper, xs)
    return Sweep(
        name=sname, label=key or sname if v["label"] is None else v["label"], unit=v["unit"],
        key=key, xs=tuple(xs), point_ids=tuple(pids), paper=paper,
        verdict=kind == "resilience" if v["verdict"] is None else v["verdict"],
        log_x=v["log_x"], note=v["note"], compare=v["compare"],
    ), metrics


def _check_plan(source: str, runs: int | None, meta: _Meta, points: _Points,
                base_point: str) -> None:
    """The study has points, and at most :data:`MAX_RUNS` runs in all."""
    if not points.points:
        raise StudyError(f"{source}: the study has no points (no sweeps and include_base = false)")
    n_points, n_runs = len(points.points), meta.runs
    total = n_points * n_runs + max(0, meta.base_runs - n_runs) * bool(base_point)
    if total > MAX_RUNS:
        what = "--runs" if runs is not None else f"{source} [study] runs"
        raise StudyError(f"{what}: got {n_runs}, expected a plan of at most {MAX_RUNS} runs "
                         f"({n_points} points x {n_runs} runs = {total}; one file per run "
                         "is stored, and the plan is held in memory)")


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
    try:
        return _build_study(data, source, runs, max_time, base_runs)
    except ConfigError as e:  # a key of the definition itself, not a point's configuration
        raise StudyError(str(e)) from None


def _build_study(data: Mapping[str, Any], source: str, runs: int | None,
                 max_time: float | None, base_runs: int | None) -> Study:
    """:func:`parse_study`, raising a ConfigError for a key of the definition."""
    meta = _parse_meta(source, data, runs, max_time, base_runs)
    base = _parse_base(source, data)
    mt = meta.max_time
    points = _Points(base, [] if mt is None else [("sim.max_time", float(mt))])
    base_point = ""
    if meta.include_base:
        base_point = points.add(f"{source} [base]", "base", [])
    raw_sweeps = SWEEPS.coerce(f"{source} sweeps", data.get("sweeps", []))
    sweeps: list[Sweep] = []
    names: set[str] = set()
    names_to_check: list[tuple[str, Any]] = [(f"{source} [study] fields", f)
                                             for f in meta.fields]
    for i, sw in enumerate(raw_sweeps):
        sweep, metrics = _parse_sweep(source, i, sw, meta.kind, names, points, base_point)
        sweeps.append(sweep)
        names_to_check.extend(metrics)
    _check_compares(source, sweeps)
    _check_plan(source, runs, meta, points, base_point)
    field_names = _field_names(points.configs[0])
    if field_names is not None:
        for where, field_name in names_to_check:
            field_names.check(where, field_name)
    return Study(
        name=meta.name, description=meta.description, kind=meta.kind,
        source=source, seed=meta.seed, runs=meta.runs,
        max_time=None if mt is None else float(mt), fields=tuple(meta.fields), base=base,
        base_point=base_point, points=tuple(points.points.values()), sweeps=tuple(sweeps),
        note=meta.note, base_runs=meta.base_runs if base_point else 0,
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
