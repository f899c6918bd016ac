"""The emergency stop: kinematics.stopping_distance and _ramp_stop_distance."""

from __future__ import annotations

import random
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import sympy as sp
import z3

from . import terms as T
from .core import Outcome, Z3Env, obligation, prove, prove_all, sym_identity
from .profiles import Piece, integrate_phases, piece_checks, speed_rule, t
from .terms import ramp_stop_at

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


def _stop_sample_pos(rng: random.Random) -> dict[sp.Symbol, sp.Rational]:
    """A sample point for the identities of stop.optimal (J written as the positive J_pos)."""
    pt = _stop_sample(rng)
    pt[_Jp] = pt.pop(T.J)
    pt[_q] = sp.Rational(rng.randint(1, 20), 7)
    return pt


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
    variants={
        "hold_half": "hold distance v1^2/(-A) (factor 2 dropped)",
        "ramp_length_2J": "the ramp to a_min taken as (a - A)/(2J)",
        "v1_sign": "v1 = v + delta (-(a + A))/(2J) (sign of the ramp's speed change)",
        "hold_time_2": "the hold taken as v1/(-2A)",
    },
)
def ramp_hold(variant: str | None) -> Outcome:
    tau1 = T.DELTA / (2 * T.J if variant == "ramp_length_2J" else T.J)
    v1_claim = T.v + T.DELTA * (-(T.a + T.A)) / (2 * T.J) if variant == "v1_sign" else T.V1
    hold_time = T.V1 / (-2 * T.A if variant == "hold_time_2" else -T.A)
    s1, v1, a1 = _integrate_phase(T.v, T.a, -T.J, tau1)
    s2, v2, _ = _integrate_phase(v1, T.A, sp.Integer(0), hold_time)
    return prove_all(
        {
            "the ramp ends at a_min": lambda: sym_identity(a1, T.A, _stop_sample),
            "the speed there is v1": lambda: sym_identity(v1, v1_claim, _stop_sample),
            "the hold ends at standstill": lambda: sym_identity(v2, sp.Integer(0), _stop_sample),
            "the distance": lambda: sym_identity(s1 + s2, ramp_hold_expr(variant), _stop_sample),
        }
    )


