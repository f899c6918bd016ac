"""The emergency leave: which histories it beats, and by how much a stop-first one can win."""

from __future__ import annotations

import random
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import sympy as sp
import z3

from . import terms as T
from .core import Outcome, Z3Env, exact_fact, obligation, prove, prove_all, sym_identity
from .profiles import Piece, integrate_phases, piece_checks, speed_rule, t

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


# ---- the leave profile as an explicit envelope, per branch ---------------------------------
q_, p_ = sp.symbols("q p", nonnegative=True)  # acceleration at the limiter; sqrt(a^2 - 2Jv)


@dataclass(frozen=True)
class LeaveBranch:
    name: str
    pieces: list[Piece]
    hyps: Callable[[Z3Env], list[Any]]
    limiter: tuple[sp.Expr, sp.Expr] | None = None  # (a where the free motion ends, a pinned starts)


def _leave_branches(variant: str | None = None) -> list[LeaveBranch]:
    """The leave profile (jerk +J to a_max, hold, pinned at v_max) from (v, a): reaching a_max
    first, reaching v_max during the ramp, and (a < 0, v <= a^2/(2J)) standing on the way."""
    v, a, J, AM, VM = T.v, T.a, T.J, T.AMAX, T.VMAX
    ramp_k = 2 if variant == "ramp_past_a_max" else 1
    lim = sp.Rational(1, 2) if variant == "late_limiter" else 0  # the limiter claimed 1/2 s late
    reset = variant == "limiter_resets_a"  # DESIGN.md's rejected world: a = 0 at v_max
    out: list[LeaveBranch] = []
    t_a = (AM - a) / J
    v_ta = T.phase_v(v, a, J, t_a)
    t_v = t_a + (VM - v_ta) / AM
    la = integrate_phases(v, a, [("ramp", ramp_k * t_a, "free", J), ("hold a_max", t_v + lim, "free", 0)])
    la_a = (la[-1].a.subs(t, t_v + lim), 0 if reset else AM)
    la += _pinned_from(la[-1], t_v + lim, la_a[1], AM, J, variant)

    def la_hyps(env: Z3Env) -> list[Any]:
        vv, aa, jj, am, vm = env(v), env(a), env(J), env(AM), env(VM)
        return [
            jj > 0,
            am > 0,
            vv >= 0,
            vv <= vm,
            aa <= am,
            env(v_ta) < vm,
            z3.Or(aa >= 0, 2 * jj * vv > aa * aa),
        ]  # never stands: min speed v - a^2/(2J) > 0

    out.append(LeaveBranch("a_max first", la, la_hyps, la_a))
    # v_max reached during the ramp, at a = q: with v = v_max - (q^2 - a^2)/(2J), at t_m = (q - a)/J
    sub = {v: VM - (q_**2 - a**2) / (2 * J)}
    t_m = (q_ - a) / J + lim
    lm = integrate_phases(sub[v], a, [("ramp", t_m, "free", J)])
    lm_a = (lm[0].a.subs(t, t_m), 0 if reset else q_)
    lm += _pinned_from(lm[0], t_m, lm_a[1], AM, J, variant)

    def lm_hyps(env: Z3Env) -> list[Any]:
        aa, jj, am, vm, q = env(a), env(J), env(AM), env(VM), env(q_)
        vv = env(sub[v])
        return [
            jj > 0,
            am > 0,
            vm > 0,
            vv >= 0,
            q >= aa,
            q >= -aa,
            q <= am,
            z3.Or(aa >= 0, 2 * jj * vv > aa * aa),
        ]

    out.append(LeaveBranch("v_max in the ramp", lm, lm_hyps, lm_a))
    # stands on the way: v = (a^2 - p^2)/(2J), 0 <= p < -a; the speed is 0 at T_L0 = (-a - p)/J
    sub_s = {v: (a**2 - p_**2) / (2 * J)}
    root = (-a + p_) / J if variant == "wrong_root" else (-a - p_) / J
    ls = integrate_phases(sub_s[v], a, [("ramp until the standstill", root, "free", J)])

    def ls_hyps(env: Z3Env) -> list[Any]:
        aa, jj, am, vm, pp = env(a), env(J), env(AM), env(VM), env(p_)
        return [jj > 0, am > 0, vm > 0, aa < 0, pp >= 0, pp < -aa, env(sub_s[v]) <= vm]

    out.append(LeaveBranch("stands on the way", ls, ls_hyps))
    return out


