"""Intersection geometry: roads, the ego path, conflict zones, lane extents and occluders.

Frame: ``x`` east, ``y`` north [m], the intersection centre at the origin. The main road runs
east-west with one lane each way, lane width ``w``: the *near* lane (centre ``y = -w/2``)
carries eastbound traffic coming from the ego's left, the *far* lane (``y = +w/2``) westbound
traffic coming from its right (right-hand traffic). The ego comes from the south on the minor
road (its lane centre ``x = +w/2``), heading north; its stop line lies ``stop_line_gap`` before
the main road's edge ``y = -w``.

* crossing: the ego goes straight north across both lanes (two conflict zones);
* merging: the ego turns left on a quarter circle of radius ``R`` (starting after the stop line)
  onto the far lane: it crosses the near lane and merges into the far lane (westbound).

Ego path coordinate ``s`` [m]: arc length of the ego *front* (the shield's origin), 0 at the
stop line. Lane coordinate ``u`` [m]: position of a vehicle front along its lane, increasing in
its travel direction (``u = x`` eastbound, ``u = -x`` westbound).

The ego body is a ``length x width`` rectangle whose axis is the chord direction from the path
point ``length`` behind the front to the front; the front centre (the sensor) is on the path.
A conflict zone is the stretch of path over which the ego body overlaps the band a lane's
vehicles sweep (lane centre +- vehicle width / 2). Along the lane the zone is the hull of the
ego body's extent over that stretch. For a straight crossing both are exact, and "both bodies in
the zone at once" is exactly body overlap; for the turn the hull is conservative (sampled at
2 cm and padded by the sample spacing; the zone boundaries on the path are bisected to 1e-9 m).

A merge is a zone too (DESIGN.md): its lane is the target lane, ``enter`` = where the ego body
first overlaps the target lane, ``exit`` = merge point + ego length (ego rear at the merge point,
the end of the turn), along the lane from the hull's start ``u_in`` to the merge point ``u_m``.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .config import WorldParams


class Box(NamedTuple):
    """Axis-aligned occluder ``[x0, x1] x [y0, y1]`` [m]."""

    x0: float
    y0: float
    x1: float
    y1: float


@dataclass(frozen=True)
class Path:
    """The ego front's path: straight north along ``x = x0`` from the stop line at ``y = y_stl``;
    with ``radius`` set, a left quarter circle starting at ``s_arc`` then straight west.

    ``point(s)`` and ``heading(s)`` take a path coordinate ``s`` [m] (0 at the stop line; any
    real: the straight parts extend to infinity both ways).
    """

    x0: float
    y_stl: float
    radius: float | None = None
    s_arc: float = math.inf  # start of the arc [m]

    @property
    def s_arc_end(self) -> float:
        """End of the arc = the merge point [m] (``inf`` for a straight path)."""
        return self.s_arc + 0.5 * math.pi * self.radius if self.radius is not None else math.inf

    def point(self, s: float) -> tuple[float, float]:
        """Position ``(x, y)`` [m] of the ego front at path coordinate ``s`` [m]."""
        if s <= self.s_arc:
            return self.x0, self.y_stl + s
        r = self.radius
        assert r is not None
        y_a = self.y_stl + self.s_arc
        phi = (s - self.s_arc) / r
        if phi <= 0.5 * math.pi:
            return self.x0 - r + r * math.cos(phi), y_a + r * math.sin(phi)
        return self.x0 - r - (s - self.s_arc_end), y_a + r

    def heading(self, s: float) -> tuple[float, float]:
        """Unit tangent ``(hx, hy)`` at ``s``."""
        if s <= self.s_arc:
            return 0.0, 1.0
        assert self.radius is not None
        phi = (s - self.s_arc) / self.radius
        if phi <= 0.5 * math.pi:
            return -math.sin(phi), math.cos(phi)
        return -1.0, 0.0

    def points(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Vectorised :meth:`point` (numpy arrays)."""
        s = np.asarray(s, dtype=float)
        x = np.full_like(s, self.x0)
        y = self.y_stl + s
        if self.radius is not None:
            # the same formulas as :meth:`point`, evaluated only where each piece applies
            r = self.radius
            y_a = self.y_stl + self.s_arc
            on_arc = s > self.s_arc
            if on_arc.any():
                # s > s_arc: the angle is positive; it is capped at the arc's end
                phi = np.minimum((s[on_arc] - self.s_arc) / r, 0.5 * math.pi)
                x[on_arc] = self.x0 - r + r * np.cos(phi)
                y[on_arc] = y_a + r * np.sin(phi)
                after = s > self.s_arc_end
                if after.any():
                    x[after] = self.x0 - r - (s[after] - self.s_arc_end)
                    y[after] = y_a + r
        return x, y

    def body_corners(self, s: np.ndarray, length: float, width: float) -> tuple[np.ndarray, np.ndarray]:
        """Corner coordinates ``(xs, ys)``, each of shape ``(len(s), 4)``, of the ego body with its
        front centre at ``s``: the axis is the chord from the path point ``length`` behind."""
        s = np.asarray(s, dtype=float)
        n = s.shape[0]
        px, py = self.points(np.concatenate((s, s - length)))  # fronts and the points behind
        fx, fy, bx, by = px[:n], py[:n], px[n:], py[n:]
        ex, ey = fx - bx, fy - by
        norm = np.hypot(ex, ey)
        ex, ey = ex / norm, ey / norm
        rx, ry = fx - length * ex, fy - length * ey  # rear centre, exactly ``length`` behind
        nx, ny = -ey * (0.5 * width), ex * (0.5 * width)
        xs = np.stack([fx + nx, fx - nx, rx - nx, rx + nx], axis=-1)
        ys = np.stack([fy + ny, fy - ny, ry - ny, ry + ny], axis=-1)
        return xs, ys

    def body_corners_at(self, s: float, length: float, width: float) -> tuple[list[float], list[float]]:
        """Scalar :meth:`body_corners`: the corner ``x`` and ``y`` lists of the body at ``s``."""
        fx, fy = self.point(s)
        bx, by = self.point(s - length)
        ex, ey = fx - bx, fy - by
        norm = math.hypot(ex, ey)
        ex, ey = ex / norm, ey / norm
        rx, ry = fx - length * ex, fy - length * ey
        nx, ny = -ey * (0.5 * width), ex * (0.5 * width)
        return [fx + nx, fx - nx, rx - nx, rx + nx], [fy + ny, fy - ny, ry - ny, ry + ny]

    def body_polygon(self, s: float, length: float, width: float) -> list[tuple[float, float]]:
        """The four corners of the ego body at ``s`` (for rendering)."""
        xs, ys = self.body_corners_at(s, length, width)
        return list(zip(xs, ys, strict=True))