@obligation(
    "stop.ramp_stop",
    solver="z3+sympy",
    statement="from (v > 0, a <= 0) under jerk -J the speed first reaches 0 at "
    "tau = (a + r)/J, r = sqrt(a^2 + 2Jv) (the other root (a - r)/J is <= 0), after "
    "(a + r)^2 (2r - a)/(6 J^2); this happens within the ramp (tau <= (a - A)/J) exactly when "
    "v1 <= 0, so the branch of _ramp_stop_distance is the right one",
    assumptions="J > 0, A < 0, A <= a <= 0, v > 0",
    variants={
        "root_minus": "tau = (a - r)/J (the wrong root)",
        "root_half": "tau = (a + r)/(2J)",
        "root_late": "tau = (a + 2r)/J",
        "branch_strict": "stops in the ramp only when v1 < 0 (the car stopping exactly at a_min)",
    },
)
def ramp_stop(variant: str | None) -> Outcome:
    sub = {T.v: (r_**2 - T.a**2) / (2 * T.J)}
    roots = {
        "root_minus": (T.a - r_) / T.J,
        "root_half": (T.a + r_) / (2 * T.J),
        "root_late": (T.a + 2 * r_) / T.J,
    }
    tau_s = roots.get(variant or "", (T.a + r_) / T.J)
    s_end, v_end, _ = _integrate_phase(T.v, T.a, -T.J, tau_s)
    stop_expr = T.RAMP_STOP.subs(sub)
    env = Z3Env()
    v, a, J, A = env(T.v), env(T.a), env(T.J), env(T.A)
    r = env(T.R)
    zroots = {"root_minus": (a - r) / J, "root_half": (a + r) / (2 * J), "root_late": (a + 2 * r) / J}
    tz = zroots.get(variant or "", env(T.T_RAMP_STOP))
    dom = [J > 0, A < 0, a >= A, a <= 0, v > 0]
    vt = lambda tt: v + a * tt - J * tt * tt / 2  # noqa: E731
    y = z3.Real("y")
    v1_stops = env(T.V1) < 0 if variant == "branch_strict" else env(T.V1) <= 0
    return prove_all(
        {
            "the speed is 0 at tau": lambda: sym_identity(
                sp.simplify(v_end.subs(sub)), sp.Integer(0), _stop_sample
            ),
            "the distance": lambda: sym_identity(
                sp.expand(s_end.subs(sub)), sp.expand(stop_expr), _stop_sample
            ),
            "tau is a positive root": lambda: prove(dom, z3.And(tz > 0, vt(tz) == 0), env),
            "the first one": lambda: prove(dom + [y > 0, y < tz], vt(y) > 0, env),
            "the branch: v1 <= 0 iff it stops in the ramp": lambda: prove(
                dom, v1_stops == (tz <= (a - A) / J), env
            ),
        }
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
    variants={
        "k6": "a^3/(6 J^2) instead of a^3/(3 J^2)",
        "rise_length_2J": "the rise taken as a/(2J)",
        "rise_3a_over_J": "the speed claimed to rise until 3a/J",
        "peak_half": "the uncapped test v + a^2/(4J) <= v_max",
    },
)
def rise(variant: str | None) -> Outcome:
    length = T.a / (2 * T.J) if variant == "rise_length_2J" else T.a / T.J
    s1, v1, a1 = _integrate_phase(T.v, T.a, -T.J, length)
    v, a, J, vm, y = z3.Reals("v a J vmax y")
    dom = [J > 0, a > 0, v >= 0, v <= vm]
    vt = v + a * y - J * y * y / 2
    rises_until = 3 * a / J if variant == "rise_3a_over_J" else a / J
    peak = v + a * a / (4 * J) if variant == "peak_half" else v + a * a / (2 * J)
    return prove_all(
        {
            "a = 0 at a/J": lambda: sym_identity(a1, sp.Integer(0), _stop_sample),
            "the peak": lambda: sym_identity(v1, T.PEAK, _stop_sample),
            "the distance": lambda: sym_identity(s1, rise_expr(variant), _stop_sample),
            "the speed rises meanwhile": lambda: prove(dom + [y > 0, y < rises_until], vt > v),
            "no limiter event below v_max": lambda: prove(dom + [y > 0, y < a / J, peak <= vm], vt <= vm),
        }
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
    variants={
        "forget_pinned": "the pinned phase v_max a1/J is forgotten",
        "limiter_late": "t_m = (a - a1/2)/J",
    },
)
def rise_capped(variant: str | None) -> Outcome:
    sub = {T.v: T.VMAX - (T.a**2 - a1_**2) / (2 * T.J)}
    tm = (T.a - a1_ / 2) / T.J if variant == "limiter_late" else (T.a - a1_) / T.J
    s1, v1, acc1 = _integrate_phase(T.v, T.a, -T.J, tm)
    total = s1 + T.VMAX * a1_ / T.J
    claimed = rise_capped_expr(variant).subs(T.A1, a1_).subs(sub)
    env = Z3Env()
    v, a, J, vm = env(T.v), env(T.a), env(T.J), env(T.VMAX)
    a1 = env(T.A1)
    y = z3.Real("y")
    dom = [J > 0, a > 0, v >= 0, v <= vm, v + a * a / (2 * J) > vm]
    t_m = (a - a1 / 2) / J if variant == "limiter_late" else (a - a1) / J
    vt = lambda tt: v + a * tt - J * tt * tt / 2  # noqa: E731
    return prove_all(
        {
            "v_max at t_m": lambda: sym_identity(sp.simplify(v1.subs(sub)), T.VMAX, _stop_sample),
            "the acceleration there is a1": lambda: sym_identity(acc1, a1_, _stop_sample),
            "the distance": lambda: sym_identity(
                sp.expand(total.subs(sub)), sp.expand(claimed), _stop_sample
            ),
            "t_m is a root, a1 in (0, a]": lambda: prove(
                dom, z3.And(a1 > 0, a1 <= a, t_m >= 0, vt(t_m) == vm), env
            ),
            "the first one": lambda: prove(dom + [y >= 0, y < t_m], vt(y) < vm, env),
        }
    )


