"""The versions a side-by-side benchmark runs, and its ratio line.

Shared by :mod:`benchmarks.instructions` and :mod:`benchmarks.late` (run with
``python -m``): "this" is the running interpreter, "baseline" the one
given with ``--python`` (another version's venv).
"""

from __future__ import annotations

import os
import sys


def interpreters(baseline: str | None) -> dict[str, str]:
    """``{"baseline": ..., "this": sys.executable}``, the baseline only if given.

    The baseline's path is made absolute, not resolved: workers may run in
    another directory, and a venv's python is a symlink that must stay the venv's.
    """
    this = {"this": sys.executable}
    return {"baseline": os.path.abspath(baseline), **this} if baseline else this


def ratio_line(rows: dict[str, dict], key: str) -> str | None:
    """``this / baseline`` of ``rows[...][key]``, saying whether their events agree; None alone."""
    if "baseline" not in rows:
        return None
    b, t = rows["baseline"], rows["this"]
    same = "same events" if b["events"] == t["events"] else "EVENTS DIFFER"
    return f"ratio this/baseline: {t[key] / b[key]:.3f} ({same})"
