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
import json
import math
from dataclasses import dataclass, field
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

    The column index of a UAV is its id: dUAVs ``0..N-1``, the mUAV ``N``.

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
        ids = np.arange(self.n_duavs + 1)[None, :]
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
    if ids.min() < 0 or ids.max() > n:
        raise TraceError(
            f"{name}: ids must lie in 0..{n} (n_duavs = {n}), found {ids.min()}..{ids.max()}"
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
    f, m = ticks.shape[0], n + 1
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
    )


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
    }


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
        _TEMPLATE.replace("__TITLE__", _html_escape(title))
        .replace("__DATA__", blob)
        .replace("__JS__", _JS)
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


_DATA_OPEN = '<script id="duavnet-data" type="application/json">'

_TEMPLATE = (
    """<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<link rel="icon" href="data:,">
<title>__TITLE__</title>
<style>
html, body { margin: 0; height: 100%; background: #f4f5f7; color: #222;
  font: 13px/1.35 system-ui, -apple-system, "Segoe UI", sans-serif; overflow: hidden; }
#view { position: absolute; left: 0; top: 0; right: 0; bottom: 52px; cursor: grab; }
#view.drag { cursor: grabbing; }
canvas { display: block; width: 100%; height: 100%; }
#hud { position: absolute; left: 10px; top: 8px; pointer-events: none;
  background: rgba(255,255,255,0.82); border-radius: 6px; padding: 6px 10px; }
#hud b { font-size: 15px; }
#legend { position: absolute; right: 10px; top: 8px; background: rgba(255,255,255,0.82);
  border-radius: 6px; padding: 6px 10px; }
#legend span.sw { display: inline-block; width: 11px; height: 11px; border-radius: 50%;
  margin-right: 6px; vertical-align: -1px; box-sizing: border-box; }
#legend label { display: block; margin-top: 4px; }
#events { position: absolute; left: 10px; bottom: 60px; pointer-events: none;
  font: 11px/1.3 ui-monospace, monospace; color: #444; white-space: pre; }
#bar { position: absolute; left: 0; right: 0; bottom: 0; height: 52px; background: #fff;
  border-top: 1px solid #ddd; display: flex; align-items: center; gap: 10px; padding: 0 12px; }
#bar button { width: 78px; height: 30px; font-size: 13px; cursor: pointer; }
#track { flex: 1; display: flex; flex-direction: column; gap: 2px; }
#slider { width: 100%; margin: 0; }
#strip { width: 100%; height: 5px; border-radius: 2px; }
#tick { min-width: 120px; font-variant-numeric: tabular-nums; text-align: right; }
</style>
</head>
<body>
<div id="view"><canvas id="c"></canvas></div>
<div id="hud"></div>
<div id="legend">
<div><span class="sw" style="background:#111"></span>cluster head (CH)</div>
<div><span class="sw" style="background:#2f6fd6"></span>member (dUAV)</div>
<div><span class="sw" style="background:#fff;border:2px solid #e08a00"></span>parent-less UAV</div>
<div><span class="sw" style="background:#b4b4b4"></span>dead</div>
<div><span class="sw" style="background:#e02020"></span>mUAV</div>
<label><input type="checkbox" id="byCluster"> colour members by cluster</label>
<label><input type="checkbox" id="follow"> follow the mUAV</label>
<label><input type="checkbox" id="shadows" checked> floor shadows</label>
<div style="margin-top:4px;color:#777">drag: orbit &middot; wheel: zoom &middot;
 space: play</div>
</div>
<div id="events"></div>
<div id="bar">
<button id="play" type="button">&#9654; play</button>
<select id="speed" title="playback speed (ticks per second)"></select>
<div id="track"><input id="slider" type="range" min="0" max="0" value="0" step="1">
<canvas id="strip" title="phase: grey cluster, blue chase, green escort"></canvas></div>
<span id="tick">tick 0</span>
</div>
"""
    + _DATA_OPEN
    + """__DATA__</script>
<script>
__JS__
</script>
</body>
</html>
"""
)

