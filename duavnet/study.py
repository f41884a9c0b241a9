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
from duavnet.errors import ConfigError, StudyError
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

MANIFEST = "manifest.json"
RUNS_DIR = "runs"
RESULTS_FILE = "results.parquet"
_RUN_FILE = re.compile(r"^([0-9a-f]{16})-r(\d{5})\.parquet$")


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


def _int(where: str, v: Any, lo: int) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or v < lo:
        raise StudyError(f"{where}: got {v!r}, expected an integer >= {lo}")
    return v


def parse_study(data: Mapping[str, Any], source: str = "<study>",
                runs: int | None = None, max_time: float | None = None,
                base_runs: int | None = None) -> Study:
    """Validate a study definition and build its plan.

    Every point's configuration is built (and so validated) here, before any
    run starts.

    Args:
        data: The parsed TOML.
        source: File name for messages.
        runs: Override of ``study.runs`` (``--runs``).
        max_time: Override of ``study.max_time`` (``--max-time``, tick).
        base_runs: Override of ``study.base_runs`` (``--base-runs``).

    Returns:
        The study.

    Raises:
        StudyError: Unknown or malformed keys, bad values, invalid configurations.
    """
    from duavnet.config import build_config

    _check_keys(source, data, ("study", "base", "sweeps"))
    meta = data.get("study", {})
    if not isinstance(meta, Mapping):
        raise StudyError(f"{source}: [study] must be a table")
    _check_keys(f"{source} [study]", meta, STUDY_KEYS)
    name = str(meta.get("name", Path(source).stem))
    kind = meta.get("kind", "generic")
    if kind not in STUDY_KINDS:
        hint = suggest(str(kind), list(STUDY_KINDS))
        raise StudyError(f"{source} [study] kind: got {kind!r}, expected one of "
                         f"{list(STUDY_KINDS)}" + (f" ({hint})" if hint else ""))
    seed = _int(f"{source} [study] seed", meta.get("seed", 0), 0)
    n_runs = _int("--runs" if runs is not None else f"{source} [study] runs",
                  runs if runs is not None else meta.get("runs", 10), 1)
    n_base = _int("--base-runs" if base_runs is not None else f"{source} [study] base_runs",
                  base_runs if base_runs is not None else meta.get("base_runs", 0), 0)
    mt = max_time if max_time is not None else meta.get("max_time")
    if mt is not None and (isinstance(mt, bool) or not isinstance(mt, (int, float))
                           or not math.isfinite(mt) or mt <= 0):
        raise StudyError(f"{source} [study] max_time: got {mt!r}, expected a number > 0 (tick)")
    fields_ = meta.get("fields", ["success", "mission_time"])
    if not isinstance(fields_, list) or not all(isinstance(f, str) for f in fields_):
        raise StudyError(f"{source} [study] fields: expected a list of record field names")
    base = data.get("base", {})
    if not isinstance(base, Mapping):
        raise StudyError(f"{source}: [base] must be a configuration table")
    base = json.loads(json.dumps(base))  # plain, picklable, JSON-ready
    base_pairs = [] if mt is None else [("sim.max_time", float(mt))]

    points: dict[str, Point] = {}

    def add_point(where: str, label: str, pairs: list[tuple[str, Any]]) -> str:
        try:
            cfg = build_config(base, [*base_pairs, *pairs])
        except ConfigError as e:
            raise StudyError(f"{where}: {e}") from None
        pid = cfg.config_hash()
        if pid not in points:
            points[pid] = Point(pid, len(points), label, tuple(pairs))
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
        sname = str(sw.get("name", sw.get("key", f"sweep{i}")))
        where = f"{source} sweep {sname!r}"
        if sname in names:
            raise StudyError(f"{where}: duplicate sweep name")
        names.add(sname)
        common = _flatten(where, sw.get("set", {}))
        xs: list[Any] = []
        pids: list[str] = []
        key = str(sw.get("key", ""))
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
        paper = sw.get("paper", {})
        if not isinstance(paper, Mapping):
            raise StudyError(f"{where}: 'paper' must be a table (claim, figure, checks)")
        sweeps.append(Sweep(
            name=sname, label=str(sw.get("label", key or sname)), unit=str(sw.get("unit", "")),
            key=key, xs=tuple(xs), point_ids=tuple(pids), paper=json.loads(json.dumps(paper)),
            verdict=bool(sw.get("verdict", kind == "resilience")),
            log_x=bool(sw.get("log_x", False)), note=str(sw.get("note", "")),
            compare=_compare_name(where, sw.get("compare", "")),
        ))
    _check_compares(source, sweeps)
    if not points:
        raise StudyError(f"{source}: the study has no points (no sweeps and include_base = false)")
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
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise StudyError(f"cannot read {str(path)!r}: {e}") from None
    study = manifest.get("study") if isinstance(manifest, dict) else None
    if not isinstance(study, dict) or not isinstance(study.get("name"), str):
        raise StudyError(f"{str(path)!r} is not a duavnet study manifest "
                         "(expected a JSON object with a 'study' table naming the study)")
    return manifest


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
        return (f"study {self.name}: {self.done}/{self.total} runs, {self.errors} failed"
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


def _run_inline(tasks: list[RunTask], sink: Callable[[dict[str, Any]], None]) -> None:
    for t in tasks:
        sink(execute_run(t))


def _run_pool(tasks: list[RunTask], sink: Callable[[dict[str, Any]], None],
              workers: int) -> None:
    import multiprocessing
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    ctx = multiprocessing.get_context("spawn")
    pending = iter(tasks)
    window = 2 * workers
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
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
                done, _ = wait(inflight, return_when=FIRST_COMPLETED)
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
            pool.shutdown(wait=False, cancel_futures=True)
            raise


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
            study (other name, other seed, or runs of points this study does not
            have), or holds runs and ``resume`` is false. Nothing is changed.
    """
    if workers < 1:
        raise StudyError(f"--workers: got {workers}, expected an integer >= 1")
    if scheduler:
        _check_scheduler(scheduler)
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
    elif out.is_dir():
        others = sorted(e.name for e in out.iterdir() if e.name != RUNS_DIR)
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
    if stored:
        import pyarrow as pa
        import pyarrow.parquet as pq

        for f in sorted(stored.values()):  # footers only: cheap, and fails before any run
            try:
                pq.read_metadata(f)
            except (OSError, pa.ArrowException) as e:
                raise _bad_run(f, e) from None
    return old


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
    runs_dir = out / RUNS_DIR
    old = check_out(study, out, workers=workers, scheduler=scheduler, resume=resume)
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
    prog = Progress(study.name, len(all_tasks), done_before, progress)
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
def cmd_study(args: Any) -> int:
    """``duavnet study``."""
    if args.list or not args.study:
        for name, path in shipped_studies().items():
            print(f"{name:12s} {path}")
        return 0
    if args.retry_failed and not args.resume:
        raise StudyError("--retry-failed: expected together with --resume (it re-runs the "
                         "failed runs of a stored study)")
    study = load_study(args.study, runs=args.runs, max_time=args.max_time,
                       base_runs=args.base_runs)
    out = Path(args.out) if args.out else Path("results") / study.name
    n_runs = study.total_runs
    extra = (f" (base point {study.runs_of(study.base_point)})"
             if study.base_point and study.runs_of(study.base_point) > study.runs else "")
    if args.dry_run:
        print(f"study {study.name} ({study.kind}) from {study.source}: {len(study.points)} points "
              f"x {study.runs} runs{extra} = {n_runs} runs, per-run max_time "
              f"{study.max_time if study.max_time is not None else 'from base'}")
        for s in study.sweeps:
            xs = ", ".join(label_value(x) for x in s.xs)
            print(f"  sweep {s.name}: {s.label} = [{xs}]")
        return 0
    where = args.scheduler or (f"{args.workers} local worker processes" if args.workers > 1
                               else "this process")
    check_out(study, out, workers=args.workers, scheduler=args.scheduler, resume=args.resume)
    _make_dir(out, out)
    print(f"study {study.name}: {len(study.points)} points x {study.runs} runs{extra} = "
          f"{n_runs} runs "
          f"on {where} -> {out}", file=sys.stderr)
    res = run_study(study, out, workers=args.workers, scheduler=args.scheduler,
                    resume=args.resume, retry_failed=args.retry_failed,
                    progress=None if args.quiet else sys.stderr)
    print(f"study {study.name}: {res.ran} runs in {_fmt_duration(res.wall_s)} "
          f"({res.wall_s:.1f} s wall), {res.errors} failed, {res.skipped} already stored; "
          f"results in {out}  (next: duavnet report {out})")
    return 0


def cmd_report(args: Any) -> int:
    """``duavnet report``."""
    from duavnet.report import write_report

    manifest = read_manifest(args.results)
    out = Path(args.out) if args.out else Path("reports") / manifest["study"]["name"]
    paths = write_report(args.results, out)
    print(f"report written: {paths['md']} and {paths['html']} ({paths['figures']} figures)")
    return 0


def _default_workers() -> int:
    return max(1, os.cpu_count() or 1)


def add_commands(sub: Any) -> None:
    """Add ``study`` and ``report`` to the ``duavnet`` subcommand parsers."""
    p = sub.add_parser("study", help="run a parameter study (sweeps x runs) and store results")
    p.add_argument("study", nargs="?", metavar="NAME_OR_FILE",
                   help="shipped study name (see --list) or a TOML file")
    p.add_argument("--runs", type=int, metavar="N", help="runs per point (overrides the study)")
    p.add_argument("--workers", type=int, metavar="N", default=_default_workers(),
                   help="local worker processes (default: CPU count; 1 = in this process)")
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                   help="run on a Dask distributed cluster (needs duavnet[distributed])")
    p.add_argument("--out", metavar="DIR", help="results directory (default results/NAME)")
    p.add_argument("--resume", action="store_true", help="continue a study, skip stored runs")
    p.add_argument("--retry-failed", action="store_true",
                   help="with --resume, run again the runs stored as failed")
    p.add_argument("--base-runs", type=int, metavar="N",
                   help="runs of the base (default) point, at least --runs (overrides the study)")
    p.add_argument("--max-time", type=float, metavar="TICKS",
                   help="per-run sim.max_time (overrides the study)")
    p.add_argument("--dry-run", action="store_true", help="print the plan, run nothing")
    p.add_argument("--list", action="store_true", help="list the shipped studies")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.set_defaults(func=cmd_study)

    p = sub.add_parser("report", help="write report.md + report.html from study results")
    p.add_argument("results", metavar="RESULTS_DIR", help="a study results directory")
    p.add_argument("--out", metavar="DIR", help="output directory (default reports/NAME)")
    p.set_defaults(func=cmd_report)


__all__ = [
    "Point", "Progress", "RunTask", "Study", "StudyOutcome", "Sweep",
    "add_commands", "execute_run", "label_value", "load_results", "load_study", "parse_study",
    "read_manifest", "resolve_study", "run_seed", "run_study", "shipped_studies",
]
