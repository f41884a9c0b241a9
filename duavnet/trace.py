"""Run traces: positions, roles and phases every K steps, and every event, as Parquet.

``OUT.parquet`` holds one row per UAV per sampled step; ``OUT.events.parquet``
holds the protocol and fault events. The schema metadata key ``duavnet`` holds
the configuration, its hash, the seed, the zone and the run record as JSON.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from duavnet.atomic import atomic_write
from duavnet.record import jsonable

if TYPE_CHECKING:
    from duavnet.simulation import Simulation

TRACE_VERSION = 1


def events_path(path: Path) -> Path:
    """Path of the events table beside a trace file."""
    return path.with_name(path.stem + ".events.parquet")


class TraceRecorder:
    """Samples the world every ``sim.trace_every`` mobility steps.

    Args:
        sim: The simulation to record.
    """

    def __init__(self, sim: Simulation) -> None:
        self.sim = sim
        self.every = sim.cfg.sim.trace_every
        self._count = 0
        self._chunks: list[dict[str, np.ndarray]] = []

    def sample(self, now: float) -> None:
        """Record one frame (called after each step, and at t = 0)."""
        if self._count % self.every:
            self._count += 1
            return
        self._count += 1
        sim = self.sim
        n = sim.n
        m = n + 1
        role = []
        cluster = np.full(m, -1, dtype=np.int32)
        parent = np.full(m, -1, dtype=np.int32)
        w_b = np.zeros(m, dtype=np.int16)
        w_k = np.zeros(m, dtype=np.int32)
        phase = []
        for node in sim.nodes:
            p = node.protocol
            role.append(p.role if node.alive else "DEAD")
            cluster[node.id] = p.cluster
            parent[node.id] = -1 if p.parent is None else p.parent
            w_b[node.id] = p.w_b
            w_k[node.id] = p.w_k
            phase.append(node.mission.phase)
        role.append("MUAV")
        phase.append("")
        pos = sim.kin.pos.astype(np.float32)
        self._chunks.append({
            "t": np.full(m, now, dtype=np.float64),
            "id": np.arange(m, dtype=np.int32),
            "kind": np.array(["duav"] * n + ["muav"]),
            "x": pos[:, 0].copy(), "y": pos[:, 1].copy(), "z": pos[:, 2].copy(),
            "role": np.array(role), "cluster": cluster, "parent": parent,
            "w_b": w_b, "w_k": w_k, "phase": np.array(phase),
        })

    def write(self, path: Path, record: dict[str, Any]) -> Path:
        """Write frames and events to ``path`` and its events file."""
        sim = self.sim
        cols = {k: np.concatenate([c[k] for c in self._chunks]) for k in self._chunks[0]}
        meta = {
            "version": TRACE_VERSION,
            "config": sim.cfg.to_dict(),
            "config_hash": sim.cfg.config_hash(),
            "seed": sim.cfg.sim.seed,
            "zone": list(map(float, sim.zone)),
            "n_duavs": sim.n,
            "record": jsonable(record),
        }
        table = pa.table(cols).replace_schema_metadata({"duavnet": json.dumps(meta)})
        ev = sim.events
        ev_table = pa.table({
            "t": pa.array([e[0] for e in ev], pa.float64()),
            "kind": pa.array([e[1] for e in ev], pa.string()),
            "node": pa.array([e[2] for e in ev], pa.int32()),
            "detail": pa.array([json.dumps(e[3], default=_json_default) for e in ev], pa.string()),
        }).replace_schema_metadata({"duavnet": json.dumps(meta)})
        check_trace_out(path)
        try:
            atomic_write(path, lambda tmp: pq.write_table(table, tmp))
            atomic_write(events_path(path), lambda tmp: pq.write_table(ev_table, tmp))
        except OSError as e:
            from duavnet.errors import ConfigError

            raise ConfigError("--trace", str(path), "a writable file path",
                              e.strerror or str(e)) from None
        return path


def is_duavnet_trace(path: Path) -> bool:
    """Whether ``path`` is a Parquet file carrying duavnet metadata (a trace or events file)."""
    try:
        schema = pq.read_schema(path)
    except (OSError, pa.ArrowException):
        return False
    return b"duavnet" in (schema.metadata or {})


def check_trace_out(path: str | Path) -> Path:
    """Check, before a run, that a trace can be written to ``path``.

    The parent directory is created if needed. An existing file is only
    replaced if it is a duavnet trace (so a typo cannot overwrite, say, the
    configuration file); the same holds for the events file beside it.

    Args:
        path: The ``--trace`` argument.

    Returns:
        ``path`` as a Path.

    Raises:
        ConfigError: ``path`` is empty, a directory, an existing file that is
            not a duavnet trace, or in a directory that cannot be created or
            written.
    """
    from duavnet.errors import ConfigError

    text = str(path)
    if not text.strip():
        raise ConfigError("--trace", text, "a file path such as out.parquet")
    p = Path(path)
    expected = "a writable .parquet file path"
    for target in (p, events_path(p)):
        if target.is_dir():
            raise ConfigError("--trace", text, expected, f"{str(target)!r} is a directory")
        if target.exists() and not is_duavnet_trace(target):
            raise ConfigError("--trace", text, expected,
                              f"{str(target)!r} exists and is not a duavnet trace; "
                              "refusing to overwrite it")
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".tmp-", dir=p.parent)
        os.close(fd)
        os.unlink(probe)
    except OSError as e:
        raise ConfigError("--trace", text, expected,
                          f"cannot write in {str(p.parent)!r}: {e.strerror or e}") from None
    return p


def _json_default(o: Any) -> Any:
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    return str(o)


def read_trace(path: str | Path) -> tuple[Any, dict[str, Any]]:
    """Read a trace as a pandas DataFrame and its metadata dict."""
    from duavnet.errors import TraceError

    p = Path(path)
    if not p.exists():
        raise TraceError(f"trace {str(p)!r} does not exist")
    try:
        table = pq.read_table(p)
    except (OSError, pa.ArrowInvalid) as e:
        raise TraceError(f"trace {str(p)!r} is not a Parquet file: {e}") from None
    raw = (table.schema.metadata or {}).get(b"duavnet")
    if raw is None:
        raise TraceError(f"{str(p)!r} is a Parquet file but not a duavnet trace")
    return table.to_pandas(), json.loads(raw)


def check_picture_out(out: str | Path, trace: str | Path, what: str,
                      suffix: str | None = None) -> Path:
    """Check an ``--out`` of ``replay`` / ``snapshot`` before anything is read or drawn.

    Args:
        out: The ``--out`` argument.
        trace: The trace being drawn (it and its events file must not be replaced).
        what: What goes there, for the message (``"an .html file"``).
        suffix: If given, the file name must end with it (case-insensitive).

    Returns:
        ``out`` as a Path.

    Raises:
        ConfigError: ``out`` is empty, a directory, the trace or its events
            file, an existing Parquet file (a trace or study result), or lacks
            ``suffix``.
    """
    from duavnet.errors import ConfigError

    text = str(out)
    if not text.strip():
        raise ConfigError("--out", text, what)
    p = Path(out)
    if p.is_dir():
        raise ConfigError("--out", text, what, "it is a directory")
    if p.exists():
        t = Path(trace)
        for src in (t, events_path(t)):
            if src.exists() and os.path.samefile(p, src):
                raise ConfigError("--out", text, what,
                                  f"it is the trace {str(src)!r}; refusing to overwrite it")
        try:
            with p.open("rb") as f:
                magic = f.read(4)
        except OSError:
            magic = b""
        if magic == b"PAR1":
            raise ConfigError("--out", text, what,
                              "it is an existing Parquet file; refusing to overwrite it")
    if suffix is not None and p.suffix.lower() != suffix:
        raise ConfigError("--out", text, what, f"the file name must end with {suffix}")
    return p
