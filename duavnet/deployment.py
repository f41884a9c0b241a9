"""Initial dUAV positions (SPEC 1): ``side`` (default), ``uniform``, ``ring``, ``file``."""

from __future__ import annotations

import hashlib
import math
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from duavnet.config_text import DEPLOYMENT_FILE_MAX, read_regular
from duavnet.errors import ConfigError

if TYPE_CHECKING:
    from duavnet.config import Config

_KEY = "swarm.deployment_file"
#: Attribute of a :class:`~duavnet.config.Config` caching its loaded ``file`` positions.
_CACHE = "_deployment_positions"


def deploy(cfg: Config, rng: np.random.Generator) -> np.ndarray:
    """Initial dUAV positions, shape ``(n_duavs, 3)`` (u).

    ``side``: uniform in the slab ``y in [0, side_fraction * Ly]``. ``uniform``:
    uniform in the zone. ``ring``: evenly on a horizontal circle of radius
    ``0.4 * min(Lx, Ly)`` around the zone centre. ``file``: rows ``x,y,z`` from a
    CSV or ``.npy`` file (see :func:`file_positions`).

    Args:
        cfg: Run configuration.
        rng: The run's ``deployment`` stream.

    Returns:
        Positions array.

    Raises:
        ConfigError: ``file``, and the file cannot be read or its rows are
            invalid (see :func:`file_positions`).
    """
    n = cfg.swarm.n_duavs
    size = np.asarray(cfg.zone.size, dtype=float)
    kind = cfg.swarm.deployment
    if kind == "side":
        hi = size.copy()
        hi[1] = cfg.swarm.side_fraction * size[1]
        return rng.uniform(0.0, 1.0, (n, 3)) * hi
    if kind == "uniform":
        return rng.uniform(0.0, 1.0, (n, 3)) * size
    if kind == "ring":
        a = 2 * np.pi * np.arange(n) / n
        r = 0.4 * min(size[0], size[1])
        c = size / 2
        return np.stack([c[0] + r * np.cos(a), c[1] + r * np.sin(a), np.full(n, c[2])], axis=1)
    return file_positions(cfg).copy()


def file_positions(cfg: Config) -> np.ndarray:
    """The positions of ``swarm.deployment_file``, read once per configuration.

    The first call reads and checks the file; the result is kept on ``cfg``
    (read-only), so the positions a run deploys are exactly those its
    :meth:`~duavnet.config.Config.config_hash` covers, even if the file
    changes afterwards. A relative path is relative to the working directory
    (:func:`~duavnet.config.load_config` has already made a path from a
    configuration file relative to that file's folder).

    A ``.npy`` file holds an array of shape ``(n_duavs, 3)``; any other file is
    CSV: one ``x,y,z`` row per dUAV, blank lines and ``#`` comments ignored.
    Every coordinate must be finite and within the zone, border included (the
    rule of :meth:`~duavnet.config.ZoneConfig.check_inside`).

    Args:
        cfg: Configuration with ``swarm.deployment = "file"``.

    Returns:
        Read-only array of shape ``(n_duavs, 3)`` (u).

    Raises:
        ConfigError: For ``swarm.deployment_file``: the file cannot be read, is
            not CSV/NPY, has the wrong number of rows or columns, or a
            coordinate is not a finite number within the zone. The message
            names the row and the coordinate.
    """
    cached = cfg.__dict__.get(_CACHE)
    if cached is not None:
        return cached
    text = cfg.swarm.deployment_file
    path = Path(text)
    n = cfg.swarm.n_duavs
    readable = "a readable CSV or .npy file of x,y,z rows"
    if not path.exists():
        raise ConfigError(_KEY, text, readable, "no such file")
    if path.is_dir():
        raise ConfigError(_KEY, text, readable, "it is a directory")
    if path.suffix.lower() == ".npy":
        pts, lines = _read_npy(text, path, readable), None
    else:
        pts, lines = _read_csv(text, path, readable, n)
    if pts.shape != (n, 3):
        raise ConfigError(_KEY, text, f"{n} rows of 3 coordinates (swarm.n_duavs = {n})",
                          f"the file has shape {pts.shape}")
    size = cfg.zone.size
    expected = (f"finite x,y,z rows within the zone, border included "
                f"(zone.size = {list(size)})")
    for i, row in enumerate(pts.tolist()):
        where = _row_label(i, None if lines is None else lines[i])
        for axis, c in zip("xyz", row, strict=True):
            if not math.isfinite(c):
                raise ConfigError(_KEY, text, expected, f"{where}: {axis} = {c} is not finite")
        why = cfg.zone.outside(row)
        if why:
            raise ConfigError(_KEY, text, expected, f"{where}: {why}")
    pts.flags.writeable = False
    object.__setattr__(cfg, _CACHE, pts)
    return pts


