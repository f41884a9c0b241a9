"""Atomic file replacement: write beside the target, then rename over it.

A reader (or a study resumed after a crash) sees either the old file or the
complete new one, never a half-written one. Temporary files are named
``.tmp-<pid>-<name>`` in the target's directory, so a killed writer's leftovers
can be recognised (``duavnet study`` removes them on resume).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path


def atomic_write(path: Path, write: Callable[[Path], None], *, fsync: bool = False) -> None:
    """Replace ``path`` with what ``write(tmp)`` writes to a temporary file beside it.

    Args:
        path: The file to create or replace.
        write: Writes the whole content to the path it is given.
        fsync: Flush the content to the disk before the rename (durable
            against a machine crash, not only a killed process).
    """
    tmp = path.with_name(f".tmp-{os.getpid()}-{path.name}")
    try:
        write(tmp)
        if fsync:
            with open(tmp, "rb+") as fh:
                os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def atomic_write_bytes(path: Path, data: bytes, *, fsync: bool = False) -> None:
    """:func:`atomic_write` of ``data``."""
    atomic_write(path, lambda p: p.write_bytes(data), fsync=fsync)
