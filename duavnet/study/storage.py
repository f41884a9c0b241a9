"""A study's results directory: one Parquet file per run, the manifest, loading."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path
from typing import Any

from duavnet.atomic import atomic_write
from duavnet.errors import StudyError
from duavnet.study.constants import _RUN_FILE, MANIFEST, RUNS_DIR
from duavnet.study.definition import run_file_name
from duavnet.study.parse import check_name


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
