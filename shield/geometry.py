"""Scene building from road geometry (numpy only): conflict zones from lane polylines and vehicle
footprints, approaches with several routes as virtual lanes.

The shield's scene is one-dimensional (DESIGN.md, Scene): distances along the ego path to the
zones it shares with other lanes, and along each lane to its zone. A simulator with a 2-D road
(highway-env, CARLA, a map) gets there with these helpers:

* :class:`Polyline`: a lane centreline or a route (arc length, points, projection);
* :func:`footprint`: a vehicle's rectangle with its front centre at arc length ``s`` of a path
  (its rear centre at ``s - length``: exact on straight paths, the chord on curves);
* :func:`conflict`: the interval of ego front positions in which the ego's footprint overlaps
  another route's corridor, and the interval of that route's front positions in which its
  vehicles' footprints overlap the ego's corridor: a :class:`Conflict`, i.e. a :class:`~shield.Zone`
  and the distances its lane's tracks are measured to; a route that joins the ego path is a
  *merge* (DESIGN.md: ``exit`` = merge point + ego length, ``length_on_lane`` = the overlap along
  the target lane);
* :func:`virtual_lanes`: an approach whose vehicles may take several routes (straight, left,
  right) whose intent is not known: each route that conflicts with the ego path is its own lane
  (``"<approach>:<route>"``) and every vehicle of the approach is a track on each of them (the
  worst case over its possible routes).

Soundness of the discretisation. Overlaps are decided on samples ``step`` apart; every footprint
and corridor is inflated by ``step`` on every side. A footprint (front centre and rear centre on
the path, the chord between them as its axis) moved along the path by at most ``step / 2`` moves
each of its corners by at most ``step / 2 * (1 + width / length)`` <= ``step`` (footprints are
no wider than long); a corridor built of chords ``step`` long deviates from the path by at most
``step / 2`` and leaves wedges of ``(width / 2 + margin + step) x turn`` at its joints, which the
helpers keep below ``step / 2`` (they refuse polylines that turn too sharply between points:
resample them finer). So a contact between two samples is seen at the nearer one, and the
intervals contain every contact (``tests/test_geometry.py`` checks this against an
independent brute force on a 40x finer grid with exact polygon overlap). ``margin`` [m] widens
every corridor and footprint sideways: the lateral tracking error the caller's world allows.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from .errors import ShieldInputError
from .types import LaneId


class Polyline:
    """A path through ``points`` (N x 2, N >= 2) [m], parametrised by arc length ``s``."""

    __slots__ = ("cum", "length", "points", "seg_dir", "seg_len")

    def __init__(self, points: Sequence[Sequence[float]] | np.ndarray) -> None:
        pts = np.asarray(points, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 2 or pts.shape[0] < 2 or not np.all(np.isfinite(pts)):
            raise ShieldInputError("polyline.points", "must be N >= 2 finite (x, y) points")
        seg = np.diff(pts, axis=0)
        seg_len = np.hypot(seg[:, 0], seg[:, 1])
        keep = np.concatenate([[True], seg_len > 1e-12])  # drop repeated points
        pts = pts[keep]
        if pts.shape[0] < 2:
            raise ShieldInputError("polyline.points", "has no length")
        seg = np.diff(pts, axis=0)
        self.seg_len = np.hypot(seg[:, 0], seg[:, 1])
        self.seg_dir = seg / self.seg_len[:, None]
        self.points = pts
        self.cum = np.concatenate([[0.0], np.cumsum(self.seg_len)])
        self.length = float(self.cum[-1])

    def point(self, s: float | np.ndarray) -> np.ndarray:
        """Point(s) at arc length ``s`` [m]; beyond the ends the end segments are extended."""
        s = np.asarray(s, dtype=float)
        i = np.clip(np.searchsorted(self.cum, s, side="right") - 1, 0, len(self.seg_len) - 1)
        out: np.ndarray = self.points[i] + (s - self.cum[i])[..., None] * self.seg_dir[i]
        return out

    def direction(self, s: float | np.ndarray) -> np.ndarray:
        """Unit tangent(s) at arc length ``s``."""
        s = np.asarray(s, dtype=float)
        i = np.clip(np.searchsorted(self.cum, s, side="right") - 1, 0, len(self.seg_len) - 1)
        out: np.ndarray = self.seg_dir[i]
        return out

    def project(self, p: Sequence[float] | np.ndarray) -> tuple[float, float]:
        """``(s, lateral)`` of the closest point of the path to ``p`` (lateral > 0: left)."""
        q = np.asarray(p, dtype=float)
        rel = q - self.points[:-1]
        t = np.clip(np.einsum("ij,ij->i", rel, self.seg_dir), 0.0, self.seg_len)
        foot = self.points[:-1] + t[:, None] * self.seg_dir
        dist = np.hypot(*(q - foot).T)
        i = int(np.argmin(dist))
        d = self.seg_dir[i]
        lat = float(d[0] * (q[1] - foot[i][1]) - d[1] * (q[0] - foot[i][0]))
        return float(self.cum[i] + t[i]), lat

    def max_turn(self) -> float:
        """The largest heading change between consecutive segments [rad]."""
        if len(self.seg_dir) < 2:
            return 0.0
        a, b = self.seg_dir[:-1], self.seg_dir[1:]
        cross = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
        dot = np.einsum("ij,ij->i", a, b)
        return float(np.max(np.abs(np.arctan2(cross, dot))))


def concat(paths: Sequence[Polyline]) -> Polyline:
    """The paths joined end to start (a route through several lanes)."""
    pts = [paths[0].points]
    for p in paths[1:]:
        pts.append(p.points[1:] if np.allclose(p.points[0], pts[-1][-1], atol=1e-6) else p.points)
    return Polyline(np.concatenate(pts))


def footprint(path: Polyline, s: float | np.ndarray, length: float | np.ndarray, width: float) -> np.ndarray:
    """The rectangle(s) (..., 4, 2) of a vehicle whose front centre is at arc length ``s`` and
    rear centre at ``s - length`` (the chord on curves), ``width`` wide."""
    front = path.point(s)
    rear = path.point(np.asarray(s, dtype=float) - length)
    axis = front - rear
    norm = np.linalg.norm(axis, axis=-1, keepdims=True)
    axis = np.where(norm > 1e-12, axis / np.maximum(norm, 1e-300), path.direction(s))
    side = np.stack([-axis[..., 1], axis[..., 0]], axis=-1) * (0.5 * width)
    return np.stack([front + side, front - side, rear - side, rear + side], axis=-2)


def _sat_overlap(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Whether convex quads ``a`` (..., 4, 2) and ``b`` (..., 4, 2) overlap (separating axes;
    touching counts as overlap). Broadcasts over the leading axes."""
    a, b = np.broadcast_arrays(a, b)
    separated = np.zeros(a.shape[:-2], dtype=bool)
    for poly in (a, b):
        edges = np.roll(poly, -1, axis=-2) - poly
        normals = np.stack([-edges[..., 1], edges[..., 0]], axis=-1)  # (..., 4, 2)
        pa = np.einsum("...kd,...md->...km", normals, a)  # (..., 4 axes, 4 points)
        pb = np.einsum("...kd,...md->...km", normals, b)
        gap = (pa.min(-1) > pb.max(-1)) | (pb.min(-1) > pa.max(-1))
        separated |= gap.any(-1)
    return ~separated


