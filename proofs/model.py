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


def leave_time(v: float, a: float, x: float, J: float, amax: float, vmax: float) -> mpmath.mpf:
    """Exact first time the leave profile (jerk +J to a_max, hold, pinned at v_max; the
    reset at standstill included) from (v, a) covers ``x`` >= 0, from the proved phase terms."""
    v0_, a0_, x0_, jj_, am_, vm_ = (mpf(q) for q in (v, a, x, J, amax, vmax))
    t_off, s_off = mpf(0), mpf(0)
    if a0_ < 0 and v0_ <= a0_ * a0_ / (2 * jj_):  # stands on the way: restart from rest
        t0 = (-a0_ - mpmath.sqrt(a0_ * a0_ - 2 * jj_ * v0_)) / jj_
        t_off, s_off = t0, _f("phase_s")(v0_, a0_, jj_, t0)
        v0_, a0_ = mpf(0), mpf(0)
    if x0_ <= s_off:
        raise ValueError("target reached before the standstill")

    def solve(f, lo, hi):  # f increasing on [lo, hi], f(lo) < 0 <= f(hi)
        for _ in range(200):
            mid = (lo + hi) / 2
            if f(mid) >= 0:
                hi = mid
            else:
                lo = mid
        return hi

    s_of = lambda tt: s_off + _f("phase_s")(v0_, a0_, jj_, tt)  # noqa: E731
    v_of = lambda tt: _f("phase_v")(v0_, a0_, jj_, tt)  # noqa: E731
    t1 = (am_ - a0_) / jj_  # the ramp to a_max
    tm = mpf("inf")
    if v_of(t1) >= vm_:  # the limiter engages within the ramp
        tm = solve(lambda tt: v_of(tt) - vm_, mpf(0), t1)
    t_ramp_end = min(t1, tm)
    if s_of(t_ramp_end) >= x0_:
        return t_off + solve(lambda tt: s_of(tt) - x0_, mpf(0), t_ramp_end)
    s1, v1 = s_of(t_ramp_end), v_of(t_ramp_end)
    if tm < mpf("inf"):  # pinned at v_max from tm on
        return t_off + tm + (x0_ - s1) / vm_
    t2 = (vm_ - v1) / am_  # hold a_max until v_max
    s2 = s1 + v1 * t2 + am_ * t2 * t2 / 2
    if s2 >= x0_:
        return t_off + t1 + solve(lambda tt: s1 + v1 * tt + am_ * tt * tt / 2 - x0_, mpf(0), t2)
    return t_off + t1 + t2 + (x0_ - s2) / vm_
