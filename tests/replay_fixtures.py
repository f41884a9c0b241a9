"""Synthetic duavnet traces with exactly the trace schema, and known answers.

The scenario of :func:`write_scenario_trace` (8 dUAVs, ids 0..7, mUAV id 8):

- t < 10: every dUAV a parent-less UAV in phase "cluster".
- t = 10: dUAV 0 becomes CH.  t = 15: 1 joins 0.
- t = 20: dUAV 4 becomes CH.  t = 25: 5 joins 4 (two clusters of two).
- t = 40: 2 joins 0, 6 joins 5 (chain).  t = 50: 3 joins 1 (cluster 0 holds 4 = half).
- t = 60: CH 4 merges into 0 as a branch root: cluster 0 holds 7 of 8 (formation).
- t = 70: dUAV 7 (a parent-less UAV) is killed.
- t = 80: cluster 0 enters phase "chase".
- t = 110: 6 drops out (parent-less); t = 130: 6 rejoins under 2.
- t = 300 .. end: phase "escort", the mUAV is pushed along +y.

Known answers (hand-derived from the list above, not from duavnet code):
first CH 10; "clustering" 25 (earliest frame with the most clusters of >= 2
UAVs before formation); "formation" 60; "chase" 230 (membership of the largest
cluster last changed at 130, settled after 100 ticks); "escort" 350 (middle of
300..400 when the trace ends at 400).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

N = 8
EXPECTED = {"first_ch": 10.0, "clustering": 25.0, "formation": 60.0, "chase": 230.0,
            "escort": 350.0}
CONFIG_HASH = "feedfacecafe0001"
SEED = 7
ZONE = [500.0, 500.0, 500.0]


def _meta(n: int, zone: list[float] | None = None) -> dict:
    zone = zone or ZONE
    return {
        "version": 1,
        "config": {"zone": {"size": zone}, "swarm": {"n_duavs": n, "body_radius": 10.0,
                                                     "eps_d": 40.0},
                   "muav": {"eps_m": 60.0}, "sim": {"seed": SEED, "trace_every": 1}},
        "config_hash": CONFIG_HASH,
        "seed": SEED,
        "zone": zone,
        "n_duavs": n,
        "record": {"seed": SEED, "success": True, "mission_time": 400.0},
    }


def _state(i: int, t: float) -> tuple[str, int, int, str]:
    """(role, cluster, parent, phase) of dUAV i at tick t in the scenario."""
    phase = "cluster" if t < 80 else ("chase" if t < 300 else "escort")
    if i == 0:
        return ("CH", 0, -1, phase) if t >= 10 else ("UAV", -1, -1, "cluster")
    if i == 7:
        return ("DEAD", -1, -1, "cluster") if t >= 70 else ("UAV", -1, -1, "cluster")
    if i == 4:
        if t >= 60:
            return "DUAV", 0, 0, phase
        return ("CH", 4, -1, "cluster") if t >= 20 else ("UAV", -1, -1, "cluster")
    joins = {1: (15, 0), 2: (40, 0), 3: (50, 1), 5: (25, 4), 6: (40, 5)}
    t_join, par = joins[i]
    if t < t_join:
        return "UAV", -1, -1, "cluster"
    if i == 6 and 110 <= t < 130:
        return "UAV", -1, -1, "cluster"
    if i == 6 and t >= 130:
        par = 2
    if t >= 60 or i in (1, 2, 3):
        return "DUAV", 0, par, phase
    return "DUAV", 4, par, "cluster"


def _append(cols: dict[str, list], t: float, i: int, kind: str, p: np.ndarray, role: str,
            cl: int, par: int, ph: str, w_k: int) -> None:
    """Append one UAV's row at time ``t`` to the column lists."""
    for key, value in (("t", t), ("id", i), ("kind", kind), ("x", p[0]), ("y", p[1]),
                       ("z", p[2]), ("role", role), ("cluster", cl), ("parent", par),
                       ("w_b", 0 if par < 0 else 1), ("w_k", w_k), ("phase", ph)):
        cols[key].append(value)


def _write_events(path: Path) -> None:
    """Write the scenario's events beside ``path`` (``*.events.parquet``)."""
    ev = [(10.0, "ch_elected", 0, {}), (15.0, "join", 1, {"parent": 0}),
          (60.0, "merge", 4, {"into": 0}), (70.0, "kill", 7, {"fault": "kill"}),
          (300.0, "escort_start", 0, {})]
    ev += [(0.5 + k * 0.1, "beacon", k % N, {}) for k in range(4000)]
    ev_table = pa.table({
        "t": pa.array([e[0] for e in ev], pa.float64()),
        "kind": pa.array([e[1] for e in ev], pa.string()),
        "node": pa.array([e[2] for e in ev], pa.int32()),
        "detail": pa.array([json.dumps(e[3]) for e in ev], pa.string()),
    })
    pq.write_table(ev_table, path.with_name(path.stem + ".events.parquet"))


