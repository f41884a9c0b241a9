"""Static 3-D pictures of one moment of a run, like the paper's Figs. 2-5.

:func:`write_snapshot` draws one trace frame with matplotlib (Agg, no display):
cluster heads black, members coloured by cluster, parent-less UAVs hollow, dead
dUAVs grey crosses, the mUAV as a red sphere with its last 500 ticks of track,
branch links child -> parent and the flight-zone box. With several intruders
(``muav.count > 1``) every intruder is drawn and numbered, with its track, and a
dashed line in its cluster's colour joins every cluster head to the intruder it
chases. The title names the tick, the phase,
the configuration hash and the seed.

The moment is a tick number or a phase name, resolved by :func:`resolve_at`
(the rules are documented there and in ``docs/model.md``).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from duavnet.errors import TraceError
from duavnet.registry import suggest
from duavnet.replay import (
    ROLE_CH,
    ROLE_DEAD,
    ROLE_DUAV,
    ROLE_MUAV,
    ROLE_UAV,
    TraceData,
    load_trace,
)
from duavnet.trace import check_picture_out

if TYPE_CHECKING:
    from matplotlib.figure import Figure

#: Phase names accepted by ``at``, with aliases, mapped to their canonical name.
PHASE_ALIASES: dict[str, str] = {
    "clustering": "clustering", "cluster": "clustering",
    "formation": "formation",
    "chase": "chase", "chasing": "chase",
    "escort": "escort", "escorting": "escort",
}
#: The membership of the largest cluster must be unchanged this long for the
#: "chase" snapshot to count the formation as settled (tick).
SETTLE_TICKS = 100.0

#: Length of the mUAV track drawn behind it (tick).
TRAIL_TICKS = 500.0

_TITLES = {
    "clustering": "Clustering", "formation": "Formation", "chase": "Chasing",
    "escort": "Escorting",
}


def _phase_frames(data: TraceData, name: str) -> np.ndarray:
    code = data.phase_code(name)
    if code < 0:
        return np.zeros(data.n_frames, dtype=bool)
    return data.display_phase() == code


def _seen_phases(data: TraceData) -> str:
    codes = np.unique(data.display_phase())
    names = [data.phase_names[c] for c in codes if data.phase_names[c]]
    return ", ".join(names) or "none"


def formation_frame(data: TraceData) -> int | None:
    """First frame where one cluster holds more than half of the living dUAVs.

    Args:
        data: The loaded trace.

    Returns:
        The frame index, or None if no cluster ever holds a majority.
    """
    _, size = data.largest_cluster()
    duav_roles = data.role[:, : data.n_duavs]
    alive = ((duav_roles > 0) & (duav_roles != ROLE_DEAD)).sum(axis=1)
    ok = (size >= 2) & (2 * size > alive)
    hits = np.flatnonzero(ok)
    return int(hits[0]) if hits.size else None


def clustering_frame(data: TraceData) -> int | None:
    """An early clustering frame: the one showing the most clusters before formation.

    Among the frames from the first cluster head up to (not including) the
    formation frame, the earliest one with the most clusters of two or more
    UAVs; if no such cluster exists then, the first frame with a cluster head.

    Args:
        data: The loaded trace.

    Returns:
        The frame index, or None if no cluster head ever appears.
    """
    has_ch = (data.role[:, : data.n_duavs] == ROLE_CH).any(axis=1)
    first = np.flatnonzero(has_ch)
    if not first.size:
        return None
    start = int(first[0])
    form = formation_frame(data)
    stop = form if form is not None and form > start else data.n_frames
    if form is not None and form <= start:
        return start
    n_clusters = (data.cluster_sizes()[start:stop] >= 2).sum(axis=1)
    if n_clusters.max() == 0:
        return start
    return start + int(np.argmax(n_clusters))


def _membership_age(data: TraceData) -> np.ndarray:
    """Ticks since the member set of the largest cluster last changed, per frame."""
    head, _ = data.largest_cluster()
    eff = data.effective_cluster()
    age = np.zeros(data.n_frames)
    since = data.ticks[0]
    prev: bytes | None = None
    for f in range(data.n_frames):
        key = b"" if head[f] < 0 else np.packbits(eff[f] == head[f]).tobytes() + bytes(
            [head[f] & 0xFF, (head[f] >> 8) & 0xFF]
        )
        if key != prev:
            since = data.ticks[f]
            prev = key
        age[f] = data.ticks[f] - since
    return age


def chase_frame(data: TraceData, settle_ticks: float = SETTLE_TICKS) -> int | None:
    """First chase frame with a settled formation.

    The largest cluster's CH is in phase ``chase``, the formation frame has
    been reached, and the set of UAVs in the largest cluster (and its head)
    has not changed for ``settle_ticks``. If no frame qualifies, the chase
    frame (at or after formation, if any) where that set has been unchanged the
    longest, earliest on ties.

    Args:
        data: The loaded trace.
        settle_ticks: Required unchanged-membership time (tick).

    Returns:
        The frame index, or None if the largest cluster's CH never chases.
    """
    chase = _phase_frames(data, "chase")
    if not chase.any():
        return None
    form = formation_frame(data)
    if form is not None:
        after = np.zeros_like(chase)
        after[form:] = True
        if (chase & after).any():
            chase = chase & after
    age = _membership_age(data)
    hits = np.flatnonzero(chase & (age >= settle_ticks))
    if hits.size:
        return int(hits[0])
    cand = np.flatnonzero(chase)
    return int(cand[np.argmax(age[cand])])


def escort_frame(data: TraceData) -> int | None:
    """The middle of the longest escort stretch.

    The escort stretch is the longest run of consecutive frames whose largest
    cluster's CH is in phase ``escort``; the frame nearest to its middle tick.

    Args:
        data: The loaded trace.

    Returns:
        The frame index, or None if no frame is in escort.
    """
    esc = _phase_frames(data, "escort")
    if not esc.any():
        return None
    padded = np.concatenate([[False], esc, [False]]).astype(np.int8)
    edges = np.flatnonzero(np.diff(padded))
    starts, ends = edges[0::2], edges[1::2] - 1  # inclusive
    lengths = data.ticks[ends] - data.ticks[starts] + (ends - starts) * 1e-9
    k = int(np.argmax(lengths))
    mid = 0.5 * (data.ticks[starts[k]] + data.ticks[ends[k]])
    f = data.frame_at(mid)
    return int(min(max(f, starts[k]), ends[k]))


def resolve_at(data: TraceData, at: str | float | int) -> tuple[int, str]:
    """Turn a tick number or phase name into a frame index.

    A number picks the frame nearest to that tick; it must lie within the
    trace's time span. A phase name uses :func:`clustering_frame`,
    :func:`formation_frame`, :func:`chase_frame` or :func:`escort_frame`.

    Args:
        data: The loaded trace.
        at: A tick (number or numeric string) or one of ``clustering``,
            ``formation``, ``chase``, ``escort`` (also ``cluster``, ``chasing``,
            ``escorting``).

    Returns:
        ``(frame, label)`` with label the canonical phase name or ``"tick"``.

    Raises:
        TraceError: ``at`` is neither, the tick is outside the trace, or the
            phase never occurs.
    """
    text = str(at).strip()
    try:
        tick = float(text)
    except ValueError:
        tick = None
    if tick is not None:
        t0, t1 = float(data.ticks[0]), float(data.ticks[-1])
        if not math.isfinite(tick):
            raise TraceError(f"--at {text}: expected a finite tick in {t0:g}..{t1:g} or a phase "
                             "name")
        if tick < t0 or tick > t1:
            raise TraceError(f"--at {text}: tick outside the trace, which spans {t0:g}..{t1:g}")
        return data.frame_at(tick), "tick"
    key = PHASE_ALIASES.get(text.lower())
    if key is None:
        hint = suggest(text.lower(), list(PHASE_ALIASES))
        raise TraceError(
            f"--at {text!r}: expected a tick number or one of clustering, formation, chase, "
            f"escort" + (f" ({hint})" if hint else "")
        )
    finder = {
        "clustering": clustering_frame, "formation": formation_frame,
        "chase": chase_frame, "escort": escort_frame,
    }[key]
    f = finder(data)
    if f is None:
        why = {
            "clustering": "no cluster head ever appears",
            "formation": "no cluster ever holds more than half of the living dUAVs",
            "chase": "the largest cluster's CH is never in phase 'chase'",
            "escort": "the largest cluster's CH is never in phase 'escort'",
        }[key]
        raise TraceError(
            f"--at {text}: nothing in {data.path.name} matches: {why} "
            f"(phases seen: {_seen_phases(data)})"
        )
    return f, key


def draw_frame(data: TraceData, f: int, label: str = "tick") -> Figure:
    """Draw frame ``f`` on a new matplotlib Figure (Agg canvas, no pyplot).

    Args:
        data: The loaded trace.
        f: Frame index.
        label: Canonical phase name used for the title, or ``"tick"``.

    Returns:
        The :class:`matplotlib.figure.Figure`.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D
    from mpl_toolkits.mplot3d.art3d import Line3DCollection

    n, zone = data.n_duavs, data.zone
    pos, role = data.pos[f], data.role[f]
    eff = data.effective_cluster()[f]
    present = (role > 0) & np.isfinite(pos).all(axis=1)
    fig = Figure(figsize=(7.2, 6.6), dpi=120)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(projection="3d")

    # flight zone box
    a, b, c = zone
    corners = np.array([[x, y, z] for x in (0, a) for y in (0, b) for z in (0, c)])
    edges = [(i, j) for i in range(8) for j in range(i + 1, 8)
             if np.count_nonzero(corners[i] != corners[j]) == 1]
    ax.add_collection3d(Line3DCollection(
        [corners[[i, j]] for i, j in edges], colors="#8a8f99", linewidths=0.8))

    # clusters ranked by size get stable colours
    heads = [int(h) for h in np.unique(eff[eff >= 0])]
    heads.sort(key=lambda h: (-int(np.count_nonzero(eff == h)), int(h)))
    palette = ["#1f77b4", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2",
               "#17becf", "#bcbd22", "#7f7f7f", "#393b79"]
    colour = {h: palette[k % len(palette)] for k, h in enumerate(heads)}

    # branch links child -> parent
    segs, seg_cols = [], []
    for i in range(n):
        p = int(data.parent[f, i])
        if role[i] in (ROLE_DEAD, ROLE_MUAV) or not present[i] or p < 0 or p > n:
            continue
        if not present[p]:
            continue
        segs.append(pos[[i, p]])
        seg_cols.append(colour.get(int(eff[i]), "#4a5568"))
    if segs:
        ax.add_collection3d(Line3DCollection(segs, colors=seg_cols, linewidths=1.4))

    # mUAV (every intruder's) track over the last TRAIL_TICKS
    m = n + data.n_intruders
    g0 = int(np.searchsorted(data.ticks, data.ticks[f] - TRAIL_TICKS))
    for u in range(n, m):
        track = data.pos[g0 : f + 1, u]
        track = track[np.isfinite(track).all(axis=1)]
        if track.shape[0] > 1:
            ax.plot(track[:, 0], track[:, 1], track[:, 2], color="#e02020", lw=0.8, ls="--",
                    alpha=0.6)
    assigned = _assignment_lines(data, f)
    for i, j in assigned:
        ax.plot(*np.array([pos[i], pos[n + j]]).T, color=colour.get(i, "#4a5568"), lw=1.3,
                ls=(0, (4, 3)))

    idx = np.arange(m)
    mem = present & (role == ROLE_DUAV)
    if mem.any():
        ax.scatter(*pos[mem].T, s=38, c=[colour.get(int(eff[i]), "#2f6fd6") for i in idx[mem]],
                   edgecolors="#333", linewidths=0.4, depthshade=False)
    uav = present & (role == ROLE_UAV)
    if uav.any():
        ax.scatter(*pos[uav].T, s=38, facecolors="white", edgecolors="#e08a00",
                   linewidths=1.2, depthshade=False)
    dead = present & (role == ROLE_DEAD)
    if dead.any():
        ax.scatter(*pos[dead].T, s=36, c="#9a9a9a", marker="x", depthshade=False)
    ch = present & (role == ROLE_CH)
    if ch.any():
        ax.scatter(*pos[ch].T, s=80, c="#111111", edgecolors="#111", depthshade=False)
    for u in range(n, m):
        if present[u]:
            ax.scatter(*pos[u], s=260, c="#e02020", edgecolors="#7a0000", linewidths=0.8,
                       depthshade=False)
            if m > n + 1:
                ax.text(*(pos[u] + 12.0), f"intruder {u - n}", fontsize=7, color="#7a0000")

    pts = pos[present]
    lo = np.minimum(pts.min(axis=0), 0) if pts.size else np.zeros(3)
    hi = np.maximum(pts.max(axis=0), zone) if pts.size else zone
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_zlim(lo[2], hi[2])
    ax.set_box_aspect(tuple(np.maximum(hi - lo, 1e-6)))
    ax.view_init(elev=22, azim=-58)
    ax.set_xlabel("x (u)")
    ax.set_ylabel("y (u)")
    ax.set_zlabel("z (u)")
    ax.tick_params(labelsize=7)

    heads_f, size = data.largest_cluster()
    head = heads_f[f]
    phase = data.phase_names[data.display_phase()[f]] or "-"
    alive = int(np.count_nonzero((role[:n] > 0) & (role[:n] != ROLE_DEAD)))
    name = _TITLES.get(label, "Snapshot")
    ax.set_title(
        f"{name}: tick {data.ticks[f]:g}, phase {phase}\n"
        f"config {data.config_hash}, seed {data.seed}", fontsize=10,
    )
    n_cl = int(np.count_nonzero(data.cluster_sizes()[f] >= 2))
    n_ch = int(np.count_nonzero(role[:n] == ROLE_CH))
    # say what is counted: the picture draws every CH, a lone one too
    fig.text(
        0.02, 0.006,
        f"clusters of 2 or more UAVs: {n_cl}   cluster heads drawn: {n_ch} (a lone CH is a "
        "cluster of one)\nlargest: "
        + (f"CH {head}, {size[f]} UAVs" if head >= 0 else "none")
        + f"   alive dUAVs: {alive}/{n}" + _intruders_text(data, f, len(assigned)),
        fontsize=8, color="#444", va="bottom", linespacing=1.4,
    )
    handles = [
        Line2D([], [], ls="", marker="o", ms=8, color="#111111", label="cluster head"),
        Line2D([], [], ls="", marker="o", ms=6, color="#1f77b4", mec="#333", label="member"),
        Line2D([], [], ls="", marker="o", ms=6, mfc="white", mec="#e08a00",
               label="parent-less UAV"),
        Line2D([], [], ls="", marker="x", ms=6, color="#9a9a9a", label="dead"),
        Line2D([], [], ls="", marker="o", ms=10, color="#e02020",
               label="mUAV" if m == n + 1 else "intruder"),
    ]
    if m > n + 1:
        handles.append(Line2D([], [], ls=(0, (4, 3)), color="#1f77b4",
                              label="cluster head -> its intruder"))
    ax.legend(handles=handles, loc="upper left", fontsize=7, framealpha=0.85)
    fig.subplots_adjust(left=0.0, right=0.97, bottom=0.04, top=0.92)
    return fig


