"""The flat run record (SPEC 12): one pandas row, or one JSON object.

Every record has the same keys whatever happened in the run (NaN where a value
is undefined, e.g. ``mission_time`` of a failed run), so that records of many
runs form one DataFrame with a stable schema.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

from duavnet.messages import MESSAGE_SIZES
from duavnet.network import DROP_CAUSES

if TYPE_CHECKING:
    from duavnet.simulation import Simulation


def build_record(sim: Simulation) -> dict[str, Any]:
    """Collect the record of a finished run.

    Args:
        sim: The simulation after :meth:`~duavnet.simulation.Simulation.run`.

    Returns:
        Flat mapping of field name to int, float, bool or str.
    """
    cfg = sim.cfg
    c = sim.network.counters
    rec: dict[str, Any] = {
        "seed": cfg.sim.seed,
        "config_hash": cfg.config_hash(),
        "n_duavs": cfg.swarm.n_duavs,
        "success": bool(sim.success),
        "mission_time": float(sim.mission_time),
        "end_time": float(sim.env.now),
    }
    for obs in sim.observers:
        rec.update(obs.record())
    kinds = sorted(set(MESSAGE_SIZES) | set(c.sent))
    rec["messages"] = int(sum(c.sent.values()))
    rec["messages_delivered"] = int(sum(c.delivered.values()))
    rec["messages_dropped"] = int(sum(c.dropped.values()))
    rec["bytes_sent"] = int(sum(c.bytes_sent.values()))
    by_cause = c.dropped_by_cause()
    for cause in DROP_CAUSES:
        rec[f"dropped_{cause}"] = int(by_cause.get(cause, 0))
    for k in kinds:
        rec[f"sent_{k}"] = int(c.sent.get(k, 0))
        rec[f"delivered_{k}"] = int(c.delivered.get(k, 0))
        rec[f"bytes_{k}"] = int(c.bytes_sent.get(k, 0))
        for cause in DROP_CAUSES:
            rec[f"dropped_{k}_{cause}"] = int(c.dropped.get((k, cause), 0))
    rec["events"] = int(sim.env.events_processed)
    rec["wall_time_s"] = float(sim.wall_time_s)
    return rec


def jsonable(rec: dict[str, Any]) -> dict[str, Any]:
    """Replace NaN/inf by None so the record is valid JSON."""
    out: dict[str, Any] = {}
    for k, v in rec.items():
        if isinstance(v, float) and not math.isfinite(v):
            out[k] = None
        else:
            out[k] = v
    return out
