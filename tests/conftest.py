"""Shared test fixtures: small study definitions, static kinematics, one run's record,
synthetic study results for the report tests.

The builders are plain functions (importable as ``from conftest import ...`` where a
module-level helper needs them); the fixtures wrap them for ``tmp_path``.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import settings

from duavnet.config import load_config
from duavnet.kinematics import Kinematics
from duavnet.simulation import Simulation

# Property tests draw their examples from a fixed seed (derandomize), so that a run of the
# suite is reproducible and CI cannot fail on an example no earlier run drew. To search
# for new counterexamples, run with DUAVNET_HYPOTHESIS=explore (random examples, more of
# them); a counterexample found so becomes an explicit test.
settings.register_profile("reproducible", derandomize=True, print_blob=True)
settings.register_profile("explore", derandomize=False, max_examples=400, print_blob=True)
settings.load_profile(os.environ.get("DUAVNET_HYPOTHESIS", "reproducible"))

#: The loss sweep of the small studies: one point at Bernoulli loss 0.3 beside a 0.0 baseline.
LOSS_SWEEP = """
[[sweeps]]
name = "loss"
{label}baseline_x = 0.0
[[sweeps.points]]
x = 0.3
set = { "channel.loss" = "bernoulli", "channel.loss_p" = 0.3 }
"""


def study_toml(name: str = "tiny", *, seed: int, runs: int, max_time: float,
               n_duavs: int | None = 4, values: Sequence[float] | None = (60, 100),
               base_runs: int | None = None, fields: Sequence[str] | None = None,
               loss_sweep: bool = False, loss_label: str | None = None,
               kind: str | None = None, include_base: bool | None = None) -> str:
    """A small study definition: a ``channel.range`` sweep over ``values``, optionally loss.

    Args:
        name: ``study.name``.
        seed, runs, max_time: ``study.seed``, ``study.runs``, ``study.max_time``.
        n_duavs: ``base.swarm.n_duavs`` (None: no ``[base.swarm]`` table).
        values: The range sweep's values (None: no range sweep).
        base_runs: ``study.base_runs`` if given.
        fields: ``study.fields`` if given.
        loss_sweep: Add the Bernoulli loss sweep (:data:`LOSS_SWEEP`) last.
        loss_label: Its ``label``, if any.
        kind: ``study.kind`` if given.
        include_base: ``study.include_base`` if given.

    Returns:
        The TOML text; the last sweep is the loss sweep when there is one, so
        that an appended ``[[sweeps.points]]`` table extends it.
    """
    out = ["[study]", f'name = "{name}"']
    if kind is not None:
        out.append(f'kind = "{kind}"')
    out += [f"seed = {seed}", f"runs = {runs}", f"max_time = {max_time}"]
    if base_runs is not None:
        out.append(f"base_runs = {base_runs}")
    if include_base is not None:
        out.append(f"include_base = {str(include_base).lower()}")
    if fields is not None:
        out.append("fields = [" + ", ".join(f'"{f}"' for f in fields) + "]")
    if n_duavs is not None:
        out += ["", "[base.swarm]", f"n_duavs = {n_duavs}"]
    if values is not None:
        out += ["", "[[sweeps]]", 'name = "range"', 'key = "channel.range"',
                "values = [" + ", ".join(str(v) for v in values) + "]"]
    text = "\n".join(out) + "\n"
    if loss_sweep:
        label = f'label = "{loss_label}"\n' if loss_label else ""
        text += LOSS_SWEEP.replace("{label}", label)
    return text


@pytest.fixture
def study_file(tmp_path: Path) -> Callable[..., Path]:
    """Factory: ``study_file(filename="tiny.toml", **study_toml_args)`` writes it in tmp_path."""

    def write(filename: str = "tiny.toml", **kwargs: Any) -> Path:
        f = tmp_path / filename
        f.write_text(study_toml(**kwargs))
        return f

    return write


def make_kin(positions: Any, vmax: float = 1.0) -> Kinematics:
    """Static kinematics (no wobble, no separation) at ``positions``, top speed ``vmax``."""
    pos = np.asarray(positions, dtype=float)
    m = len(pos)
    return Kinematics(pos, eps=np.full(m, 1e-9), vmax=np.full(m, vmax),
                      wobble_radius=np.zeros(m), wobble_frequency=np.full(m, 0.01),
                      body_radius=0.0, separation_c=0.0, horizon=1000.0,
                      rng=np.random.default_rng(0))


def intruder_kin(duavs: Any, muav: Any, duav_speed: float = 0.0) -> Kinematics:
    """Kinematics without wobble of dUAVs (eps 40) and one resisting intruder last (eps 60).

    The dUAVs are pinned (speed 0) unless ``duav_speed`` is given; the intruder
    steers clear itself (no separation force for it).
    """
    pos = np.vstack([np.asarray(duavs, float).reshape(-1, 3), np.asarray(muav, float)[None]])
    m = len(pos)
    kin = Kinematics(pos, eps=np.r_[np.full(m - 1, 40.0), 60.0],
                     vmax=np.r_[np.full(m - 1, duav_speed), 0.75], wobble_radius=np.zeros(m),
                     wobble_frequency=np.full(m, 0.005), body_radius=10.0, separation_c=0.0,
                     horizon=5000.0, rng=np.random.default_rng(1))
    kin.steers_clear = m - 1
    return kin


def resister(*overrides: str) -> tuple[Any, Any]:
    """The configuration with ``overrides`` and its ``resister`` behaviour (the default)."""
    from duavnet.muav import BEHAVIOURS

    cfg = load_config(overrides=list(overrides))
    assert cfg.muav.behaviour == "resister"  # the default
    return cfg, BEHAVIOURS.get("resister")(cfg, np.random.default_rng(0))


def run_record(overrides: Sequence[str], seed: int, *, preset: str | None = None,
               drop: Sequence[str] = ("wall_time_s",)) -> tuple[Simulation, dict[str, Any]]:
    """Run the default mission with ``overrides``; the simulation and its record less ``drop``."""
    sim = Simulation(load_config(overrides=list(overrides), seed=seed, preset=preset))
    rec = sim.run()
    for key in drop:
        rec.pop(key)
    return sim, rec


# --------------------------------------------------------------------------- report results
#: The first bytes of every PNG file.
PNG = b"\x89PNG\r\n\x1a\n"

#: A paper study of two sweeps (12 runs a point) for the synthetic results of the report tests.
SYNTH_DEF = {
    "study": {"name": "synth", "kind": "paper", "seed": 1, "runs": 12, "max_time": 500.0,
              # sent_CUSTOM: a message kind no protocol registers, so only the runs can tell
              # whether it is recorded (it is not: the report says so)
              "fields": ["success", "mission_time", "clusterless_end", "sent_CUSTOM"]},
    "sweeps": [
        {"name": "n", "label": "number of dUAVs", "key": "swarm.n_duavs",
         "values": [10, 20, 30, 40],
         "paper": {"figure": "F", "claim": "time grows with n",
                   "checks": [{"metric": "mission_time", "expect": "increasing"},
                              {"metric": "clusterless_end", "expect": "flat"}]}},
        {"name": "eps", "label": "dUAV collision threshold", "unit": "u", "key": "swarm.eps_d",
         "values": [30, 40, 50, 70],
         "paper": {"figure": "G", "claim": "fails above 60",
                   "checks": [{"metric": "success", "expect": "fails_above", "at": 60}]}},
    ],
}


def synth_results(tmp_path: Path, definition: dict | None = None) -> tuple[Path, Any]:
    """A results directory with synthetic rows written by the real storage code.

    Args:
        tmp_path: Where the directory ``res`` is made.
        definition: The study (default :data:`SYNTH_DEF`).

    Returns:
        The directory and its rows as a pandas DataFrame.
    """
    import pandas as pd

    from duavnet.study import MANIFEST, RUNS_DIR, parse_study, write_row

    study = parse_study(definition or SYNTH_DEF, "synth.toml")
    out = tmp_path / "res"
    (out / RUNS_DIR).mkdir(parents=True)
    (out / MANIFEST).write_text(json.dumps({
        "format": 1, "study": study.to_dict(), "sessions": [{"wall_s": 12.5, "workers": 2}],
        "cpu_count": 2}))
    rng = np.random.default_rng(5)
    rows = []
    for p in study.points:
        cfg = study.config(p)
        n, eps = cfg.swarm.n_duavs, cfg.swarm.eps_d
        p_succ = 0.05 if eps > 60 else 0.9 - 2 * cfg.channel.loss_p
        for r in range(study.runs_of(p.id)):
            if r == 11 and p.index == 1:
                row = {"point": p.id, "point_index": p.index, "point_label": p.label,
                       "run_index": r, "seed": r, "status": "error", "error": "Boom: x",
                       "success": False, "config_hash": p.id, "wall_time_s": 0.1}
            else:
                ok = bool(rng.random() < p_succ)
                row = {"point": p.id, "point_index": p.index, "point_label": p.label,
                       "run_index": r, "seed": r, "status": "ok", "error": "",
                       "config_hash": p.id, "n_duavs": n, "success": ok,
                       "mission_time": float(300 + 5 * n + rng.normal(0, 20)) if ok else math.nan,
                       "clusterless_end": float(rng.integers(0, 3)),
                       "messages": int(100 * n + rng.integers(0, 50)),
                       "sent_BEACON": int(80 * n), "sent_CM": int(rng.integers(0, 40)),
                       "sent_JOIN_REQ": 0, "dropped_lost": int(rng.integers(0, 9)),
                       "wall_time_s": 0.5}
            rows.append(row)
            write_row(out / RUNS_DIR, row)
    return out, pd.DataFrame(rows)
