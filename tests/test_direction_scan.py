"""The exact shortcuts of the 400-direction scans equal the full scans, bit for bit.

``duavnet.direction_scan`` picks the resister's escape direction and the
enclosure gap from an approximate table of dots and the exact floats of a few
candidates; the full scans (``Resister.escape_full``, ``formation.largest_gap``)
are the reference. Compared on random and adversarial bearings (on the grid's
directions, perpendicular to them, coincident dUAVs, everything blocked, ties,
a single bearing, NaN) and over whole runs.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from duavnet import direction_scan
from duavnet.config import load_config
from duavnet.direction_scan import (
    closed_all_round,
    escape_choice,
    largest_free_angle,
    largest_gap_scan,
)
from duavnet.formation import (
    GAP_DIRECTIONS,
    angles_of_cosines,
    bearing_dots,
    free_angles,
    largest_gap,
)
from duavnet.muav import BEHAVIOURS, ESCAPE_DIRECTIONS, Resister, closed_by_walls, face_dots
from duavnet.protocols.mission_observer import MissionObserver
from duavnet.simulation import Simulation

N_DIRS = len(ESCAPE_DIRECTIONS)


def _bits(a: np.ndarray) -> bytes:
    return np.ascontiguousarray(a, dtype=np.float64).tobytes()


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


@st.composite
def bearing_sets(draw, max_k: int = 14) -> np.ndarray:
    """Bearings as the callers make them, many on or across the grid's own directions."""
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    k = draw(st.integers(1, max_k))
    rows = []
    for _ in range(k):
        kind = draw(st.sampled_from(["any", "on", "anti", "perp", "mid", "zero", "axis"]))
        e = ESCAPE_DIRECTIONS[rng.integers(N_DIRS)]
        if kind == "any":
            rows.append(_unit(rng.normal(size=3)))
        elif kind == "on":  # exactly a candidate: its dot is 1 (or a few ulps off)
            rows.append(e.copy())
        elif kind == "anti":  # the candidate's opposite: its best score
            rows.append(-e)
        elif kind == "perp":  # a dot of (about) 0 with a candidate: blocked or not by ulps
            rows.append(_unit(np.cross(e, rng.normal(size=3))))
        elif kind == "mid":  # halfway between two candidates: equal dots with both
            f = ESCAPE_DIRECTIONS[rng.integers(N_DIRS)]
            rows.append(_unit(e + f) if np.linalg.norm(e + f) > 1e-6 else e.copy())
        elif kind == "zero":  # a dUAV on the mUAV: rel / 1e-9 is the zero vector
            rows.append(np.zeros(3))
        else:
            v = np.zeros(3)
            v[rng.integers(3)] = rng.choice([-1.0, 1.0])
            rows.append(v)
    if draw(st.booleans()):  # mirror images: ties between symmetric candidates
        rows = rows + [-r for r in rows[: draw(st.integers(0, len(rows)))]]
    return np.array(rows, dtype=float)


@st.composite
def mirrored_rings(draw) -> np.ndarray:
    """Bearings symmetric under the reflection that swaps two neighbouring candidates.

    The two are then the best directions with cosines that differ by rounding
    alone, near 0, where ``arccos`` often maps both to one float: a tie that
    only the full scan's ``arccos`` decides.
    """
    i = draw(st.integers(0, N_DIRS - 1))
    e = ESCAPE_DIRECTIONS[i]
    dist = np.linalg.norm(ESCAPE_DIRECTIONS - e, axis=1)
    dist[i] = np.inf
    f = ESCAPE_DIRECTIONS[int(np.argmin(dist))]
    m = _unit(e + f)
    n = _unit(e - f)
    w = np.cross(m, n)
    rows = [-m]  # a ring near the great circle around m, one farther, and -m
    azimuths = [0.0, *draw(st.lists(st.floats(0.0, 2 * math.pi), min_size=4, max_size=7))]
    for theta in (draw(st.floats(1.5, 1.62)), 2.4):
        for phi in azimuths:
            for az in (phi, math.pi - phi):  # and its mirror image
                rows.append(math.cos(theta) * m + math.sin(theta) * (
                    math.cos(az) * n + math.sin(az) * w))
    return np.array(rows)


