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

UP = math.inf
DOWN = -math.inf
# ``_nx(x, UP)`` is the next float above a rounded result ``x``: an upper bound of the exact
# value. Called directly (not through a helper) because it sits on the shield's hot path.
_nx = math.nextafter
_sqrt = math.sqrt


def up(x: float) -> float:
    """The next float above ``x``: an upper bound of any real that rounds to ``x``."""
    return _nx(x, UP)


def dn(x: float) -> float:
    """The next float below ``x``: a lower bound of any real that rounds to ``x``."""
    return _nx(x, DOWN)


def perception_box(
    d: float, v: float, sigma_d: float, sigma_v: float, k: float
) -> tuple[float, float, float, float]:
    """The k-sigma box ``(d_lo, d_hi, v_lo, v_hi)`` [m, m, m/s, m/s] of a measurement,
    rounded outward; ``v_lo`` is clipped at 0 (vehicles on a lane do not reverse)."""
    kd = _nx(k * sigma_d, UP)
    kv = _nx(k * sigma_v, UP)
    v_lo = _nx(v - kv, DOWN)
    return _nx(d - kd, DOWN), _nx(d + kd, UP), (v_lo if v_lo > 0.0 else 0.0), _nx(v + kv, UP)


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
        return _nx(d_lo / v_cap, DOWN)
    dv = v_cap - v_hi
    d_cap = _nx(_nx(_nx(dv, UP) * _nx(v_cap + v_hi, UP), UP) / (2.0 * a_other), UP)  # distance to the cap
    if d_lo > d_cap:
        return _nx(
            _nx(d_lo / v_cap, DOWN)
            + _nx(_nx(_nx(dv, DOWN) * _nx(dv, DOWN), DOWN) / _nx(2.0 * a_other * v_cap, UP), DOWN),
            DOWN,
        )
    root = _nx(_sqrt(_nx(_nx(v_hi * v_hi, UP) + _nx(2.0 * a_other * d_lo, UP), UP)), UP)
    return _nx(2.0 * d_lo / _nx(_nx(v_hi + root, UP), UP), DOWN)


def ghost_arrival(visible_until: float, lane_v_max: float) -> float:
    """Lower bound [s] on the arrival of a hidden vehicle at ``visible_until`` [m] driving at
    the lane's ``v_max`` [m/s] (H1); 0 when the ghost is already at the zone."""
    if visible_until <= 0.0:
        return 0.0
    return _nx(visible_until / lane_v_max, DOWN)


def has_left_zone(d_hi: float, length_on_lane: float | None, length: float | None) -> bool:
    """True when a vehicle whose front is surely past ``d_hi`` [m] (negative: beyond the zone
    entry) has surely left a zone of ``length_on_lane`` [m]: ``d_hi < -(length_on_lane +
    length)``. Unknown lengths: never (the caller removes tracks that have left)."""
    if length_on_lane is None or length is None:
        return False
    return d_hi < -_nx(length_on_lane + length, UP)


def front_position(gap_lo: float, v_lo: float, b_max: float, t: float) -> float:
    """Lower bound [m] on the rear of the worst-case front vehicle at time ``t`` [s] (H3):
    from ``gap_lo`` at ``v_lo`` braking with ``b_max`` to standstill.

    ``gap + v t - b t^2/2`` is a lower bound at every ``t`` (past the stop it bends back), the
    standstill form ``gap + v^2 / (2 b)`` is used only once the stop is certain.
    """
    t_stop_hi = _nx(v_lo / b_max, UP)
    if t >= t_stop_hi:
        return _nx(gap_lo + _nx(_nx(v_lo * v_lo, DOWN) / (2.0 * b_max), DOWN), DOWN)
    return _nx(gap_lo + _nx(_nx(v_lo * t, DOWN) - _nx(0.5 * b_max * _nx(t * t, UP), UP), DOWN), DOWN)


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
    d_hi = _nx(a - A, UP)
    d_lo = _nx(a - A, DOWN)
    if d_lo < 0.0:
        d_lo = 0.0
    s_hi = _nx(-(a + A), UP)  # = |a| + |A| >= 0
    s_lo = _nx(-(a + A), DOWN)
    v1_hi = _nx(v - _nx(_nx(d_lo * s_lo, DOWN) / (2.0 * J), DOWN), UP)
    v1_lo = _nx(v - _nx(_nx(d_hi * s_hi, UP) / (2.0 * J), UP), DOWN)
    best = 0.0
    if v1_hi > 0.0:  # the car may still move when a_min is reached
        vv = v1_hi if v1_hi > 0.0 else 0.0
        w = _nx(-a - 2.0 * A, UP)
        ramp = _nx(_nx(d_hi / J, UP) * _nx(vv + _nx(_nx(d_hi * w, UP) / _nx(6.0 * J, DOWN), UP), UP), UP)
        hold = _nx(_nx(vv * vv, UP) / (-2.0 * A), UP)
        best = _nx(ramp + hold, UP)
    if v1_lo <= 0.0:  # the car may stop during the ramp
        r = _nx(_sqrt(_nx(_nx(a * a, UP) + _nx((2.0 * J) * v, UP), UP)), UP)
        stop = _nx(
            _nx(_nx(_nx(a + r, UP) * _nx(a + r, UP), UP) * _nx(2.0 * r - a, UP), UP)
            / _nx(_nx(6.0 * J, DOWN) * J, DOWN),
            UP,
        )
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
    peak_lo = _nx(v + _nx(_nx(a * a, DOWN) / (2.0 * J), DOWN), DOWN)
    if peak_lo > v_max:  # certainly pinned by the limiter
        disc_lo = _nx(_nx(a * a, DOWN) - _nx((2.0 * J) * _nx(v_max - v, UP), UP), DOWN)
        disc_hi = _nx(_nx(a * a, UP) - _nx((2.0 * J) * _nx(v_max - v, DOWN), DOWN), UP)
        a1_lo = _nx(_sqrt(disc_lo), DOWN) if disc_lo > 0.0 else 0.0
        a1_hi = _nx(_sqrt(disc_hi), UP) if disc_hi > 0.0 else 0.0
        if a1_hi > a:
            a1_hi = a
        da = _nx(a - a1_lo, UP)
        rise = _nx(
            _nx(
                _nx(v * da, UP)
                + _nx(_nx(_nx(da * da, UP) * _nx(2.0 * a + a1_hi, UP), UP) / _nx(6.0 * J, DOWN), UP),
                UP,
            )
            / J,
            UP,
        )
        pinned = _nx(_nx(v_max * a1_hi, UP) / J, UP)
        return _nx(_nx(rise + pinned, UP) + _ramp_stop_distance(v_max, 0.0, config), UP)
    # Uncapped: a bound of the capped motion too.
    peak_hi = _nx(v + _nx(_nx(a * a, UP) / (2.0 * J), UP), UP)
    rise = _nx(
        _nx(_nx(v * a, UP) / J, UP)
        + _nx(_nx(_nx(a * a, UP) * a, UP) / _nx(_nx(3.0 * J, DOWN) * J, DOWN), UP),
        UP,
    )
    return _nx(rise + _ramp_stop_distance(peak_hi, 0.0, config), UP)