def _assignment_lines(data: TraceData, f: int) -> list[tuple[int, int]]:
    """``(CH id, intruder)`` of every cluster head that chases an intruder in frame ``f``.

    Only with several intruders (the trace's ``intruder`` column); empty otherwise.
    """
    if data.intruder is None:
        return []
    row, role = data.intruder[f], data.role[f]
    n = data.n_duavs
    return [(i, int(row[i])) for i in range(n)
            if role[i] == ROLE_CH and 0 <= row[i] < data.n_intruders
            and np.isfinite(data.pos[f, i]).all() and np.isfinite(data.pos[f, n + row[i]]).all()]


def _intruders_text(data: TraceData, f: int, n_lines: int) -> str:
    """The caption's intruder count (several intruders only): in the zone, CHs assigned."""
    k = data.n_intruders
    if k == 1:
        return ""
    p = data.pos[f, data.n_duavs:data.n_duavs + k]
    inside = int(np.count_nonzero(np.isfinite(p).all(axis=1)
                                  & (p >= 0).all(axis=1) & (p <= data.zone).all(axis=1)))
    return f"   intruders in the zone: {inside}/{k}   cluster heads chasing one: {n_lines}"


#: The PNG ``Software`` text of a snapshot: how a later ``--out`` knows duavnet wrote it.
SNAPSHOT_MARK = b"duavnet snapshot"


