"""Same seed and configuration -> identical record and trace, also across processes."""

from __future__ import annotations

import hashlib
import subprocess
import sys

import pandas as pd
import pyarrow.parquet as pq
import pytest

from duavnet.config import load_config
from duavnet.record import jsonable
from duavnet.simulation import run

OVR = ["sim.max_time=80", "channel.loss=bernoulli", "channel.loss_p=0.2"]


def _strip(rec):
    rec = jsonable(rec)  # NaN -> None, so that equal records compare equal
    rec.pop("wall_time_s")
    return rec


def test_same_seed_identical_record_in_process():
    a = run(load_config(overrides=OVR, seed=4))
    b = run(load_config(overrides=OVR, seed=4))
    assert _strip(a) == _strip(b)


def test_trace_identical_across_processes(tmp_path):
    paths = []
    for k in range(2):
        out = tmp_path / f"t{k}.parquet"
        cmd = [sys.executable, "-m", "duavnet.cli", "run", "--seed", "4", "--trace", str(out)]
        for o in OVR:
            cmd += ["--set", o]
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
        assert p.returncode == 0, p.stderr
        paths.append(out)
    a, b = (pq.read_table(p).to_pandas() for p in paths)
    pd.testing.assert_frame_equal(a, b)
    ea, eb = (pq.read_table(p.with_name(p.stem + ".events.parquet")).to_pandas() for p in paths)
    pd.testing.assert_frame_equal(ea, eb)
    digest = [hashlib.sha256(pd.util.hash_pandas_object(x).values.tobytes()).hexdigest()
              for x in (a, b)]
    assert digest[0] == digest[1]


def test_streams_are_independent():
    """Changing the loss draws must not move the deployment or the wobble."""
    from duavnet.simulation import Simulation

    a = Simulation(load_config(overrides=["channel.loss=none"], seed=3))
    b = Simulation(load_config(overrides=["channel.loss=bernoulli", "channel.loss_p=0.5"], seed=3))
    assert (a.kin.pos == b.kin.pos).all()
    assert (a.kin.noise.gradients == b.kin.noise.gradients).all()


def test_trace_content(tmp_path):
    out = tmp_path / "t.parquet"
    cfg = load_config(overrides=["sim.max_time=30"], seed=2)
    rec = run(cfg, trace=out)
    df = pq.read_table(out).to_pandas()
    n = cfg.swarm.n_duavs
    assert set(df.columns) >= {"t", "id", "kind", "x", "y", "z", "role", "cluster", "parent",
                               "phase"}
    assert df["t"].nunique() == int(rec["end_time"]) + 1  # t = 0 and every tick
    assert (df.groupby("t").size() == n + 1).all()
    assert (df.loc[df.kind == "muav", "role"] == "MUAV").all()


@pytest.mark.parametrize("every", [1, 3])
def test_a_shorter_run_is_a_prefix_of_a_longer_one(tmp_path, every):
    """``sim.max_time`` only cuts the run: nothing drawn or decided depends on it.

    The shorter run's trace is the longer one's up to the shorter run's end,
    except its final frame: the end of the run is always written, so with
    ``sim.trace_every = 3`` the shorter run has a frame at t = 40 that the
    longer one (frames 39, 42, ...) has not.
    """
    frames = {}
    for horizon in (40, 800):  # wobble tables of 5 and 9 lattice cells
        out = tmp_path / f"h{horizon}.parquet"
        run(load_config(overrides=[*OVR[1:], f"sim.max_time={horizon}",
                                   f"sim.trace_every={every}"], seed=5), trace=out)
        frames[horizon] = (pq.read_table(out).to_pandas(),
                           pq.read_table(out.with_name(out.stem + ".events.parquet")).to_pandas())
    (short, short_ev), (long_, long_ev) = frames[40], frames[800]
    assert short["t"].max() == 40.0 and long_["t"].max() > 40.0
    assert short["t"].nunique() == 40 // every + 1 + (40 % every != 0)
    body = short[short["t"] < 40.0].reset_index(drop=True)
    cut = long_[long_["t"] < 40.0].reset_index(drop=True)
    pd.testing.assert_frame_equal(body, cut)
    final = short[short["t"] == 40.0].reset_index(drop=True)
    if every == 1:
        pd.testing.assert_frame_equal(final, long_[long_["t"] == 40.0].reset_index(drop=True))
    else:
        assert not (long_["t"] == 40.0).any()
    cut_ev = long_ev[long_ev["t"] <= 40.0].reset_index(drop=True)
    pd.testing.assert_frame_equal(short_ev, cut_ev)
    assert len(long_ev) > len(cut_ev)  # the longer run went on


def _frames(cfg_overrides, seed, out):
    rec = run(load_config(overrides=cfg_overrides, seed=seed), trace=out)
    return rec, pq.read_table(out).to_pandas()


def test_sparse_trace_is_the_full_one_at_its_ticks_and_ends_with_the_run(tmp_path):
    """``sim.trace_every = 3`` samples the every-step trace, and its last frame is the end."""
    base = ["sim.max_time=40", "swarm.n_duavs=8"]
    _, full = _frames([*base, "sim.trace_every=1"], 2, tmp_path / "full.parquet")
    rec, sparse = _frames([*base, "sim.trace_every=3"], 2, tmp_path / "sparse.parquet")
    ticks = sorted(sparse["t"].unique())
    assert ticks == [*range(0, 40, 3), 40.0]  # 0, 3, ..., 39 and the end of the run
    assert ticks[-1] == rec["end_time"]
    pd.testing.assert_frame_equal(
        sparse, full[full["t"].isin(ticks)].reset_index(drop=True))


def test_sparse_trace_ends_when_the_muav_leaves(tmp_path):
    """A successful run's last frame is the step the mUAV left the zone at."""
    rec, df = _frames(["sim.max_time=200", "swarm.n_duavs=6", "muav.start=[499.0, 250.0, 250.0]",
                       "sim.trace_every=7", "muav.behaviour=drifter"], 1, tmp_path / "s.parquet")
    assert rec["success"] and rec["mission_time"] % 7 != 0
    assert sorted(df["t"].unique()) == [0.0, rec["mission_time"]]
    last = df[(df["kind"] == "muav") & (df["t"] == rec["mission_time"])]
    assert (last[["x", "y", "z"]].to_numpy() > 500).any()