def _any_overlap(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """For each quad of ``a`` (M, 4, 2): whether it overlaps any quad of ``b`` (K, 4, 2). Pairs
    whose bounding circles are apart are skipped (they cannot overlap); the rest go through
    :func:`_sat_overlap`."""
    ca, cb = a.mean(axis=1), b.mean(axis=1)
    ra = np.max(np.linalg.norm(a - ca[:, None], axis=-1), axis=1)
    rb = np.max(np.linalg.norm(b - cb[:, None], axis=-1), axis=1)
    dist = np.linalg.norm(ca[:, None] - cb[None, :], axis=-1)
    i, k = np.nonzero(dist <= ra[:, None] + rb[None, :] + 1e-9)
    out = np.zeros(len(a), dtype=bool)
    if i.size:
        hit = _sat_overlap(a[i], b[k])
        out[np.unique(i[hit])] = True
    return out


def _lateral(path: Polyline, pts: np.ndarray) -> np.ndarray:
    """Distance of each point (N, 2) to ``path`` (vectorised :meth:`Polyline.project`)."""
    rel = pts[:, None, :] - path.points[None, :-1, :]
    t = np.clip(np.einsum("nij,ij->ni", rel, path.seg_dir), 0.0, path.seg_len[None, :])
    foot = path.points[None, :-1, :] + t[..., None] * path.seg_dir[None]
    out: np.ndarray = np.min(np.linalg.norm(pts[:, None, :] - foot, axis=-1), axis=1)
    return out


def _corridor(
    path: Polyline, width: float, step: float, s0: float = 0.0, s1: float | None = None
) -> np.ndarray:
    """The corridor of ``path`` over ``[s0, s1]`` as quads (M, 4, 2) of length <= ``step``."""
    s1 = path.length if s1 is None else s1
    n = max(1, math.ceil((s1 - s0) / step))
    s = np.linspace(s0, s1, n + 1)
    return footprint(path, s[1:], s[1:] - s[:-1], width)


@dataclass(frozen=True)
class Conflict:
    """Where the ego path meets another route.

    ``s_enter`` / ``s_exit`` [m]: ego front positions along the ego path between which the ego's
    footprint overlaps the route's corridor (``Zone.enter`` / ``Zone.exit`` are these minus the
    ego's current front position); ``u_enter`` [m]: the route's front position at which its
    vehicles first overlap the ego's corridor (a track's ``d`` = ``u_enter`` minus its front
    position); ``length_on_lane`` [m]: beyond ``u_enter + length_on_lane + length`` a vehicle has
    surely left; ``merge``: the route joins the ego path (``s_exit`` = merge point + ego length,
    ``u_merge`` the merge point on the route).
    """

    lane: LaneId
    s_enter: float
    s_exit: float
    u_enter: float
    length_on_lane: float
    merge: bool = False
    s_merge: float | None = None
    u_merge: float | None = None


def _interval(hit: np.ndarray, s: np.ndarray, step: float) -> tuple[float, float] | None:
    idx = np.flatnonzero(hit)
    if idx.size == 0:
        return None
    return float(s[idx[0]] - step), float(s[idx[-1]] + step)


def conflict(
    ego_path: Polyline,
    route: Polyline,
    lane: LaneId,
    *,
    ego_length: float,
    ego_width: float,
    other_length: float,
    other_width: float,
    margin: float = 0.5,
    step: float = 0.25,
    join_tol: float = 0.05,
) -> Conflict | None:
    """The :class:`Conflict` of ``route`` with ``ego_path`` (``None`` if their corridors never
    overlap), for vehicles of the given sizes [m] (module docstring: ``margin``, ``step``).

    A route whose centreline comes within ``join_tol`` [m] of the ego path and stays on it to
    the end of ``ego_path`` (or of ``route``) joins it: a merge. The merge point is the first
    such point; the zone then ends at ``merge point + ego_length`` (the ego rear past it) and
    ``length_on_lane`` is the overlap's length along the route up to the merge point."""
    for name, value in (
        ("ego_length", ego_length),
        ("ego_width", ego_width),
        ("other_length", other_length),
        ("other_width", other_width),
        ("step", step),
    ):
        if not (math.isfinite(value) and value > 0.0):
            raise ShieldInputError(name, f"must be a finite number > 0, got {value!r}")
    if not (math.isfinite(margin) and margin >= 0.0):
        raise ShieldInputError("margin", f"must be a finite number >= 0, got {margin!r}")
    for name, path, w in (("ego_path", ego_path, ego_width), ("route", route, other_width)):
        # a corridor of chords `step` long leaves wedges of (half width) x (turn) at its joints:
        # the inflation (step per side) covers them while they stay below step / 2
        if path.max_turn() * (0.5 * w + margin + step) > 0.5 * step:
            raise ShieldInputError(
                name, f"turns too sharply between its points for step={step}: resample it finer"
            )
    if max(ego_width / ego_length, other_width / other_length) > 1.0:
        raise ShieldInputError("width", "a footprint wider than long is not supported (module docstring)")
    grow = 2.0 * step  # the discretisation's inflation (module docstring), both sides
    ego_w, other_w = ego_width + 2.0 * margin + grow, other_width + 2.0 * margin + grow
    # ego side: front positions whose (inflated) footprint meets the route's corridor
    s = np.arange(0.0, ego_path.length + ego_length + step, step)
    ego_fp = footprint(ego_path, s, ego_length + grow, ego_w)
    ego_fp = _shift_front(ego_fp, ego_path, s, step)
    route_cor = _corridor(route, other_w, step)
    hit_ego = _any_overlap(ego_fp, route_cor)
    span_s = _interval(hit_ego, s, step)
    if span_s is None:
        return None
    u = np.arange(0.0, route.length + other_length + step, step)
    oth_fp = _shift_front(footprint(route, u, other_length + grow, other_w), route, u, step)
    ego_cor = _corridor(ego_path, ego_w, step)
    hit_oth = _any_overlap(oth_fp, ego_cor)
    span_u = _interval(hit_oth, u, step)
    if span_u is None:  # pragma: no cover - the two overlaps are the same contact
        return None
    u_a, u_b = span_u
    # merge: the route's centreline runs on the ego path from some point to its end
    lat = _lateral(ego_path, route.point(u[u <= route.length]))
    on = lat <= join_tol
    if on.size and on[-1]:
        first = int(np.flatnonzero(~on)[-1] + 1) if (~on).any() else 0
        u_m = float(u[first])
        s_m = ego_path.project(route.point(u_m))[0]
        return Conflict(
            lane, span_s[0], s_m + ego_length + step, u_a, max(step, u_m - u_a + step), True, s_m, u_m
        )
    return Conflict(lane, span_s[0], span_s[1], u_a, max(step, u_b - u_a - other_length), False)


def _shift_front(fp: np.ndarray, path: Polyline, s: np.ndarray, step: float) -> np.ndarray:
    """Footprints lengthened by ``step`` at the front as well (the inflation is symmetric)."""
    d = path.direction(s) * step
    out = fp.copy()
    out[..., 0, :] += d
    out[..., 1, :] += d
    return out


def virtual_lanes(
    ego_path: Polyline,
    approach: LaneId,
    routes: Mapping[str, Polyline],
    **sizes: float,
) -> dict[str, Conflict]:
    """The conflicts of every route of ``approach`` with the ego path, keyed (and named as
    lanes) ``"<approach>:<route>"``; routes that never meet the ego path are left out. A vehicle
    of the approach whose route is not known is a track on each of them (the worst case over
    its possible routes); once its position tells its route, on that route's lane only.
    ``sizes``: the keywords of :func:`conflict`."""
    out: dict[str, Conflict] = {}
    for name, path in routes.items():
        lane = f"{approach}:{name}"
        c = conflict(ego_path, path, lane, **sizes)
        if c is not None:
            out[lane] = c
    return out