def _choice_reference(bear, close, faces, walls):
    """``escape_full``'s choice from the full table: ``(-1, False)`` boxed, else ``(best, pos)``."""
    dots = bearing_dots(bear, ESCAPE_DIRECTIONS)
    cos = np.maximum.reduce(dots, axis=0)
    for row in faces:
        np.maximum(cos, row, out=cos)
    score = angles_of_cosines(cos)
    if close is not None:
        blocked = np.logical_or.reduce(dots[close] > 0.0, axis=0)
        if walls is not None:
            blocked = blocked | walls
        if blocked.all():
            return -1, False
        score = np.where(blocked, -np.inf, score)
    best = int(np.argmax(score))
    return best, bool(score[best] > 0.0)


_FACE_SETS = [(), ((0, 0),), ((2, 1),), ((0, 1), (1, 0)), ((0, 0), (1, 0), (2, 0))]


@settings(max_examples=600, deadline=None)
@given(bear=bearing_sets(), close_bits=st.integers(0, 2**40 - 1),
       mode=st.sampled_from(["none", "some", "all"]), faces=st.sampled_from(_FACE_SETS),
       walled=st.booleans())
def test_escape_choice_equals_the_full_table(bear, close_bits, mode, faces, walled):
    """Wherever the shortcut decides, it decides as the full table; undecided is allowed."""
    k = len(bear)
    if mode == "none":
        close = None
    else:
        close = np.array([mode == "all" or bool(close_bits >> j & 1) for j in range(k)])
        if not close.any():
            close[0] = True
    rows = [face_dots(axis, high) for axis, high in faces]
    walls = closed_by_walls(faces) if walled and faces and close is not None else None
    got = escape_choice(bear, close, ESCAPE_DIRECTIONS, rows, walls)
    if got is not None:
        assert got == _choice_reference(bear, close, rows, walls)


@settings(max_examples=300, deadline=None)
@given(bear=bearing_sets(max_k=4), k_close=st.integers(1, 4))
def test_escape_choice_decides_typical_bearings(bear, k_close):
    """Random bearings in general position: the shortcut decides (and is right)."""
    rng = np.random.default_rng(len(bear))
    bear = np.array([_unit(rng.normal(size=3)) for _ in range(len(bear))])
    close = np.arange(len(bear)) < k_close
    got = escape_choice(bear, close, ESCAPE_DIRECTIONS, [], None)
    assert got is not None and got == _choice_reference(bear, close, [], None)
    got = escape_choice(bear, None, ESCAPE_DIRECTIONS, [], None)
    assert got is not None and got == _choice_reference(bear, None, [], None)


@settings(max_examples=300, deadline=None)
@given(bear=mirrored_rings(), closed=st.booleans())
def test_near_ties_equal_the_full_scans(bear, closed):
    close = (np.arange(len(bear)) == len(bear) - 1) if closed else None
    got = escape_choice(bear, close, ESCAPE_DIRECTIONS, [], None)
    if got is not None:
        assert got == _choice_reference(bear, close, [], None)
    got = largest_free_angle(bear, GAP_DIRECTIONS)
    if got is not None:
        assert got == float(free_angles(bear, GAP_DIRECTIONS).max())


