"""The emergency stop: kinematics.stopping_distance and _ramp_stop_distance."""

from __future__ import annotations

import random

import sympy as sp
import z3

from . import terms as T
from .core import Outcome, Z3Env, obligation, prove, prove_all, sym_identity

x, tau = sp.symbols("x tau", real=True)
r_, a1_ = sp.symbols("r a1", positive=True)


def _integrate_phase(v0: sp.Expr, a0: sp.Expr, jj: sp.Expr, dur: sp.Expr) -> tuple[sp.Expr, sp.Expr, sp.Expr]:
    """(s, v, a) after ``dur`` of jerk ``jj``, by integrating a' = j, v' = a, s' = v."""
    acc = a0 + sp.integrate(jj, (x, 0, tau))
    vel = v0 + sp.integrate(acc.subs(tau, x), (x, 0, tau))
    pos = sp.integrate(vel.subs(tau, x), (x, 0, tau))
    return pos.subs(tau, dur), vel.subs(tau, dur), acc.subs(tau, dur)


def _stop_sample(rng: random.Random) -> dict[sp.Symbol, sp.Rational]:
    J = sp.Rational(rng.randint(1, 40), 4)
    A = -sp.Rational(rng.randint(1, 40), 4)
    a = A * sp.Rational(rng.randint(0, 9), 10)
    return {T.J: J, T.A: A, T.a: a, T.v: sp.Rational(rng.randint(1, 80), 3), T.VMAX: 15, r_: 3, a1_: 1}


def ramp_hold_expr(variant: str | None = None) -> sp.Expr:
    if variant == "hold_half":
        return T.DELTA / T.J * (T.V1 + T.DELTA * (-T.a - 2 * T.A) / (6 * T.J)) + T.V1**2 / (-T.A)
    return T.RAMP_HOLD


@obligation(
    "stop.ramp_hold",
    solver="sympy",
    statement="from (v, a <= 0) jerk -J until a_min then holding a_min: the speed when a_min is "
    "reached is v1 = v - delta (-(a + A))/(2J), delta = a - A, and the distance to standstill "
    "is delta/J (v1 + delta (-a - 2A)/(6J)) + v1^2/(-2A) (integrating a' = -J, then a = A)",
    assumptions="J > 0, A < 0, A <= a <= 0, v1 > 0 (the car still moves when a_min is reached; "
    "else stop.ramp_stop)",
    variants={"hold_half": "hold distance v1^2/(-A) (factor 2 dropped)"},
)
def ramp_hold(variant: str | None) -> Outcome:
    tau1 = T.DELTA / T.J
    s1, v1, a1 = _integrate_phase(T.v, T.a, -T.J, tau1)
    s2, v2, _ = _integrate_phase(T.V1, T.A, sp.Integer(0), T.V1 / (-T.A))
    return prove_all(
        [
            lambda: sym_identity(a1, T.A, _stop_sample),
            lambda: sym_identity(v1, T.V1, _stop_sample),
            lambda: sym_identity(v2, sp.Integer(0), _stop_sample),
            lambda: sym_identity(s1 + s2, ramp_hold_expr(variant), _stop_sample),
        ]
    )


@obligation(
    "stop.ramp_stop",
    solver="z3+sympy",
    statement="from (v > 0, a <= 0) under jerk -J the speed first reaches 0 at "
    "tau = (a + r)/J, r = sqrt(a^2 + 2Jv) (the other root (a - r)/J is <= 0), after "
    "(a + r)^2 (2r - a)/(6 J^2); this happens within the ramp (tau <= (a - A)/J) exactly when "
    "v1 <= 0, so the branch of _ramp_stop_distance is the right one",
    assumptions="J > 0, A < 0, A <= a <= 0, v > 0",
    variants={"root_minus": "tau = (a - r)/J (the wrong root)"},
)
def ramp_stop(variant: str | None) -> Outcome:
    sub = {T.v: (r_**2 - T.a**2) / (2 * T.J)}
    tau_s = (T.a + r_) / T.J if variant != "root_minus" else (T.a - r_) / T.J
    s_end, v_end, _ = _integrate_phase(T.v, T.a, -T.J, tau_s)
    stop_expr = T.RAMP_STOP.subs(sub)
    env = Z3Env()
    v, a, J, A = env(T.v), env(T.a), env(T.J), env(T.A)
    r = env(T.R)
    tz = env(T.T_RAMP_STOP) if variant != "root_minus" else (a - r) / J
    dom = [J > 0, A < 0, a >= A, a <= 0, v > 0]
    vt = lambda tt: v + a * tt - J * tt * tt / 2  # noqa: E731
    y = z3.Real("y")
    return prove_all(
        [
            lambda: sym_identity(sp.simplify(v_end.subs(sub)), sp.Integer(0), _stop_sample),
            lambda: sym_identity(sp.expand(s_end.subs(sub)), sp.expand(stop_expr), _stop_sample),
            lambda: prove(dom, z3.And(tz > 0, vt(tz) == 0), env),
            lambda: prove(dom + [y > 0, y < tz], vt(y) > 0, env),
            lambda: prove(dom, (env(T.V1) <= 0) == (tz <= (a - A) / J), env),
        ]
    )


