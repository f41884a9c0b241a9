"""Behaviours of the malicious UAV, chosen by ``muav.behaviour``.

A behaviour returns the mUAV's own force for the next step. Separation from
dUAVs and wobble are added by the kinematics for every behaviour (SPEC 11).

The default, ``resister`` (SPEC 13), is the paper's intruder that "tends to
escape, while avoiding collision, when it detects the dUAVs": it holds a goal
inside the zone and, with dUAVs in sight, flies at top speed toward open space.
It avoids collision by *steering*: it never heads toward a dUAV inside its
collision threshold, and the kinematics add no separation for it
(:attr:`MuavBehaviour.steers_clear`). Only when every direction is blocked
(it is enclosed) does it yield as the SPEC-3 separation says. So one pursuer,
which blocks one half-space at most, cannot shove it, and a closed formation,
which blocks all of them, moves it.

Border rule: the mUAV never crosses the zone border of its own will. Along
each axis, the outward component of its own force is removed when its
position *or* its anchor is within ``muav.eps_m`` of that face (or beyond it).
Checking the anchor too matters because the position is ``anchor + wobble``:
with the position alone, wind can carry the position inward while the mUAV's
own force walks the anchor out, and the next gust would then carry it across
"by its own will". A step is at most ``muav.speed`` (0.75 u) long, far less
than the margin, so the own force alone can never take the anchor or the
position across a face. Only separation from dUAVs (being escorted) and wobble
(the environment) can push it out.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from duavnet.direction_scan import escape_choice
from duavnet.formation import (
    DirectionColumns,
    angles_of_cosines,
    bearing_dots,
    sphere_directions,
)
from duavnet.registry import Registry
from duavnet.vec3 import norm3

_sqrt = math.sqrt
_add_reduce = np.add.reduce
_or_reduce = np.logical_or.reduce

if TYPE_CHECKING:
    from duavnet.config import Config
    from duavnet.kinematics import Kinematics


class MuavBehaviour:
    """Base class: a drifter (no own force).

    Args:
        cfg: Run configuration.
        rng: The run's ``muav`` stream.
    """

    name: ClassVar[str] = ""
    #: True: the behaviour handles collision avoidance itself, the kinematics add
    #: no separation force for the mUAV.
    steers_clear: ClassVar[bool] = False

    def __init__(self, cfg: Config, rng: np.random.Generator) -> None:
        self.cfg = cfg
        self.rng = rng
        self.zone = np.asarray(cfg.zone.size, dtype=float)
        self.vmax = cfg.muav.speed
        #: The dUAVs are the kinematics indices below this (the intruders follow).
        self.n_duavs = cfg.swarm.n_duavs

    def own_force(self, t: float, kin: Kinematics, me: int) -> np.ndarray:
        """The behaviour's force before the border rule (u/tick)."""
        return np.zeros(3)

    def force(self, t: float, kin: Kinematics, me: int) -> np.ndarray:
        """The behaviour's force with outward components removed near the border."""
        f = self.own_force(t, kin, me)
        if not f.any():
            return f
        return border_rule(f, kin.pos[me], kin.anchor[me], self.zone, self.cfg.muav.eps_m)


def border_rule(f: np.ndarray, pos: np.ndarray, anchor: np.ndarray, zone: np.ndarray,
                margin: float) -> np.ndarray:
    """Remove the outward components of the mUAV's own force near the border.

    Args:
        f: Own force (u/tick).
        pos: Current position (u).
        anchor: Current anchor (u).
        zone: Zone edge lengths (u).
        margin: Distance from a face within which outward motion is refused (u).

    Returns:
        The force with every component pointing out through a near face zeroed
        (``f`` itself when none is).
    """
    # == near_faces(...), out = (near_low & (f < 0)) | (near_high & (f > 0)), f[out] = 0
    # on a copy, in plain floats (comparisons and the subtraction zone - margin are exact)
    out = None
    for axis, (fi, pi, ai, zi) in enumerate(zip(f.tolist(), pos.tolist(), anchor.tolist(),
                                                zone.tolist(), strict=True)):
        if (fi < 0 and (pi < margin or ai < margin)) or (
                fi > 0 and (pi > zi - margin or ai > zi - margin)):
            if out is None:
                out = f.copy()
            out[axis] = 0.0
    return f if out is None else out


