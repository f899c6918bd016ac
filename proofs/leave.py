"""The emergency leave: which histories it beats, and by how much a stop-first one can win."""

from __future__ import annotations

import sympy as sp
import z3

from . import terms as T
from .core import Outcome, Z3Env, obligation, prove, prove_all

# DESIGN.md's example: defaults j_emg = 5, a_max = 2, v_max = 14, a_min = -8; state (6.4, -8).
EXAMPLE = {
    "J": sp.Integer(5),
    "AMAX": sp.Integer(2),
    "VMAX": sp.Integer(14),
    "A": sp.Integer(-8),
    "v": sp.Rational(32, 5),
    "a": sp.Integer(-8),
    "D": sp.Integer(40),
}


def from_rest_time(dist: sp.Expr, J: sp.Expr, amax: sp.Expr, vmax: sp.Expr) -> sp.Expr:
    """Exact time for the leave profile from (0, 0) to cover ``dist`` (ramp, hold, cruise)."""
    t_r = amax / J
    s_r = J * t_r**3 / 6
    v_r = amax * t_r / 2
    t_h = (vmax - v_r) / amax
    s_h = s_r + v_r * t_h + amax * t_h**2 / 2
    tau = sp.Symbol("tau", positive=True)
    if dist <= s_r:
        return sp.cbrt(6 * dist / J)
    if dist <= s_h:
        sol = [x for x in sp.solve(sp.Eq(s_r + v_r * tau + amax * tau**2 / 2, dist), tau) if x.is_positive]
        return t_r + sol[0]
    return t_r + t_h + (dist - s_h) / vmax


def example_numbers() -> dict[str, sp.Expr]:
    """Exact times over DESIGN.md's example: the leave profile and the best stop-first history
    (hold a_min to standstill, then leave from rest)."""
    E = EXAMPLE
    J, A, v, a, D = E["J"], E["A"], E["v"], E["a"], E["D"]
    t = sp.Symbol("t", real=True)
    # leave profile: j = +J from (v, a); its speed v + a t + J t^2/2 touches 0 where a = 0
    vL = v + a * t + J * t**2 / 2
    disc = a**2 - 2 * J * v
    t_l0 = (-a - sp.sqrt(disc)) / J  # its standstill (here a double root: disc = 0)
    s_l0 = sp.integrate(vL, (t, 0, t_l0))
    t_leave = t_l0 + from_rest_time(D - s_l0, J, E["AMAX"], E["VMAX"])
    # stop profile from a = a_min: hold a_min; stops at v/(-A) after v^2/(-2A)
    t_s = v / (-A)
    s_s = v**2 / (-2 * A)
    t_stopfirst = t_s + from_rest_time(D - s_s, J, E["AMAX"], E["VMAX"])
    return {
        "disc": disc,
        "t_l0": t_l0,
        "s_l0": s_l0,
        "t_leave": t_leave,
        "t_s": t_s,
        "s_s": s_s,
        "t_stopfirst": t_stopfirst,
        "advantage": sp.nsimplify(t_leave - t_stopfirst),
        "bound": -a / J - t_s,
    }


@obligation(
    "leave.optimal_nonstanding",
    solver="z3",
    kind="semi-formal",
    statement="no admissible history that does not stand still on the way covers a distance "
    "sooner than the leave profile (j = +J to a_max, hold, pinned at v_max). Pointwise steps "
    "checked: (1) where a > a_leave the profile is on its ramp and (a - a_leave)' = j - J <= 0 "
    "(its reset at standstill only raises a_leave); (2) where v > v_leave, v_leave < v_max so "
    "(v - v_leave)' = f(v, a) - a_leave <= a - a_leave <= 0; (3) positions follow. The "
    "integration is the hand proof in proofs/README.md",
    assumptions="j <= J, a <= a_max, 0 <= v <= v_max with the limiter; the history has v > 0 after its start",
    variants={"no_amax": "histories not bounded by a_max"},
)
def optimal_nonstanding(variant: str | None) -> Outcome:
    J, amax, vm, jj, acc, aL, v, vL = z3.Reals("J amax vmax j a a_leave v v_leave")
    f = lambda vv, ac: z3.If(z3.And(vv >= vm, ac > 0), z3.RealVal(0), ac)  # noqa: E731
    acc_ok = [] if variant == "no_amax" else [acc <= amax]
    return prove_all(
        [
            lambda: prove(
                [J > 0, amax > 0, jj <= J, acc > aL, aL <= amax] + acc_ok, z3.And(aL < amax, jj - J <= 0)
            ),
            lambda: prove([vm > 0, v > vL, vL >= 0, v <= vm, acc <= aL], f(v, acc) - f(vL, aL) <= 0),
        ]
    )