def _from_rest_forms(variant: str | None):
    """The two branches of the stopping distance from (w, 0) as sympy terms in ``w``."""
    w = sp.Symbol("w", real=True)
    hold = T.RAMP_HOLD.subs({T.a: 0, T.v: w}, simultaneous=True)
    if variant == "hold_sign":
        hold = hold - 2 * (w - T.A**2 / (2 * T.J)) ** 2 / (-2 * T.A)
    stop = T.RAMP_STOP.subs({T.a: 0, T.v: w}, simultaneous=True)
    if variant == "stop_root_minus":  # the ramp-stop distance with the wrong root -r
        rr = sp.sqrt(2 * T.J * w)
        stop = (0 - rr) ** 2 * (-2 * rr - 0) / (6 * T.J**2)
    return w, hold, stop


@obligation(
    "stop.distance_monotone",
    solver="z3",
    statement="the stopping distance from (w, 0) (ramp-and-hold when the car still moves at "
    "a_min, i.e. w > A^2/(2J), ramp-stop otherwise) is nondecreasing in w and continuous at "
    "the switch; so a stop from a higher peak speed needs at least as much distance",
    assumptions="J > 0, A < 0, 0 <= w1 <= w2",
    variants={
        "hold_sign": "the hold term v1^2/(-2A) with its sign flipped",
        "stop_root_minus": "the ramp-stop distance with the wrong root -r",
    },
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
        {
            "the ramp-and-hold form": lambda: prove(dom + [z1 >= sw], h1 <= h2, env),
            "the ramp-stop form": lambda: prove(dom + [z2 <= sw], s1 <= s2, env),
            "across the switch": lambda: prove(dom + [z1 <= sw, sw <= z2], z3.And(s1 <= ss, hs <= h2), env),
            "continuous at the switch": lambda: prove(dom, hs == ss, env),
        }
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
    variants={
        "v1_any_sign": "v1 allowed negative (the code guards v1_hi > 0)",
        "r_from_zero": "r taken from 0 (not from -a: the root is >= |a|)",
        "da_any_sign": "da allowed negative (the code's da = up(a - a1_lo) >= 0)",
    },
)
def rounding_monotone(variant: str | None) -> Outcome:
    J, A, a, v, vm = z3.Reals("J A a v vmax")
    dl, dh, v1l, v1h, wl, wh, rl, rh, dal, dah, a1l, a1h = z3.Reals(
        "dl dh v1l v1h wl wh rl rh dal dah a1l a1h"
    )
    hold = lambda D, V, W: D / J * (V + D * W / (6 * J)) + V * V / (-2 * A)  # noqa: E731
    lo0 = [] if variant == "v1_any_sign" else [v1l >= 0]
    r_lo = 0 if variant == "r_from_zero" else -a
    da_lo = [] if variant == "da_any_sign" else [dal >= 0]
    rs = lambda r: (a + r) * (a + r) * (2 * r - a)  # noqa: E731
    cap = lambda D, B: (v * D + D * D * (2 * a + B) / (6 * J)) / J + vm * B / J  # noqa: E731
    return prove_all(
        {
            "ramp-and-hold in delta, v1, w": lambda: prove(
                [J > 0, A < 0, dl >= 0, dl <= dh, v1l <= v1h, wl >= 0, wl <= wh] + lo0,
                hold(dl, v1l, wl) <= hold(dh, v1h, wh),
            ),
            "ramp-stop in r": lambda: prove([a <= 0, r_lo <= rl, rl <= rh], rs(rl) <= rs(rh)),
            "capped rise in da, a1": lambda: prove(
                [J > 0, a > 0, v >= 0, vm >= 0, dal <= dah, a1l >= 0, a1l <= a1h] + da_lo,
                cap(dal, a1l) <= cap(dah, a1h),
            ),
        }
    )


