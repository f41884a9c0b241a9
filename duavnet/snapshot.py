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
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from duavnet.errors import TraceError
from duavnet.registry import suggest
from duavnet.trace import check_picture_out
from duavnet.trace_data import (
    ROLE_CH,
    ROLE_DEAD,
    ROLE_DUAV,
    ROLE_MUAV,
    ROLE_UAV,
    TraceData,
    load_trace,
)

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


#: Colours of the clusters, largest first (cycled when there are more clusters).
PALETTE: tuple[str, ...] = ("#1f77b4", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2",
                            "#17becf", "#bcbd22", "#7f7f7f", "#393b79")
#: Colour of a link or member whose cluster has no colour.
NO_CLUSTER = "#4a5568"
#: Colour of the intruders and their tracks.
INTRUDER = "#e02020"


@dataclass(frozen=True)
class FrameView:
    """What one frame shows: the arrays :func:`draw_frame` draws, decided before drawing.

    Attributes:
        n: Number of dUAVs N.
        m: Number of UAVs drawn, dUAVs and intruders (N + K).
        pos: Positions of frame ``f``, shape ``(N+K, 3)`` (u).
        role: Role codes, shape ``(N+K,)``.
        eff: Effective cluster (CH id or -1), shape ``(N+K,)``.
        present: UAVs in the frame with a finite position, shape ``(N+K,)``.
        colour: CH id -> its cluster's colour (largest cluster first).
    """

    n: int
    m: int
    pos: np.ndarray
    role: np.ndarray
    eff: np.ndarray
    present: np.ndarray
    colour: dict[int, str]

    def colour_of(self, i: int, default: str = NO_CLUSTER) -> str:
        """Colour of UAV ``i``'s cluster, or ``default`` if it has none."""
        return self.colour.get(int(self.eff[i]), default)


def cluster_colours(eff: np.ndarray) -> dict[int, str]:
    """Stable colours of the clusters of one frame: ranked by size, then by CH id.

    Args:
        eff: Effective cluster of every UAV in the frame (CH id or -1).

    Returns:
        CH id -> colour from :data:`PALETTE`.
    """
    heads = [int(h) for h in np.unique(eff[eff >= 0])]
    heads.sort(key=lambda h: (-int(np.count_nonzero(eff == h)), int(h)))
    return {h: PALETTE[k % len(PALETTE)] for k, h in enumerate(heads)}


def frame_view(data: TraceData, f: int) -> FrameView:
    """The :class:`FrameView` of frame ``f``."""
    pos, role = data.pos[f], data.role[f]
    eff = data.effective_cluster()[f]
    present = (role > 0) & np.isfinite(pos).all(axis=1)
    return FrameView(data.n_duavs, data.n_duavs + data.n_intruders, pos, role, eff, present,
                     cluster_colours(eff))


def zone_edges(zone: np.ndarray) -> list[np.ndarray]:
    """The 12 edges of the flight-zone box ``[0, Lx] x [0, Ly] x [0, Lz]``, as point pairs (u)."""
    a, b, c = zone
    corners = np.array([[x, y, z] for x in (0, a) for y in (0, b) for z in (0, c)])
    edges = [(i, j) for i in range(8) for j in range(i + 1, 8)
             if np.count_nonzero(corners[i] != corners[j]) == 1]
    return [corners[[i, j]] for i, j in edges]


def branch_links(data: TraceData, f: int, view: FrameView) -> tuple[list[np.ndarray], list[str]]:
    """The child -> parent links of frame ``f`` between two present UAVs, with their colours.

    Returns:
        ``(segments, colours)``: point pairs (u) and the child's cluster colour.
    """
    segs, cols = [], []
    for i in range(view.n):
        p = int(data.parent[f, i])
        if (view.role[i] in (ROLE_DEAD, ROLE_MUAV) or not view.present[i] or p < 0
                or p > view.n or not view.present[p]):
            continue
        segs.append(view.pos[[i, p]])
        cols.append(view.colour_of(i))
    return segs, cols


def intruder_tracks(data: TraceData, f: int) -> list[np.ndarray]:
    """Each intruder's track over the last :data:`TRAIL_TICKS` up to frame ``f`` (u).

    Returns:
        One ``(k, 3)`` array per intruder that has at least two finite positions.
    """
    n, m = data.n_duavs, data.n_duavs + data.n_intruders
    g0 = int(np.searchsorted(data.ticks, data.ticks[f] - TRAIL_TICKS))
    out = []
    for u in range(n, m):
        track = data.pos[g0 : f + 1, u]
        track = track[np.isfinite(track).all(axis=1)]
        if track.shape[0] > 1:
            out.append(track)
    return out


