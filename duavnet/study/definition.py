"""A study's plan: points, sweeps, run tasks and the seed rule; shipped study files."""

from __future__ import annotations

import os
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from duavnet.errors import StudyError
from duavnet.registry import suggest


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
