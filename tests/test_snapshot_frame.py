"""The snapshot decides before it draws: colours, links, tracks, box, caption."""

from __future__ import annotations

import numpy as np
import pytest
from replay_fixtures import N, write_scenario_trace

from duavnet.replay import load_trace
from duavnet.snapshot import (
    PALETTE,
    TRAIL_TICKS,
    branch_links,
    cluster_colours,
    frame_footer,
    frame_title,
    frame_view,
    intruder_tracks,
    view_box,
    zone_edges,
)


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    return load_trace(write_scenario_trace(tmp_path_factory.mktemp("snap") / "run.parquet"),
                      events=False)


def test_cluster_colours_rank_by_size_then_by_lower_head_id():
    eff = np.array([3, 3, 1, 1, 5, 5, 5, -1])
    assert cluster_colours(eff) == {5: PALETTE[0], 1: PALETTE[1], 3: PALETTE[2]}
    many = np.arange(len(PALETTE) + 2)  # every UAV its own cluster: the palette cycles
    assert cluster_colours(many)[len(PALETTE)] == PALETTE[0]


def test_zone_edges_are_the_twelve_axis_parallel_edges_of_the_box():
    zone = np.array([500.0, 300.0, 200.0])
    edges = zone_edges(zone)
    assert len(edges) == 12
    lengths = sorted(float(np.abs(a - b).sum()) for a, b in edges)
    assert lengths == [200.0] * 4 + [300.0] * 4 + [500.0] * 4
    assert all(np.count_nonzero(a != b) == 1 for a, b in edges)


def test_links_and_colours_at_tick_50(data):
    # t = 50: cluster 0 = {0, 1, 2, 3} (3 under 1), cluster 4 = {4, 5, 6} (6 under 5)
    f = data.frame_at(50.0)
    view = frame_view(data, f)
    assert (view.n, view.m) == (N, N + 1)
    assert view.colour == {0: PALETTE[0], 4: PALETTE[1]}
    segs, cols = branch_links(data, f, view)
    got = {(int(np.flatnonzero((data.pos[f] == s[0]).all(axis=1))[0]),
            int(np.flatnonzero((data.pos[f] == s[1]).all(axis=1))[0])): c
           for s, c in zip(segs, cols, strict=True)}
    assert got == {(1, 0): PALETTE[0], (2, 0): PALETTE[0], (3, 1): PALETTE[0],
                   (5, 4): PALETTE[1], (6, 5): PALETTE[1]}


def test_caption_and_title_at_tick_50_and_after_the_kill(data):
    f = data.frame_at(50.0)
    assert frame_footer(data, f, 0) == (
        "clusters of 2 or more UAVs: 2   cluster heads drawn: 2 (a lone CH is a cluster of "
        "one)\nlargest: CH 0, 4 UAVs   alive dUAVs: 8/8")
    assert frame_title(data, f, "formation").startswith("Formation: tick 50, phase cluster\n")
    assert frame_title(data, f, "tick").startswith("Snapshot: tick 50,")
    g = data.frame_at(75.0)  # 7 died at 70; 4 merged into 0 at 60: one cluster of 7
    assert frame_footer(data, g, 0).endswith("largest: CH 0, 7 UAVs   alive dUAVs: 7/8")


def test_intruder_track_covers_the_trail_and_the_box_holds_everyone(data):
    f = data.n_frames - 1  # t = 400: the trail starts at 400 - TRAIL_TICKS
    (track,) = intruder_tracks(data, f)
    first = int(np.searchsorted(data.ticks, data.ticks[f] - TRAIL_TICKS))
    np.testing.assert_array_equal(track, data.pos[first:f + 1, N])
    view = frame_view(data, f)
    lo, hi = view_box(view, data.zone)
    pts = data.pos[f][view.present]
    assert (lo <= 0).all() and (hi >= data.zone).all()
    assert (pts >= lo).all() and (pts <= hi).all()
