"""Self-contained 3-D HTML replay of a run trace, and the trace reader it shares.

:func:`load_trace` turns a trace (``OUT.parquet`` plus the optional
``OUT.events.parquet`` beside it, written by :mod:`duavnet.trace`) into dense
per-frame arrays (:class:`TraceData`). :func:`write_replay` packs those arrays
into one HTML file that draws the swarm on a ``<canvas>`` with its own
perspective projection: no network access, no external script, nothing to
install. :mod:`duavnet.snapshot` draws static pictures from the same arrays.

Encoding of the embedded frames (all little-endian, base64):

- positions: ``uint16`` per UAV and axis, quantised linearly over the bounding
  box of all positions and the flight zone (resolution well below 0.1 u for a
  500 u zone); 65535 marks a UAV absent from a frame;
- role, phase: ``uint8`` codes; cluster and parent: ``int16`` (-1 for none);
- per frame: tick (``float64``), the display phase, the head and size of the
  largest cluster.

A long trace is decimated to at most ``max_frames`` evenly spaced frames (the
last frame is always kept), so a 20 000-tick, 20-dUAV run stays near 1 MB.
"""

from __future__ import annotations

import base64
import functools
import json
import math
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from duavnet.errors import TraceError
from duavnet.trace import check_picture_out, identity_mismatch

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

_ABSENT_Q = 65535  # quantised-position sentinel: UAV not in this frame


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
    try:
        n = int(meta["n_duavs"])
        zone = np.asarray(meta["zone"], dtype=np.float64)
        if n < 1 or zone.shape != (3,) or not np.all(zone > 0):
            raise ValueError("need n_duavs >= 1 and zone = three positive lengths")
    except (KeyError, TypeError, ValueError) as e:
        raise TraceError(f"{name}: bad 'n_duavs'/'zone' in metadata ({e})") from None
    try:
        table = pq.read_table(path, columns=list(REQUIRED_COLUMNS))
    except (OSError, pa.ArrowException) as e:
        raise TraceError(f"{name} cannot be read ({e})") from None
    if table.num_rows == 0:
        raise TraceError(f"{name} has no rows (no frame was sampled)")

    t = table.column("t").to_numpy().astype(np.float64)
    ids = table.column("id").to_numpy().astype(np.int64)
    k = _intruder_count(meta, name)
    if ids.min() < 0 or ids.max() > n + k - 1:
        also = f", muav.count = {k}" if k > 1 else ""
        raise TraceError(
            f"{name}: ids must lie in 0..{n + k - 1} (n_duavs = {n}{also}), "
            f"found {ids.min()}..{ids.max()}"
        )
    if not np.all(np.isfinite(t)):
        raise TraceError(f"{name}: column 't' holds non-finite times")
    role = _codes(table.column("role"), ROLE_NAMES, f"{name}: column 'role'")
    if (role == 0).any():
        raise TraceError(f"{name}: column 'role' holds empty strings")
    phase_col = table.column("phase").cast(pa.string())
    extra = sorted(set(pc.unique(phase_col).to_pylist()) - set(PHASE_NAMES) - {None})
    phase_names = PHASE_NAMES + tuple(extra)
    if len(phase_names) > 250:
        raise TraceError(f"{name}: column 'phase' holds {len(phase_names)} distinct values")
    phase_codes = _codes(pc.fill_null(phase_col, ""), phase_names, f"{name}: column 'phase'")

    ticks, frame = np.unique(t, return_inverse=True)
    f, m = ticks.shape[0], n + k
    pos = np.full((f, m, 3), np.nan, dtype=np.float32)
    for a, col in enumerate("xyz"):
        pos[frame, ids, a] = table.column(col).to_numpy().astype(np.float32)
    roles = np.zeros((f, m), dtype=np.uint8)
    roles[frame, ids] = role
    cluster = np.full((f, m), -1, dtype=np.int32)
    cluster[frame, ids] = table.column("cluster").to_numpy()
    parent = np.full((f, m), -1, dtype=np.int32)
    parent[frame, ids] = table.column("parent").to_numpy()
    phase = np.zeros((f, m), dtype=np.uint8)
    phase[frame, ids] = phase_codes
    intruder = None
    if k > 1 and "intruder" in schema.names:
        try:
            col = pq.read_table(path, columns=["intruder"]).column("intruder")
        except (OSError, pa.ArrowException) as e:
            raise TraceError(f"{name} cannot be read ({e})") from None
        if not _kind_ok(col.type, "integer"):
            raise TraceError(f"{name}: column 'intruder' is {col.type}, expected integers")
        intruder = np.full((f, m), -1, dtype=np.int16)
        intruder[frame, ids] = np.clip(col.to_numpy(), -1, k - 1)

    ev = None
    ep = _events_path(path)
    if ep.exists() and ep != path:
        _check_pair(path, meta, ep)
    if events and ep.exists() and ep != path:
        try:
            ev_schema = pq.read_schema(ep)
            _check_columns(ev_schema, EVENT_COLUMNS, f"events file {str(ep)!r}", "")
            ev = pq.read_table(ep, columns=list(EVENT_COLUMNS))
        except (OSError, pa.ArrowException) as e:
            raise TraceError(f"events file {str(ep)!r} cannot be read ({e})") from None
        ev = ev.sort_by("t")
    return TraceData(
        path=path, meta=meta, n_duavs=n, zone=zone, ticks=ticks, pos=pos, role=roles,
        cluster=cluster, parent=parent, phase=phase, phase_names=phase_names, events=ev,
        n_intruders=k, intruder=intruder,
    )


