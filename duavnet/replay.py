"""Self-contained 3-D HTML replay of a run trace.

:func:`write_replay` packs the dense per-frame arrays of a trace
(:class:`~duavnet.trace_data.TraceData`, read by
:func:`~duavnet.trace_data.load_trace`, which this module re-exports) into one
HTML file that draws the swarm on a ``<canvas>`` with its own perspective
projection: no network access, no external script, nothing to install.
:mod:`duavnet.snapshot` draws static pictures from the same arrays.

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
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from duavnet.errors import TraceError
from duavnet.trace import check_picture_out
from duavnet.trace_data import (
    EVENT_COLUMNS,
    PHASE_NAMES,
    REQUIRED_COLUMNS,
    ROLE_CH,
    ROLE_DEAD,
    ROLE_DUAV,
    ROLE_MUAV,
    ROLE_NAMES,
    ROLE_UAV,
    TraceData,
    load_trace,
)

__all__ = [
    "EVENT_COLUMNS", "PHASE_NAMES", "REQUIRED_COLUMNS", "ROLE_CH", "ROLE_DEAD", "ROLE_DUAV",
    "ROLE_MUAV", "ROLE_NAMES", "ROLE_UAV", "DATA_OPEN", "TraceData", "decode_payload_array",
    "extract_payload", "frame_selection", "load_trace", "page_template", "quantise_positions",
    "replay_payload", "write_replay",
]

_ABSENT_Q = 65535  # quantised-position sentinel: UAV not in this frame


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


def frame_selection(n_frames: int, max_frames: int) -> np.ndarray:
    """The frames a replay keeps: evenly spaced, at most ``max_frames``, the last one always.

    Args:
        n_frames: Frames of the trace F.
        max_frames: Keep at most this many (at least 2).

    Returns:
        Increasing frame indices ending with ``F - 1``.

    Raises:
        ValueError: ``max_frames < 2``.
    """
    if max_frames < 2:
        raise ValueError("max_frames must be >= 2")
    stride = max(1, math.ceil(n_frames / max_frames))
    sel = np.arange(0, n_frames, stride)
    if sel[-1] != n_frames - 1:
        sel = np.append(sel, n_frames - 1)
        if sel.shape[0] > max_frames:
            sel = np.delete(sel, -2)
    return sel


def quantise_positions(pos: np.ndarray, zone: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Positions as ``uint16`` over the box of all positions and the flight zone.

    Args:
        pos: Positions, shape ``(F, M, 3)``, NaN where a UAV is absent (u).
        zone: Flight-zone size (u).

    Returns:
        ``(q, lo, scale)``: the codes (65535 where absent), the box's lower
        corner (u) and the size of one step per axis (u); a position is
        ``lo + q * scale``.
    """
    finite = np.isfinite(pos).all(axis=2)
    lo = np.minimum(np.nanmin(pos, axis=(0, 1)) if finite.any() else 0.0, 0.0)
    hi = np.maximum(np.nanmax(pos, axis=(0, 1)) if finite.any() else zone, zone)
    lo, hi = np.asarray(lo, np.float64), np.asarray(hi, np.float64)
    span = np.maximum(hi - lo, 1e-6)
    scale = span / (_ABSENT_Q - 1)
    q = np.rint((np.nan_to_num(pos.astype(np.float64)) - lo) / scale)
    q = np.clip(q, 0, _ABSENT_Q - 1).astype(np.uint16)
    q[~finite] = _ABSENT_Q
    return q, lo, scale


