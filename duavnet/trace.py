"""Run traces: positions, roles and phases every K steps, and every event, as Parquet.

``OUT.parquet`` holds one row per UAV per sampled step (t = 0, every
``sim.trace_every`` mobility steps, and always the last step, the end of the
run); ``OUT.events.parquet`` holds the protocol and fault events. The schema
metadata key ``duavnet`` of both files holds the configuration, its hash, the
seed, the zone and the run record as JSON, plus the run identity that ties the
two files together: ``write_id`` (a token new at every write) and ``trace``
(the file name of the trace). With several intruders (``muav.count > 1``) every
intruder has its rows (kind ``muav``) and the column ``intruder`` holds the
intruder each leading CH chases (-1 for every other row); one-intruder traces
have no such column. :func:`duavnet.trace_data.load_trace` refuses a pair
whose identity differs, and :func:`check_trace_out` refuses to replace an
events file that belongs to another trace.
"""

from __future__ import annotations

import json
import os
import tempfile
import uuid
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


#: Metadata keys that must agree between a trace and its events file.
IDENTITY_KEYS = ("write_id", "seed", "config_hash")
TRACE_SUFFIX = ".parquet"
EVENTS_SUFFIX = ".events.parquet"


def events_path(path: Path) -> Path:
    """Path of the events table beside a trace file."""
    return path.with_name(path.stem + EVENTS_SUFFIX)


def parquet_metadata(path: Path) -> dict[str, Any] | None:
    """The decoded ``duavnet`` schema metadata of a Parquet file, or None.

    None if the file cannot be read as Parquet or has no (valid) ``duavnet``
    metadata.
    """
    try:
        raw = (pq.read_schema(path).metadata or {}).get(b"duavnet")
    except (OSError, pa.ArrowException):
        return None
    if raw is None:
        return None
    try:
        meta = json.loads(raw)
    except ValueError:
        return None
    return meta if isinstance(meta, dict) else None


def identity_mismatch(trace_meta: dict[str, Any], events_meta: dict[str, Any]) -> str:
    """How the run identities of a trace and an events file differ ("" if they agree).

    Args:
        trace_meta: The trace's ``duavnet`` metadata.
        events_meta: The events file's ``duavnet`` metadata.

    Returns:
        E.g. ``"seed 1 vs 2, config_hash ab.. vs cd.."`` (trace first), or "".
    """
    diff = [f"{k} {trace_meta.get(k)!r} vs {events_meta.get(k)!r}" for k in IDENTITY_KEYS
            if trace_meta.get(k) != events_meta.get(k)]
    return ", ".join(diff)