def _intruder_count(meta: dict[str, Any], name: str) -> int:
    """``muav.count`` of the traced run (1 when the metadata's configuration omits it)."""
    cfg = meta.get("config")
    mu = cfg.get("muav") if isinstance(cfg, dict) else None
    k = mu.get("count", 1) if isinstance(mu, dict) else 1
    if isinstance(k, bool) or not isinstance(k, int) or k < 1:
        raise TraceError(f"{name}: bad muav.count {k!r} in metadata, expected an integer >= 1")
    return k


def _b64(a: np.ndarray, dtype: str) -> str:
    return base64.b64encode(np.ascontiguousarray(a, dtype=dtype).tobytes()).decode("ascii")


def _select_events(ev: pa.Table | None, cap: int) -> dict[str, Any]:
    """Pick at most ``cap`` events, whole kinds at a time, rarest kinds first.

    Faults and rare protocol events survive; a flood of one kind (e.g. a message
    log) is dropped and only counted.
    """
    out: dict[str, Any] = {"kinds": [], "t": [], "k": [], "n": [], "d": [], "omitted": {}}
    if ev is None or ev.num_rows == 0:
        return out
    kinds = ev.column("kind").cast(pa.string()).to_pylist()
    counts: dict[str, int] = {}
    for k in kinds:
        counts[k] = counts.get(k, 0) + 1
    keep: list[str] = []
    total = 0
    for k, c in sorted(counts.items(), key=lambda kc: (kc[1], kc[0])):
        if total + c <= cap:
            keep.append(k)
            total += c
        else:
            out["omitted"][k] = c
    code = {k: i for i, k in enumerate(keep)}
    ts = ev.column("t").to_pylist()
    nodes = ev.column("node").to_pylist()
    details = ev.column("detail").cast(pa.string()).to_pylist()
    out["kinds"] = keep
    for t, k, nd, d in zip(ts, kinds, nodes, details, strict=True):
        if k in code:
            out["t"].append(round(float(t), 3))
            out["k"].append(code[k])
            out["n"].append(-1 if nd is None else int(nd))
            d = d or ""
            out["d"].append(d if len(d) <= 80 else d[:77] + "...")
    return out


def replay_payload(data: TraceData, *, max_frames: int = 4000, max_events: int = 3000) -> dict:
    """Build the JSON-able frame payload that the replay page decodes.

    Args:
        data: The loaded trace.
        max_frames: Keep at most this many frames (evenly spaced, last kept).
        max_events: Keep at most this many events (see :func:`_select_events`).

    Returns:
        A dict of metadata, base64 arrays and event lists.
    """
    if max_frames < 2:
        raise ValueError("max_frames must be >= 2")
    f = data.n_frames
    stride = max(1, math.ceil(f / max_frames))
    sel = np.arange(0, f, stride)
    if sel[-1] != f - 1:
        sel = np.append(sel, f - 1)
        if sel.shape[0] > max_frames:
            sel = np.delete(sel, -2)
    pos = data.pos[sel]
    finite = np.isfinite(pos).all(axis=2)
    lo = np.minimum(np.nanmin(pos, axis=(0, 1)) if finite.any() else 0.0, 0.0)
    hi = np.maximum(np.nanmax(pos, axis=(0, 1)) if finite.any() else data.zone, data.zone)
    lo, hi = np.asarray(lo, np.float64), np.asarray(hi, np.float64)
    span = np.maximum(hi - lo, 1e-6)
    scale = span / (_ABSENT_Q - 1)
    q = np.rint((np.nan_to_num(pos.astype(np.float64)) - lo) / scale)
    q = np.clip(q, 0, _ABSENT_Q - 1).astype(np.uint16)
    q[~finite] = _ABSENT_Q
    head, size = data.largest_cluster()
    disp = data.display_phase()
    eff = data.effective_cluster()
    n_clusters = ((data.cluster_sizes() >= 2).sum(axis=1)).astype(np.uint16)
    cfg = data.meta.get("config") if isinstance(data.meta.get("config"), dict) else {}
    swarm = cfg.get("swarm", {}) if isinstance(cfg.get("swarm", {}), dict) else {}
    muav = cfg.get("muav", {}) if isinstance(cfg.get("muav", {}), dict) else {}
    record = data.meta.get("record") if isinstance(data.meta.get("record"), dict) else {}
    return {
        "version": 1,
        "n": data.n_duavs,
        "frames": int(sel.shape[0]),
        "sourceFrames": f,
        "zone": [float(v) for v in data.zone],
        "lo": [float(v) for v in lo],
        "scale": [float(v) for v in scale],
        "seed": data.seed,
        "configHash": data.config_hash,
        "trace": data.path.name,
        "bodyRadius": float(swarm.get("body_radius", 10.0) or 10.0),
        "epsM": float(muav.get("eps_m", 0.0) or 0.0),
        "record": {
            k: record[k] for k in ("success", "mission_time", "end_time", "collisions")
            if k in record
        },
        "roleNames": list(ROLE_NAMES),
        "phaseNames": list(data.phase_names),
        "ticks": _b64(data.ticks[sel], "<f8"),
        "pos": _b64(q, "<u2"),
        "role": _b64(data.role[sel], "u1"),
        "cluster": _b64(np.clip(eff[sel], -1, 32767), "<i2"),
        "parent": _b64(np.clip(data.parent[sel], -1, 32767), "<i2"),
        "phase": _b64(data.phase[sel], "u1"),
        "dispPhase": _b64(disp[sel], "u1"),
        "head": _b64(head[sel], "<i2"),
        "headSize": _b64(size[sel], "<u2"),
        "nClusters": _b64(n_clusters[sel], "<u2"),
        "events": _select_events(data.events, max_events),
        **_intruder_payload(data, sel),
    }


