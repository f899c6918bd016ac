"""Exact (50-digit mpmath) evaluators of the proved terms, for the drift tests.

Each evaluator is ``sympy.lambdify`` of the very terms in :mod:`proofs.terms` that the
obligations prove; only the choice of branch (which the obligations also cover:
stop.ramp_stop for v1 <= 0, stop.rise_capped for the peak above v_max, others.arrival_cap
for d >= d_cap) is made here, in exact arithmetic.
"""

from __future__ import annotations

import functools

import mpmath
import sympy as sp

from . import terms as T

mpmath.mp.dps = 50
mpf = mpmath.mpf


@functools.cache
def _f(name: str):
    expr, args = {
        "ramp_hold": (T.RAMP_HOLD, (T.v, T.a, T.J, T.A)),
        "ramp_stop": (T.RAMP_STOP, (T.v, T.a, T.J)),
        "v1": (T.V1, (T.v, T.a, T.J, T.A)),
        "rise": (T.RISE, (T.v, T.a, T.J)),
        "peak": (T.PEAK, (T.v, T.a, T.J)),
        "rise_capped": (T.RISE_CAPPED, (T.v, T.a, T.J, T.VMAX)),
        "t_acc": (T.T_ACC, (T.d, T.u, T.Ao)),
        "t_clear_cruise": (T.T_CLEAR_CRUISE, (T.d, T.VMAX)),
        "t_clear_acc": (T.T_CLEAR_ACC, (T.d, T.v, T.AMAX)),
        "t_cap": (T.T_CAP, (T.d, T.u, T.vc, T.Ao)),
        "d_cap": (T.D_CAP, (T.u, T.vc, T.Ao)),
        "t_ghost": (T.T_GHOST, (T.vis, T.vl)),
        "f_para": (T.F_PARA, (T.gap, T.vf, T.b, T.t)),
        "f_stand": (T.F_STAND, (T.gap, T.vf, T.b)),
        "phase_s": (T.phase_s(T.v, T.a, T.j, T.t), (T.v, T.a, T.j, T.t)),
        "phase_v": (T.phase_v(T.v, T.a, T.j, T.t), (T.v, T.a, T.j, T.t)),
    }[name]
    return sp.lambdify(args, expr, modules="mpmath")


def ev(name: str, *args: float) -> mpmath.mpf:
    return _f(name)(*[mpf(x) for x in args])


def ramp_stop_distance(v: float, a: float, J: float, A: float) -> mpmath.mpf:
    """Exact stop distance from (v, a <= 0): the proved forms, branch on the exact v1."""
    if v <= 0:
        return mpf(0)
    if ev("v1", v, a, J, A) > 0:
        return ev("ramp_hold", v, a, J, A)
    return ev("ramp_stop", v, a, J)


def _from_zero(w: mpmath.mpf, J: float, A: float) -> mpmath.mpf:
    f_v1 = _f("v1")(w, mpf(0), mpf(J), mpf(A))
    if w <= 0:
        return mpf(0)
    if f_v1 > 0:
        return _f("ramp_hold")(w, mpf(0), mpf(J), mpf(A))
    return _f("ramp_stop")(w, mpf(0), mpf(J))


def stopping_distance(v: float, a: float, J: float, A: float, vmax: float) -> mpmath.mpf:
    """Exact emergency-stop distance (the proved closed forms, exact branch choice)."""
    if v <= 0 and a <= 0:
        return mpf(0)
    if a <= 0:
        return ramp_stop_distance(v, a, J, A)
    peak = ev("peak", v, a, J)
    if peak > vmax:
        return ev("rise_capped", v, a, J, vmax) + _from_zero(mpf(vmax), J, A)
    return ev("rise", v, a, J) + _from_zero(peak, J, A)


def earliest_arrival(d: float, u: float, vc: float, Ao: float) -> mpmath.mpf:
    """Exact earliest arrival (H2), the proved forms with the exact branch."""
    if d <= 0:
        return mpf(0)
    if u >= vc:
        return mpf(d) / mpf(vc)
    if mpf(d) > ev("d_cap", u, vc, Ao):
        return ev("t_cap", d, u, vc, Ao)
    return ev("t_acc", d, u, Ao)