# ---- stop.optimal: the stop profile as an explicit envelope, per branch -------------------
_Jp, _q = sp.symbols("J_pos q", positive=True)  # q = sqrt(2 v_max / J) where the stop ends in the ramp


@dataclass(frozen=True)
class StopBranch:
    """One branch of the stop profile: its phases (integrated by sympy), its stopping time,
    the code's distance formula for it, and the branch's assumptions (a z3 builder)."""

    name: str
    pieces: list[Piece]
    t_stop: sp.Expr
    distances: dict[str, sp.Expr]  # kinematics.stopping_distance's closed forms on this branch
    hyps: Callable[[Z3Env], list[Any]]


def _stop_branches(variant: str | None = None) -> list[StopBranch]:
    v, a, J, A, VM = T.v, T.a, T.J, T.A, T.VMAX
    late = sp.Rational(1, 8) if variant == "late_stop" else 0  # claims the stop later than it is
    ramp_k = 2 if variant == "ramp_past_a_min" else 1  # the ramp to a_min twice as long
    lim_k = 2 if variant == "late_limiter" else 1  # the limiter engages later than it does
    # the limiter holds v_max also while braking: pinned 1/4 s past a = 0
    pin_extra = sp.Rational(1, 4) if variant == "limiter_while_braking" else 0
    hold_k = 2 if variant == "hold_half" else 1  # the hold distance v1^2/(-A): factor 2 dropped
    rise = rise_expr("k6" if variant == "k6" else None)
    capped_rise = rise_capped_expr("forget_pinned" if variant == "forget_pinned" else None)

    def hold_form(vv: sp.Expr, aa: sp.Expr) -> sp.Expr:
        d, v1 = aa - A, vv - (aa - A) * (-(aa + A)) / (2 * J)
        return d / J * (v1 + d * (-aa - 2 * A) / (6 * J)) + hold_k * v1**2 / (-2 * A)

    out: list[StopBranch] = []
    tau1 = (a - A) / J
    # uncapped (a <= 0, or the peak v + a^2/(2J) within v_max), still moving at a_min: ramp, hold
    t_uh = tau1 + T.V1 / (-A)
    uh = integrate_phases(v, a, [("ramp", ramp_k * tau1, "free", -J), ("hold", t_uh + late, "free", 0)])

    def uh_hyps(env: Z3Env) -> list[Any]:
        vv, aa, jj, aA, vm = env(v), env(a), env(J), env(A), env(VM)
        return [
            jj > 0,
            aA < 0,
            aa >= aA,
            vv >= 0,
            z3.Or(vv > 0, aa > 0),
            vv <= vm,
            z3.Or(aa <= 0, env(T.PEAK) <= vm),
            env(T.V1) > 0,
        ]

    uh_dist = {", a > 0": rise + hold_form(T.PEAK, sp.Integer(0)), ", a <= 0": hold_form(v, a)}
    out.append(StopBranch("uncapped, hold", uh, t_uh + late, uh_dist, uh_hyps))
    # uncapped, stops during the ramp: with v = (r^2 - a^2)/(2J) the stop time is (a + r)/J
    sub_r = {v: (r_**2 - a**2) / (2 * J)}
    t_us = (a + r_) / J
    us = integrate_phases(sub_r[v], a, [("ramp", t_us + late, "free", -J)])

    def us_hyps(env: Z3Env) -> list[Any]:
        aa, jj, aA, vm, r = env(a), env(J), env(A), env(VM), env(r_)
        vv = env(sub_r[v])
        peak = env(T.PEAK.subs(sub_r))
        v1 = env(T.V1.subs(sub_r))
        return [
            jj > 0,
            aA < 0,
            aa >= aA,
            r > 0,
            vv >= 0,
            z3.Or(vv > 0, aa > 0),
            vv <= vm,
            z3.Or(aa <= 0, peak <= vm),
            v1 <= 0,
        ]

    ramp_stop = T.RAMP_STOP.subs(sub_r)
    us_dist = {
        ", a > 0": rise.subs(sub_r) + ramp_stop_at(r_**2 / (2 * J), sp.Integer(0)),
        ", a <= 0": ramp_stop,
    }
    out.append(StopBranch("uncapped, stops in the ramp", us, t_us + late, us_dist, us_hyps))
    # capped: the limiter engages at t_m = (a - a1)/J, pinned until a = 0 at a/J, then from (v_max, 0)
    sub_c = {v: VM - (a**2 - a1_**2) / (2 * J)}
    t_m, t_z = (a - a1_ / lim_k) / J, a / J + pin_extra
    t_ch = t_z - A / J + (VM - A**2 / (2 * J)) / (-A)
    ch = integrate_phases(
        sub_c[v],
        a,
        [
            ("rise", t_m, "free", -J),
            ("pinned", t_z, "pinned", -J),
            ("ramp", t_z - ramp_k * A / J, "free", -J),
            ("hold", t_ch + late, "free", 0),
        ],
    )

    def c_hyps(env: Z3Env) -> list[Any]:
        aa, jj, aA, a1 = env(a), env(J), env(A), env(a1_)
        vv = env(sub_c[v])
        return [jj > 0, aA < 0, aa > 0, a1 > 0, a1 <= aa, vv >= 0]

    def ch_hyps(env: Z3Env) -> list[Any]:
        return c_hyps(env) + [env(VM) > env(A**2 / (2 * J))]

    capped = capped_rise.subs(T.A1, a1_).subs(sub_c)
    out.append(
        StopBranch("capped, hold", ch, t_ch + late, {"": capped + hold_form(VM, sp.Integer(0))}, ch_hyps)
    )
    # capped, stops in the ramp from v_max: with v_max = J q^2/2 it stands q after a = 0
    sub_q = {VM: J * _q**2 / 2}
    t_cs = t_z + _q
    cs = integrate_phases(
        sub_c[v].subs(sub_q),
        a,
        [("rise", t_m, "free", -J), ("pinned", t_z, "pinned", -J), ("ramp", t_cs + late, "free", -J)],
    )

    def cs_hyps(env: Z3Env) -> list[Any]:
        return c_hyps(env) + [env(_q) * env(J) <= -env(A), env(VM) == env(sub_q[VM])]

    cs_dist = capped.subs(sub_q) + ramp_stop_at(sub_q[VM], sp.Integer(0))
    out.append(StopBranch("capped, stops in the ramp", cs, t_cs + late, {"": cs_dist}, cs_hyps))
    return out


