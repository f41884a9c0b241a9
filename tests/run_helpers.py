"""Whole runs for the tests that compare a fast path with its reference path.

Each such test runs one configuration twice (fast path on and off) and
requires the same record and the same trace tables.
"""

from __future__ import annotations

import pyarrow.parquet as pq

from duavnet.config import load_config
from duavnet.simulation import run
from duavnet.trace import EVENTS_SUFFIX


def traced_run(tmp_path, name: str, overrides: list[str], seed: int,
               preset: str | None = None, trace_every: int = 3) -> tuple[dict, list[dict]]:
    """Run with a trace; return the record (less ``wall_time_s``) and both trace tables."""
    path = tmp_path / f"{name}.parquet"
    cfg = load_config(overrides=[*overrides, f"sim.trace_every={trace_every}"], seed=seed,
                      preset=preset)
    rec = run(cfg, trace=path)
    rec.pop("wall_time_s")
    tables = []
    for p in (path, path.with_name(path.name[:-len(".parquet")] + EVENTS_SUFFIX)):
        t = pq.read_table(p)
        tables.append({c: t.column(c).to_pylist() for c in t.column_names})
    return rec, tables


def differing_keys(a: dict, b: dict) -> list[str]:
    """The keys of record ``a`` whose values differ in ``b`` (NaN equals NaN)."""
    return [k for k in a if not (a[k] == b[k] or (a[k] != a[k] and b[k] != b[k]))]