def near_faces(pos: np.ndarray, anchor: np.ndarray, zone: np.ndarray,
               margin: float) -> tuple[np.ndarray, np.ndarray]:
    """Per axis, whether the position or the anchor is within ``margin`` of the low / high face.

    Args:
        pos: Current position (u).
        anchor: Current anchor (u).
        zone: Zone edge lengths (u).
        margin: Distance from a face (u).

    Returns:
        ``(near_low, near_high)``, boolean arrays of shape ``(3,)``.
    """
    near_low = (pos < margin) | (anchor < margin)
    near_high = (pos > zone - margin) | (anchor > zone - margin)
    return near_low, near_high


def near_face_keys(pos: list[float], anchor: list[float], zone: list[float],
                   margin: float) -> tuple[tuple[int, int], ...]:
    """The faces :func:`near_faces` marks, as ``(axis, high)`` in the order ``-x, +x, -y, ...``.

    Plain floats (the same comparisons); a tuple, so that it can key a cache.
    """
    keys = []
    for axis in range(3):
        p, a, z = pos[axis], anchor[axis], zone[axis]
        if p < margin or a < margin:
            keys.append((axis, 0))
        if p > z - margin or a > z - margin:
            keys.append((axis, 1))
    return tuple(keys)


BEHAVIOURS: Registry[type[MuavBehaviour]] = Registry("mUAV behaviour", "muav.behaviour")


@BEHAVIOURS.register("drifter")
class Drifter(MuavBehaviour):
    """The paper's mUAV: moved only by separation from dUAVs and by its wobble."""

    name = "drifter"


@BEHAVIOURS.register("evader")
class Evader(MuavBehaviour):
    """Flees at top speed from the dUAVs within ``muav.sense_range``.

    The flight direction is the sum of unit vectors away from each sensed dUAV,
    weighted by ``1 - d / sense_range`` so that near dUAVs dominate.
    """

    name = "evader"

    def own_force(self, t: float, kin: Kinematics, me: int) -> np.ndarray:
        """Top-speed flight away from the weighted sensed dUAVs."""
        r = self.cfg.muav.sense_range
        idx, d = kin.within(me, r, limit=self.n_duavs)
        if len(idx) == 0:
            return np.zeros(3)
        away = kin.pos[me] - kin.pos[idx]
        w = (1.0 - d / r) / np.maximum(d, 1e-9)
        v = (away * w[:, None]).sum(axis=0)
        n = norm3(v)
        return v / n * self.vmax if n > 1e-12 else np.zeros(3)


@BEHAVIOURS.register("goal_seeker")
class GoalSeeker(Evader):
    """An evader that is also pulled back toward ``muav.goal`` (default: zone centre)."""

    name = "goal_seeker"

    def __init__(self, cfg: Config, rng: np.random.Generator) -> None:
        super().__init__(cfg, rng)
        self.goal = np.asarray(cfg.zone.point_or_centre(cfg.muav.goal), dtype=float)

    def own_force(self, t: float, kin: Kinematics, me: int) -> np.ndarray:
        """Evasion plus ``goal_weight`` times move-to(goal)."""
        d = self.goal - kin.pos[me]
        n = norm3(d)
        pull = d / n * min(self.vmax, n) if n > 1e-12 else np.zeros(3)
        return super().own_force(t, kin, me) + self.cfg.muav.goal_weight * pull


#: Up to this many sensed dUAVs the resister's yield is computed in plain floats
#: (about 0.5 us a dUAV; numpy rows cost some ten calls whatever their length).
YIELD_FLOATS = 24
#: Candidate flight directions of the ``resister`` (about 10 degrees apart).
ESCAPE_DIRECTIONS = sphere_directions(400)
#: Score penalty (rad) of flying straight at a face that the mUAV touches.
FACE_PENALTY = math.pi
#: A near face closes (``muav.border_margin = "wind"``) the directions whose outward
#: component exceeds this: the sine of half the grid spacing of ``ESCAPE_DIRECTIONS``
#: (about 10 degrees), so that the directions along the face stay open on the grid.
#: Without it a pursuer behind and a face ahead, which leave only the great circle
#: along the face open, would box the intruder in: the grid has no direction on it.
WALL_TOLERANCE = math.sin(math.radians(5.0))