def _pinned_from(
    prev: Piece, t0: sp.Expr, a0: sp.Expr, AM: sp.Expr, J: sp.Expr, variant: str | None = None
) -> list[Piece]:
    """The pinned pieces from (v_max, a0) at t0 (the end of ``prev``): the acceleration state
    rising with J to a_max (none when a0 = a_max), then held there."""
    s0 = prev.s.subs(t, t0)
    pos = sp.expand(s0 + T.VMAX * (t - t0))
    t1 = t0 + (AM - a0) / J
    a_held = sp.Integer(0) if variant == "cruise_at_a_zero" else AM
    held = Piece("pinned at a_max", t1, sp.oo, "pinned", sp.Integer(0), a_held, T.VMAX, pos)
    if a0 == AM:
        return [held]
    rate = -J if variant == "limiter_lowers_a" else J
    return [Piece("pinned", t0, t1, "pinned", rate, sp.expand(a0 + rate * (t - t0)), T.VMAX, pos), held]


def _leave_rule(p: Piece, env: Z3Env) -> tuple[list[Any], Any]:
    """DESIGN.md's rules for the leave profile on one piece (t free): 0 <= v <= v_max, moving
    after t = 0; free pieces not pinned (v < v_max or a <= 0), ramps (jerk +J) with a <= a_max,
    holds at a = a_max; pinned pieces at v_max with 0 < a <= a_max, held ones at a_max."""
    tt, a, v = env(t), env(p.a), env(p.v)
    vm, am = env(T.VMAX), env(T.AMAX)
    if p.mode == "pinned":  # pinned while a > 0, or at a = 0 under a positive jerk
        held = a == am if p.jerk == 0 else z3.And(a <= am, a >= 0)
        return [], z3.And(v == vm, z3.Or(a > 0, env(p.jerk) > 0), held)
    moving = z3.And(v >= 0, z3.Implies(tt > 0, v > 0), v <= vm)
    shape = a <= am if p.jerk != 0 else a == am
    return [], z3.And(moving, z3.Or(v < vm, a <= 0), shape)


@obligation(
    "leave.optimal_nonstanding",
    solver="z3+sympy",
    statement="no admissible history that does not stand still on the way is ahead of the leave "
    "profile (j = +J to a_max, hold, pinned at v_max) at any time, so none covers a distance "
    "sooner. The profile is explicit: per branch (a_max first; v_max during the ramp; standing "
    "on the way) sympy integrates its phases piece by piece, and (0) z3 checks on every piece, "
    "t universally quantified, that it obeys DESIGN.md's rules. Machine-checked comparison: "
    "(1) where a > a_L the profile still ramps (a_L < a_max), so (a_L - a)' = J - j >= 0; "
    "(2) where v > v_L, v_L < v_max, so (v_L - v)' = a_L - f(v, a) >= a_L - a >= 0; (3) a "
    "profile that stands on the way has speed 0 at its first root T_L0, so a history below it "
    "stands by then: nonstanding histories are compared on [0, T_L0] only. Lemma C turns (1) "
    "into a <= a_L, (2) into v <= v_L, and then s <= s_L: no such history covers x before the "
    "profile's first time T_L(x)",
    assumptions="J > 0, a_max > 0, v_max > 0; histories with j <= J, a <= a_max, 0 <= v <= "
    "v_max, v' = f(v, a) a.e., absolutely continuous (no standstill, so no reset, on the way); "
    "Lemma C (proofs/README.md)",
    variants={
        "slow_ramp": "(1) the profile's jerk taken as J/2",
        "early_limiter": "(2) the profile pinned from 0.9 v_max on",
        "ramp_past_a_max": "(0) the ramp to a_max claimed twice as long (a above a_max)",
        "late_limiter": "(0) the limiter claimed to engage 1/2 s after v_max is reached",
        "limiter_resets_a": "(0) the limiter resets a to 0 (the world DESIGN.md rejects)",
        "limiter_lowers_a": "(0) pinned at v_max, the acceleration state falls with -J",
        "cruise_at_a_zero": "(0) at v_max with a_max reached the acceleration state is 0",
        "wrong_root": "(3) T_L0 taken as the larger root (-a + sqrt(a^2 - 2Jv))/J",
    },
)
def optimal_nonstanding(variant: str | None) -> Outcome:
    parts: dict[str, Callable[[], Outcome]] = {}
    branches = _leave_branches(variant)
    for br in branches:
        parts.update(piece_checks(br.pieces, _leave_rule, br.hyps, f"(0) rules, {br.name}"))
        if br.limiter is not None:  # the pinned pieces start from the acceleration reached

            def joint(br: LeaveBranch = br) -> Outcome:
                env = Z3Env()
                assert br.limiter is not None
                return prove(br.hyps(env), env(br.limiter[0]) == env(br.limiter[1]), env)

            parts[f"(0) a continuous at the limiter, {br.name}"] = joint
    standing = branches[-1]

    def stands() -> Outcome:
        env = Z3Env()
        end = standing.pieces[0].hi
        return prove(
            standing.hyps(env),
            z3.And(env(standing.pieces[0].v.subs(t, end)) == 0, env(end) <= env(-T.a / T.J)),
            env,
        )

    parts["(3) stands at T_L0 <= -a/J"] = stands
    J, amax, vm, jj, acc, aL, v, vL, daL = z3.Reals("J amax vmax j a a_leave v v_leave da_leave")
    ramp = J / 2 if variant == "slow_ramp" else J
    parts["(1) a <= a_leave"] = lambda: prove(
        [J > 0, amax > 0, jj <= J, acc <= amax, aL <= amax, acc > aL, daL == z3.If(aL < amax, ramp, 0)],
        daL - jj >= 0,
    )

    def f_leave(vv: Any, aa: Any) -> Any:
        if variant == "early_limiter":
            return z3.If(z3.And(vv >= vm * 9 / 10, aa > 0), z3.RealVal(0), aa)
        return speed_rule(vv, aa, vm)

    parts["(2) v <= v_leave"] = lambda: prove(
        [vm > 0, v > vL, vL >= 0, v <= vm, acc <= aL], f_leave(vL, aL) - speed_rule(v, acc, vm) >= 0
    )
    return prove_all(parts)


