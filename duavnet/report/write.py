"""Writing a report's files from a results directory."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pandas as pd

from duavnet.atomic import atomic_write_bytes
from duavnet.errors import StudyError
from duavnet.report.build import _report_figures, build_report
from duavnet.report.document import Doc
from duavnet.report.provenance import _SOURCE_LINE, check_own_out, report_source, written_from


def write_report(results: str | Path, out: str | Path, *, force: bool = False) -> dict[str, Any]:
    """Write ``report.md``, ``report.html``, ``figures/*.png`` and ``summary.csv``.

    Args:
        results: A study results directory.
        out: The report directory (created).
        force: Replace report files there even if duavnet did not write them
            (:func:`check_own_out`); the figures such a ``report.md`` refers to
            are still never removed.

    Returns:
        ``md``, ``html``, ``csv`` paths, ``figures`` count, ``trends``, ``verdicts``.

    Raises:
        StudyError: ``results`` is not a results directory or holds no runs;
            ``out`` holds report files duavnet did not write and ``force`` is false.
    """
    try:
        import matplotlib
    except ImportError:
        from duavnet.extras import missing_message

        raise StudyError(missing_message("matplotlib", "duavnet report")) from None
    matplotlib.use("Agg")
    from duavnet.study.storage import load_results, read_manifest

    manifest = read_manifest(results)
    df = load_results(results)
    if not len(df):
        raise StudyError(f"{str(results)!r} holds no stored runs yet")
    root = Path(out)
    if root.exists() and not root.is_dir():
        raise StudyError(f"--out: got {str(root)!r}, expected a report directory (it is a file)")
    if not force:
        check_own_out(root)
    try:
        (root / "figures").mkdir(parents=True, exist_ok=True)
        # only a report duavnet wrote has figures duavnet may remove
        ours = written_from(root / "report.md") is not None
        stale = _report_figures(root / "report.md") if ours else set()
        doc, meta = _build(manifest, df, root, results)
        md, page, csv = _write_files(doc, meta, manifest, results, root)
    except OSError as e:
        raise StudyError(f"--out: got {str(root)!r}, expected a writable directory "
                         f"({e.strerror or e})") from None
    # Only now, with the new report complete, drop the figures an older report
    # in this directory referred to and this one no longer has; no other file.
    fresh = {Path(v[0]).name for k, v in doc.blocks if k == "fig"}
    for name in stale - fresh:
        (root / "figures" / name).unlink(missing_ok=True)
    return {"md": md, "html": page, "csv": csv, "figures": meta["figures"],
            "trends": meta["trends"], "verdicts": meta["verdicts"]}


def _build(manifest: dict[str, Any], df: pd.DataFrame, root: Path,
           results: str | Path) -> tuple[Doc, dict[str, Any]]:
    """The document without its ``meta`` block, and that block."""
    import matplotlib

    try:
        # labels come from the study: "$" there is a dollar sign, not matplotlib mathtext
        with matplotlib.rc_context({"text.parse_math": False}):
            doc = build_report(manifest, df, root)
    except (KeyError, TypeError, AttributeError, IndexError) as e:  # a hand-made manifest
        raise StudyError(f"cannot report on {str(Path(results) / 'manifest.json')!r}: the "
                         f"manifest lacks or mistypes an entry ({type(e).__name__}: {e})"
                         ) from None
    meta = next(v for k, v in doc.blocks if k == "meta")
    doc.blocks = [b for b in doc.blocks if b[0] != "meta"]
    return doc, meta


def _write_files(doc: Doc, meta: dict[str, Any], manifest: dict[str, Any],
                 results: str | Path, root: Path) -> tuple[Path, Path, Path]:
    """Write ``report.md``, ``report.html`` and ``summary.csv``; their paths."""
    md = root / "report.md"
    source = _SOURCE_LINE.format(json.dumps(report_source(manifest, results)))
    atomic_write_bytes(md, (source + "\n\n" + doc.markdown()).encode("utf-8"))
    page = root / "report.html"
    title = f"duavnet study report: {manifest['study']['name']}"
    atomic_write_bytes(page, doc.html(root, title).encode("utf-8"))
    csv = root / "summary.csv"
    if meta["summaries"]:
        summary = pd.concat(meta["summaries"], ignore_index=True).to_csv(index=False)
        atomic_write_bytes(csv, summary.encode("utf-8"))
    return md, page, csv
