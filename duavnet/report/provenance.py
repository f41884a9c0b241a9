"""Where a report came from: its first line, and the checks before replacing a report."""

from __future__ import annotations

import json
import os
import re
from pathlib import Path
from typing import Any

from duavnet.errors import StudyError

#: First line of a ``report.md``: which results it was written from (see :func:`report_source`).
_SOURCE_LINE = "<!-- duavnet report of {} -->"
_SOURCE_RE = re.compile(r"<!-- duavnet report of (\{.*\}) -->")


def source_path(path: str) -> str:
    """``path`` relative to the current directory if inside it, else its last component.

    A report records where its results and definition came from without the
    absolute path of the machine that made it (often a temporary folder):
    ``results/paper`` from the repository, ``paper`` from elsewhere.
    """
    if not path:
        return path
    try:
        rel = os.path.relpath(path)
    except ValueError:  # another drive (Windows)
        return Path(path).name
    return Path(path).name if rel.startswith("..") else rel


def report_source(manifest: dict[str, Any], results: str | Path) -> dict[str, Any]:
    """What identifies the results a report is written from.

    The study name, its seed and the time its results directory was created
    (``manifest.json``: ``created``, kept by every ``--resume``) tell one study
    run from another even at the same path; ``results`` is the path, for
    messages.
    """
    study = manifest.get("study", {})
    return {"study": study.get("name", ""), "seed": study.get("seed"),
            "created": manifest.get("created", ""), "results": source_path(str(results))}


def written_from(md: Path) -> dict[str, Any] | None:
    """The :func:`report_source` recorded in an existing ``report.md``, or None."""
    try:
        with md.open(encoding="utf-8") as f:
            first = f.readline().strip()
    except (OSError, UnicodeDecodeError):
        return None
    m = _SOURCE_RE.fullmatch(first)
    if not m:
        return None
    try:
        src = json.loads(m.group(1))
    except json.JSONDecodeError:
        return None
    return src if isinstance(src, dict) else None


def check_default_out(manifest: dict[str, Any], results: str | Path, out: str | Path) -> None:
    """Refuse to replace, in the default ``reports/NAME``, a report of other results.

    ``duavnet report RESULTS`` without ``--out`` writes to ``reports/NAME``,
    where a repository keeps its committed reports; a report there is replaced
    only if it was written from the same results (same study, seed and
    creation time, see :func:`report_source`).

    Args:
        manifest: The manifest of ``results``.
        results: The results directory.
        out: The default report directory.

    Raises:
        StudyError: ``out`` holds a ``report.md`` of other results, or one that
            does not say where it came from.
    """
    out = Path(out)
    md = out / "report.md"
    if not md.is_file():
        return
    then = written_from(md)
    now = report_source(manifest, results)
    if then is not None and all(then.get(k) == now[k] for k in ("study", "seed", "created")):
        return
    if then is None:
        what = "a report that does not say which results it was written from (e.g. a committed one)"
    else:
        what = (f"a report of other results ({then.get('results')!r}, study "
                f"{then.get('study')!r} created {then.get('created') or '?'})")
    raise StudyError(f"--out: not given, so the report would replace {str(out)!r}, which holds "
                     f"{what}; give --out DIR for another directory, or --force to replace it")


#: The files a report consists of, beside ``figures/*.png``.
REPORT_FILES = ("report.md", "report.html", "summary.csv")


def check_own_out(out: str | Path) -> None:
    """Refuse a report directory whose report files duavnet did not write.

    A ``report.md`` that duavnet wrote starts with its source line (see
    :func:`report_source`); it vouches for the ``report.html``,
    ``summary.csv`` and ``figures/*.png`` beside it. Without one, the
    directory may hold none of these files (nor a non-empty ``figures``),
    since they would be replaced or removed.

    Args:
        out: The report directory.

    Raises:
        StudyError: ``out`` holds report files, or figures, but no ``report.md``
            written by duavnet.
    """
    out = Path(out)
    if written_from(out / "report.md") is not None:
        return
    theirs = [n for n in REPORT_FILES if (out / n).exists()]
    figs = out / "figures"
    if figs.is_dir() and any(figs.iterdir()):
        theirs.append("figures/")
    if theirs:
        raise StudyError(f"--out: got {str(out)!r}, which holds {', '.join(theirs)} not written "
                         "by duavnet (report.md has no duavnet source line); refusing to replace "
                         "them: choose another --out, or --force to replace them")
