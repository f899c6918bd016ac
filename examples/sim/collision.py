"""Continuous-time contact checks within one decision step.

The ego front ``s(t)`` is the exact piecewise cubic of :func:`shield.dynamics.run` (a list of
:class:`shield.Segment`, monotone non-decreasing); another vehicle's front ``u(t)`` is a quadratic
until it stops (:class:`examples.sim.traffic.Vehicle`). Both bodies occupy a conflict zone on an
open time interval, found exactly (closed-form quadratic roots for vehicles; bisection to
machine precision on the monotone cubic for the ego, which is needed only in the rare steps in
which the ego crosses a zone boundary). A collision is an overlap of the two intervals, so a
contact that begins and ends between two step ends is caught.

Rear-end contact (front vehicle) and follower contact are minima of a position difference over
the step, evaluated at every breakpoint and at every instant where the two speeds are equal
(the only interior extrema), again in closed form.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from shield import Segment

from .traffic import Vehicle

INF = math.inf


def _seg_end(seg: Segment) -> float:
    return seg.position(seg.t1)


def ego_position(segs: Sequence[Segment], t: float) -> float:
    """Ego front position [m] at time ``t`` [s] of the step."""
    for seg in segs:
        if t <= seg.t1:
            return seg.position(t)
    return segs[-1].position(segs[-1].t1)


def _bisect(seg: Segment, x: float, strict_low: bool) -> float:
    """Time in ``seg`` at which the monotone front position crosses ``x``: the boundary between
    ``s <= x`` and ``s > x`` (``strict_low``) or between ``s < x`` and ``s >= x``."""
    lo, hi = seg.t0, seg.t1
    position = seg.position  # (bound once: ~55 halvings to adjacent floats)
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if mid <= lo or mid >= hi:
            break
        p = position(mid)
        below = p <= x if strict_low else p < x
        if below:
            lo = mid
        else:
            hi = mid
    return hi


def ego_zone_interval(segs: Sequence[Segment], s_lo: float, s_hi: float) -> tuple[float, float] | None:
    """Open time interval [s] in the step during which ``s_lo < s(t) < s_hi``, or ``None``."""
    s_start = segs[0].s0
    s_end = _seg_end(segs[-1])
    if s_end <= s_lo or s_start >= s_hi:
        return None
    t_end = segs[-1].t1
    # entry: last instant with s <= s_lo
    if s_start > s_lo:
        t_a = segs[0].t0
    else:
        t_a = t_end
        for seg in segs:
            if _seg_end(seg) > s_lo:
                t_a = _bisect(seg, s_lo, True)
                break
    # exit: first instant with s >= s_hi
    if s_end < s_hi:
        t_b = t_end
    else:
        t_b = t_end
        for seg in segs:
            if _seg_end(seg) >= s_hi:
                t_b = _bisect(seg, s_hi, False) if seg.s0 < s_hi else seg.t0
                break
    return (t_a, t_b) if t_a < t_b else None


def vehicle_first_time_at(veh: Vehicle, x: float, dt: float) -> float:
    """First time [s] in ``[0, dt]`` at which ``veh``'s front reaches ``x`` [m]; ``inf`` if never."""
    u0, v0, a = veh.u0, veh.v0, veh.acc
    dx = x - u0
    if dx <= 0.0:
        return 0.0
    t_end = dt if veh.t_stop > dt else veh.t_stop
    if veh.position(t_end) < x:
        return INF
    disc = v0 * v0 + 2.0 * a * dx
    if disc < 0.0:  # rounding at a stop exactly at x
        disc = 0.0
    denom = v0 + math.sqrt(disc)
    t = 2.0 * dx / denom if denom > 0.0 else t_end
    return t if t < t_end else t_end


def vehicle_zone_interval(veh: Vehicle, u_lo: float, u_hi: float, dt: float) -> tuple[float, float] | None:
    """Open time interval [s] in ``[0, dt]`` during which ``u_lo < u(t) < u_hi + length`` (the
    vehicle's body overlaps the zone ``(u_lo, u_hi)`` of its lane), or ``None``."""
    hi = u_hi + veh.length
    if veh.u0 >= hi:
        return None
    t_c = vehicle_first_time_at(veh, u_lo, dt) if veh.u0 <= u_lo else 0.0
    if t_c == INF:
        return None
    t_d = vehicle_first_time_at(veh, hi, dt)
    if t_d == INF:
        t_d = dt
    return (t_c, t_d) if t_c < t_d else None


def zone_collision(ego_iv: tuple[float, float] | None, veh_iv: tuple[float, float] | None) -> float | None:
    """Start time [s] of the overlap of two open intervals, or ``None`` if they do not overlap."""
    if ego_iv is None or veh_iv is None:
        return None
    lo = ego_iv[0] if ego_iv[0] > veh_iv[0] else veh_iv[0]
    hi = ego_iv[1] if ego_iv[1] < veh_iv[1] else veh_iv[1]
    return lo if lo < hi else None


def _quad_roots(c2: float, c1: float, c0: float, lo: float, hi: float) -> list[float]:
    """Real roots of ``c2 t^2 + c1 t + c0`` inside ``(lo, hi)``."""
    out: list[float] = []
    if c2 == 0.0:
        if c1 != 0.0:
            r = -c0 / c1
            if lo < r < hi:
                out.append(r)
        return out
    disc = c1 * c1 - 4.0 * c2 * c0
    if disc < 0.0:
        return out
    q = -0.5 * (c1 + math.copysign(math.sqrt(disc), c1))
    for r in (q / c2, c0 / q if q != 0.0 else INF):
        if lo < r < hi:
            out.append(r)
    return out


def difference_range(segs: Sequence[Segment], veh: Vehicle, offset: float) -> tuple[float, float]:
    """``(min, max)`` over the step of ``D(t) = u(t) + offset - s(t)`` [m], with ``u`` the
    vehicle front and ``s`` the ego front (exact: breakpoints plus equal-speed instants).

    Rear-end gap to a front vehicle: ``gap = D`` with ``offset = -length - (u_m - s_m)``;
    follower: ``ego_rear - follower_front = -D`` with ``offset = ego_length - (u_m - s_m)``.
    """
    t_stop = veh.t_stop
    times: list[float] = []
    for seg in segs:
        t0, t1 = seg.t0, seg.t1
        times.append(t0)
        pieces = ((t0, t1),) if not (t0 < t_stop < t1) else ((t0, t_stop), (t_stop, t1))
        for a, b in pieces:
            if a >= t_stop:  # the vehicle stands on (a, b)
                va, ac = 0.0, 0.0
            else:
                va, ac = veh.v0, veh.acc
            # v_ego(t0 + tau) - v_veh(t0 + tau) = 0 with tau in (a - t0, b - t0)
            c2 = 0.5 * seg.j
            c1 = seg.a0 - ac
            c0 = seg.v0 - va - ac * t0
            for tau in _quad_roots(c2, c1, c0, a - t0, b - t0):
                times.append(t0 + tau)
            times.append(b)
    lo, hi = INF, -INF
    for t in times:
        for seg in segs:
            if t <= seg.t1:
                s = seg.position(t)
                break
        else:
            s = segs[-1].position(segs[-1].t1)
        d = veh.position(t) + offset - s
        if d < lo:
            lo = d
        if d > hi:
            hi = d
    return lo, hi