def _run_facts(data: TraceData) -> dict[str, Any]:
    """Payload keys from the run's configuration and record (defaults where missing)."""
    cfg = data.meta.get("config") if isinstance(data.meta.get("config"), dict) else {}
    swarm = cfg.get("swarm", {}) if isinstance(cfg.get("swarm", {}), dict) else {}
    muav = cfg.get("muav", {}) if isinstance(cfg.get("muav", {}), dict) else {}
    record = data.meta.get("record") if isinstance(data.meta.get("record"), dict) else {}
    return {
        "bodyRadius": float(swarm.get("body_radius", 10.0) or 10.0),
        "epsM": float(muav.get("eps_m", 0.0) or 0.0),
        "record": {
            k: record[k] for k in ("success", "mission_time", "end_time", "collisions")
            if k in record
        },
    }


def _frame_arrays(data: TraceData, sel: np.ndarray, q: np.ndarray) -> dict[str, str]:
    """The payload's base64 per-frame arrays of the selected frames ``sel``."""
    head, size = data.largest_cluster()
    n_clusters = ((data.cluster_sizes() >= 2).sum(axis=1)).astype(np.uint16)
    return {
        "ticks": _b64(data.ticks[sel], "<f8"),
        "pos": _b64(q, "<u2"),
        "role": _b64(data.role[sel], "u1"),
        "cluster": _b64(np.clip(data.effective_cluster()[sel], -1, 32767), "<i2"),
        "parent": _b64(np.clip(data.parent[sel], -1, 32767), "<i2"),
        "phase": _b64(data.phase[sel], "u1"),
        "dispPhase": _b64(data.display_phase()[sel], "u1"),
        "head": _b64(head[sel], "<i2"),
        "headSize": _b64(size[sel], "<u2"),
        "nClusters": _b64(n_clusters[sel], "<u2"),
    }


def replay_payload(data: TraceData, *, max_frames: int = 4000, max_events: int = 3000) -> dict:
    """Build the JSON-able frame payload that the replay page decodes.

    Args:
        data: The loaded trace.
        max_frames: Keep at most this many frames (evenly spaced, last kept).
        max_events: Keep at most this many events (see :func:`_select_events`).

    Returns:
        A dict of metadata, base64 arrays and event lists.
    """
    sel = frame_selection(data.n_frames, max_frames)
    q, lo, scale = quantise_positions(data.pos[sel], data.zone)
    return {
        "version": 1,
        "n": data.n_duavs,
        "frames": int(sel.shape[0]),
        "sourceFrames": data.n_frames,
        "zone": [float(v) for v in data.zone],
        "lo": [float(v) for v in lo],
        "scale": [float(v) for v in scale],
        "seed": data.seed,
        "configHash": data.config_hash,
        "trace": data.path.name,
        **_run_facts(data),
        "roleNames": list(ROLE_NAMES),
        "phaseNames": list(data.phase_names),
        **_frame_arrays(data, sel, q),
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
    start = html.index(DATA_OPEN) + len(DATA_OPEN)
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
    check_picture_out(out_path, trace_path, "an .html file path", marker=DATA_OPEN.encode())
    data = load_trace(trace_path)
    payload = replay_payload(data, max_frames=max_frames)
    # no "<" at all inside the <script> element ("</script>", "<!--" would end or change it)
    blob = json.dumps(payload, separators=(",", ":")).replace("<", "\\u003c")
    title = f"duavnet replay - {data.path.name}"
    html = (
        page_template()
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
DATA_OPEN = '<script id="duavnet-data" type="application/json">'

#: Package-data folder with the page's HTML skeleton, stylesheet and script.
ASSETS = "replay_assets"
#: The files of :data:`ASSETS` that a replay page is built from.
ASSET_FILES: tuple[str, ...] = ("replay.html", "replay.css", "replay.js")


@functools.cache
def _asset(name: str) -> str:
    """The text of package-data file ``replay_assets/<name>`` (read once per process)."""
    return (resources.files("duavnet") / ASSETS / name).read_text(encoding="utf-8")


def page_template() -> str:
    """The HTML skeleton with its stylesheet; ``__TITLE__``, ``__DATA__``, ``__JS__`` still open."""
    return _asset("replay.html").replace("__CSS__", _asset("replay.css"))
