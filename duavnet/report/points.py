"""The points of a study (manifest form): their overrides and effective settings."""

from __future__ import annotations

from typing import Any


def _point(study: dict[str, Any], pid: str) -> dict[str, Any]:
    """The point ``pid`` of the study (a stand-in without overrides if unknown)."""
    for p in study["points"]:
        if p["id"] == pid:
            return p
    return {"id": pid, "label": pid, "overrides": []}


def setting(study: dict[str, Any], pid: str, key: str) -> Any:
    """The value of dotted ``key`` at point ``pid``: its override, else the base config's.

    Returns:
        The value, or None if neither the point nor the base configuration has it.
    """
    over = dict(map(tuple, _point(study, pid)["overrides"]))
    return over[key] if key in over else base_setting(study, key)


def base_setting(study: dict[str, Any], key: str) -> Any:
    """The value of dotted ``key`` in the study's base configuration (None if absent)."""
    section, _, name = key.partition(".")
    return (study.get("base_config") or {}).get(section, {}).get(name)


def sensed_points(study: dict[str, Any]) -> frozenset[str]:
    """Ids of the points whose dUAVs sense the mUAV themselves (``monitor.source = "sensed"``)."""
    base = (study.get("base_config") or {}).get("monitor", {}).get("source", "global")
    return frozenset(p["id"] for p in study["points"]
                     if dict(map(tuple, p["overrides"])).get("monitor.source", base) == "sensed")


def has_baseline(study: dict[str, Any], sweep: dict[str, Any]) -> bool:
    """The sweep's first point is the study's base point (its ``baseline_x``)."""
    bp = study.get("base_point")
    return bool(bp) and bool(sweep["point_ids"]) and sweep["point_ids"][0] == bp