class TraceRecorder:
    """Samples the world every ``sim.trace_every`` mobility steps, and at the end of the run.

    Args:
        sim: The simulation to record.
    """

    def __init__(self, sim: Simulation) -> None:
        self.sim = sim
        self.every = sim.cfg.sim.trace_every
        self._count = 0
        self._chunks: list[dict[str, np.ndarray]] = []
        self._last_now: float | None = None  # time of the latest sample() call
        self._last_frame: float | None = None  # time of the latest recorded frame

    def sample(self, now: float) -> None:
        """Record one frame (called after each step, and at t = 0).

        A frame is recorded every ``sim.trace_every`` calls and at the last
        step of the run (the mUAV has left the zone, or the next step would
        come after ``sim.max_time``), so the end of the run is always the last
        frame, whatever the sampling period.
        """
        self._last_now = now
        due = self._count % self.every == 0
        self._count += 1
        if due or self._is_last_step(now):
            self._record(now)

    def _is_last_step(self, now: float) -> bool:
        """Whether the step at ``now`` ends the run (no further step follows)."""
        sim = self.sim
        # the mobility loop's next step is at now + dt (SimPy adds the delay to now)
        return now + sim.cfg.sim.dt > sim.cfg.sim.max_time or sim.outside_zone()

    def _record(self, now: float) -> None:
        """Append the frame of the current state at time ``now``."""
        self._last_frame = now
        sim = self.sim
        n = sim.n
        m = sim.kin.m  # n dUAVs, then the intruder(s) (muav.count)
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
        role += ["MUAV"] * (m - n)
        phase += [""] * (m - n)
        pos = sim.kin.pos.astype(np.float32)
        extra: dict[str, np.ndarray] = {}
        if m - n > 1:  # several intruders: the intruder each leading CH chases, else -1
            target = np.full(m, -1, dtype=np.int16)
            for node in sim.nodes:
                a = getattr(node.mission, "assign", None)
                if node.alive and a is not None and a.leads() and a.chosen:
                    target[node.id] = node.mission.intruder
            extra["intruder"] = target
        self._chunks.append({
            "t": np.full(m, now, dtype=np.float64),
            "id": np.arange(m, dtype=np.int32),
            "kind": np.array(["duav"] * n + ["muav"] * (m - n)),
            "x": pos[:, 0].copy(), "y": pos[:, 1].copy(), "z": pos[:, 2].copy(),
            "role": np.array(role), "cluster": cluster, "parent": parent,
            "w_b": w_b, "w_k": w_k, "phase": np.array(phase), **extra,
        })

    def write(self, path: Path, record: dict[str, Any]) -> Path:
        """Write frames and events to ``path`` and its events file.

        Both files carry the same run identity (seed, config hash, a fresh
        ``write_id`` and the trace's file name) in their metadata. Both are
        written to temporary files first and then renamed over the old ones,
        so a failed write replaces neither; re-running with the same path
        replaces both.

        Args:
            path: The trace file (see :func:`check_trace_out`).
            record: The run record, stored in the metadata.

        Returns:
            ``path``.

        Raises:
            ConfigError: ``path`` is not a valid ``--trace`` (see
                :func:`check_trace_out`) or cannot be written.
        """
        sim = self.sim
        if self._last_now is not None and self._last_frame != self._last_now:
            self._record(self._last_now)  # the end of the run is the last frame
        cols = {k: np.concatenate([c[k] for c in self._chunks]) for k in self._chunks[0]}
        meta = {
            "version": TRACE_VERSION,
            "config": sim.cfg.to_dict(),
            "config_hash": sim.cfg.config_hash(),
            "seed": sim.cfg.sim.seed,
            "write_id": uuid.uuid4().hex,
            "trace": path.name,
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

        def write_both(ev_tmp: Path) -> None:
            # the events go to a temporary file, then the trace is written and
            # renamed, then the events file is renamed (by atomic_write)
            pq.write_table(ev_table, ev_tmp)
            atomic_write(path, lambda tmp: pq.write_table(table, tmp))

        try:
            atomic_write(events_path(path), write_both)
        except OSError as e:
            from duavnet.errors import ConfigError

            raise ConfigError("--trace", str(path), "a writable .parquet file path",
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

    The file name must end with ``.parquet`` (any case) but not with
    ``.events.parquet`` (the name of an events file). The parent directory is
    created if needed. An existing file is only replaced if it is a duavnet
    trace (so a typo cannot overwrite, say, the configuration file). An
    existing events file ``OUT.events.parquet`` is only replaced if it belongs
    to this trace: it was written for this file name, or it has the run
    identity of the existing ``OUT.parquet``. So re-running with the same
    ``--trace`` replaces both files, but the events of another trace (say
    ``OUT.PARQUET`` beside ``OUT.parquet``, or a trace of an older duavnet) are
    never replaced.

    Args:
        path: The ``--trace`` argument.

    Returns:
        ``path`` as a Path.

    Raises:
        ConfigError: ``path`` is empty, a directory, an existing file that is
            not a duavnet trace, not a ``.parquet`` name or an ``.events.parquet``
            name, its events file belongs to another trace, or it is in a
            directory that cannot be created or written.
    """
    from duavnet.errors import ConfigError

    text = str(path)
    if not text.strip():
        raise ConfigError("--trace", text, "a file path such as out.parquet")
    p = Path(path)
    _refuse_foreign(p, text)
    problem = trace_name_problem(p.name)
    if problem:
        raise ConfigError("--trace", text, _TRACE_EXPECTED, problem)
    ev = events_path(p)
    _refuse_foreign(ev, text)
    conflict = _events_conflict(ev, p) if ev.exists() else ""
    if conflict:
        raise ConfigError("--trace", text, _TRACE_EXPECTED,
                          f"{str(ev)!r} {conflict}; refusing to overwrite it (move or delete "
                          "it, or choose another --trace name)")
    _probe_dir(p.parent, text)
    return p


#: What ``--trace`` expects, in its error messages.
_TRACE_EXPECTED = "a writable .parquet file path"


def trace_name_problem(name: str) -> str:
    """Why a file name cannot be a trace's ("" if it can).

    A trace's name ends with ``.parquet`` (any case) and is more than that,
    and does not end with ``.events.parquet`` (the name of an events file).

    Args:
        name: The file name (no directory).

    Returns:
        The reason, for the message, or "".
    """
    low = name.lower()
    if not low.endswith(TRACE_SUFFIX) or low == TRACE_SUFFIX:
        return "the file name must end with .parquet, e.g. out.parquet"
    if low.endswith(EVENTS_SUFFIX):
        return (f"a name ending with .events.parquet is the events file of the trace "
                f"{name[: -len(EVENTS_SUFFIX)] + TRACE_SUFFIX!r}; choose another name")
    return ""


def _refuse_foreign(target: Path, text: str) -> None:
    """Refuse a ``--trace`` whose ``target`` is a directory or an existing non-trace file."""
    from duavnet.errors import ConfigError

    if target.is_dir():
        raise ConfigError("--trace", text, _TRACE_EXPECTED, f"{str(target)!r} is a directory")
    if target.exists() and not is_duavnet_trace(target):
        raise ConfigError("--trace", text, _TRACE_EXPECTED,
                          f"{str(target)!r} exists and is not a duavnet trace; "
                          "refusing to overwrite it")


def _probe_dir(folder: Path, text: str) -> None:
    """Create ``folder`` if needed and check that a file can be written in it."""
    from duavnet.errors import ConfigError

    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".tmp-", dir=folder)
        os.close(fd)
        os.unlink(probe)
    except OSError as e:
        raise ConfigError("--trace", text, _TRACE_EXPECTED,
                          f"cannot write in {str(folder)!r}: {e.strerror or e}") from None


def _events_conflict(ev: Path, trace: Path) -> str:
    """Why the existing events file ``ev`` must not be replaced by a trace at ``trace``.

    Returns "" if it may be replaced: it was written for ``trace``'s file name;
    or it names a trace whose events file it is not (a copy, or an orphan whose
    trace is gone); or it carries no trace name (an older duavnet) but has the
    run identity of the existing ``trace``. Otherwise the reason, for the
    message.
    """
    ev_meta = parquet_metadata(ev)
    if ev_meta is None:
        return "has 'duavnet' metadata that is not valid JSON"
    owner = ev_meta.get("trace")
    if owner is not None:
        if owner == trace.name:
            return ""
        other = ev.parent / str(owner)
        if not other.exists() or (trace.exists() and os.path.samefile(other, trace)):
            return ""  # an orphan, or the same file under another case
        theirs = events_path(other)
        if theirs.exists() and os.path.samefile(theirs, ev):
            return f"holds the events of the trace {str(other)!r}"
        return ""  # a copy: no trace reads it as its events
    if not trace.exists():
        return ("was written by an older duavnet and may hold the events of another trace "
                f"(it names none, and {str(trace)!r} does not exist)")
    trace_meta = parquet_metadata(trace)
    diff = "no readable trace metadata" if trace_meta is None else identity_mismatch(
        trace_meta, ev_meta)
    if diff:
        return f"is not the events file of {str(trace)!r} (trace vs events: {diff})"
    return ""


def _json_default(o: Any) -> Any:
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    return str(o)


#: How far into an existing ``--out`` file :func:`check_picture_out` looks for its marker (bytes).
_MARKER_WINDOW = 1 << 16


def check_picture_out(out: str | Path, trace: str | Path, what: str,
                      suffix: str | None = None, marker: bytes | None = None) -> Path:
    """Check an ``--out`` of ``replay`` / ``snapshot`` before anything is read or drawn.

    Args:
        out: The ``--out`` argument.
        trace: The trace being drawn (it and its events file must not be replaced).
        what: What goes there, for the message (``"an .html file"``).
        suffix: If given, the file name must end with it (case-insensitive).
        marker: If given, an existing ``out`` is only replaced if these bytes
            occur in its first 64 KiB: the mark of a file duavnet wrote (as
            ``--trace`` only replaces a duavnet trace).

    Returns:
        ``out`` as a Path.

    Raises:
        ConfigError: ``out`` is empty, a directory, the trace or its events
            file, an existing Parquet file (a trace or study result), an
            existing file without ``marker``, or lacks ``suffix``.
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
                head = f.read(_MARKER_WINDOW) if p.is_file() else b""
        except OSError:
            head = b""
        if head[:4] == b"PAR1":
            raise ConfigError("--out", text, what,
                              "it is an existing Parquet file; refusing to overwrite it")
        if marker is not None and marker not in head:
            raise ConfigError("--out", text, what,
                              f"{text!r} exists and duavnet did not write it; refusing to "
                              "overwrite it")
    if suffix is not None and p.suffix.lower() != suffix:
        raise ConfigError("--out", text, what, f"the file name must end with {suffix}")
    return p
