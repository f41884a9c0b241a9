"""Sweep Bernoulli loss with the Python API and print a pandas summary.

Run: ``python examples/loss_sweep.py [--seeds N] [--max-time T]``.
"""

from __future__ import annotations

import argparse

import pandas as pd

from duavnet import load_config, run


def main() -> None:
    """Run the sweep and print one row per loss probability."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--max-time", type=float, default=20000.0)
    args = ap.parse_args()
    rows = []
    for p in (0.0, 0.1, 0.2, 0.3):
        for seed in range(args.seeds):
            cfg = load_config(overrides=[
                "channel.loss=bernoulli", f"channel.loss_p={p}", f"sim.max_time={args.max_time}",
            ], seed=seed)
            rows.append({"loss_p": p, **run(cfg)})
    df = pd.DataFrame(rows)
    table = df.groupby("loss_p").agg(
        runs=("seed", "size"),
        success_rate=("success", "mean"),
        mission_time_median=("mission_time", "median"),
        messages_per_duav=("messages", lambda s: s.mean() / df["n_duavs"].iloc[0]),
        dropped_lost=("dropped_lost", "mean"),
    )
    print(table.to_string())


if __name__ == "__main__":
    main()