def rise_expr(variant: str | None = None) -> sp.Expr:
    if variant == "k6":
        return T.v * T.a / T.J + T.a**3 / (6 * T.J**2)
    return T.RISE


@obligation(
    "stop.rise",
    solver="z3+sympy",
    statement="from a > 0 under jerk -J the acceleration falls to 0 after a/J, the speed "
    "rises to v + a^2/(2J) and the distance is v a/J + a^3/(3 J^2); the speed increases "
    "meanwhile (no standstill), and no limiter event occurs before a/J when the peak is "
    "<= v_max",
    assumptions="J > 0, a > 0, 0 <= v <= v_max",
    variants={"k6": "a^3/(6 J^2) instead of a^3/(3 J^2)"},
)
def rise(variant: str | None) -> Outcome:
    s1, v1, a1 = _integrate_phase(T.v, T.a, -T.J, T.a / T.J)
    v, a, J, vm, y = z3.Reals("v a J vmax y")
    dom = [J > 0, a > 0, v >= 0, v <= vm]
    vt = v + a * y - J * y * y / 2
    return prove_all(
        [
            lambda: sym_identity(a1, sp.Integer(0), _stop_sample),
            lambda: sym_identity(v1, T.PEAK, _stop_sample),
            lambda: sym_identity(s1, rise_expr(variant), _stop_sample),
            lambda: prove(dom + [y > 0, y < a / J], vt > v),
            lambda: prove(dom + [y > 0, y < a / J, v + a * a / (2 * J) <= vm], vt <= vm),
        ]
    )


def rise_capped_expr(variant: str | None = None) -> sp.Expr:
    if variant == "forget_pinned":
        return (T.v * (T.a - T.A1) + (T.a - T.A1) ** 2 * (2 * T.a + T.A1) / (6 * T.J)) / T.J
    return T.RISE_CAPPED


@obligation(
    "stop.rise_capped",
    solver="z3+sympy",
    statement="from a > 0 with peak v + a^2/(2J) > v_max the limiter engages at "
    "t_m = (a - a1)/J, a1 = sqrt(a^2 - 2J (v_max - v)) > 0, the first time v = v_max; pinned "
    "at v_max the acceleration falls from a1 to 0 in a1/J; the distance until a = 0 is "
    "(v (a - a1) + (a - a1)^2 (2a + a1)/(6J))/J + v_max a1/J, and a = 0 is reached at a/J "
    "as without the cap",
    assumptions="J > 0, a > 0, 0 <= v <= v_max < v + a^2/(2J)",
    variants={"forget_pinned": "the pinned phase v_max a1/J is forgotten"},
)
def rise_capped(variant: str | None) -> Outcome:
    sub = {T.v: T.VMAX - (T.a**2 - a1_**2) / (2 * T.J)}
    tm = (T.a - a1_) / T.J
    s1, v1, acc1 = _integrate_phase(T.v, T.a, -T.J, tm)
    total = s1 + T.VMAX * a1_ / T.J
    claimed = rise_capped_expr(variant).subs(T.A1, a1_).subs(sub)
    env = Z3Env()
    v, a, J, vm = env(T.v), env(T.a), env(T.J), env(T.VMAX)
    a1 = env(T.A1)
    y = z3.Real("y")
    dom = [J > 0, a > 0, v >= 0, v <= vm, v + a * a / (2 * J) > vm]
    t_m = (a - a1) / J
    vt = lambda tt: v + a * tt - J * tt * tt / 2  # noqa: E731
    return prove_all(
        [
            lambda: sym_identity(sp.simplify(v1.subs(sub)), T.VMAX, _stop_sample),
            lambda: sym_identity(acc1, a1_, _stop_sample),
            lambda: sym_identity(sp.expand(total.subs(sub)), sp.expand(claimed), _stop_sample),
            lambda: prove(dom, z3.And(a1 > 0, a1 <= a, t_m >= 0, vt(t_m) == vm), env),
            lambda: prove(dom + [y >= 0, y < t_m], vt(y) < vm, env),
        ]
    )


