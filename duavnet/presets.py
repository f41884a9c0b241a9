"""Named presets: whole alternative models, reachable by name.

A preset is a set of configuration overrides applied before a ``--config``
file and ``--set`` overrides (``duavnet run --preset literal``,
``load_config(preset="literal")``).

- ``literal``: the model as first implemented from SPEC 3-11 before revision 2
  (SPEC 13, commit 4253393): the drifting mUAV moved by separation, every
  clusterless dUAV chasing alone, a lone parent-less dUAV hovering, the chase
  cap kept during escort (CH at its pole), a neighbour timeout of 3 beacons and
  no branch repair (``protocol.repair_branches``, added later). With it, the
  record of a seed is the one of 4253393 (the new record fields aside).
  Revision 3's keys are pinned to revision 2's values, which the first model
  had (``muav.border_margin`` matters only for ``resister``).
- ``revision2``: the defaults before revision 3 (the trap): dUAVs avoid the
  intruder by the separation force alone (``swarm.avoidance = "separation"``)
  and the intruder stops its own outward motion within ``eps_m`` of a face
  (``muav.border_margin = "threshold"``).
"""

from __future__ import annotations

from typing import Any

from duavnet.errors import UnknownNameError
from duavnet.registry import suggest

#: The first model's own settings (before revision 2); a study point with all of them is
#: recognised as the ``literal`` preset also in results stored before revision 3.
LITERAL_CORE: dict[str, Any] = {
    "muav.behaviour": "drifter",
    "mission.clusterless_chase": True,
    "mission.escort_formation": "cap",
    "mission.standoff": 0.0,
    "protocol.neighbor_timeout": 3.0,
    "protocol.repair_branches": False,
}

#: Revision 3's keys at their revision-2 values.
REVISION2: dict[str, Any] = {
    "swarm.avoidance": "separation",
    "muav.border_margin": "threshold",
}

#: Preset name -> dotted overrides.
PRESETS: dict[str, dict[str, Any]] = {
    "literal": {**LITERAL_CORE, **REVISION2},
    "revision2": dict(REVISION2),
}


def preset_overrides(name: str) -> list[tuple[str, Any]]:
    """The ``(dotted key, value)`` overrides of preset ``name``.

    Raises:
        UnknownNameError: ``name`` is not a preset (with a suggestion).
    """
    if name not in PRESETS:
        raise UnknownNameError("--preset", name, f"one of {sorted(PRESETS)}",
                               suggest(name, sorted(PRESETS)))
    return list(PRESETS[name].items())
