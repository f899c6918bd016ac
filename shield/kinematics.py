"""Closed-form worst-case kinematics (paper IV-A), each a pure function with outward rounding.

Every function returns a *sound bound* in the direction that decides safety: upper bounds on
how far or how long the ego needs, lower bounds on when others arrive or where the car ahead
is. Each floating-point operation is rounded outward with ``math.nextafter``, which is sound
because IEEE round-to-nearest errs by at most half an ulp. The formulas are written in forms
whose terms are non-negative where possible (no cancellation), so the bounds are tight.
Each is a proof obligation in ``proofs/`` under the same name.
"""

from __future__ import annotations

import math

from .types import Config

_INF = math.inf
_next = math.nextafter
_sqrt = math.sqrt


def up(x: float) -> float:
    """The next float above ``x``: an upper bound of any real that rounds to ``x``."""
    return _next(x, _INF)


def dn(x: float) -> float:
    """The next float below ``x``: a lower bound of any real that rounds to ``x``."""
    return _next(x, -_INF)


def perception_box(
    d: float, v: float, sigma_d: float, sigma_v: float, k: float
) -> tuple[float, float, float, float]:
    """The k-sigma box ``(d_lo, d_hi, v_lo, v_hi)`` [m, m, m/s, m/s] of a measurement,
    rounded outward; ``v_lo`` is clipped at 0 (vehicles on a lane do not reverse)."""
    kd = up(k * sigma_d)
    kv = up(k * sigma_v)
    v_lo = dn(v - kv)
    return dn(d - kd), up(d + kd), (v_lo if v_lo > 0.0 else 0.0), up(v + kv)


def earliest_arrival(d_lo: float, v_hi: float, v_cap: float, a_other: float) -> float:
    """Lower bound [s] on when a vehicle from ``d_lo`` [m] at ``v_hi`` [m/s], accelerating
    with ``a_other`` [m/s^2] up to ``v_cap`` >= ``v_hi``, reaches the zone entry (H2).

    Two phases: ``t = 2 d / (v + sqrt(v^2 + 2 A d))`` while accelerating; once the cap is
    reached ``t = d / v_cap + (v_cap - v)^2 / (2 A v_cap)``. The first form ignores the cap
    and so is a lower bound everywhere: it is used whenever the branch is not certain.
    """
    if d_lo <= 0.0:
        return 0.0
    if v_hi >= v_cap:
        return dn(d_lo / v_cap)
    dv = v_cap - v_hi
    d_cap = up(up(up(dv) * up(v_cap + v_hi)) / dn(2.0 * a_other))  # distance to reach the cap
    if d_lo > d_cap:
        return dn(dn(d_lo / v_cap) + dn(dn(dn(dv) * dn(dv)) / up(up(2.0 * a_other) * v_cap)))
    root = up(_sqrt(up(up(v_hi * v_hi) + up(up(2.0 * a_other) * d_lo))))
    return dn(dn(2.0 * d_lo) / up(up(v_hi + root)))


def ghost_arrival(visible_until: float, lane_v_max: float) -> float:
    """Lower bound [s] on the arrival of a hidden vehicle at ``visible_until`` [m] driving at
    the lane's ``v_max`` [m/s] (H1); 0 when the ghost is already at the zone."""
    if visible_until <= 0.0:
        return 0.0
    return dn(visible_until / lane_v_max)


def has_left_zone(d_hi: float, length_on_lane: float | None, length: float | None) -> bool:
    """True when a vehicle whose front is surely past ``d_hi`` [m] (negative: beyond the zone
    entry) has surely left a zone of ``length_on_lane`` [m]: ``d_hi < -(length_on_lane +
    length)``. Unknown lengths: never (the caller removes tracks that have left)."""
    if length_on_lane is None or length is None:
        return False
    return d_hi < -up(length_on_lane + length)


def front_position(gap_lo: float, v_lo: float, b_max: float, t: float) -> float:
    """Lower bound [m] on the rear of the worst-case front vehicle at time ``t`` [s] (H3):
    from ``gap_lo`` at ``v_lo`` braking with ``b_max`` to standstill.

    ``gap + v t - b t^2/2`` is a lower bound at every ``t`` (past the stop it bends back), the
    standstill form ``gap + v^2 / (2 b)`` is used only once the stop is certain.
    """
    t_stop_hi = up(v_lo / b_max)
    if t >= t_stop_hi:
        return dn(gap_lo + dn(dn(v_lo * v_lo) / up(2.0 * b_max)))
    return dn(gap_lo + dn(dn(v_lo * t) - up(up(0.5 * b_max) * up(t * t))))


