"""Report figures: numeric x in order, categorical x unjoined, intervals honest, units once."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import PNG

import duavnet.report.figures as figures
from duavnet.figures import NO_INTERVAL, axis_label, sweep_order


def table(xs, mt_mean, mt_lo, mt_hi, mt_n, success=None):
    k = len(xs)
    success = [1.0] * k if success is None else success
    return pd.DataFrame({
        "x": xs, "mt_mean": mt_mean, "mt_lo": mt_lo, "mt_hi": mt_hi, "mt_n": mt_n,
        "mt_median": mt_mean, "success_rate": success,
        "success_lo": [max(s - 0.1, 0) for s in success],
        "success_hi": [min(s + 0.1, 1) for s in success],
        "clusterless_mean": [1.0] * k, "clusterless_lo": [-3.0] * k,
        "clusterless_hi": [5.0] * k, "clusterless_n": mt_n,
        "sent_BEACON_per_duav": [100.0] * k,
    })


def mt_axes(fig):
    return next(a for a in fig.axes if a.get_title() == "mission time of successful runs")


def mean_line(ax):
    return ax.containers[0].lines[0]  # the errorbar's data line


def test_numeric_x_is_drawn_in_increasing_order(tmp_path):
    # the sensing study's order: the baseline 200 first, then 50, 100, 400
    t = table([200, 50, 100, 400], [1000, 4000, 2000, 900], [900, 3000, 1500, 800],
              [1100, 5000, 2500, 1000], [20, 20, 20, 20])
    sw = {"label": "sensing range (network loss-free)", "unit": "u"}
    path = figures.sweep_figure(sw, t, ["BEACON"], [], "t", tmp_path / "s.png")
    assert path.read_bytes()[:8] == PNG
    fig = figures.draw_sweep(sw, t, ["BEACON"], [], "t")
    line = mean_line(mt_axes(fig))
    assert list(line.get_xdata()) == [50, 100, 200, 400]
    assert list(line.get_ydata()) == [4000, 2000, 1000, 900]  # each y stays with its x
    assert line.get_linestyle() == "-"
    assert mt_axes(fig).get_xlabel() == "sensing range (network loss-free) [u]"


def test_categorical_x_is_points_not_lines():
    t = table(["balanced", "khopca"], [1300, 1100], [1200, 1000], [1400, 1200], [30, 30])
    ax = mt_axes(figures.draw_sweep({"label": "clustering protocol"}, t, ["BEACON"], [], "t"))
    assert mean_line(ax).get_linestyle() == "None"
    assert [tl.get_text() for tl in ax.get_xticklabels()] == ["balanced", "khopca"]
    median = next(ln for ln in ax.get_lines() if ln.get_label() == "median")
    assert median.get_linestyle() == "None"


def _bar_segments(container):
    """Lower and upper ends of each error bar of an errorbar container."""
    (bars,) = container.lines[2]
    return [(seg[0][1], seg[1][1]) for seg in bars.get_segments()]


def test_two_runs_per_point_give_no_interval_and_no_negative_time():
    # 2 successful runs: the t interval 1000 +- 12.7 * s / sqrt(2) reaches below 0
    t = table([10, 20, 30], [1000, 1200, 800], [-3000, -2000, 700], [5000, 4400, 900],
              [2, 2, 5])
    fig = figures.draw_sweep({"label": "number of dUAVs"}, t, ["BEACON"], [], "t")
    ax = mt_axes(fig)
    segs = _bar_segments(ax.containers[0])
    assert segs[0] == (1000, 1000) and segs[1] == (1200, 1200)  # not drawn: zero length
    assert segs[2] == (700, 900)
    assert NO_INTERVAL in [h.get_label() for h in ax.get_legend().legend_handles]
    clusterless = next(a for a in fig.axes if a.get_title() == "clusterless dUAVs")
    assert min(lo for lo, _ in _bar_segments(clusterless.containers[0])) >= 0  # clipped
    assert "(dUAVs)" not in clusterless.get_ylabel()


def test_verdict_figure_keeps_the_baseline_and_explains_its_lines(tmp_path):
    t = table([0.0, 0.5, 0.2], [1000, 3000, 1200], [900, 2500, 1100], [1100, 3500, 1300],
              [20, 20, 20], success=[1.0, 0.5, 0.95])
    sw = {"label": "dUAVs killed at t = 150 (highest ids)", "unit": "dUAVs"}
    path = figures.verdict_figure([sw], [t], "v", tmp_path / "v.png")
    assert path.read_bytes()[:8] == PNG
    a1, a2 = figures.draw_verdict([sw], [t], "v").axes[:2]
    assert a1.get_xlabel() == "dUAVs killed at t = 150 (highest ids)"
    assert list(mean_line(a2).get_xdata()) == [0.0, 0.2, 0.5]
    # relative to the baseline (x = 0, first in the table): +20 % and +200 %
    assert np.allclose(mean_line(a2).get_ydata(), [0.0, 20.0, 200.0])
    labels = [h.get_label() for h in a1.get_legend().legend_handles]
    assert "verdict threshold: baseline success - 10 percentage points" in labels
    rule = next(ln for ln in a1.get_lines() if ln.get_label().startswith("verdict"))
    assert rule.get_ydata()[0] == pytest.approx(90.0)


def test_axis_label_and_order_rules():
    assert axis_label("communication range", "u") == "communication range (u)"
    assert axis_label("number of dUAVs", "") == "number of dUAVs"
    assert axis_label("dUAVs killed at t = 150 (highest ids)", "dUAVs") == \
        "dUAVs killed at t = 150 (highest ids)"
    assert axis_label("monitoring feed delay (not a network condition)", "ticks") == \
        "monitoring feed delay (not a network condition) [ticks]"
    assert sweep_order([200, 50, 100, 400]) == [1, 2, 0, 3]
    assert sweep_order(["b", "a"]) == [0, 1]
    assert sweep_order([True, False]) == [0, 1]  # booleans are categories
    assert not math.isnan(figures.MIN_N_INTERVAL)


def test_report_figures_of_a_real_study_still_write(tmp_path):
    from duavnet.cli import main

    f = tmp_path / "s.toml"
    f.write_text("""
[study]
name = "fig"
seed = 2
runs = 2
max_time = 40
[base.swarm]
n_duavs = 4
[[sweeps]]
name = "range"
key = "channel.range"
values = [150, 60, 100]
[[sweeps]]
name = "protocol"
key = "protocol.name"
values = ["khopca", "balanced"]
""")
    assert main(["study", str(f), "--workers", "1", "--quiet", "--out", str(tmp_path / "o")]) == 0
    assert main(["report", str(tmp_path / "o"), "--out", str(tmp_path / "r")]) == 0
    pngs = sorted(Path(tmp_path / "r" / "figures").glob("*.png"))
    assert [p.name for p in pngs] == ["protocol.png", "range.png"]
    assert all(p.read_bytes()[:8] == PNG for p in pngs)