def front_position(gap: float, vf: float, b: float, t: float) -> mpmath.mpf:
    """Exact worst-case front position (H3)."""
    if mpf(t) >= mpf(vf) / mpf(b):
        return ev("f_stand", gap, vf, b)
    return ev("f_para", gap, vf, b, t)


def _first_root_of_increasing(f, lo: mpmath.mpf, hi: mpmath.mpf) -> mpmath.mpf:
    """The least t in [lo, hi] with f(t) >= 0, for f nondecreasing with f(hi) >= 0 (bisection
    at 50 digits; 200 halvings)."""
    if f(lo) >= 0:
        return lo
    for _ in range(200):
        mid = (lo + hi) / 2
        if f(mid) >= 0:
            hi = mid
        else:
            lo = mid
    return hi


def leave_position(v: float, a: float, t: float, J: float, amax: float, vmax: float) -> mpmath.mpf:
    """Exact position at time ``t`` >= 0 of the leave profile (jerk +J until a_max, hold,
    pinned at v_max once reached with a > 0; the reset to a = 0 where the speed reaches 0 with
    a < 0, then a restart from rest) from an admissible (v, a), from the proved phase terms.
    Every admissible input is decided: (v = 0, a < 0) reads as (0, 0) (DESIGN.md), and the
    tangent case v = a^2/(2J) (the speed touches 0 as a reaches 0) needs no special case."""
    v0_, a0_, t_, jj_, am_, vm_ = (mpf(q) for q in (v, a, t, J, amax, vmax))
    if v0_ <= 0 and a0_ < 0:
        a0_ = mpf(0)
    s_off = mpf(0)
    if a0_ < 0 and v0_ <= a0_ * a0_ / (2 * jj_):  # the speed reaches 0 at the first root t0
        t0 = (-a0_ - mpmath.sqrt(a0_ * a0_ - 2 * jj_ * v0_)) / jj_
        if t_ <= t0:
            return _f("phase_s")(v0_, a0_, jj_, t_)
        s_off = _f("phase_s")(v0_, a0_, jj_, t0)
        t_, v0_, a0_ = t_ - t0, mpf(0), mpf(0)  # reset at standstill, restart from rest
    v_of = lambda tt: _f("phase_v")(v0_, a0_, jj_, tt)  # noqa: E731
    t1 = (am_ - a0_) / jj_  # end of the ramp to a_max
    if v_of(t1) >= vm_:  # the limiter engages within the ramp, at its first time tm:
        # the larger root of v(t) = v_max (the smaller is <= 0 since v <= v_max; from
        # (v_max, a < 0) the speed first dips, and the larger root is the return to v_max)
        tm = (-a0_ + mpmath.sqrt(a0_ * a0_ + 2 * jj_ * (vm_ - v0_))) / jj_
        if t_ <= tm:
            return s_off + _f("phase_s")(v0_, a0_, jj_, t_)
        return s_off + _f("phase_s")(v0_, a0_, jj_, tm) + vm_ * (t_ - tm)
    if t_ <= t1:
        return s_off + _f("phase_s")(v0_, a0_, jj_, t_)
    s1, v1 = _f("phase_s")(v0_, a0_, jj_, t1), v_of(t1)
    t2 = (vm_ - v1) / am_  # hold a_max until v_max
    u = t_ - t1
    if u <= t2:
        return s_off + s1 + v1 * u + am_ * u * u / 2
    return s_off + s1 + v1 * t2 + am_ * t2 * t2 / 2 + vm_ * (u - t2)


def leave_time(v: float, a: float, x: float, J: float, amax: float, vmax: float) -> mpmath.mpf:
    """Exact first time the leave profile from an admissible (v, a) covers ``x`` >= 0: the
    least t with leave_position(t) >= x (the position is nondecreasing and continuous, and the
    profile reaches v_max > 0, so every target is reached: bracket by doubling)."""
    if mpf(x) <= 0:
        return mpf(0)
    pos = lambda tt: leave_position(v, a, tt, J, amax, vmax) - mpf(x)  # noqa: E731
    hi = mpf(1)
    while pos(hi) < 0:
        hi *= 2
    return _first_root_of_increasing(pos, mpf(0), hi)