def test_escape_choice_boxed_and_undecided_cases():
    """Six close axes block everything; a zero bearing ties all 400 (full scan)."""
    axes = np.vstack([np.eye(3), -np.eye(3)])
    assert escape_choice(axes, np.ones(6, bool), ESCAPE_DIRECTIONS, [], None) == (-1, False)
    assert _choice_reference(axes, np.ones(6, bool), [], None) == (-1, False)
    zero = np.zeros((1, 3))
    assert escape_choice(zero, None, ESCAPE_DIRECTIONS, [], None) is None
    # a close dUAV on the mUAV: its dots of 0 block nothing, and tie a hemisphere at 0
    on = np.array([[0.0, 0.0, 0.0], [0.0, 0.6, 0.8]])
    assert escape_choice(on, np.array([True, False]), ESCAPE_DIRECTIONS, [], None) is None
    nan = np.array([[np.nan, 0.0, 0.0], [1.0, 0.0, 0.0]])
    assert escape_choice(nan, np.array([False, True]), ESCAPE_DIRECTIONS, [], None) is None
    assert escape_choice(nan, None, ESCAPE_DIRECTIONS, [], None) is None


@settings(max_examples=400, deadline=None)
@given(bear=bearing_sets())
def test_largest_free_angle_equals_the_full_scan(bear):
    got = largest_free_angle(bear, GAP_DIRECTIONS)
    want = float(free_angles(bear, GAP_DIRECTIONS).max())
    if got is not None:
        assert _bits(np.array(got)) == _bits(np.array(want))
    assert _bits(np.array(largest_gap_scan(bear))) == _bits(np.array(largest_gap(bear)))


@settings(max_examples=400, deadline=None)
@given(bear=bearing_sets() | mirrored_rings(), gap_grid=st.booleans())
def test_closed_all_round_equals_the_gap_below_pi(bear, gap_grid):
    dirs = GAP_DIRECTIONS if gap_grid else ESCAPE_DIRECTIONS
    if len(bear) < 2:
        bear = np.vstack([bear, -bear])
    got = closed_all_round(bear, dirs)
    if got is not None:
        assert got == (largest_gap(bear, dirs) < math.pi)


def test_closed_all_round_cases():
    ring = np.array([[1.0, 0, 0], [-1.0, 0, 0], [0, 1.0, 0], [0, -1.0, 0], [0, 0, 1.0],
                     [0, 0, -1.0]])
    assert closed_all_round(ring) is True and largest_gap(ring) < math.pi
    half = ring[[0, 2, 3, 4, 5]]  # -x free: a half-space, the gap exactly pi at most
    assert closed_all_round(half) is None or closed_all_round(half) == (
        largest_gap(half) < math.pi)
    side = np.array([[1.0, 0, 0], [0.9, 0.1, 0]])
    assert closed_all_round(side) is False and largest_gap(side) > math.pi
    assert closed_all_round(np.array([[np.nan, 0, 0], [1.0, 0, 0]])) is None


def test_largest_gap_scan_small_and_odd_sets():
    for bear in (np.empty((0, 3)), np.array([[1.0, 0.0, 0.0]]), np.zeros((3, 3)),
                 np.array([[np.nan, 1.0, 0.0], [0.0, 1.0, 0.0]])):
        assert _bits(np.array(largest_gap_scan(bear))) == _bits(np.array(largest_gap(bear)))


@settings(max_examples=200, deadline=None)
@given(vals=st.lists(st.one_of(st.floats(-1.0, 1.0), st.sampled_from(
    [1.0, -1.0, 0.0, -0.0, 1.0 - 2**-53, -1.0 + 2**-53, 1e-17, -1e-17])), min_size=1,
    max_size=40), start=st.integers(0, 39), length=st.integers(1, 9))
def test_arccos_is_elementwise(vals, start, length):
    """What largest_free_angle rests on: arccos of a few values is their arccos in a long array."""
    a = np.array(vals * 12)
    part = a[start:start + length].copy()
    assert _bits(np.arccos(part)) == _bits(np.arccos(a)[start:start + length])


def test_arccos_is_zero_only_at_one():
    """What escape_choice rests on: a score is positive exactly when its cosine is below 1."""
    got = np.arccos(np.array([1.0, 1.0 - 2**-53, 1.0 - 2**-52]))
    assert got[0] == 0.0 and got[1] > 0.0 and got[2] > 0.0