def _ramp_stop_distance(v: float, a: float, config: Config) -> float:
    """Upper bound [m] on the stopping distance from ``v >= 0`` [m/s], ``a <= 0`` [m/s^2] under
    jerk ``-j_emg`` until ``a_min`` then holding ``a_min``.

    With ``J = j_emg``, ``A = a_min`` and ``delta = a - A``, the speed once ``a_min`` is reached
    is ``v1 = v - delta (-(a + A)) / (2 J)``. If ``v1 > 0``:
    ``d = delta / J * (v1 + delta (-a - 2A) / (6 J)) + v1^2 / (-2 A)``; otherwise the car stops
    during the ramp, with ``r = sqrt(a^2 + 2 J v)``: ``d = (a + r)^2 (2 r - a) / (6 J^2)``.
    An uncertain branch takes the larger of the two bounds.
    """
    J = config.j_emg
    A = config.a_min
    if v <= 0.0:
        return 0.0
    d_hi = up(a - A)
    d_lo = dn(a - A)
    if d_lo < 0.0:
        d_lo = 0.0
    s_hi = up(-(a + A))  # = |a| + |A| >= 0
    s_lo = dn(-(a + A))
    v1_hi = up(v - dn(dn(d_lo * s_lo) / up(2.0 * J)))
    v1_lo = dn(v - up(up(d_hi * s_hi) / dn(2.0 * J)))
    best = 0.0
    if v1_hi > 0.0:  # the car may still move when a_min is reached
        vv = v1_hi if v1_hi > 0.0 else 0.0
        w = up(-a - 2.0 * A)
        ramp = up(up(d_hi / J) * up(vv + up(up(d_hi * w) / dn(6.0 * J))))
        hold = up(up(vv * vv) / dn(-2.0 * A))
        best = up(ramp + hold)
    if v1_lo <= 0.0:  # the car may stop during the ramp
        r = up(_sqrt(up(up(a * a) + up(up(2.0 * J) * v))))
        stop = up(up(up(up(a + r) * up(a + r)) * up(2.0 * r - a)) / dn(dn(6.0 * J) * J))
        if stop > best:
            best = stop
    return best


def stopping_distance(v: float, a: float, config: Config) -> float:
    """Upper bound [m] on the distance the emergency stop (jerk ``-j_emg`` until ``a_min``,
    hold until standstill) needs from speed ``v`` [m/s] and acceleration ``a`` [m/s^2].

    With ``a > 0`` the acceleration first falls to 0 over ``a / J`` while the speed rises to
    ``v + a^2 / (2J)``, distance ``v a / J + a^3 / (3 J^2)``; when that peak exceeds ``v_max``
    the limiter holds ``v_max`` from the acceleration ``a1 = sqrt(a^2 - 2 J (v_max - v))`` on:
    distance ``(v (a - a1) + (a - a1)^2 (2a + a1) / (6J)) / J + v_max a1 / J``. The uncapped
    form bounds the capped one, so it is used whenever the cap is not certain.
    """
    J = config.j_emg
    if v <= 0.0 and a <= 0.0:
        return 0.0
    if a <= 0.0:
        return _ramp_stop_distance(v, a, config)
    v_max = config.v_max
    peak_lo = dn(v + dn(dn(a * a) / up(2.0 * J)))
    if peak_lo > v_max:  # certainly pinned by the limiter
        disc_lo = dn(dn(a * a) - up(up(2.0 * J) * up(v_max - v)))
        disc_hi = up(up(a * a) - dn(dn(2.0 * J) * dn(v_max - v)))
        a1_lo = dn(_sqrt(disc_lo)) if disc_lo > 0.0 else 0.0
        a1_hi = up(_sqrt(disc_hi)) if disc_hi > 0.0 else 0.0
        if a1_hi > a:
            a1_hi = a
        da = up(a - a1_lo)
        rise = up(up(up(v * da) + up(up(up(da * da) * up(2.0 * a + a1_hi)) / dn(6.0 * J))) / J)
        pinned = up(up(v_max * a1_hi) / J)
        return up(up(rise + pinned) + _ramp_stop_distance(v_max, 0.0, config))
    peak_hi = up(v + up(up(a * a) / dn(2.0 * J)))  # uncapped: bounds the capped motion too
    rise = up(up(up(v * a) / J) + up(up(up(a * a) * a) / dn(dn(3.0 * J) * J)))
    return up(rise + _ramp_stop_distance(peak_hi, 0.0, config))