@obligation(
    "leave.stop_first_bound",
    solver="z3",
    statement="a history that stands still first covers any distance at most "
    "delta = max(0, T_m - T_s) sooner than the leave profile: x(t) <= s_L(t + delta) for all "
    "t, T_m = max(0, -a/J) (the leave profile's acceleration reaches 0) and T_s the stop "
    "profile's stopping time. Machine-checked: (a) for tau >= T_m the leave profile's "
    "acceleration is >= 0 (when it stands on the way, from its reset at T_L0 <= T_m on), so by "
    "leave.optimal_nonstanding's (1), (2) (Lemma C, the profile from tau in the role of the "
    "envelope, the leave from rest in the role of the history) s_L(tau + u) - s_L(tau) >= "
    "s_R(u); (b) a leave profile that stands does so at T_L0 <= T_m (its first root); (c) after "
    "the history's first standstill T1 every later reset sets a = 0 <= a_R(u) = min(J u, a_max), "
    "so (Lemma C with jumps, (1), (2) again) x(t) <= x(T1) + s_R(t - T1); (d) with T1 >= T_s "
    "(stop.optimal), x(T1) <= s_L(T1) (leave.optimal_nonstanding on [0, T1]) and s_L, s_R "
    "nondecreasing, these instances imply x(t) <= s_L(t + delta) in both cases T1 >= T_m and "
    "T1 < T_m",
    assumptions="J > 0, a_max > 0, a_min <= a <= a_max, 0 <= v <= v_max; histories as in "
    "leave.optimal_nonstanding between their standstills, finitely many resets on bounded "
    "intervals (each sets a from < 0 to 0 at v = 0); Lemma C (proofs/README.md)",
    variants={
        "from_zero": "(a) domination claimed from tau >= 0 (not from T_m)",
        "no_profile_reset": "(a) the standing leave profile keeps a + J tau after its standstill",
        "wrong_root": "(b) T_L0 taken as the larger root (-a + sqrt(a^2 - 2Jv))/J",
        "reset_to_a_max": "(c) a reset sets a to a_max instead of 0",
        "no_delta": "(d) claims delta = 0: the leave profile is always soonest",
    },
)
def stop_first_bound(variant: str | None) -> Outcome:
    J, amax, a, v, u, sq, tau, tl0 = z3.Reals("J amax a v u sq tau T_L0")
    mn = lambda x, y: z3.If(x <= y, x, y)  # noqa: E731
    t_m = z3.If(-a / J > 0, -a / J, 0)
    start = 0 if variant == "from_zero" else t_m
    sgn = 1 if variant == "wrong_root" else -1
    root = (-a + sgn * sq) / J
    stand = [a < 0, v >= 0, 2 * J * v <= a * a, sq >= 0, sq * sq == a * a - 2 * J * v]
    new_a = amax if variant == "reset_to_a_max" else z3.RealVal(0)
    # (d): the instances, as values: X = x(t), L(.) = s_L(.), R(.) = s_R(.)
    T1, Ts, Tm, tt, X, L1, Lm, Lt, Ltd, R1, Rs = z3.Reals("T1 T_s T_m t X sL_T1 sL_Tm sL_t sL_td sR_1 sR_s")
    inst = [
        Ts >= 0,
        Tm >= 0,
        Ts <= T1,
        tt >= T1,  # stop.optimal: the first standstill is no sooner than T_s
        X <= L1 + R1,  # (c) and leave.optimal_nonstanding on [0, T1]
        z3.Implies(Tm >= T1, Lm >= L1),  # s_L nondecreasing (v_L >= 0)
        Lt <= Ltd,  # s_L nondecreasing, delta >= 0
        Rs >= R1,  # s_R nondecreasing, t - T1 <= t - T_s
        z3.Implies(Tm <= T1, Lt >= L1 + R1),  # (a) from tau = T1 >= T_m, u = t - T1
        z3.Implies(Tm > Ts, Lm + Rs <= Ltd),  # (a) from tau = T_m, u = t - T_s = t + delta - T_m
    ]
    return prove_all(
        {
            "(a) a_L(tau) >= 0 for tau >= T_m, not standing": lambda: prove(
                [J > 0, amax > 0, a <= amax, tau >= start], mn(a + J * tau, amax) >= 0
            ),
            "(a) a_L(tau) >= 0 from T_L0 on, after its reset": lambda: prove(
                [J > 0, amax > 0, *stand, tl0 == (-a - sq) / J, tau >= tl0],
                mn((a + J * tau) if variant == "no_profile_reset" else J * (tau - tl0), amax) >= 0,
            ),
            "(b) T_L0 first root, <= T_m": lambda: prove(
                [J > 0, *stand],
                z3.And(
                    root >= 0,
                    root <= -a / J,
                    v + a * root + J * root * root / 2 == 0,
                    z3.Implies(z3.And(u >= 0, u < root), v + a * u + J * u * u / 2 > 0),
                ),
            ),
            "(c) a reset stays below the restart": lambda: prove(
                [J > 0, amax > 0, u >= 0], new_a <= mn(J * u, amax)
            ),
            "(d) combination": lambda: prove(inst, Ltd >= X if variant != "no_delta" else Lt >= X),
        }
    )


