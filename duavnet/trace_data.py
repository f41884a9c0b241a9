"""Reading a trace file, as dense per-frame arrays or as its rows, with one set of checks.

:func:`read_trace` gives the rows (a pandas DataFrame) and the metadata, after
the checks every reading starts with (a duavnet trace of version 1 with its
required columns).

:func:`load_trace` turns a trace (``OUT.parquet`` plus the optional
``OUT.events.parquet`` beside it, written by :mod:`duavnet.trace`) into one row
per sampled frame and one column per UAV, after checking that it is a duavnet
trace (metadata, columns, roles, ids) and that the events file is its own.
:mod:`duavnet.replay` and :mod:`duavnet.snapshot` draw from these arrays.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from duavnet.errors import TraceError
from duavnet.trace import identity_mismatch

#: Role names of the trace's ``role`` column; index = code (0 = absent from the frame).
ROLE_NAMES: tuple[str, ...] = ("", "UAV", "DUAV", "CH", "DEAD", "MUAV")
ROLE_UAV, ROLE_DUAV, ROLE_CH, ROLE_DEAD, ROLE_MUAV = 1, 2, 3, 4, 5
#: Known mission phases; index = code (0 = none, the mUAV's empty phase).
PHASE_NAMES: tuple[str, ...] = ("", "cluster", "chase", "escort")

REQUIRED_COLUMNS: dict[str, str] = {
    "t": "float", "id": "integer", "kind": "string", "x": "float", "y": "float",
    "z": "float", "role": "string", "cluster": "integer", "parent": "integer",
    "w_b": "integer", "w_k": "integer", "phase": "string",
}
EVENT_COLUMNS: dict[str, str] = {
    "t": "float", "kind": "string", "node": "integer", "detail": "string",
}

@dataclass
class TraceData:
    """A trace as dense arrays, one row per sampled frame, one column per UAV.

    The column index of a UAV is its id: dUAVs ``0..N-1``, the mUAV ``N`` (with
    several intruders, ``muav.count = K``, the intruders ``N..N+K-1``).

    Attributes:
        path: The trace file.
        meta: The decoded ``duavnet`` schema metadata.
        n_duavs: N, number of dUAVs.
        zone: Flight-zone size ``[Lx, Ly, Lz]`` (u).
        ticks: Frame times, increasing, shape ``(F,)`` (tick).
        pos: Positions, shape ``(F, N+1, 3)``, NaN where a UAV is absent (u).
        role: Role codes (:data:`ROLE_NAMES`), shape ``(F, N+1)``.
        cluster: Cluster (CH id) or -1, shape ``(F, N+1)``.
        parent: Parent id or -1, shape ``(F, N+1)``.
        phase: Phase codes (:attr:`phase_names`), shape ``(F, N+1)``.
        phase_names: Names of the phase codes (the known ones, then any others).
        events: Events table ``(t, kind, node, detail)`` sorted by time, or None.
        n_intruders: K, number of intruders (``muav.count``; 1 for the paper's mUAV).
        intruder: With ``K > 1``, the intruder each leading CH chases (0..K-1) or
            -1, shape ``(F, N+K)``; None with one intruder.
    """

    path: Path
    meta: dict[str, Any]
    n_duavs: int
    zone: np.ndarray
    ticks: np.ndarray
    pos: np.ndarray
    role: np.ndarray
    cluster: np.ndarray
    parent: np.ndarray
    phase: np.ndarray
    phase_names: tuple[str, ...]
    events: pa.Table | None
    _cache: dict[str, Any] = field(default_factory=dict, repr=False, compare=False)
    n_intruders: int = 1
    intruder: np.ndarray | None = None

    @property
    def n_frames(self) -> int:
        """Number of sampled frames F."""
        return int(self.ticks.shape[0])

    @property
    def config_hash(self) -> str:
        """The run's configuration hash ("?" if the metadata lacks it)."""
        return str(self.meta.get("config_hash", "?"))

    @property
    def seed(self) -> Any:
        """The run's seed ("?" if the metadata lacks it)."""
        return self.meta.get("seed", "?")

    def phase_code(self, name: str) -> int:
        """Code of phase ``name``, or -1 if the trace never uses it."""
        return self.phase_names.index(name) if name in self.phase_names else -1

    def effective_cluster(self) -> np.ndarray:
        """Cluster of every UAV per frame: own id for a CH, -1 unless CH or member.

        Returns:
            Array ``(F, N+1)`` of CH ids or -1.
        """
        if "eff" in self._cache:
            return self._cache["eff"]
        ids = np.arange(self.role.shape[1])[None, :]
        eff = np.where(self.role == ROLE_DUAV, self.cluster, -1)
        eff = np.where(self.role == ROLE_CH, ids, eff)
        # Only clusters whose head really is a CH in that frame count.
        ok = (eff >= 0) & (eff < self.n_duavs)
        head_is_ch = np.zeros_like(ok)
        rows = np.nonzero(ok)
        head_is_ch[rows] = self.role[rows[0], eff[rows]] == ROLE_CH
        out = np.where(head_is_ch, eff, -1)
        out.flags.writeable = False
        self._cache["eff"] = out
        return out

    def cluster_sizes(self) -> np.ndarray:
        """Members plus head of every cluster, per frame.

        Returns:
            Array ``(F, N)``: entry ``[f, h]`` counts the UAVs whose cluster is CH
            ``h`` in frame ``f`` (0 if ``h`` is not a CH then).
        """
        if "sizes" not in self._cache:
            eff = self.effective_cluster()
            f_idx, u_idx = np.nonzero(eff >= 0)
            sizes = np.zeros((self.n_frames, self.n_duavs), dtype=np.int32)
            np.add.at(sizes, (f_idx, eff[f_idx, u_idx]), 1)
            sizes.flags.writeable = False
            self._cache["sizes"] = sizes
        return self._cache["sizes"]

    def largest_cluster(self) -> tuple[np.ndarray, np.ndarray]:
        """Head and size of the largest cluster in every frame.

        Ties go to the lowest CH id. A frame without CH has head -1, size 0.

        Returns:
            ``(head, size)``, both of shape ``(F,)``.
        """
        if "largest" not in self._cache:
            sizes = self.cluster_sizes()
            head = np.argmax(sizes, axis=1).astype(np.int32)
            size = sizes[np.arange(self.n_frames), head]
            head[size == 0] = -1
            head.flags.writeable = False
            size.flags.writeable = False
            self._cache["largest"] = (head, size)
        return self._cache["largest"]

    def display_phase(self) -> np.ndarray:
        """The phase shown for every frame: that of the largest cluster's CH.

        A frame without any CH shows the most common phase among living dUAVs.

        Returns:
            Phase codes, shape ``(F,)``.
        """
        if "disp" in self._cache:
            return self._cache["disp"]
        head, _ = self.largest_cluster()
        frames = np.arange(self.n_frames)
        out = self.phase[frames, np.maximum(head, 0)].astype(np.uint8)
        no_head = head < 0
        if no_head.any():
            alive = (self.role[:, : self.n_duavs] != ROLE_DEAD) & (
                self.role[:, : self.n_duavs] > 0
            )
            counts = np.zeros((self.n_frames, len(self.phase_names)), dtype=np.int32)
            f_idx, u_idx = np.nonzero(alive)
            np.add.at(counts, (f_idx, self.phase[f_idx, u_idx]), 1)
            counts[:, 0] = 0
            out[no_head] = np.argmax(counts[no_head], axis=1)
        out.flags.writeable = False
        self._cache["disp"] = out
        return out

    def frame_at(self, tick: float) -> int:
        """Index of the frame nearest to ``tick`` (ties to the earlier frame)."""
        i = int(np.searchsorted(self.ticks, tick))
        if i >= self.n_frames:
            return self.n_frames - 1
        if i > 0 and tick - self.ticks[i - 1] <= self.ticks[i] - tick:
            return i - 1
        return i


def _events_path(path: Path) -> Path:
    try:
        from duavnet.trace import events_path
    except ImportError:  # pragma: no cover - trace.py always ships with duavnet
        return path.with_name(path.stem + ".events.parquet")
    return events_path(path)


def _kind_ok(typ: pa.DataType, kind: str) -> bool:
    if kind == "float":
        return pa.types.is_floating(typ) or pa.types.is_integer(typ)
    if kind == "integer":
        return pa.types.is_integer(typ)
    return pa.types.is_string(typ) or pa.types.is_large_string(typ) or (
        pa.types.is_dictionary(typ) and pa.types.is_string(typ.value_type)
    )


def _check_columns(schema: pa.Schema, wanted: dict[str, str], what: str, hint: str) -> None:
    missing = [c for c in wanted if c not in schema.names]
    if missing:
        raise TraceError(f"{what} lacks column(s) {', '.join(missing)}{hint}")
    for name, kind in wanted.items():
        typ = schema.field(name).type
        if not _kind_ok(typ, kind):
            raise TraceError(f"{what}: column {name!r} has type {typ}, expected {kind}")


def _codes(column: pa.ChunkedArray, names: tuple[str, ...], what: str) -> np.ndarray:
    """Map a string column to indices into ``names``; error on unknown values."""
    column = column.cast(pa.string())
    idx = pc.index_in(column, value_set=pa.array(list(names), pa.string()))
    if idx.null_count:
        bad = pc.filter(column, pc.is_null(idx))
        sample = sorted(set(bad.slice(0, 1000).to_pylist()), key=str)[:5]
        raise TraceError(f"{what}: unknown value(s) {sample}, expected one of {list(names)}")
    return idx.to_numpy(zero_copy_only=False).astype(np.uint8)


def _check_pair(path: Path, meta: dict[str, Any], ep: Path) -> None:
    """Refuse an events file ``ep`` that was not written with the trace ``path``.

    The ``duavnet`` metadata of both must agree on the run identity (seed,
    config hash and, for traces that have one, the per-write ``write_id``).
    An events file without ``duavnet`` metadata is accepted only beside a
    trace without ``write_id`` (one not written by :mod:`duavnet.trace` of
    this version, e.g. a hand-made trace).
    """
    what = f"events file {str(ep)!r}"
    fix = ("; it was written by another run (move or delete it, or re-run "
           f"duavnet run --trace {path.name})")
    try:
        raw = (pq.read_schema(ep).metadata or {}).get(b"duavnet")
    except (OSError, pa.ArrowException) as e:
        raise TraceError(f"{what} cannot be read ({e})") from None
    if raw is None:
        if "write_id" in meta:
            raise TraceError(f"{what} does not belong to the trace {str(path)!r}: it has no "
                             f"'duavnet' metadata{fix}")
        return
    ev_meta = _json_meta(raw, what)
    diff = identity_mismatch(meta, ev_meta)
    if diff:
        raise TraceError(f"{what} does not belong to the trace {str(path)!r} (trace vs events: "
                         f"{diff}){fix}")


def _json_meta(raw: bytes, what: str) -> dict[str, Any]:
    """The ``duavnet`` Parquet metadata ``raw`` of file ``what`` as a dict, or a TraceError."""
    try:
        meta = json.loads(raw)
        if not isinstance(meta, dict):
            raise ValueError("not a JSON object")
    except ValueError as e:
        raise TraceError(f"{what}: 'duavnet' metadata is not valid JSON ({e})") from None
    return meta


def load_trace(trace_path: str | Path, *, events: bool = True) -> TraceData:
    """Read and check a duavnet trace.

    If ``OUT.events.parquet`` exists it must belong to the trace (the same
    seed, config hash and write id in its metadata), even when ``events`` is
    False: a trace beside another run's events is refused, not shown with them.

    Args:
        trace_path: The trace ``OUT.parquet``.
        events: Also read ``OUT.events.parquet`` if it exists.

    Returns:
        The trace as dense per-frame arrays.

    Raises:
        TraceError: The file is missing, not Parquet, not a duavnet trace
            (no or bad ``duavnet`` metadata, missing columns, unknown roles,
            ids outside ``0..N``) or has no rows, or its events file belongs
            to another run.
    """
    path = Path(trace_path)
    name = f"trace {str(path)!r}"
    schema, meta = _trace_schema(path, name)
    n, zone = _swarm_shape(meta, name)
    table = _trace_rows(path, name)
    k = _intruder_count(meta, name)
    t, ids = _row_times_and_ids(table, n, k, name)
    role = _codes(table.column("role"), ROLE_NAMES, f"{name}: column 'role'")
    if (role == 0).any():
        raise TraceError(f"{name}: column 'role' holds empty strings")
    phase_names, phase_codes = _phase_codes(table, name)
    ticks, frame = np.unique(t, return_inverse=True)
    grid = _Grid(frame, ids, ticks.shape[0], n + k)
    intruder = _intruder_column(path, schema, name, grid, k) if k > 1 else None
    ev = _events_of(path, meta, events)
    return TraceData(
        path=path, meta=meta, n_duavs=n, zone=zone, ticks=ticks,
        pos=grid.positions(table), role=grid.fill(role, 0, np.uint8),
        cluster=grid.fill(table.column("cluster").to_numpy(), -1, np.int32),
        parent=grid.fill(table.column("parent").to_numpy(), -1, np.int32),
        phase=grid.fill(phase_codes, 0, np.uint8), phase_names=phase_names, events=ev,
        n_intruders=k, intruder=intruder,
    )


def read_trace(trace_path: str | Path) -> tuple[Any, dict[str, Any]]:
    """Read a trace's rows as a pandas DataFrame, one row per UAV and frame, and its metadata.

    The file is recognised and checked as :func:`load_trace` does it (a duavnet
    trace, version 1, with the required columns), without the events file.

    Args:
        trace_path: The trace ``OUT.parquet``.

    Returns:
        ``(rows, meta)``: every column of the file, and its ``duavnet`` metadata.

    Raises:
        TraceError: The file is missing, not Parquet, not a duavnet trace or
            lacks a required column.
    """
    path = Path(trace_path)
    name = f"trace {str(path)!r}"
    _, meta = _trace_schema(path, name)
    try:
        table = pq.read_table(path)
    except (OSError, pa.ArrowException) as e:
        raise TraceError(f"{name} cannot be read ({e})") from None
    return table.to_pandas(), meta


def _trace_schema(path: Path, name: str) -> tuple[pa.Schema, dict[str, Any]]:
    """The schema and ``duavnet`` metadata of a trace file, checked (version 1, columns)."""
    if not path.exists():
        raise TraceError(f"{name} does not exist")
    if not path.is_file():
        raise TraceError(f"{name} is not a file")
    try:
        schema = pq.read_schema(path)
    except (OSError, pa.ArrowException) as e:
        raise TraceError(f"{name} is not a Parquet file ({e})") from None
    hint = ""
    if path.name.endswith(".events.parquet"):
        hint = f"; this is an events file, pass the trace beside it ({path.name[:-15]}.parquet)"
    raw = (schema.metadata or {}).get(b"duavnet")
    if raw is None:
        raise TraceError(
            f"{name} is a Parquet file but not a duavnet trace (no 'duavnet' metadata){hint}"
        )
    meta = _json_meta(raw, name)
    if meta.get("version") != 1:
        raise TraceError(f"{name}: trace version {meta.get('version')!r} is not supported, "
                         "expected version 1 (written by another duavnet version?)")
    _check_columns(schema, REQUIRED_COLUMNS, name, hint)
    return schema, meta


def _swarm_shape(meta: dict[str, Any], name: str) -> tuple[int, np.ndarray]:
    """``(n_duavs, zone)`` of the metadata: N >= 1 and three positive lengths (u)."""
    try:
        n = int(meta["n_duavs"])
        zone = np.asarray(meta["zone"], dtype=np.float64)
        if n < 1 or zone.shape != (3,) or not np.all(zone > 0):
            raise ValueError("need n_duavs >= 1 and zone = three positive lengths")
    except (KeyError, TypeError, ValueError) as e:
        raise TraceError(f"{name}: bad 'n_duavs'/'zone' in metadata ({e})") from None
    return n, zone


def _trace_rows(path: Path, name: str) -> pa.Table:
    """The required columns of every row (at least one row)."""
    try:
        table = pq.read_table(path, columns=list(REQUIRED_COLUMNS))
    except (OSError, pa.ArrowException) as e:
        raise TraceError(f"{name} cannot be read ({e})") from None
    if table.num_rows == 0:
        raise TraceError(f"{name} has no rows (no frame was sampled)")
    return table


def _row_times_and_ids(table: pa.Table, n: int, k: int, name: str
                       ) -> tuple[np.ndarray, np.ndarray]:
    """Every row's time (finite) and UAV id (in ``0..N+K-1``)."""
    t = table.column("t").to_numpy().astype(np.float64)
    ids = table.column("id").to_numpy().astype(np.int64)
    if ids.min() < 0 or ids.max() > n + k - 1:
        also = f", muav.count = {k}" if k > 1 else ""
        raise TraceError(
            f"{name}: ids must lie in 0..{n + k - 1} (n_duavs = {n}{also}), "
            f"found {ids.min()}..{ids.max()}"
        )
    if not np.all(np.isfinite(t)):
        raise TraceError(f"{name}: column 't' holds non-finite times")
    return t, ids


def _phase_codes(table: pa.Table, name: str) -> tuple[tuple[str, ...], np.ndarray]:
    """The phase names (the known ones, then the others sorted) and every row's phase code."""
    phase_col = table.column("phase").cast(pa.string())
    extra = sorted(set(pc.unique(phase_col).to_pylist()) - set(PHASE_NAMES) - {None})
    phase_names = PHASE_NAMES + tuple(extra)
    if len(phase_names) > 250:
        raise TraceError(f"{name}: column 'phase' holds {len(phase_names)} distinct values")
    return phase_names, _codes(pc.fill_null(phase_col, ""), phase_names,
                               f"{name}: column 'phase'")


@dataclass(frozen=True)
class _Grid:
    """Where each trace row goes in the dense ``(frame, UAV)`` arrays.

    Attributes:
        frame: Frame index of every row.
        ids: UAV id (column) of every row.
        n_frames: F.
        m: Columns, N + K.
    """

    frame: np.ndarray
    ids: np.ndarray
    n_frames: int
    m: int

    def fill(self, values: Any, empty: int, dtype: Any) -> np.ndarray:
        """A ``(F, N+K)`` array of ``dtype``: ``values`` at the rows' cells, ``empty`` elsewhere."""
        out = np.full((self.n_frames, self.m), empty, dtype=dtype)
        out[self.frame, self.ids] = values
        return out

    def positions(self, table: pa.Table) -> np.ndarray:
        """The ``(F, N+K, 3)`` positions of the rows' ``x, y, z``, NaN where absent (u)."""
        pos = np.full((self.n_frames, self.m, 3), np.nan, dtype=np.float32)
        for a, col in enumerate("xyz"):
            pos[self.frame, self.ids, a] = table.column(col).to_numpy().astype(np.float32)
        return pos


def _intruder_column(path: Path, schema: pa.Schema, name: str, grid: _Grid, k: int
                     ) -> np.ndarray | None:
    """The ``intruder`` column as a ``(F, N+K)`` array clipped to ``-1..K-1``, if present."""
    if "intruder" not in schema.names:
        return None
    try:
        col = pq.read_table(path, columns=["intruder"]).column("intruder")
    except (OSError, pa.ArrowException) as e:
        raise TraceError(f"{name} cannot be read ({e})") from None
    if not _kind_ok(col.type, "integer"):
        raise TraceError(f"{name}: column 'intruder' is {col.type}, expected integers")
    return grid.fill(np.clip(col.to_numpy(), -1, k - 1), -1, np.int16)


def _events_of(path: Path, meta: dict[str, Any], events: bool) -> pa.Table | None:
    """The events file beside the trace, checked to be its own, sorted by time (if wanted)."""
    ep = _events_path(path)
    if not ep.exists() or ep == path:
        return None
    _check_pair(path, meta, ep)
    if not events:
        return None
    try:
        ev_schema = pq.read_schema(ep)
        _check_columns(ev_schema, EVENT_COLUMNS, f"events file {str(ep)!r}", "")
        ev = pq.read_table(ep, columns=list(EVENT_COLUMNS))
    except (OSError, pa.ArrowException) as e:
        raise TraceError(f"events file {str(ep)!r} cannot be read ({e})") from None
    return ev.sort_by("t")


def _intruder_count(meta: dict[str, Any], name: str) -> int:
    """``muav.count`` of the traced run (1 when the metadata's configuration omits it)."""
    cfg = meta.get("config")
    mu = cfg.get("muav") if isinstance(cfg, dict) else None
    k = mu.get("count", 1) if isinstance(mu, dict) else 1
    if isinstance(k, bool) or not isinstance(k, int) or k < 1:
        raise TraceError(f"{name}: bad muav.count {k!r} in metadata, expected an integer >= 1")
    return k