def _from_rest_forms(variant: str | None):
    """The two branches of the stopping distance from (w, 0) as sympy terms in ``w``."""
    w = sp.Symbol("w", real=True)
    hold = T.RAMP_HOLD.subs({T.a: 0, T.v: w}, simultaneous=True)
    if variant == "hold_sign":
        hold = hold - 2 * (w - T.A**2 / (2 * T.J)) ** 2 / (-2 * T.A)
    stop = T.RAMP_STOP.subs({T.a: 0, T.v: w}, simultaneous=True)
    return w, hold, stop


@obligation(
    "stop.distance_monotone",
    solver="z3",
    statement="the stopping distance from (w, 0) (ramp-and-hold when the car still moves at "
    "a_min, i.e. w > A^2/(2J), ramp-stop otherwise) is nondecreasing in w and continuous at "
    "the switch; so a stop from a higher peak speed needs at least as much distance",
    assumptions="J > 0, A < 0, 0 <= w1 <= w2",
    variants={"hold_sign": "the hold term v1^2/(-2A) with its sign flipped"},
)
def distance_monotone(variant: str | None) -> Outcome:
    w, hold, stop = _from_rest_forms(variant)
    w1, w2 = sp.symbols("w1 w2", real=True)
    env = Z3Env()
    J, A = env(T.J), env(T.A)
    z1, z2 = env(w1), env(w2)
    sw = A * A / (2 * J)  # the switch: v1 = w - A^2/(2J) = 0
    dom = [J > 0, A < 0, z1 >= 0, z1 <= z2]
    h1, h2 = env(hold.subs(w, w1)), env(hold.subs(w, w2))
    s1, s2 = env(stop.subs(w, w1)), env(stop.subs(w, w2))
    hs = env(hold.subs(w, T.A**2 / (2 * T.J)))
    ss = env(stop.subs(w, T.A**2 / (2 * T.J)))
    return prove_all(
        [
            lambda: prove(dom + [z1 >= sw], h1 <= h2, env),
            lambda: prove(dom + [z2 <= sw], s1 <= s2, env),
            lambda: prove(dom + [z1 <= sw, sw <= z2], z3.And(s1 <= ss, hs <= h2), env),
            lambda: prove(dom, hs == ss, env),
        ]
    )


@obligation(
    "stop.uncapped_bounds_capped",
    solver="z3",
    statement="when the limiter engages, the capped rise is no longer than the uncapped "
    "one and v_max <= the uncapped peak; with stop.distance_monotone the uncapped form of "
    "stopping_distance bounds the capped one, so it may be used whenever the cap is uncertain",
    assumptions="J > 0, a > 0, 0 <= v <= v_max < v + a^2/(2J)",
    variants={"reversed": "claims the capped rise is at least the uncapped one"},
)
def uncapped_bounds_capped(variant: str | None) -> Outcome:
    env = Z3Env()
    v, a, J, vm = env(T.v), env(T.a), env(T.J), env(T.VMAX)
    dom = [J > 0, a > 0, v >= 0, v <= vm, v + a * a / (2 * J) > vm]
    rc, ru = env(T.RISE_CAPPED), env(T.RISE)
    goal = rc >= ru if variant == "reversed" else z3.And(rc <= ru, vm <= env(T.PEAK))
    return prove(dom, goal, env)