def write_scenario_trace(
    path: Path, *, t_end: float = 400.0, every: float = 1.0, events: bool = True,
    meta: dict | None = None,
) -> Path:
    """Write the scenario above to ``path`` (and ``*.events.parquet``)."""
    ts = np.arange(0.0, t_end + 1e-9, every)
    m = N + 1
    rng = np.random.default_rng(3)
    start = np.column_stack([rng.uniform(50, 450, N), rng.uniform(0, 50, N),
                             rng.uniform(50, 450, N)])
    ang = np.linspace(0, 2 * np.pi, N, endpoint=False)
    offsets = np.column_stack([120 * np.cos(ang), -60 - 20 * np.sin(ang), 120 * np.sin(ang)])
    cols: dict[str, list] = {k: [] for k in
                             ("t", "id", "kind", "x", "y", "z", "role", "cluster", "parent",
                              "w_b", "w_k", "phase")}
    for t in ts:
        muav = np.array([250.0, 250.0 + max(0.0, t - 300) * 2.6, 250.0 + 20 * np.sin(t / 40)])
        for i in range(N):
            role, cl, par, ph = _state(i, t)
            s = min(1.0, max(0.0, (t - 80) / 170))
            tt = min(t, 70.0) if i == 7 else t
            s = 0.0 if i == 7 else s
            p = start[i] * (1 - s) + (muav + offsets[i]) * s
            p = p + 5 * np.sin(tt / 17 + i)
            _append(cols, t, i, "duav", p, role, cl, par, ph, 16 if role == "CH" else 0)
        _append(cols, t, N, "muav", muav, "MUAV", -1, -1, "", 0)
    assert len(cols["t"]) == len(ts) * m
    table = _table(cols, meta or _meta(N))
    path.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(table, path)
    if events:
        _write_events(path)
    return path


def _table(cols: dict, meta: dict) -> pa.Table:
    schema = pa.schema([
        ("t", pa.float64()), ("id", pa.int32()), ("kind", pa.string()),
        ("x", pa.float32()), ("y", pa.float32()), ("z", pa.float32()),
        ("role", pa.string()), ("cluster", pa.int32()), ("parent", pa.int32()),
        ("w_b", pa.int16()), ("w_k", pa.int32()), ("phase", pa.string()),
    ])
    arrays = [pa.array(np.asarray(cols[f.name]), f.type) if f.type != pa.string()
              else pa.array(list(cols[f.name]), pa.string()) for f in schema]
    return pa.Table.from_arrays(arrays, schema=schema).replace_schema_metadata(
        {"duavnet": json.dumps(meta)})


def write_long_trace(
    path: Path, *, n: int = 20, ticks: int = 20000
) -> tuple[Path, np.ndarray]:
    """A long trace (one frame per tick): CH 0, everyone else on three branches.

    Returns the path and the positions, shape (ticks + 1, n + 1, 3).
    """
    ts = np.arange(ticks + 1, dtype=np.float64)
    m = n + 1
    f = ts.shape[0]
    rng = np.random.default_rng(5)
    steps = rng.normal(0, 0.8, size=(f, m, 3)).astype(np.float32)
    pos = 250 + np.cumsum(steps, axis=0)
    ids = np.tile(np.arange(m, dtype=np.int32), f)
    role = np.array(["CH"] + ["DUAV"] * (n - 1) + ["MUAV"])
    parent = np.array([-1] + [0 if i <= 3 else i - 3 for i in range(1, n)] + [-1], np.int32)
    cluster = np.array([0] * n + [-1], np.int32)
    phase = np.array(["chase"] * n + [""])
    cols = {
        "t": np.repeat(ts, m), "id": ids, "kind": np.tile(np.array(["duav"] * n + ["muav"]), f),
        "x": pos[:, :, 0].ravel(), "y": pos[:, :, 1].ravel(), "z": pos[:, :, 2].ravel(),
        "role": np.tile(role, f), "cluster": np.tile(cluster, f), "parent": np.tile(parent, f),
        "w_b": np.zeros(f * m, np.int16), "w_k": np.zeros(f * m, np.int32),
        "phase": np.tile(phase, f),
    }
    schema = pa.schema([
        ("t", pa.float64()), ("id", pa.int32()), ("kind", pa.string()),
        ("x", pa.float32()), ("y", pa.float32()), ("z", pa.float32()),
        ("role", pa.string()), ("cluster", pa.int32()), ("parent", pa.int32()),
        ("w_b", pa.int16()), ("w_k", pa.int32()), ("phase", pa.string()),
    ])
    table = pa.Table.from_arrays([pa.array(cols[fl.name], fl.type) for fl in schema],
                                 schema=schema)
    table = table.replace_schema_metadata({"duavnet": json.dumps(_meta(n))})
    pq.write_table(table, path)
    return path, pos


CHROMIUM = "/usr/bin/chromium"
CHROMEDRIVER = "/usr/bin/chromedriver"


def chromium_available() -> str:
    """Return "" if headless Chromium can be used, else the reason it cannot."""
    import os

    for exe in (CHROMIUM, CHROMEDRIVER):
        if not os.access(exe, os.X_OK):
            return f"{exe} not installed (apt-get install chromium chromium-driver)"
    try:
        import selenium  # noqa: F401
    except ImportError:
        return "selenium is not installed"
    return ""


def chromium_driver(user_data_dir: Path, width: int = 1280, height: int = 800):
    """A headless Chromium WebDriver that never touches the network on its own."""
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-quic",
                "--no-first-run", "--disable-background-networking",
                "--disable-component-update", "--disable-sync", "--disable-dev-shm-usage",
                "--disable-extensions", "--disable-default-apps", "--mute-audio",
                f"--window-size={width},{height}", f"--user-data-dir={user_data_dir}"):
        opts.add_argument(arg)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    return webdriver.Chrome(service=Service(executable_path=CHROMEDRIVER), options=opts)