#: The outward unit normals of the zone's faces, ``FACE_NORMALS[axis][high]`` (read-only).
FACE_NORMALS = tuple((-np.eye(3)[axis], np.eye(3)[axis]) for axis in range(3))
for _low, _high in FACE_NORMALS:
    _low.flags.writeable = _high.flags.writeable = False


def closed_by_wall(n_f: np.ndarray) -> np.ndarray:
    """The candidates of ``ESCAPE_DIRECTIONS`` that a near face of normal ``n_f`` closes.

    ``ESCAPE_DIRECTIONS @ n_f > WALL_TOLERANCE``; a face normal is one of six
    vectors, so each mask is computed once (:data:`_WALL_MASKS`) and shared.

    Args:
        n_f: An outward face normal (a signed unit axis).

    Returns:
        Shape ``(len(ESCAPE_DIRECTIONS),)``, bool, read-only.
    """
    key = tuple(n_f.tolist())
    mask = _WALL_MASKS.get(key)
    if mask is None:
        mask = _WALL_MASKS[key] = ESCAPE_DIRECTIONS @ n_f > WALL_TOLERANCE
        mask.flags.writeable = False
    return mask


_WALL_MASKS: dict[tuple[float, ...], np.ndarray] = {}


def closed_by_walls(faces: tuple[tuple[int, int], ...]) -> np.ndarray:
    """The union of :func:`closed_by_wall` of the faces ``(axis, high)``, kept per face set.

    One reason: the border rule's near faces are one of a few dozen sets, and
    the union of their masks is the same array each time (read-only).
    """
    mask = _WALLS_MASKS.get(faces)
    if mask is None:
        mask = np.zeros(len(ESCAPE_DIRECTIONS), dtype=bool)
        for axis, high in faces:
            mask = mask | closed_by_wall(FACE_NORMALS[axis][high])
        mask.flags.writeable = False
        _WALLS_MASKS[faces] = mask
    return mask


_WALLS_MASKS: dict[tuple[tuple[int, int], ...], np.ndarray] = {}


def face_dots(axis: int, high: int) -> np.ndarray:
    """``bearing_dots`` of the face normal ``FACE_NORMALS[axis][high]`` with ``ESCAPE_DIRECTIONS``.

    One reason: the resister's table of dots has a row per near face, and a
    face normal is one of six constants: each row is computed once, by
    :func:`~duavnet.formation.bearing_dots` itself (the same floats), and shared
    (read-only).
    """
    row = _FACE_DOTS.get((axis, high))
    if row is None:
        row = bearing_dots(FACE_NORMALS[axis][high][None, :], ESCAPE_DIRECTIONS)[0]
        row.flags.writeable = False
        _FACE_DOTS[(axis, high)] = row
    return row


_FACE_DOTS: dict[tuple[int, int], np.ndarray] = {}