@obligation(
    "stop.rounding_monotone",
    solver="z3",
    statement="the forms evaluated on outward-rounded inputs are monotone in them, so "
    "evaluating at the upper ends gives upper bounds: delta/J (v1 + delta w/(6J)) + "
    "v1^2/(-2A) is nondecreasing in delta, v1, w taken independently (w = -a - 2A); "
    "(a + r)^2 (2r - a) is nondecreasing in r >= -a; the capped rise (v da + da^2 (2a + "
    "a1)/(6J))/J + v_max a1/J is nondecreasing in da and a1 independently",
    assumptions="J > 0, A < 0, a <= 0 (a > 0 for the capped rise), delta, v1, w, da, a1 >= 0, "
    "v >= 0; the inputs v, a themselves are exact floats",
    variants={"v1_any_sign": "v1 allowed negative (the code guards v1_hi > 0)"},
)
def rounding_monotone(variant: str | None) -> Outcome:
    J, A, a, v, vm = z3.Reals("J A a v vmax")
    dl, dh, v1l, v1h, wl, wh, rl, rh, dal, dah, a1l, a1h = z3.Reals(
        "dl dh v1l v1h wl wh rl rh dal dah a1l a1h"
    )
    hold = lambda D, V, W: D / J * (V + D * W / (6 * J)) + V * V / (-2 * A)  # noqa: E731
    lo0 = [] if variant == "v1_any_sign" else [v1l >= 0]
    rs = lambda r: (a + r) * (a + r) * (2 * r - a)  # noqa: E731
    cap = lambda D, B: (v * D + D * D * (2 * a + B) / (6 * J)) / J + vm * B / J  # noqa: E731
    return prove_all(
        [
            lambda: prove(
                [J > 0, A < 0, dl >= 0, dl <= dh, v1l <= v1h, wl >= 0, wl <= wh] + lo0,
                hold(dl, v1l, wl) <= hold(dh, v1h, wh),
            ),
            lambda: prove([a <= 0, -a <= rl, rl <= rh], rs(rl) <= rs(rh)),
            lambda: prove(
                [J > 0, a > 0, v >= 0, vm >= 0, dal >= 0, dal <= dah, a1l >= 0, a1l <= a1h],
                cap(dal, a1l) <= cap(dah, a1h),
            ),
        ]
    )


@obligation(
    "stop.optimal",
    solver="z3",
    kind="semi-formal",
    statement="no admissible jerk history (|j| <= J, a >= a_min, 0 <= v <= v_max with the "
    "limiter, a = 0 reset only at standstill) stops sooner or shorter than the stop profile. "
    "Machine-checked pointwise steps: (1) where a < a_stop the profile is on its ramp and "
    "(a - a_stop)' = j + J >= 0; (2) where v < v_stop (so v < v_max and v > 0 before the "
    "history stops) (v - v_stop)' = a - f(v_stop, a_stop) >= a - a_stop >= 0, f the speed "
    "rule with the limiter; (3) v >= v_stop > 0 on [0, T_stop) gives a stop time >= T_stop "
    "and s(T) >= s(T_stop) >= s_stop(T_stop). The integration that lifts (1)-(3) to whole "
    "histories is the hand proof in proofs/README.md",
    assumptions="J > 0, A < 0, v_max > 0; histories absolutely continuous between resets",
    variants={"jerk_2J": "histories may use jerk down to -2J"},
)
def optimal(variant: str | None) -> Outcome:
    J, A, vm, jj, acc, a_s, v, v_s, aa = z3.Reals("J A vmax j a a_stop v v_stop aa")
    jlo = -2 * J if variant == "jerk_2J" else -J
    f = lambda vv, ac: z3.If(z3.And(vv >= vm, ac > 0), z3.RealVal(0), ac)  # noqa: E731
    dom = [J > 0, A < 0, vm > 0]
    return prove_all(
        [
            # (1): a < a_stop: a_stop = max(a0 - J t, A) is on its ramp (a_stop > A since a >= A)
            lambda: prove(dom + [jj >= jlo, acc >= A, acc < a_s, a_s >= A], z3.And(a_s > A, jj + J >= 0)),
            # (2): speed rule monotone on the bad set
            lambda: prove(
                dom + [v >= 0, v < v_s, v_s <= vm, acc >= a_s, v > 0], f(v, acc) - f(v_s, a_s) >= 0
            ),
            # (2'): the standing profile (v_stop = 0) is never above a moving history
            lambda: prove(dom + [v >= 0, v_s == 0], v >= v_s),
            # (3): stop time and distance
            lambda: prove(dom + [v >= v_s, v_s > 0], v > 0),
        ]
    )
