"""README snapshot grid: time order, honest captions; the footer says what it counts."""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

import numpy as np
from replay_fixtures import write_scenario_trace

from duavnet.replay import load_trace
from duavnet.snapshot import ROLE_CH, draw_frame, resolve_at

ROOT = Path(__file__).resolve().parents[1]


def _make_images():
    spec = importlib.util.spec_from_file_location("make_images",
                                                  ROOT / "docs" / "images" / "make_images.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_snapshot_block_is_in_time_order():
    mi = _make_images()
    block = mi.snapshot_block([("clustering", 1.0, "chase"), ("formation", 331.0, "escort"),
                               ("chase", 103.0, "chase"), ("escort", 680.0, "escort")])
    assert re.findall(r"\*\*(\w+)\*\* at t = (\d+)", block) == [
        ("clustering", "1"), ("chase", "103"), ("formation", "331"), ("escort", "680")]
    assert "**formation** at t = 331: the first moment one cluster holds more than half of " \
           "the living dUAVs (main CH: escort)" in block
    assert block.startswith(mi.BEGIN) and block.endswith(mi.END)


def test_readme_grid_is_in_time_order_and_names_existing_pictures():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    mi = _make_images()
    block = readme[readme.index(mi.BEGIN):readme.index(mi.END)]
    captions = re.findall(r"\*\*(\w+)\*\* at t = ([\d.]+)", block)
    images = re.findall(r"!\[(\w+) at t = ([\d.]+)\]\(docs/images/snapshot-(\w+)\.png\)", block)
    assert sorted(p for p, _ in captions) == sorted(mi.PHASES)
    ticks = [float(t) for _, t in captions]
    assert ticks == sorted(ticks)  # a time sequence reads left to right, top to bottom
    assert sorted((p, t) for p, t, _ in images) == sorted(captions)
    assert all(p == f for p, _, f in images)
    assert all((ROOT / "docs" / "images" / f"snapshot-{p}.png").is_file() for p, _ in captions)


def test_snapshot_footer_counts_clusters_and_the_heads_it_draws(tmp_path):
    data = load_trace(write_scenario_trace(tmp_path / "run.parquet"))
    for at in ("clustering", "chase"):
        f, label = resolve_at(data, at)
        fig = draw_frame(data, f, label)
        footer = fig.texts[0].get_text()
        n_cl = int((data.cluster_sizes()[f] >= 2).sum())
        n_ch = int(np.count_nonzero(data.role[f, : data.n_duavs] == ROLE_CH))
        assert f"clusters of 2 or more UAVs: {n_cl}" in footer
        assert f"cluster heads drawn: {n_ch} (a lone CH is a cluster of one)" in footer