@obligation(
    "leave.stop_first_bound",
    solver="z3",
    kind="semi-formal",
    statement="a history that stands still first covers any distance at most "
    "max(0, T_m - T_s) sooner than the leave profile, T_m = max(0, -a/J) the time the leave "
    "profile's acceleration reaches 0 and T_s the stop profile's stopping time. Checked: "
    "(a) from any state with v >= 0, a >= 0 the leave profile's acceleration "
    "min(a + J u, a_max) dominates the one from rest min(J u, a_max), so from T_m on it gains "
    "on any restart from rest; (b) when the leave profile itself stands (a < 0, "
    "v <= a^2/(2J)) it does so at T_L0 = (-a - sqrt(a^2 - 2Jv))/J <= T_m; (c) after a "
    "history's first standstill T1 >= T_s (stop.optimal) each later reset raises a only to "
    "0 <= J (t - T1). The combination (x(t) <= x_leave(t + T_m - T_s)) is the hand proof in "
    "proofs/README.md",
    assumptions="J > 0, a_max > 0, a_min <= a <= a_max, 0 <= v <= v_max",
    variants={"wrong_root": "T_L0 taken as the larger root (-a + sqrt(a^2 - 2Jv))/J"},
)
def stop_first_bound(variant: str | None) -> Outcome:
    J, amax, a, v, u, sq, T2 = z3.Reals("J amax a v u sq T2")
    mn = lambda x, y: z3.If(x <= y, x, y)  # noqa: E731
    sgn = 1 if variant == "wrong_root" else -1
    tl0 = (-a + sgn * sq) / J
    return prove_all(
        [
            lambda: prove([J > 0, amax > 0, a >= 0, u >= 0], mn(a + J * u, amax) >= mn(J * u, amax)),
            lambda: prove(
                [J > 0, a < 0, v >= 0, 2 * J * v <= a * a, sq >= 0, sq * sq == a * a - 2 * J * v],
                z3.And(tl0 >= 0, tl0 <= -a / J, v + a * tl0 + J * tl0 * tl0 / 2 == 0),
            ),
            lambda: prove(
                [J > 0, amax > 0, u >= 0, T2 >= 0, u >= T2], mn(J * (u - T2), amax) <= mn(J * u, amax)
            ),
        ]
    )


def clearing_lower_terms(variant: str | None = None) -> tuple[sp.Expr, sp.Expr]:
    """The two lower bounds ``_clearing_time_lower`` takes the larger of (d/v_max and the
    time from v at a_max throughout)."""
    if variant == "no_half":
        return T.T_CLEAR_CRUISE, 2 * T.T_CLEAR_ACC
    return T.T_CLEAR_CRUISE, T.T_CLEAR_ACC


@obligation(
    "leave.clearing_time_lower",
    solver="z3",
    kind="semi-formal",
    statement="the early reject of the leave check is sound: any admissible history from speed "
    "v that covers d > 0 by time T has T >= max(d/v_max, 2d/(v + sqrt(v^2 + 2 a_max d))). "
    "Pointwise steps: v(t) <= v_max and a(t) <= a_max (so v(t) <= v + a_max t); integrating "
    "(hand proof in proofs/README.md) gives s(T) <= min(v_max T, v T + a_max T^2/2), and z3 "
    "checks that s(T) >= d then forces both bounds. So a zone whose worst-case arrival is "
    "within sg_t of t1 + that bound fails the full clearing-time check too",
    assumptions="0 <= v <= v_max, a_max > 0, d > 0, T >= 0",
    variants={"no_half": "the accelerating bound doubled (4d/(v + sqrt(...)))"},
)
def clearing_time_lower(variant: str | None) -> Outcome:
    env = Z3Env()
    d, v, amax, vmax = env(T.d), env(T.v), env(T.AMAX), env(T.VMAX)
    tt, s = z3.Reals("T s")
    cruise, acc = (env(x) for x in clearing_lower_terms(variant))
    dom = [d > 0, v >= 0, v <= vmax, amax > 0, tt >= 0, s >= d]
    dom += [s <= vmax * tt, s <= v * tt + amax * tt * tt / 2]
    return prove_all([lambda: prove(dom, tt >= cruise, env), lambda: prove(dom, tt >= acc, env)])


@obligation(
    "leave.example_6_4",
    solver="sympy",
    statement="DESIGN.md's example, in exact arithmetic with the default parameters: from "
    "v = 6.4 m/s, a = -8 m/s^2 the leave profile touches v = 0 at 1.6 s (a double root) "
    "after 256/75 m; braking on to a stop (0.8 s, 2.56 m) and then leaving covers 40 m "
    "0.730 s sooner, within [0.7, 0.8] and within the bound T_m - T_s = 0.8 s of "
    "leave.stop_first_bound",
    assumptions="j_emg = 5, a_max = 2, v_max = 14, a_min = -8 (the defaults; these are numbers)",
    variants={"leave_soonest": "claims the leave profile is soonest here (advantage <= 0)"},
)
def example_6_4(variant: str | None) -> Outcome:
    n = example_numbers()
    adv = n["advantage"]
    lo, hi = (
        (sp.Integer(-100), sp.Integer(0))
        if variant == "leave_soonest"
        else (sp.Rational(7, 10), sp.Rational(8, 10))
    )
    checks = {
        "double root": n["disc"] == 0,
        "t_l0 = 1.6": sp.simplify(n["t_l0"] - sp.Rational(8, 5)) == 0,
        "s_l0 = 256/75": sp.simplify(n["s_l0"] - sp.Rational(256, 75)) == 0,
        "t_s = 0.8": n["t_s"] == sp.Rational(4, 5),
        "advantage in range": bool(sp.simplify(adv - lo) >= 0) and bool(sp.simplify(hi - adv) >= 0),
        "within bound": bool(sp.simplify(n["bound"] - adv) >= 0),
    }
    bad = [k for k, ok in checks.items() if not ok]
    if bad:
        return Outcome(
            "refuted",
            f"fails: {bad}; advantage = {sp.N(adv, 6)} s",
            {"v": 6.4, "a": -8.0, "distance": 40.0, "advantage": float(adv)},
        )
    return Outcome("proved", f"advantage {sp.N(adv, 6)} s, bound {n['bound']} s")