def positions_digest(cfg: Config) -> str:
    """``sha256:<hex>`` of the ``file`` positions (what ``config_hash`` covers).

    Args:
        cfg: Configuration with ``swarm.deployment = "file"``.

    Returns:
        The digest of the positions as little-endian float64, row-major.

    Raises:
        ConfigError: The file is invalid (see :func:`file_positions`).
    """
    pts = file_positions(cfg)
    blob = np.ascontiguousarray(pts, dtype="<f8").tobytes()
    return "sha256:" + hashlib.sha256(blob).hexdigest()


def _row_label(i: int, line: int | None) -> str:
    """``row 3``, or ``row 3 (line 5)`` when the file line differs (0-based row ``i``)."""
    return f"row {i + 1}" + ("" if line is None or line == i + 1 else f" (line {line})")


def _os_error(e: OSError) -> str:
    return (e.strerror or str(e)).rstrip(".")


def _read(text: str, path: Path, readable: str) -> bytes:
    """The file's bytes: a regular file of at most :data:`DEPLOYMENT_FILE_MAX` bytes."""
    try:
        return read_regular(path, DEPLOYMENT_FILE_MAX)
    except OSError as e:
        raise ConfigError(_KEY, text, readable, _os_error(e)) from None
    except ValueError as e:
        raise ConfigError(_KEY, text, readable, str(e)) from None


def _read_npy(text: str, path: Path, readable: str) -> np.ndarray:
    import io

    data = _read(text, path, readable)
    try:
        pts = np.load(io.BytesIO(data), allow_pickle=False)
    except (ValueError, EOFError) as e:
        raise ConfigError(_KEY, text, readable,
                          f"not a .npy array of numbers: {str(e).rstrip('.')}") from None
    if not isinstance(pts, np.ndarray) or pts.dtype.kind not in "iuf":
        kind = getattr(pts, "dtype", type(pts).__name__)
        raise ConfigError(_KEY, text, readable, f"the array holds {kind}, not real numbers")
    return pts.astype(float)


def _read_csv(text: str, path: Path, readable: str,
              n: int) -> tuple[np.ndarray, list[int]]:
    """Rows of a CSV file and the file line of each row (1-based)."""
    data = _read(text, path, readable)
    try:
        content = data.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise ConfigError(_KEY, text, readable,
                          f"byte {e.object[e.start]:#04x} at offset {e.start} is not UTF-8 "
                          "(a binary file? NPY files must end with .npy)") from None
    rows: list[list[float]] = []
    lines: list[int] = []
    for number, line in enumerate(content.splitlines(), start=1):
        data = line.split("#", 1)[0].strip()
        if not data:
            continue
        fields = [f.strip() for f in data.split(",")]
        where = _row_label(len(rows), number)
        if len(fields) != 3:
            raise ConfigError(_KEY, text, f"{n} rows of 3 comma-separated coordinates x,y,z",
                              f"{where} has {len(fields)} value(s): {data!r}")
        row = []
        for axis, f in zip("xyz", fields, strict=True):
            try:
                row.append(float(f))
            except ValueError:
                raise ConfigError(_KEY, text, "rows of numbers x,y,z",
                                  f"{where}: {axis} = {f!r} is not a number") from None
        rows.append(row)
        lines.append(number)
    return np.array(rows, dtype=float).reshape(-1, 3), lines