def _clear_sample(rng: random.Random) -> dict[sp.Symbol, sp.Rational]:
    return {
        T.v: sp.Rational(rng.randint(0, 40), 3),
        T.AMAX: sp.Rational(rng.randint(1, 20), 4),
        t: sp.Rational(rng.randint(1, 30), 7),
    }


def clearing_lower_terms(variant: str | None = None) -> tuple[sp.Expr, sp.Expr]:
    """The two lower bounds ``_clearing_time_lower`` takes the larger of (d/v_max and the
    time from v at a_max throughout)."""
    if variant == "no_half":
        return T.T_CLEAR_CRUISE, 2 * T.T_CLEAR_ACC
    if variant == "cruise_double":
        return 2 * T.T_CLEAR_CRUISE, T.T_CLEAR_ACC
    return T.T_CLEAR_CRUISE, T.T_CLEAR_ACC


@obligation(
    "leave.clearing_time_lower",
    solver="z3+sympy",
    statement="the early reject of the leave check is sound: no admissible history from speed v "
    "covers d > 0 before max(d/v_max, 2d/(v + sqrt(v^2 + 2 a_max d))). Machine-checked: (1) the "
    "speed envelope v + a_max t: where v(t) > v + a_max t, (v + a_max t - v(t))' = a_max - "
    "f(v, a) >= 0 (f <= a <= a_max, 0 <= a_max pinned); the cruise envelope v_max is "
    "admissibility itself; (2) sympy integrates both envelopes: s(T) <= v T + a_max T^2/2 and "
    "s(T) <= v_max T (Lemma C); (3) with T universally quantified, T below either bound implies "
    "that envelope is < d. So a zone whose worst-case arrival is not more than sg_t after t1 + "
    "that bound fails the full clearing-time check too",
    assumptions="0 <= v <= v_max, a_max > 0, d > 0; histories with a <= a_max, v' = f(v, a) a.e., "
    "v continuous (resets change a, not v); Lemma C (proofs/README.md)",
    variants={
        "slow_envelope": "(1) the speed envelope with slope a_max/2",
        "integral_k1": "(2) the envelope's integral v T + a_max T^2 (the 1/2 dropped)",
        "no_half": "(3) the accelerating bound doubled (4d/(v + sqrt(...)))",
        "cruise_double": "(3) the cruise bound doubled (2d/v_max)",
    },
)
def clearing_time_lower(variant: str | None) -> Outcome:
    x = sp.Symbol("x", real=True)
    slope = T.AMAX / 2 if variant == "slow_envelope" else T.AMAX
    envelope = T.v + slope * t  # the speed envelope [m/s]
    integral = T.v * t + (T.AMAX if variant == "integral_k1" else T.AMAX / 2) * t**2  # claimed
    cruise, acc = clearing_lower_terms(variant)

    def speed() -> Outcome:
        env = Z3Env()
        v, a, vm, am, dv = env(T.v), z3.Real("a"), env(T.VMAX), env(T.AMAX), z3.Real("dv")
        dom = [vm > 0, am > 0, a <= am, v >= 0, v <= vm, dv == speed_rule(v, a, vm)]
        return prove(dom, env(sp.diff(envelope, t)) - dv >= 0, env)

    def final(bound: sp.Expr, covered: sp.Expr) -> Callable[[], Outcome]:
        def run() -> Outcome:
            env = Z3Env()
            d, v, amax, vmax, tt = env(T.d), env(T.v), env(T.AMAX), env(T.VMAX), env(t)
            dom = [d > 0, v >= 0, v <= vmax, amax > 0, tt >= 0, tt < env(bound)]
            return prove(dom, env(covered) < d, env)

        return run

    return prove_all(
        {
            "(1) speed envelope v + a_max t": speed,
            "(2) integral of the envelope": lambda: sym_identity(
                sp.integrate(envelope.subs(t, x), (x, 0, t)), integral, _clear_sample
            ),
            "(3) before the accelerating bound": final(acc, integral),
            "(3) before the cruise bound": final(cruise, T.VMAX * t),
        }
    )


