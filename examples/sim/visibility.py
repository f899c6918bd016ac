"""Visibility by ray casting from the ego's sensor point onto the (straight) lane centre lines.

A point ``P`` of a lane is seen when it lies within ``sensor_range`` of the sensor ``S`` and the
segment ``S -> P`` crosses no occluder box. For a horizontal line and a convex box lying between
``S`` and the line, the hidden points form one open interval, the *shadow*: the central
projection from ``S`` of the box (clipped to the slab between ``S`` and the line) onto the line,
i.e. the hull of its projected corners. Rays that graze a box edge see (open intervals).
Only the static boxes occlude (not other vehicles), as in the paper's high-level simulator.

All functions are pure and work on plain floats (they run every step).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from .geometry import Box

INF = math.inf
Interval = tuple[float, float]


def shadow_on_line(sx: float, sy: float, box: Box, y_line: float) -> Interval | None:
    """Open ``x``-interval [m] of the line ``y = y_line`` that ``box`` hides from ``(sx, sy)``,
    or ``None``. Endpoints may be infinite (sensor level with the box: the shadow runs off)."""
    x0, y0, x1, y1 = box
    # the box clipped to the slab between the sensor and the line (as max / min: ties keep the
    # box's own value)
    if y_line > sy:
        c0, c1 = (sy if sy > y0 else y0), (y_line if y_line < y1 else y1)
    elif y_line < sy:
        c0, c1 = (y_line if y_line > y0 else y0), (sy if sy < y1 else y1)
    else:
        return None  # rays along the line itself; boxes never touch a lane
    if c0 >= c1:
        return None  # the box is not between the sensor and the line
    # The hull of the four projected corners, row by row (the two corners of a row written out:
    # this runs for every box between the sensor and a lane, every step).
    lo, hi = INF, -INF
    dy_line = y_line - sy
    for cy in (c0, c1):
        dy = cy - sy
        if abs(dy) < 1e-12:  # the row is level with the sensor: its rays run parallel to the line
            if x0 == sx or x1 == sx:  # sensor on the box boundary: hides everything (never happens)
                return (-INF, INF)
            xa = -INF if x0 < sx else INF
            xb = -INF if x1 < sx else INF
        else:
            scale = dy_line / dy
            xa = sx + (x0 - sx) * scale
            xb = sx + (x1 - sx) * scale
        if xa < lo:
            lo = xa
        if xa > hi:
            hi = xa
        if xb < lo:
            lo = xb
        if xb > hi:
            hi = xb
    return (lo, hi)


def range_on_line(sx: float, sy: float, y_line: float, sensor_range: float) -> Interval | None:
    """Closed ``x``-interval [m] of the line within ``sensor_range`` of the sensor, or ``None``."""
    h = y_line - sy
    rem = sensor_range * sensor_range - h * h
    if rem < 0.0:
        return None
    half = math.sqrt(rem)
    return (sx - half, sx + half)


def lane_view(
    sx: float, sy: float, boxes: Sequence[Box], y_line: float, direction: int, sensor_range: float
) -> tuple[Interval | None, list[Interval]]:
    """What the sensor sees of a lane, in lane coordinates ``u`` (``u = direction * x``):
    the closed range interval (``None``: out of range) and the list of open shadow intervals."""
    rng = range_on_line(sx, sy, y_line, sensor_range)
    shadows: list[Interval] = []
    lo, hi = (sy, y_line) if y_line > sy else (y_line, sy)
    for box in boxes:
        if box.y1 <= lo or box.y0 >= hi:
            continue  # not between the sensor and the line (the common case: skip the call)
        sh = shadow_on_line(sx, sy, box, y_line)
        if sh is not None:
            shadows.append(sh if direction > 0 else (-sh[1], -sh[0]))
    if rng is not None and direction < 0:
        rng = (-rng[1], -rng[0])
    return rng, shadows


def is_seen(u: float, rng: Interval | None, shadows: Sequence[Interval]) -> bool:
    """Whether the lane point ``u`` is seen (in range and in no shadow)."""
    if rng is None or u < rng[0] or u > rng[1]:
        return False
    return all(not a < u < b for a, b in shadows)


def first_hidden_upstream(u_start: float, rng: Interval | None, shadows: Sequence[Interval]) -> float:
    """The first lane point not seen when scanning *upstream* (decreasing ``u``) from
    ``u_start``: ``sup {u <= u_start : u hidden}`` [m] (``-inf`` if everything upstream is seen,
    which cannot happen with a finite range). Returns ``u_start`` when ``u_start`` is hidden."""
    if rng is None or u_start > rng[1]:
        return u_start
    h = rng[0] if rng[0] <= u_start else u_start
    for a, b in shadows:
        if a < u_start:
            top = b if b < u_start else u_start
            if top > h:
                h = top
    return h


def visible_until(u_in: float, u_relevant: float, rng: Interval | None,
                  shadows: Sequence[Interval]) -> float:
    """The shield's ``visible_until`` [m] of a lane whose zone starts at ``u_in``: the distance
    from the zone entry, upstream, of the first point not seen, scanning from ``u_relevant``
    (the downstream end of the stretch that matters: zone end + the longest vehicle, past which
    a vehicle has surely left). A hidden point inside that stretch gives a value <= 0: the ghost
    sits at the zone (the shield treats it as arriving at once)."""
    return u_in - first_hidden_upstream(u_relevant, rng, shadows)