def _stop_rule(p: Piece, env: Z3Env) -> tuple[list[Any], Any]:
    """DESIGN.md's rules for the stop profile on one piece (t free): moving (v > 0 after t = 0),
    v <= v_max; free pieces not pinned (v < v_max or a <= 0); ramps (jerk -J) with a >= a_min,
    holds at a = a_min; pinned pieces at v_max with a > 0."""
    tt, a, v = env(t), env(p.a), env(p.v)
    vm, aA = env(T.VMAX), env(T.A)
    moving = z3.And(v >= 0, z3.Implies(tt > 0, v > 0), v <= vm)
    if p.mode == "pinned":
        return [], z3.And(v == vm, a > 0)
    shape = a >= aA if p.jerk != 0 else a == aA
    return [], z3.And(moving, z3.Or(v < vm, a <= 0), shape)


@obligation(
    "stop.optimal",
    solver="z3+sympy",
    statement="no admissible jerk history (|j| <= J, a_min <= a <= a_max, 0 <= v <= v_max with "
    "the limiter) stands still sooner than the stop profile's T_s or after a shorter distance "
    "than stopping_distance's closed form. The stop profile is explicit: per branch (uncapped or "
    "pinned at v_max; still moving at a_min or stopping in the ramp) sympy integrates its phases "
    "piece by piece. Machine-checked: (0) on every piece, with t universally quantified, the "
    "profile obeys DESIGN.md's rules and moves until T_s, where its speed is 0; (1) where "
    "a < a_s the profile ramps, so (a - a_s)' = j + J >= 0; (2) where v < v_s (the history "
    "still moving), v < v_max and (v - v_s)' = a - f(v_s, a_s) >= a - a_s >= 0; (3) the "
    "distance the profile covers, the integral of its speed over its pieces, is the code's "
    "closed form. Lemma C turns (1) into a >= a_s and (2) into v >= v_s until the history first "
    "stands at T1; then v(T1) = 0 < v_s(T1) if T1 < T_s, so T1 >= T_s, and s(T1) >= s_s(T_s) "
    "(Lemma C, s' = v >= v_s = s_s') = the closed form",
    assumptions="J > 0, a_min < 0, v_max > 0; histories: a absolutely continuous with |a'| <= J "
    "a.e., v absolutely continuous with v' = f(v, a) a.e., until their first standstill "
    "(DESIGN.md); Lemma C (proofs/README.md)",
    variants={
        "slow_ramp": "(1) the profile's jerk taken as -J/2 (it would fall slower than a history can)",
        "limiter_while_braking": "(0), (2) the limiter holds v_max also while braking (a <= 0)",
        "late_stop": "(0) the profile claimed to move, and to stop, 1/8 s later than it does",
        "ramp_past_a_min": "(0) the ramp to a_min claimed twice as long (a below a_min)",
        "late_limiter": "(0) the limiter claimed to engage at (a - a1/2)/J, after v_max is reached",
        "hold_half": "(3) the hold distance v1^2/(-A) (factor 2 dropped)",
        "k6": "(3) the rise distance with a^3/(6J^2)",
        "forget_pinned": "(3) the capped rise without its pinned phase",
    },
)
def optimal(variant: str | None) -> Outcome:
    parts: dict[str, Callable[[], Outcome]] = {}
    for br in _stop_branches(variant):
        parts.update(piece_checks(br.pieces, _stop_rule, br.hyps, f"(0) rules, {br.name}"))
        last = br.pieces[-1]

        def stands(br: StopBranch = br, last: Piece = last) -> Outcome:
            env = Z3Env()
            return prove(br.hyps(env), env(last.v.subs(t, br.t_stop)) == 0, env)

        parts[f"(0) stands at T_s, {br.name}"] = stands
        covered = last.s.subs(t, br.t_stop)
        for form_name, form in br.distances.items():
            # (J > 0: sympy may then take sqrt(J^2 q^2) = J q)
            parts[f"(3) distance, {br.name}{form_name}"] = lambda covered=covered, form=form: sym_identity(
                covered.subs(T.J, _Jp), form.subs(T.J, _Jp), _stop_sample_pos
            )
    J, A, vm, jj, acc, a_s, v, v_s, da_s = z3.Reals("J A vmax j a a_stop v v_stop da_stop")
    dom = [J > 0, A < 0, vm > 0]
    ramp = -J / 2 if variant == "slow_ramp" else -J
    parts["(1) a >= a_stop"] = lambda: prove(
        dom + [acc >= A, a_s >= A, jj >= -J, jj <= J, acc < a_s, da_s == z3.If(a_s > A, ramp, 0)],
        jj - da_s >= 0,
    )

    def f_stop(vv: Any, aa: Any) -> Any:
        if variant == "limiter_while_braking":
            return z3.If(vv >= vm, z3.RealVal(0), aa)
        return speed_rule(vv, aa, vm)

    parts["(2) v >= v_stop"] = lambda: prove(
        dom + [v > 0, v < v_s, v_s <= vm, v_s >= 0, acc >= a_s],
        speed_rule(v, acc, vm) - f_stop(v_s, a_s) >= 0,
    )
    return prove_all(parts)
