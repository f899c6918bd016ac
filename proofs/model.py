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