@dataclass(frozen=True)
class LaneGeom:
    """One main-road lane and its conflict zone with the ego path.

    ``y`` [m] centre line; ``direction`` +1 (eastbound, ``u = x``) or -1 (westbound,
    ``u = -x``). Along the lane: the zone spans ``(u_in, u_in + zone_len)``; a vehicle (front
    ``u``, length ``L``) is in it while ``u_in < u < u_in + zone_len + L``; its shield distance is
    ``d = u_in - u``. Along the ego path the zone spans front positions ``(s_enter, s_exit)``.
    Vehicles spawn with their front at ``u_spawn`` (out of sensor range from every ego position
    of the episode) and are removed once their rear passes ``u_remove`` (out of sensor reach for
    the target lane; 60 m past the zone for a crossed lane, where they can no longer interact).
    """

    id: str
    y: float
    direction: int
    u_in: float
    zone_len: float
    s_enter: float
    s_exit: float
    u_spawn: float
    u_remove: float
    merge: bool = False  # the ego merges into this lane (its zone is the merge zone)

    def u_to_x(self, u: float) -> float:
        """Lane coordinate to ``x`` [m]."""
        return u if self.direction > 0 else -u


@dataclass(frozen=True)
class Geometry:
    """Everything geometric about one episode (drawn by :func:`make_geometry`)."""

    scenario: str
    lane_width: float
    stop_line_gap: float
    path: Path
    lanes: tuple[LaneGeom, ...]  # index 0 = near lane, 1 = far lane
    occluders: tuple[Box, ...]
    s_goal: float  # [m] the goal is reached when the ego front passes s_goal
    s_merge: float  # [m] merge point on the ego path (inf when crossing)
    u_merge: float  # [m] merge point on the target lane (nan when crossing)
    ego_length: float
    ego_width: float
    vehicle_width: float

    def ego_u(self, s: float) -> float:
        """The ego front's coordinate along the target lane [m]: merge point, then along the lane
        (extended linearly before the merge point: the front-gap convention of DESIGN.md)."""
        return self.u_merge + (s - self.s_merge)


