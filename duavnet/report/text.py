"""How a report writes numbers: values, x values with units, percentages."""

from __future__ import annotations

import math
from typing import Any

import numpy as np


def _f(v: Any, digits: int = 1) -> str:
    """A number with ``digits`` decimals (``-`` for None or NaN, 2 significant digits if tiny)."""
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    if isinstance(v, (bool, np.bool_)):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        v = float(v)
        if digits > 0 and v != 0 and abs(v) < 10 ** -digits:
            return f"{v:.2g}"
        return f"{v:.{digits}f}"
    return str(v)


def _x(v: Any, unit: str = "") -> str:
    """An x value as the study wrote it (``150.0`` -> ``150``), with its unit."""
    if isinstance(v, float) and v.is_integer():
        v = int(v)
    s = _f(v, 3) if isinstance(v, float) else str(v).lower() if isinstance(v, bool) else str(v)
    if isinstance(v, float):
        s = s.rstrip("0").rstrip(".") if "." in s else s
    return f"{s} {unit}".strip() if unit else s


def _pct(v: float) -> str:
    """A fraction as a whole percentage (``0.25`` -> ``25 %``)."""
    return "-" if not math.isfinite(v) else f"{100 * v:.0f} %"


def _signed(v: float, digits: int = 0) -> str:
    """A number with its sign (``+12``, ``-3``)."""
    return ("+" if math.isfinite(v) and v >= 0 else "") + _f(v, digits)