def _intruder_payload(data: TraceData, sel: np.ndarray) -> dict[str, Any]:
    """Payload keys of several intruders (none with one): their count and assignments."""
    if data.n_intruders == 1:
        return {}
    out: dict[str, Any] = {"m": data.n_duavs + data.n_intruders}
    if data.intruder is not None:
        out["intruder"] = _b64(data.intruder[sel], "<i2")
    return out


def decode_payload_array(payload: dict, key: str) -> np.ndarray:
    """Decode one base64 array of a payload (the inverse used by tests and tools).

    Args:
        payload: A dict from :func:`replay_payload`.
        key: ``ticks``, ``pos``, ``role``, ``cluster``, ``parent``, ``phase``,
            ``dispPhase``, ``head``, ``headSize`` or ``nClusters``.

    Returns:
        The flat array with its stored dtype.
    """
    dtypes = {
        "ticks": "<f8", "pos": "<u2", "role": "u1", "cluster": "<i2", "parent": "<i2",
        "phase": "u1", "dispPhase": "u1", "head": "<i2", "headSize": "<u2", "nClusters": "<u2",
    }
    return np.frombuffer(base64.b64decode(payload[key]), dtype=dtypes[key])


def extract_payload(html: str) -> dict:
    """Return the payload embedded in a replay page written by :func:`write_replay`."""
    start = html.index(_DATA_OPEN) + len(_DATA_OPEN)
    end = html.index("</script>", start)
    return json.loads(html[start:end])


def write_replay(
    trace_path: str | Path, out_path: str | Path, *, max_frames: int = 4000
) -> Path:
    """Write a self-contained HTML replay of a trace.

    Args:
        trace_path: The trace ``OUT.parquet`` (its events file is used if present).
        out_path: The HTML file to write (parent directories are created).
        max_frames: Decimate to at most this many frames.

    Returns:
        ``out_path`` as a Path.

    Raises:
        TraceError: The trace is missing or invalid, or the output cannot be written.
    """
    check_picture_out(out_path, trace_path, "an .html file path", marker=_DATA_OPEN.encode())
    data = load_trace(trace_path)
    payload = replay_payload(data, max_frames=max_frames)
    # no "<" at all inside the <script> element ("</script>", "<!--" would end or change it)
    blob = json.dumps(payload, separators=(",", ":")).replace("<", "\\u003c")
    title = f"duavnet replay - {data.path.name}"
    html = (
        _page_template()
        .replace("__TITLE__", _html_escape(title))
        .replace("__DATA__", blob)
        .replace("__JS__", _asset("replay.js"))
    )
    out = Path(out_path)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(html, encoding="utf-8")
    except OSError as e:
        raise TraceError(f"cannot write replay {str(out)!r}: {e.strerror or e}") from None
    return out


def _html_escape(s: str) -> str:
    return s.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")


#: Opening tag of the page's payload element (in replay_assets/replay.html).
_DATA_OPEN = '<script id="duavnet-data" type="application/json">'

#: Package-data folder with the page's HTML skeleton, stylesheet and script.
ASSETS = "replay_assets"
#: The files of :data:`ASSETS` that a replay page is built from.
ASSET_FILES: tuple[str, ...] = ("replay.html", "replay.css", "replay.js")


@functools.cache
def _asset(name: str) -> str:
    """The text of package-data file ``replay_assets/<name>`` (read once per process)."""
    return (resources.files("duavnet") / ASSETS / name).read_text(encoding="utf-8")


def _page_template() -> str:
    """The HTML skeleton with its stylesheet; ``__TITLE__``, ``__DATA__``, ``__JS__`` still open."""
    return _asset("replay.html").replace("__CSS__", _asset("replay.css"))