def write_snapshot(trace_path: str | Path, at: str, out_path: str | Path) -> Path:
    """Write a PNG picture of one moment of a run.

    Args:
        trace_path: The trace ``OUT.parquet``.
        at: A tick number (as a string) or a phase: ``clustering``,
            ``formation``, ``chase`` or ``escort`` (see :func:`resolve_at`).
        out_path: The PNG file to write (parent directories are created).

    Returns:
        ``out_path`` as a Path.

    Raises:
        TraceError: The trace is missing or invalid, the events file beside it
            belongs to another run (see :func:`~duavnet.replay.load_trace`),
            ``at`` matches nothing, or the picture cannot be written.
    """
    check_picture_out(out_path, trace_path, "a .png file path", suffix=".png",
                      marker=SNAPSHOT_MARK)
    data = load_trace(trace_path, events=False)
    f, label = resolve_at(data, at)
    import matplotlib

    # the title shows trace metadata: "$" there is a dollar sign, not matplotlib mathtext
    with matplotlib.rc_context({"text.parse_math": False}):
        fig = draw_frame(data, f, label)
    out = Path(out_path)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(out, format="png", metadata={"Software": SNAPSHOT_MARK.decode()})
    except OSError as e:
        raise TraceError(f"cannot write snapshot {str(out)!r}: {e.strerror or e}") from None
    return out