@obligation(
    "leave.example_6_4",
    solver="sympy",
    statement="DESIGN.md's example, in exact arithmetic with the default parameters: from "
    "v = 6.4 m/s, a = -8 m/s^2 the leave profile touches v = 0 at 1.6 s (a double root) "
    "after 256/75 m; braking on to a stop (0.8 s, 2.56 m) and then leaving covers 40 m "
    "0.730 s sooner, within [0.7, 0.8] and within the bound T_m - T_s = 0.8 s of "
    "leave.stop_first_bound",
    assumptions="j_emg = 5, a_max = 2, v_max = 14, a_min = -8 (the defaults; these are numbers)",
    variants={
        "leave_soonest": "claims the leave profile is soonest here (advantage <= 0)",
        "single_root": "claims the leave profile crosses v = 0 (no double root)",
        "late_standstill": "the leave profile's standstill claimed at 1.7 s",
        "s_l0_doubled": "the distance to it claimed 512/75 m",
        "t_s_half_second": "the stop claimed at 0.5 s",
        "bound_0_7": "the bound claimed 0.7 s (the advantage exceeds it)",
    },
)
def example_6_4(variant: str | None) -> Outcome:
    n = example_numbers()
    adv = n["advantage"]
    w = variant or ""
    lo, hi = (
        (sp.Integer(-100), sp.Integer(0))
        if w == "leave_soonest"
        else (sp.Rational(7, 10), sp.Rational(8, 10))
    )
    claimed = {
        "t_l0": sp.Rational(17, 10) if w == "late_standstill" else sp.Rational(8, 5),
        "s_l0": sp.Rational(256, 75) * (2 if w == "s_l0_doubled" else 1),
        "t_s": sp.Rational(1, 2) if w == "t_s_half_second" else sp.Rational(4, 5),
        "bound": sp.Rational(7, 10) if w == "bound_0_7" else n["bound"],
    }
    point = {"v": 6.4, "a": -8.0, "distance": 40.0, "advantage": float(adv)}

    def fact(ok: bool, what: str) -> Callable[[], Outcome]:
        return lambda: exact_fact(bool(ok), f"{what}; advantage = {sp.N(adv, 6)} s", point)

    disc_zero = n["disc"] != 0 if w == "single_root" else n["disc"] == 0
    return prove_all(
        {
            "a double root": fact(disc_zero, "discriminant a^2 - 2Jv"),
            "t_l0 = 1.6 s": fact(sp.simplify(n["t_l0"] - claimed["t_l0"]) == 0, "leave standstill"),
            "s_l0 = 256/75 m": fact(sp.simplify(n["s_l0"] - claimed["s_l0"]) == 0, "distance to it"),
            "t_s = 0.8 s": fact(n["t_s"] == claimed["t_s"], "stop time"),
            "advantage in [0.7, 0.8] s": fact(
                bool(sp.simplify(adv - lo) >= 0) and bool(sp.simplify(hi - adv) >= 0), "advantage"
            ),
            "within T_m - T_s": fact(bool(sp.simplify(claimed["bound"] - adv) >= 0), "the bound"),
        }
    )