def escape_bearings(x: np.ndarray, others: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The distances, bearings and approximate table of dots of :meth:`Resister.escape`.

    Args:
        x: The mUAV's position (u).
        others: Positions of the sensed dUAVs, shape ``(K, 3)`` (u).

    Returns:
        ``(d, bear, table)``: the distances ``(K,)`` (u), the bearings ``(K,
        3)`` as :meth:`Resister.escape_full` makes them, and ``bear @
        DirectionColumns.of(ESCAPE_DIRECTIONS)``, ``(K, D)``; all read-only.
    """
    # The bearings of escape_full (``.sum`` is ``np.add.reduce``, without its wrapper)
    rel = others - x
    d = np.sqrt(_add_reduce(rel * rel, axis=1))
    bear = rel / np.maximum(d, 1e-9)[:, None]
    table = bear @ DirectionColumns.of(ESCAPE_DIRECTIONS)
    d.flags.writeable = bear.flags.writeable = table.flags.writeable = False
    return d, bear, table


class SharedSensing:
    """What the resister senses at one set of positions, kept for the next asker.

    One reason: the mission observer's enclosure test after step ``t``
    (:meth:`~duavnet.protocols.mission_observer.MissionObserver.enclosed`) and
    the resister's escape before step ``t + 1`` see the same positions (nothing
    moves between a step's observers and the next step's forces), so what the
    first one computes serves the second:

    - :meth:`sensed`, the ``kin.within`` query, keyed by the positions'
      version (``Kinematics.version``, bumped by every step) and the liveness
      version (``Kinematics.alive_version``, bumped by every kill): a step or a
      kill asks again;
    - :meth:`get`, :func:`escape_bearings`, keyed by the bytes of the mUAV's
      position and of the sensed positions: a changed position or set makes a
      new table.

    A kept result is what a new computation gives (the same floats in, the same
    operations); the arrays are read-only.
    """

    def __init__(self) -> None:
        self._where: tuple | None = None
        self._found: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._key: bytes | None = None
        self._held: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def sensed(self, kin: Kinematics, me: int, r: float, limit: int
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``kin.within(me, r, limit)`` and the positions ``kin.pos[idx]``, kept or made."""
        where = (kin, kin.version, kin.alive_version, me, r, limit)
        found = self._found
        old = self._where
        if found is None or old[0] is not kin or old[1:] != where[1:]:
            idx, dists = kin.within(me, r, limit=limit)
            others = kin.pos.take(idx, axis=0)  # == pos[idx]
            idx.flags.writeable = dists.flags.writeable = others.flags.writeable = False
            found = self._found = (idx, dists, others)
            self._where = where
        return found

    def get(self, x: np.ndarray, others: np.ndarray
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:func:`escape_bearings` of ``(x, others)``, kept or made."""
        key = x.tobytes() + others.tobytes()
        held = self._held
        if held is None or key != self._key:
            held = self._held = escape_bearings(x, others)
            self._key = key
        return held


@BEHAVIOURS.register("resister")
class Resister(MuavBehaviour):
    """The default intruder: holds its goal, escapes toward open space, steers clear (SPEC 13).

    Each step, with ``S`` the dUAVs within ``muav.sense_range`` and ``C`` those
    of them closer than ``muav.eps_m``:

    - ``S`` empty: move to ``muav.goal`` (default the zone centre) with weight
      ``muav.goal_weight``: it wants to stay in the zone.
    - Otherwise it scores every candidate direction ``d`` by its angle to the
      nearest sensed dUAV (the direction of the largest angular gap scores
      highest) minus ``FACE_PENALTY * max(0, d . n_f) * (1 - s_f / margin)`` for
      every face ``f`` (outward normal ``n_f``) nearer than ``margin =
      max(muav.wobble_radius, muav.eps_m)``, ``s_f`` its distance to that face: a
      direction into a near face is worth less, since the wind (its wobble, up to
      ``wobble_radius``) could carry it out. Directions toward any dUAV in ``C``
      (``d . b_j > 0``) are excluded: it does not close in on a dUAV inside its
      threshold. It flies the best remaining direction at top speed; if the best
      score is not positive it holds (zero own force).
    - No direction left (``C`` surrounds it, no half-space is free): it is
      boxed in and yields as SPEC 3 says, ``sum_j (x - x_j)/d_j (eps_m - d_j + c)``.

    The own part obeys the border rule; the yield, like separation, does not.
    """

    name = "resister"
    steers_clear = True

    def __init__(self, cfg: Config, rng: np.random.Generator) -> None:
        super().__init__(cfg, rng)
        mu = cfg.muav
        self.goal = np.asarray(cfg.zone.point_or_centre(mu.goal), dtype=float)
        self.eps = mu.eps_m
        self.avoid = mu.avoid_range
        self.c = cfg.swarm.separation_c
        self.margin = max(mu.wobble_radius, mu.eps_m)
        #: Distance from a face within which its own outward motion stops (u):
        #: ``eps_m``, or with ``muav.border_margin = "wind"`` the wind's reach too.
        self.border = self.margin if mu.border_margin == "wind" else self.eps
        #: ``wind``: a face within ``border`` closes its half-space of directions.
        self.faces_close = mu.border_margin == "wind"
        self._zone_l = self.zone.tolist()
        #: What it senses, shared with the mission observer (:class:`SharedSensing`).
        self.shared = SharedSensing()

    def sensed(self, kin: Kinematics, me: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The sensed dUAVs of :meth:`force`: ``kin.within`` of the sense range, with positions.

        Kept by :class:`SharedSensing` until the next step or kill.

        Returns:
            ``(idx, dists, others)``: the ids ascending, their distances from
            ``kin.within`` (u), and ``kin.pos[idx]`` (u).
        """
        return self.shared.sensed(kin, me, self.cfg.muav.sense_range, self.n_duavs)

    def escape(self, x: np.ndarray, others: np.ndarray,
               anchor: np.ndarray | None = None) -> tuple[np.ndarray, bool]:
        """The own force and whether the mUAV is boxed in, given the sensed dUAVs.

        :meth:`escape_full` (the plain reference path), with its direction chosen
        by :func:`~duavnet.direction_scan.escape_choice`: the exact floats of the
        few directions that can win, the full scan where it cannot decide.

        Args:
            x: The mUAV's position (u).
            others: Positions of the sensed dUAVs, shape ``(K, 3)``, ``K >= 1`` (u).
            anchor: The mUAV's anchor, whose distance to the faces counts (u);
                None: ``x``.

        Returns:
            ``(force, boxed)`` as :meth:`escape_full`.
        """
        d, bear, table = self.shared.get(x, others)  # == escape_bearings(x, others)
        a_l = x.tolist() if anchor is None else anchor.tolist()
        faces = [face_dots(axis, high) for axis, high in self._near_faces(a_l)]
        close = d < self.avoid
        closes = close.tolist()  # == close.any() below, and escape_choice's list
        walls = None
        if True not in closes:
            close = closes = None
        elif self.faces_close:
            keys = near_face_keys(x.tolist(), a_l, self._zone_l, self.border)
            if keys:
                walls = closed_by_walls(keys)
        got = escape_choice(bear, close, ESCAPE_DIRECTIONS, faces, walls, closes, table)
        if got is None:
            return self.escape_full(x, others, anchor)
        best, positive = got
        if best < 0:
            return np.zeros(3), True
        if not positive:
            return np.zeros(3), False
        return ESCAPE_DIRECTIONS[best] * self.vmax, False

    def escape_full(self, x: np.ndarray, others: np.ndarray,
                    anchor: np.ndarray | None = None) -> tuple[np.ndarray, bool]:
        """:meth:`escape` by scoring every candidate direction.

        Args:
            x: The mUAV's position (u).
            others: Positions of the sensed dUAVs, shape ``(K, 3)``, ``K >= 1`` (u).
            anchor: The mUAV's anchor, whose distance to the faces counts (u);
                None: ``x``.

        Returns:
            ``(force, boxed)``: the own force before the border rule (u/tick), and
            True when every candidate direction is blocked.
        """
        rel = others - x
        d = np.sqrt((rel * rel).sum(axis=1))
        bear = rel / np.maximum(d, 1e-9)[:, None]
        a = x if anchor is None else anchor
        dots = bearing_dots(bear, ESCAPE_DIRECTIONS)
        # == angles_of_dots of the table of the bearings' rows and a row per near face:
        # the face rows are constants (face_dots), and a maximum is exact in any order
        cos = np.maximum.reduce(dots, axis=0)
        for axis, high in self._near_faces(a.tolist()):
            np.maximum(cos, face_dots(axis, high), out=cos)
        score = angles_of_cosines(cos)
        close = d < self.avoid
        if close.any():
            # == facing_any(bear[close], dirs): some close dUAV ahead (positive dot)
            blocked = np.logical_or.reduce(dots[close] > 0.0, axis=0)
            if self.faces_close:
                walls = near_face_keys(x.tolist(), a.tolist(), self._zone_l, self.border)
                if walls:
                    blocked = blocked | closed_by_walls(walls)
            if blocked.all():
                return np.zeros(3), True
            score = np.where(blocked, -np.inf, score)
        best = int(np.argmax(score))
        if not score[best] > 0.0:
            return np.zeros(3), False
        return ESCAPE_DIRECTIONS[best] * self.vmax, False

    def _near_faces(self, a: list[float]) -> list[tuple[int, int]]:
        """The faces ``(axis, high)`` nearer to ``a`` than ``margin``, ``-x, +x, -y, ...``.

        :meth:`_near_faces_full` (the plain reference path), with its six
        comparisons first: mostly none holds, and the list is empty.
        """
        zone = self._zone_l
        margin = self.margin
        a0, a1, a2 = a
        if not (a0 < margin or zone[0] - a0 < margin or a1 < margin
                or zone[1] - a1 < margin or a2 < margin or zone[2] - a2 < margin):
            return []
        return self._near_faces_full(a)

    def _near_faces_full(self, a: list[float]) -> list[tuple[int, int]]:
        """:meth:`_near_faces` as one list of every axis and face."""
        zone = self._zone_l
        margin = self.margin
        return [(axis, high) for axis, ai in enumerate(a)
                for high, dist in ((0, ai), (1, zone[axis] - ai)) if dist < margin]

    def yield_force(self, x: np.ndarray, others: np.ndarray) -> np.ndarray:
        """SPEC-3 separation from the dUAVs closer than ``eps_m`` (u/tick).

        ``sum_j (x - x_j) / max(d_j, 1e-9) * (eps_m - d_j + c)`` over ``d_j <
        eps_m``. A few dUAVs (up to :data:`YIELD_FLOATS`) in plain floats
        (:meth:`yield_floats`), more as numpy rows (:meth:`yield_rows`, the
        plain reference path): the same floats.
        """
        if len(others) <= YIELD_FLOATS:
            return self.yield_floats(x, others)
        return self.yield_rows(x, others)

    def yield_rows(self, x: np.ndarray, others: np.ndarray) -> np.ndarray:
        """:meth:`yield_force` as numpy rows."""
        rel = x - others
        d = np.sqrt((rel * rel).sum(axis=1))
        hit = d < self.eps
        if not hit.any():
            return np.zeros(3)
        dh = np.maximum(d[hit], 1e-9)
        return ((rel[hit] / dh[:, None]) * (self.eps - d[hit] + self.c)[:, None]).sum(axis=0)

    def yield_floats(self, x: np.ndarray, others: np.ndarray) -> np.ndarray:
        """:meth:`yield_rows` in plain floats, bit for bit.

        Each term as the rows' elementwise operations make it, summed from
        ``0.0`` in row order as ``sum(axis=0)`` does.
        """
        eps, c = self.eps, self.c
        x0, x1, x2 = x.tolist()
        s0 = s1 = s2 = 0.0
        hit = False
        for o0, o1, o2 in others.tolist():
            r0, r1, r2 = x0 - o0, x1 - o1, x2 - o2
            d = _sqrt((r0 * r0 + r1 * r1) + r2 * r2)
            if d < eps:
                hit = True
                dh = max(d, 1e-9)
                mag = eps - d + c
                s0 += r0 / dh * mag
                s1 += r1 / dh * mag
                s2 += r2 / dh * mag
        return np.array([s0, s1, s2]) if hit else np.zeros(3)

    def force(self, t: float, kin: Kinematics, me: int) -> np.ndarray:
        """Own force (border rule applied) plus the yield when boxed in (u/tick)."""
        x = kin.pos[me]
        anchor = kin.anchor[me]
        idx, _, others = self.sensed(kin, me)
        if len(idx) == 0:
            d = self.goal - anchor
            n = norm3(d)
            if n < 1e-12:
                return np.zeros(3)
            f = d / n * min(self.vmax, n) * self.cfg.muav.goal_weight
            return border_rule(f, x, kin.anchor[me], self.zone, self.border)
        f, boxed = self.escape(x, others, anchor)
        if boxed:
            return self.yield_force(x, others)
        if _or_reduce(f):  # == f.any()
            f = border_rule(f, x, kin.anchor[me], self.zone, self.border)
        return f