_ZONE = "zone.size=[1000.0, 1000.0, 1000.0]"
_coord = st.one_of(st.floats(-10.0, 1010.0), st.sampled_from(
    [0.0, 60.0, 150.0, 850.0, 940.0, 1000.0, 59.999999999, 150.00000000001]))
_point = st.tuples(_coord, _coord, _coord).map(lambda p: np.array(p, dtype=float))


@pytest.mark.parametrize("margin", ["wind", "threshold"])
@settings(max_examples=250, deadline=None)
@given(x=_point, anchor_off=st.tuples(st.floats(-40.0, 40.0), st.floats(-40.0, 40.0),
                                      st.floats(-40.0, 40.0)),
       bear=bearing_sets(max_k=20), dist=st.lists(st.sampled_from(
           [0.0, 5.0, 29.0, 30.0, 31.0, 45.0, 80.0, 200.0]), min_size=40, max_size=40),
       anchored=st.booleans())
def test_escape_equals_escape_full(margin, x, anchor_off, bear, dist, anchored):
    """dUAVs on the grid's directions (and across them), inside and outside avoid_range."""
    cfg = load_config(overrides=[_ZONE, f"muav.border_margin={margin}"])
    beh = BEHAVIOURS.get("resister")(cfg, np.random.default_rng(0))
    others = x + bear * np.array(dist[: len(bear)])[:, None]
    anchor = x + np.array(anchor_off) if anchored else None
    f, boxed = beh.escape(x, others, anchor)
    g, boxed_full = beh.escape_full(x, others, anchor)
    assert boxed == boxed_full and _bits(f) == _bits(g)


def _records(overrides: list[str], seed: int, full: bool, monkeypatch) -> dict:
    with monkeypatch.context() as mp:
        if full:
            mp.setattr(Resister, "escape", Resister.escape_full)
            mp.setattr(MissionObserver, "enclosure_gap", MissionObserver.enclosure_gap_full)
            mp.setattr(MissionObserver, "enclosed",
                       lambda self: self.enclosure_gap_full() < math.pi)
        rec = Simulation(load_config(overrides=overrides, seed=seed)).run()
    rec.pop("wall_time_s")
    return rec


def test_whole_runs_equal_the_full_scans(monkeypatch):
    """Default missions (one intruder, and three): the same records, float for float."""
    calls = {"escape": 0, "undecided": 0}
    scan = direction_scan.escape_choice

    def counted(*args):
        calls["escape"] += 1
        got = scan(*args)
        calls["undecided"] += got is None
        return got

    for overrides, seed in (([], 5), (["sim.max_time=300", "muav.count=3"], 2)):
        with monkeypatch.context() as mp:
            mp.setattr("duavnet.muav.escape_choice", counted)
            fast = _records(overrides, seed, False, monkeypatch)
        assert repr(fast) == repr(_records(overrides, seed, True, monkeypatch))
    assert calls["escape"] > 300 and calls["undecided"] < calls["escape"] / 100


@settings(max_examples=100, deadline=None)
@given(faces=st.lists(st.tuples(st.integers(0, 2), st.integers(0, 1)), min_size=1, max_size=3,
                      unique=True),
       cmc=st.lists(st.sampled_from([-0.0, 0.0, 1e-9, -1e-9, 1.0, -1.0]) | st.floats(-1.5, 1.5),
                    min_size=N_DIRS, max_size=N_DIRS))
def test_wall_rows_shut_the_walls_as_where(faces, cmc):
    """``cmc + WallRows.of(walls)`` decides as ``np.where(walls, inf, cmc)`` (finite ``cmc``)."""
    walls = closed_by_walls(tuple(sorted(faces)))
    cmc = np.array(cmc)
    got = cmc + direction_scan.WallRows.of(walls)
    ref = np.where(walls, np.inf, cmc)
    assert direction_scan.WallRows.of(walls) is direction_scan.WallRows.of(walls)
    assert (got == ref).all() and int(got.argmin()) == int(ref.argmin())
    assert ((got <= direction_scan.MARGIN) == (ref <= direction_scan.MARGIN)).all()