_JS = r"""
"use strict";
(function () {
  const D = JSON.parse(document.getElementById("duavnet-data").textContent);
  const ESC = { "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;", "'": "&#39;" };
  function esc(v) { return String(v).replace(/[&<>"']/g, (c) => ESC[c]); }
  function dec(b64, Type) {
    const s = atob(b64), u = new Uint8Array(s.length);
    for (let i = 0; i < s.length; i++) u[i] = s.charCodeAt(i);
    return new Type(u.buffer);
  }
  const M = D.n + 1, F = D.frames;
  const ticks = dec(D.ticks, Float64Array), pos = dec(D.pos, Uint16Array);
  const role = dec(D.role, Uint8Array), cluster = dec(D.cluster, Int16Array);
  const parent = dec(D.parent, Int16Array), dispPhase = dec(D.dispPhase, Uint8Array);
  const head = dec(D.head, Int16Array), headSize = dec(D.headSize, Uint16Array);
  const nClusters = dec(D.nClusters, Uint16Array);
  const ROLE = { UAV: 1, DUAV: 2, CH: 3, DEAD: 4, MUAV: 5 };
  const BG = [244, 245, 247], TRAIL = 500;
  const PALETTE = ["#1f77b4", "#2ca02c", "#9467bd", "#8c564b", "#e377c2", "#17becf",
    "#bcbd22", "#ff7f0e", "#7f7f7f", "#393b79", "#637939", "#8c6d31"];
  const canvas = document.getElementById("c"), ctx = canvas.getContext("2d");
  const view = document.getElementById("view"), hud = document.getElementById("hud");
  const slider = document.getElementById("slider"), tickEl = document.getElementById("tick");
  const playBtn = document.getElementById("play"), speedSel = document.getElementById("speed");
  const evEl = document.getElementById("events");
  const byCluster = document.getElementById("byCluster");
  const follow = document.getElementById("follow"), shadows = document.getElementById("shadows");
  const Z = D.zone, centre = [Z[0] / 2, Z[1] / 2, Z[2] / 2];
  const big = Math.max(Z[0], Z[1], Z[2]);
  const cam = { yaw: -0.95, pitch: 0.38, dist: 2.3 * big, fov: 45 * Math.PI / 180,
    target: centre.slice() };
  function fitDist() {  // whole zone box (its bounding sphere) in view
    const r = 0.5 * Math.hypot(Z[0], Z[1], Z[2]);
    const half = Math.min(cam.fov / 2, Math.atan(Math.tan(cam.fov / 2) * W / H));
    return 1.02 * r / Math.sin(half);
  }
  let frame = 0, playing = false, simTick = ticks[0], lastT = null, dirty = true;
  let W = 1, H = 1, dpr = 1;

  function P(f, i) {  // position of UAV i in frame f, or null if absent
    const o = (f * M + i) * 3;
    if (pos[o] === 65535) return null;
    return [D.lo[0] + pos[o] * D.scale[0], D.lo[1] + pos[o + 1] * D.scale[1],
      D.lo[2] + pos[o + 2] * D.scale[2]];
  }
  function sub(a, b) { return [a[0] - b[0], a[1] - b[1], a[2] - b[2]]; }
  function dot(a, b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
  function cross(a, b) {
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
  }
  function norm(a) { const l = Math.hypot(a[0], a[1], a[2]) || 1; return [a[0] / l, a[1] / l,
    a[2] / l]; }
  let eye, right, up, fwd, focal;
  function setupCamera() {
    const cp = Math.cos(cam.pitch);
    const dir = [cp * Math.cos(cam.yaw), cp * Math.sin(cam.yaw), Math.sin(cam.pitch)];
    eye = [cam.target[0] + cam.dist * dir[0], cam.target[1] + cam.dist * dir[1],
      cam.target[2] + cam.dist * dir[2]];
    fwd = norm(sub(cam.target, eye));
    right = norm(cross(fwd, [0, 0, 1]));
    up = cross(right, fwd);
    focal = (H / 2) / Math.tan(cam.fov / 2);
  }
  function project(p) {  // -> [sx, sy, depth] or null behind the camera
    const d = sub(p, eye), z = dot(d, fwd);
    if (z < 1) return null;
    return [W / 2 + focal * dot(d, right) / z, H / 2 - focal * dot(d, up) / z, z];
  }
  function line(a, b, color, width, dash) {
    const pa = project(a), pb = project(b);
    if (!pa || !pb) return;
    ctx.strokeStyle = color; ctx.lineWidth = width;
    ctx.setLineDash(dash || []);
    ctx.beginPath(); ctx.moveTo(pa[0], pa[1]); ctx.lineTo(pb[0], pb[1]); ctx.stroke();
    ctx.setLineDash([]);
  }
  function drawZone() {
    const [a, b, c] = Z;
    const g = 5;
    for (let i = 1; i < g; i++) {
      line([a * i / g, 0, 0], [a * i / g, b, 0], "#e2e4e8", 1);
      line([0, b * i / g, 0], [a, b * i / g, 0], "#e2e4e8", 1);
    }
    const v = [[0, 0, 0], [a, 0, 0], [a, b, 0], [0, b, 0], [0, 0, c], [a, 0, c], [a, b, c],
      [0, b, c]];
    const e = [[0, 1], [1, 2], [2, 3], [3, 0], [4, 5], [5, 6], [6, 7], [7, 4], [0, 4], [1, 5],
      [2, 6], [3, 7]];
    for (const [i, j] of e) line(v[i], v[j], "#8a8f99", 1.2);
    ctx.fillStyle = "#8a8f99"; ctx.font = "12px system-ui, sans-serif";
    const lab = [["x (u)", [a * 1.1, 0, 0]], ["y (u)", [0, b * 1.1, 0]],
      ["z (u)", [0, 0, c * 1.06]]];
    for (const [t, p] of lab) { const q = project(p); if (q) ctx.fillText(t, q[0], q[1]); }
    drawScale(a, b, c, g);
  }
  let scaleLabels = [];
  function drawScale(a, b, c, g) {  // tick marks and values (u) along the three edges at 0
    const out = [], off = 0.03 * Math.max(a, b, c);
    ctx.fillStyle = "#4a4f59"; ctx.font = "11px system-ui, sans-serif";
    ctx.textAlign = "center"; ctx.textBaseline = "middle";
    for (let i = 0; i <= g; i++) {
      const x = a * i / g, y = b * i / g, z = c * i / g;
      for (const [k, at, out1] of [[0, [x, 0, 0], [x, -off, 0]], [1, [0, y, 0], [-off, y, 0]],
        [2, [0, 0, z], [-off, -off, z]]]) {
        if (i === 0 && k !== 0) continue;  // the origin is labelled once
        line(at, out1, "#8a8f99", 1);
        const q = project([2 * out1[0] - at[0], 2 * out1[1] - at[1], out1[2]]);
        if (!q) continue;
        const text = String(Math.round([a, b, c][k] * i / g * 10) / 10);
        ctx.fillText(text, q[0], q[1]);
        out.push({ axis: "xyz"[k], text: text, x: q[0], y: q[1] });
      }
    }
    ctx.textAlign = "start"; ctx.textBaseline = "alphabetic";
    scaleLabels = out;
  }
  function plain(v) {  // an event detail value in words: no JSON quotes or braces
    if (v === null || v === undefined) return "-";
    if (typeof v === "number") return String(Math.round(v * 100) / 100);
    if (Array.isArray(v)) return v.length ? "[" + v.map(plain).join(", ") + "]" : "none";
    if (typeof v === "object") return Object.keys(v).length ? "(" + Object.keys(v).map((k) =>
      k + " " + plain(v[k])).join(", ") + ")" : "none";
    return String(v);
  }
  function detailText(s) {  // '{"phase": "chase", "from": "x"}' -> 'phase chase, from x'
    if (!s || s === "{}" || s === "null") return "";
    let o;
    try { o = JSON.parse(s); } catch (err) { return String(s); }
    if (o === null || typeof o !== "object" || Array.isArray(o)) return plain(o);
    return Object.keys(o).filter((k) => k !== "node").map((k) => k + " " + plain(o[k]))
      .join(", ");
  }
  function colourOf(f, i, r) {
    if (r === ROLE.MUAV) return "#e02020";
    if (r === ROLE.DEAD) return "#b4b4b4";
    if (r === ROLE.CH) return "#111111";
    if (r === ROLE.UAV) return "#ffffff";
    if (byCluster.checked) {
      const c = cluster[f * M + i];
      return c >= 0 ? PALETTE[c % PALETTE.length] : "#2f6fd6";
    }
    return "#2f6fd6";
  }
  function draw() {
    dirty = false;
    const f = frame;
    if (follow.checked) { const m = P(f, D.n); if (m) cam.target = m; }
    else cam.target = centre.slice();
    setupCamera();
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    ctx.fillStyle = "rgb(" + BG.join(",") + ")";
    ctx.fillRect(0, 0, W, H);
    drawZone();
    const pts = [];
    for (let i = 0; i < M; i++) {
      const r = role[f * M + i];
      if (!r) continue;
      const p = P(f, i);
      if (p) pts.push([i, r, p]);
    }
    if (shadows.checked) {
      ctx.fillStyle = "rgba(0,0,0,0.10)";
      for (const [, , p] of pts) {
        const q = project([p[0], p[1], 0]);
        if (q) { ctx.beginPath(); ctx.arc(q[0], q[1], Math.max(1.5, focal * 6 / q[2]), 0,
          2 * Math.PI); ctx.fill(); }
      }
    }
    // mUAV trail over the last TRAIL ticks, thinned to at most 300 points
    const g0 = frameOf(ticks[f] - TRAIL), step = Math.max(1, Math.floor((f - g0) / 300));
    let prev = null;
    for (let g = g0; g <= f; g += step) {
      const p = P(g, D.n);
      if (p && prev) line(prev, p, "rgba(224,32,32,0.35)", 1.2);
      if (p) prev = p;
    }
    const cur = P(f, D.n);
    if (prev && cur) line(prev, cur, "rgba(224,32,32,0.35)", 1.2);
    // branch links child -> parent
    for (const [i, r, p] of pts) {
      if (r === ROLE.DEAD || r === ROLE.MUAV) continue;
      const pa = parent[f * M + i];
      if (pa < 0 || pa >= M) continue;
      const q = P(f, pa);
      if (!q || !role[f * M + pa]) continue;
      const col = byCluster.checked && cluster[f * M + i] >= 0 ?
        PALETTE[cluster[f * M + i] % PALETTE.length] : "#4a5568";
      line(p, q, col, 1.6);
    }
    // nodes, far to near
    const proj = [];
    for (const [i, r, p] of pts) { const q = project(p); if (q) proj.push([q, i, r]); }
    proj.sort((a, b) => b[0][2] - a[0][2]);
    for (const [q, i, r] of proj) {
      const world = r === ROLE.MUAV ? 1.6 * D.bodyRadius : (r === ROLE.CH ? 1.25 : 1.0) *
        D.bodyRadius;
      const rad = Math.max(r === ROLE.MUAV ? 4 : 2.5, focal * world / q[2]);
      ctx.beginPath(); ctx.arc(q[0], q[1], rad, 0, 2 * Math.PI);
      ctx.fillStyle = colourOf(f, i, r); ctx.fill();
      if (r === ROLE.UAV) { ctx.lineWidth = 2; ctx.strokeStyle = "#e08a00"; ctx.stroke(); }
      else if (r !== ROLE.DEAD) {
        ctx.lineWidth = 1; ctx.strokeStyle = "rgba(0,0,0,0.45)"; ctx.stroke();
        ctx.beginPath(); ctx.arc(q[0] - rad * 0.35, q[1] - rad * 0.35, rad * 0.3, 0, 2 * Math.PI);
        ctx.fillStyle = "rgba(255,255,255,0.35)"; ctx.fill();
      }
    }
    updateText();
  }
  function updateText() {
    const f = frame, t = ticks[f];
    const ph = D.phaseNames[dispPhase[f]] || "-";
    let alive = 0;
    for (let i = 0; i < D.n; i++) { const r = role[f * M + i]; if (r && r !== ROLE.DEAD) alive++; }
    const h = head[f];
    const tt = (Math.round(t * 100) / 100).toString();
    tickEl.textContent = "tick " + tt;
    document.title = "duavnet replay \u00b7 tick " + tt + " \u00b7 " + ph;
    let rec = "";
    if (D.record.success !== undefined) rec = D.record.success ?
      "success at t = " + D.record.mission_time : "failure (t = " + D.record.end_time + ")";
    // everything from the trace file goes through esc(): it is text, never markup
    hud.innerHTML = "<b>tick " + esc(tt) + "</b> &nbsp; phase <b>" + esc(ph) + "</b><br>" +
      "largest cluster: " + (h >= 0 ? "CH " + esc(h) + ", " + esc(headSize[f]) + " UAVs" :
      "none") + " &middot; clusters " + esc(nClusters[f]) + " &middot; alive dUAVs " +
      esc(alive) + "/" + esc(D.n) + "<br>frame " + esc(f + 1) + "/" + esc(F) +
      (D.sourceFrames > F ? " (of " + esc(D.sourceFrames) + " sampled)" : "") +
      "<br>seed " + esc(D.seed) + " &middot; config " + esc(D.configHash) +
      (rec ? "<br>" + esc(rec) : "");
    const E = D.events, lines = [];
    for (let k = 0; k < E.t.length && E.t[k] <= t; k++) {
      const more = detailText(E.d[k]);
      lines.push("t = " + plain(E.t[k]) + "  " + String(E.kinds[E.k[k]]).replace(/_/g, " ") +
        (E.n[k] >= 0 ? ", dUAV " + E.n[k] : "") + (more ? ": " + more : ""));
      if (lines.length > 6) lines.shift();
    }
    evEl.textContent = lines.join("\n");
    if (+slider.value !== f) slider.value = f;
  }
  function frameOf(tk) {  // last frame with tick <= tk
    let lo = 0, hi = F - 1;
    if (tk >= ticks[hi]) return hi;
    while (lo < hi) { const mid = (lo + hi + 1) >> 1; if (ticks[mid] <= tk) lo = mid;
      else hi = mid - 1; }
    return lo;
  }
  function seek(i) {
    frame = Math.max(0, Math.min(F - 1, i | 0));
    simTick = ticks[frame]; dirty = true;
  }
  function play() {
    if (frame >= F - 1) seek(0);
    playing = true; lastT = null; playBtn.innerHTML = "&#10074;&#10074; pause";
  }
  function pause() { playing = false; playBtn.innerHTML = "&#9654; play"; }
  function loop(now) {
    if (playing) {
      if (lastT !== null) {
        simTick += Math.min(0.25, (now - lastT) / 1000) * (+speedSel.value);
        const f = frameOf(simTick);
        if (f !== frame) { frame = f; dirty = true; }
        if (frame >= F - 1) pause();
      }
      lastT = now;
    }
    if (dirty) draw();
    requestAnimationFrame(loop);
  }
  function resize() {
    dpr = window.devicePixelRatio || 1;
    W = Math.max(1, view.clientWidth); H = Math.max(1, view.clientHeight);
    canvas.width = Math.round(W * dpr); canvas.height = Math.round(H * dpr);
    dirty = true;
  }
  // speeds: ticks per second; default makes the whole run last about a minute
  const spanT = ticks[F - 1] - ticks[0];
  const speeds = [5, 10, 25, 50, 100, 200, 400, 800, 1600];
  let best = speeds[0];
  for (const s of speeds) if (Math.abs(Math.log(s * 60 / Math.max(spanT, 1))) <
    Math.abs(Math.log(best * 60 / Math.max(spanT, 1)))) best = s;
  for (const s of speeds) {
    const o = document.createElement("option"); o.value = s; o.textContent = s + " ticks/s";
    if (s === best) o.selected = true;
    speedSel.appendChild(o);
  }
  function drawStrip() {  // the shown phase along the time axis
    const st = document.getElementById("strip"), w = Math.max(1, st.clientWidth);
    st.width = w; st.height = 5;
    const sc = st.getContext("2d");
    const cols = { cluster: "#c8ccd4", chase: "#2f6fd6", escort: "#2ca02c" };
    for (let x = 0; x < w; x++) {
      const f = Math.min(F - 1, Math.floor(x * F / w));
      sc.fillStyle = cols[D.phaseNames[dispPhase[f]]] || "#999";
      sc.fillRect(x, 0, 1, 5);
    }
  }
  slider.max = F - 1;
  slider.addEventListener("input", () => { seek(+slider.value); });
  playBtn.addEventListener("click", () => { playing ? pause() : play(); });
  for (const el of [byCluster, follow, shadows]) el.addEventListener("change", () => {
    dirty = true; });
  let drag = null;
  view.addEventListener("pointerdown", (e) => {
    drag = [e.clientX, e.clientY]; view.classList.add("drag");
    view.setPointerCapture(e.pointerId);
  });
  view.addEventListener("pointermove", (e) => {
    if (!drag) return;
    cam.yaw -= (e.clientX - drag[0]) * 0.008;
    cam.pitch = Math.max(-1.45, Math.min(1.45, cam.pitch + (e.clientY - drag[1]) * 0.008));
    drag = [e.clientX, e.clientY]; dirty = true;
  });
  const endDrag = () => { drag = null; view.classList.remove("drag"); };
  view.addEventListener("pointerup", endDrag);
  view.addEventListener("pointercancel", endDrag);
  view.addEventListener("wheel", (e) => {
    e.preventDefault();
    cam.dist = Math.max(0.2 * big, Math.min(8 * big, cam.dist * Math.exp(e.deltaY * 0.001)));
    dirty = true;
  }, { passive: false });
  view.addEventListener("dblclick", () => {
    cam.yaw = -0.95; cam.pitch = 0.38; cam.dist = fitDist(); dirty = true; });
  window.addEventListener("keydown", (e) => {
    if (e.target && e.target.tagName === "SELECT") return;
    if (e.code === "Space") { e.preventDefault(); playing ? pause() : play(); }
    else if (e.code === "ArrowRight") { pause(); seek(frame + 1); }
    else if (e.code === "ArrowLeft") { pause(); seek(frame - 1); }
  });
  window.addEventListener("resize", () => { resize(); drawStrip(); });
  function pixelStats() {  // for tests: counts of non-background, red and dark pixels
    const img = ctx.getImageData(0, 0, canvas.width, canvas.height).data;
    let painted = 0, red = 0, dark = 0;
    for (let k = 0; k < img.length; k += 4) {
      const r = img[k], g = img[k + 1], b = img[k + 2];
      if (Math.abs(r - BG[0]) + Math.abs(g - BG[1]) + Math.abs(b - BG[2]) > 24) painted++;
      if (r > 190 && g < 80 && b < 80) red++;
      if (r < 40 && g < 40 && b < 40) dark++;
    }
    return { painted: painted, red: red, dark: dark, total: img.length / 4 };
  }
  window.duavnetReplay = {
    frameCount: F,
    tick: () => ticks[frame],
    frame: () => frame,
    phase: () => D.phaseNames[dispPhase[frame]],
    play: play, pause: pause, seek: (i) => { seek(i); draw(); },
    seekTick: (t) => { seek(frameOf(t)); draw(); },
    isPlaying: () => playing,
    pixelStats: pixelStats,
    scaleLabels: () => scaleLabels,
    camera: cam,
  };
  resize();
  cam.dist = fitDist();
  drawStrip();
  draw();
  requestAnimationFrame(loop);
})();
"""