def view_box(view: FrameView, zone: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Axis limits: the flight zone, widened to every present UAV (u)."""
    pts = view.pos[view.present]
    lo = np.minimum(pts.min(axis=0), 0) if pts.size else np.zeros(3)
    hi = np.maximum(pts.max(axis=0), zone) if pts.size else zone
    return lo, hi


def frame_title(data: TraceData, f: int, label: str) -> str:
    """The picture's title: what it shows, the tick, the phase, the configuration and seed."""
    phase = data.phase_names[data.display_phase()[f]] or "-"
    return (f"{_TITLES.get(label, 'Snapshot')}: tick {data.ticks[f]:g}, phase {phase}\n"
            f"config {data.config_hash}, seed {data.seed}")


def frame_footer(data: TraceData, f: int, n_assigned: int) -> str:
    """The picture's caption: what it counts (clusters, heads, largest, alive, intruders).

    Args:
        data: The loaded trace.
        f: Frame index.
        n_assigned: Cluster heads drawn chasing an intruder (several intruders only).
    """
    n, role = data.n_duavs, data.role[f]
    heads_f, size = data.largest_cluster()
    head = heads_f[f]
    alive = int(np.count_nonzero((role[:n] > 0) & (role[:n] != ROLE_DEAD)))
    n_cl = int(np.count_nonzero(data.cluster_sizes()[f] >= 2))
    n_ch = int(np.count_nonzero(role[:n] == ROLE_CH))
    # say what is counted: the picture draws every CH, a lone one too
    return (f"clusters of 2 or more UAVs: {n_cl}   cluster heads drawn: {n_ch} (a lone CH is a "
            "cluster of one)\nlargest: "
            + (f"CH {head}, {size[f]} UAVs" if head >= 0 else "none")
            + f"   alive dUAVs: {alive}/{n}" + _intruders_text(data, f, n_assigned))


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

    view = frame_view(data, f)
    fig = Figure(figsize=(7.2, 6.6), dpi=120)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(projection="3d")
    _draw_lines(ax, data, f, view)
    assigned = assignment_lines(data, f)
    for i, j in assigned:
        ax.plot(*np.array([view.pos[i], view.pos[view.n + j]]).T,
                color=view.colour.get(i, NO_CLUSTER), lw=1.3, ls=(0, (4, 3)))
    _draw_uavs(ax, view)
    _draw_axes(ax, view, data.zone)
    ax.set_title(frame_title(data, f, label), fontsize=10)
    fig.text(0.02, 0.006, frame_footer(data, f, len(assigned)), fontsize=8, color="#444",
             va="bottom", linespacing=1.4)
    ax.legend(handles=_legend_handles(view.m > view.n + 1), loc="upper left", fontsize=7,
              framealpha=0.85)
    fig.subplots_adjust(left=0.0, right=0.97, bottom=0.04, top=0.92)
    return fig


def _draw_lines(ax: Any, data: TraceData, f: int, view: FrameView) -> None:
    """The zone box, the branch links and the intruders' tracks."""
    from mpl_toolkits.mplot3d.art3d import Line3DCollection

    ax.add_collection3d(Line3DCollection(zone_edges(data.zone), colors="#8a8f99",
                                         linewidths=0.8))
    segs, seg_cols = branch_links(data, f, view)
    if segs:
        ax.add_collection3d(Line3DCollection(segs, colors=seg_cols, linewidths=1.4))
    for track in intruder_tracks(data, f):
        ax.plot(track[:, 0], track[:, 1], track[:, 2], color=INTRUDER, lw=0.8, ls="--",
                alpha=0.6)


def _draw_uavs(ax: Any, view: FrameView) -> None:
    """Members, parent-less UAVs, dead dUAVs, cluster heads, then the intruders."""
    pos, role, present = view.pos, view.role, view.present
    idx = np.arange(view.m)
    mem = present & (role == ROLE_DUAV)
    if mem.any():
        ax.scatter(*pos[mem].T, s=38, c=[view.colour_of(i, "#2f6fd6") for i in idx[mem]],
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
    for u in range(view.n, view.m):
        if present[u]:
            ax.scatter(*pos[u], s=260, c=INTRUDER, edgecolors="#7a0000", linewidths=0.8,
                       depthshade=False)
            if view.m > view.n + 1:
                ax.text(*(pos[u] + 12.0), f"intruder {u - view.n}", fontsize=7,
                        color="#7a0000")


def _draw_axes(ax: Any, view: FrameView, zone: np.ndarray) -> None:
    """Limits, aspect, viewpoint and labels of the 3-D axes."""
    lo, hi = view_box(view, zone)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_zlim(lo[2], hi[2])
    ax.set_box_aspect(tuple(np.maximum(hi - lo, 1e-6)))
    ax.view_init(elev=22, azim=-58)
    ax.set_xlabel("x (u)")
    ax.set_ylabel("y (u)")
    ax.set_zlabel("z (u)")
    ax.tick_params(labelsize=7)


def _legend_handles(several: bool) -> list[Any]:
    """The legend: the roles, the mUAV (or intruders) and, with several, the chase lines."""
    from matplotlib.lines import Line2D

    handles = [
        Line2D([], [], ls="", marker="o", ms=8, color="#111111", label="cluster head"),
        Line2D([], [], ls="", marker="o", ms=6, color="#1f77b4", mec="#333", label="member"),
        Line2D([], [], ls="", marker="o", ms=6, mfc="white", mec="#e08a00",
               label="parent-less UAV"),
        Line2D([], [], ls="", marker="x", ms=6, color="#9a9a9a", label="dead"),
        Line2D([], [], ls="", marker="o", ms=10, color=INTRUDER,
               label="intruder" if several else "mUAV"),
    ]
    if several:
        handles.append(Line2D([], [], ls=(0, (4, 3)), color="#1f77b4",
                              label="cluster head -> its intruder"))
    return handles


def assignment_lines(data: TraceData, f: int) -> list[tuple[int, int]]:
    """``(CH id, intruder)`` of every cluster head that chases an intruder in frame ``f``.

    Only with several intruders (the trace's ``intruder`` column); empty otherwise.

    Args:
        data: The loaded trace.
        f: Frame index.

    Returns:
        One pair per chasing CH whose position and intruder's position are finite.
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
            belongs to another run (see :func:`~duavnet.trace_data.load_trace`),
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