def _uniform(rng: random.Random, lo_hi: tuple[float, float]) -> float:
    lo, hi = lo_hi
    return lo + (hi - lo) * rng.random()


def _band_overlap(ys: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """Whether each body (rows of corner ``y``) overlaps the open band ``lo < y < hi``.

    (The rows' extremes as column-wise maxima and minima: a reduction along rows of four is
    three times slower, and the comparisons do not depend on which of equal values is kept.)"""
    c0, c1, c2, c3 = ys[:, 0], ys[:, 1], ys[:, 2], ys[:, 3]
    top = np.maximum(np.maximum(c0, c1), np.maximum(c2, c3))
    bottom = np.minimum(np.minimum(c0, c1), np.minimum(c2, c3))
    out: np.ndarray = (top > lo) & (bottom < hi)
    return out


def _refine(path: Path, s_out: float, s_in: float, lo: float, hi: float, length: float,
            width: float) -> float:
    """Bisect between a sample outside the band (``s_out``) and one inside (``s_in``); return the
    last point known to be *outside* (conservative: the zone grows by < 1e-9 m)."""
    while abs(s_in - s_out) > 1e-9:
        mid = 0.5 * (s_out + s_in)
        _, ys = path.body_corners_at(mid, length, width)
        if max(ys) > lo and min(ys) < hi:
            s_in = mid
        else:
            s_out = mid
    return s_out


def conflict_interval(path: Path, band: tuple[float, float], s_range: tuple[float, float],
                      length: float, width: float, ds: float = 0.1,
                      need_exit: bool = True,
                      samples: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[float, float]:
    """Ego front positions ``(s_enter, s_exit)`` [m] between which the ego body overlaps the
    horizontal band ``band = (y_lo, y_hi)``; searched over ``s_range`` (must bracket it) on a
    ``ds`` grid, each boundary then bisected to 1e-9 m (the overlap set is one interval).
    With ``need_exit=False`` the body may stay in the band (a merge): ``s_exit`` is then inf.
    ``samples``: that grid and its corner ``y`` (:func:`body_samples`), when the caller has it."""
    lo, hi = band
    s, ys = samples if samples is not None else body_samples(path, s_range, length, width, ds)
    inside = _band_overlap(ys, lo, hi)
    idx = np.flatnonzero(inside)
    if idx.size == 0 or idx[0] == 0 or (need_exit and idx[-1] == len(s) - 1):
        raise ValueError("conflict_interval: s_range does not bracket the band crossing")
    i0, i1 = int(idx[0]), int(idx[-1])
    s_enter = _refine(path, float(s[i0 - 1]), float(s[i0]), lo, hi, length, width)
    if not need_exit:
        return s_enter, math.inf
    s_exit = _refine(path, float(s[i1 + 1]), float(s[i1]), lo, hi, length, width)
    return s_enter, s_exit


def body_samples(path: Path, s_range: tuple[float, float], length: float, width: float,
                 ds: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
    """The grid of :func:`conflict_interval` over ``s_range`` and the body corners' ``y`` on it."""
    s = np.arange(s_range[0], s_range[1] + ds, ds)
    _, ys = path.body_corners(s, length, width)
    return s, ys


def lane_extent_of_body(path: Path, s_lo: float, s_hi: float, direction: int, length: float,
                        width: float, ds: float = 0.02) -> tuple[float, float]:
    """Hull ``(u_lo, u_hi)`` [m] along a lane of direction ``direction`` of the ego body over
    front positions ``[s_lo, s_hi]``, padded by ``ds`` (a body point moves < ds between
    samples: every point is within ds of the chord, so the pad makes the hull conservative)."""
    s = np.append(np.arange(s_lo, s_hi, ds), s_hi)
    xs, _ = path.body_corners(s, length, width)
    u = xs * direction
    return float(u.min()) - ds, float(u.max()) + ds


def coverage_samples(path: Path, s_lo: float, s_hi: float, ds: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """The sensor positions ``(x, y)`` of :func:`lane_coverage`: the path over ``[s_lo, s_hi]``
    sampled every ``ds`` (one grid serves every lane)."""
    return path.points(np.append(np.arange(s_lo, s_hi, ds), s_hi))


def lane_coverage(path: Path, s_lo: float, s_hi: float, y_line: float, sensor_range: float,
                  ds: float = 1.0,
                  samples: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[float, float]:
    """``x``-interval [m] of the line ``y = y_line`` within ``sensor_range`` of any sensor
    position on the path over ``[s_lo, s_hi]`` (sampled every ``ds``; callers add a margin
    larger than ``ds``). ``samples``: :func:`coverage_samples` of the same grid, when the
    caller has it."""
    x, y = samples if samples is not None else coverage_samples(path, s_lo, s_hi, ds)
    h = np.abs(y - y_line)
    ok = h < sensor_range
    half = np.sqrt(np.maximum(sensor_range**2 - h[ok] ** 2, 0.0))
    return float((x[ok] - half).min()), float((x[ok] + half).max())


def make_occluders(rng: random.Random, w: float, params: WorldParams) -> tuple[Box, ...]:
    """Axis-aligned boxes at the four corners of the intersection (random presence, setback
    from both road edges and size). The roads span ``|x| <= w`` and ``|y| <= w``, so no box
    touches a lane or the ego path. Draw order is fixed (4 corners x 5 draws)."""
    boxes = []
    for cx, cy in ((-1, -1), (1, -1), (-1, 1), (1, 1)):  # SW, SE (near), NW, NE (far)
        p = params.occluder_p_near if cy < 0 else params.occluder_p_far
        present = rng.random() < p
        sbx, sby = _uniform(rng, params.occluder_setback), _uniform(rng, params.occluder_setback)
        lx, ly = _uniform(rng, params.occluder_size), _uniform(rng, params.occluder_size)
        if not present:
            continue
        xa = w + sbx
        ya = w + sby
        x0, x1 = (xa, xa + lx) if cx > 0 else (-xa - lx, -xa)
        y0, y1 = (ya, ya + ly) if cy > 0 else (-ya - ly, -ya)
        boxes.append(Box(x0, y0, x1, y1))
    return tuple(boxes)


def make_geometry(scenario: str, rng: random.Random, params: WorldParams,
                  occluders: tuple[Box, ...] | None = None) -> Geometry:
    """Draw one episode's geometry for ``scenario`` ("crossing" or "merging").

    Drawn: lane width, stop-line gap, (merging) turn radius, occluders (unless given).
    Derived: the zones, the goal, each lane's spawn / removal points.
    """
    w = _uniform(rng, params.lane_width)
    gap = _uniform(rng, params.stop_line_gap)
    y_stl = -w - gap
    x_e = 0.5 * w
    L, W, Wv = params.ego_length, params.ego_width, params.vehicle_width
    if scenario == "crossing":
        radius = None
        path = Path(x_e, y_stl)
        s_merge, u_merge = math.inf, math.nan
        s_goal = (w - y_stl) + L  # ego rear past the main road's far edge
    elif scenario == "merging":
        # The arc starts at or after the stop line (a car does not turn before it): R <= 1.5 w + gap.
        radius = min(w * _uniform(rng, params.turn_radius), 1.5 * w + gap)
        y_arc = 0.5 * w - radius
        path = Path(x_e, y_stl, radius, s_arc=y_arc - y_stl)
        s_merge = path.s_arc_end
        u_merge = -(x_e - radius)  # westbound: u = -x
        s_goal = s_merge + L + params.merge_goal_extra
    else:
        raise ValueError(f"unknown scenario {scenario!r}")
    if occluders is None:
        occluders = make_occluders(rng, w, params)

    L_MAX = params.vehicle_length[1]
    s_lo = -params.start_distance[1] - 1.0
    s_search = (-2.0 * w - 1.0, s_goal + 1.0)
    lanes = []
    # one sampled grid serves the conflict zones of both lanes (turns only)
    samples = body_samples(path, s_search, L, W) if scenario != "crossing" else None
    sensor_samples = coverage_samples(path, s_lo, s_goal)  # one grid for both lanes too
    for lane_id, y_c, direction in (("near", -0.5 * w, 1), ("far", 0.5 * w, -1)):
        band = (y_c - 0.5 * Wv, y_c + 0.5 * Wv)
        merge = scenario == "merging" and lane_id == "far"
        if scenario == "crossing":
            # Straight path: the front enters the band at its near edge, the rear leaves at its
            # far edge (exact).
            s_enter, s_exit = band[0] - y_stl, band[1] + L - y_stl
        elif merge:
            s_enter = conflict_interval(path, band, s_search, L, W, need_exit=False, samples=samples)[0]
            s_exit = s_merge + L
        else:
            s_enter, s_exit = conflict_interval(path, band, s_search, L, W, samples=samples)
        if scenario == "crossing":
            # Straight path: the body's extent along the lane is exact.
            u_lo, u_hi = sorted((direction * (x_e - 0.5 * W), direction * (x_e + 0.5 * W)))
        else:
            u_lo, u_hi = lane_extent_of_body(path, s_enter, s_exit, direction, L, W)
        if merge:
            u_hi = u_merge  # the merge zone ends at the merge point (DESIGN.md)
        x_lo, x_hi = lane_coverage(path, s_lo, s_goal, y_c, params.sensor_range, samples=sensor_samples)
        cov_lo, cov_hi = (x_lo, x_hi) if direction > 0 else (-x_hi, -x_lo)
        margin = 5.0  # > coverage sampling step (1 m): spawns are surely out of range
        lanes.append(
            LaneGeom(
                id=lane_id, y=y_c, direction=direction, u_in=u_lo, zone_len=u_hi - u_lo,
                s_enter=s_enter, s_exit=s_exit, u_spawn=min(cov_lo - margin, u_lo - 20.0),
                # Past its zone a vehicle of a crossed lane can no longer meet the ego: it leaves
                # the simulation 60 m on (saves IDM work; the car behind then has a gap > 60 m, where IDM's
                # interaction term is < 0.1 m/s^2). Target-lane vehicles stay
                # until out of sensor reach: they are the front vehicle.
                u_remove=cov_hi + margin if merge else min(cov_hi + margin, u_hi + 60.0 + L_MAX),
                merge=merge,
            )
        )
    return Geometry(
        scenario=scenario, lane_width=w, stop_line_gap=gap, path=path, lanes=tuple(lanes),
        occluders=occluders, s_goal=s_goal, s_merge=s_merge, u_merge=u_merge,
        ego_length=L, ego_width=W, vehicle_width=Wv,
    )
