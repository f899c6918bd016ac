"""One-step soundness, recursive feasibility and their lemmas; the fallback rule."""

from __future__ import annotations

import random
from collections.abc import Callable, Sequence
from fractions import Fraction
from typing import Any

import sympy as sp
import z3

from shield.verifier import DRIFT_FLOOR, DRIFT_STEP

from . import terms as T
from .core import Outcome, Z3Env, obligation, prove, prove_all, sym_identity

tau = sp.Symbol("tau", real=True)
r_, a1_ = sp.symbols("r a1", positive=True)


def _smp(rng: random.Random) -> dict[sp.Symbol, sp.Rational]:
    return {
        T.v: sp.Rational(rng.randint(1, 90), 7),
        T.a: -sp.Rational(rng.randint(0, 30), 7),
        T.J: sp.Rational(rng.randint(1, 30), 4),
        T.A: -sp.Rational(rng.randint(31, 60), 7),
        tau: sp.Rational(rng.randint(1, 9), 17),
        T.VMAX: 15,
        r_: 4,
        a1_: 1,
    }


def _after(v0: sp.Expr, a0: sp.Expr, jj: sp.Expr) -> tuple[sp.Expr, sp.Expr, sp.Expr]:
    return T.phase_s(v0, a0, jj, tau), T.phase_v(v0, a0, jj, tau), T.phase_a(a0, jj, tau)


def rise_for_flow(variant: str | None) -> sp.Expr:
    if variant == "k6":
        return T.v * T.a / T.J + T.a**3 / (6 * T.J**2)
    return T.RISE


@obligation(
    "step.stop_flow_invariant",
    solver="sympy",
    statement="each closed form of the stopping distance decreases by exactly the distance "
    "covered along the stop profile: D(state after tau) + s(tau) = D(state) in the ramp "
    "(ramp-and-hold and ramp-stop forms; a^2 + 2Jv is invariant, so r is), in the hold at "
    "a_min, in the uncapped rise (the peak v + a^2/(2J) is invariant) and in the capped rise "
    "(a^2 - 2J (v_max - v) is invariant, so a1 is) and its pinned phase; so the stop margin "
    "enter - s - D is the same after a step of -j_emg",
    assumptions="tau within the phase (identities of the closed forms along the phase)",
    variants={
        "k6": "the rise distance with a^3/(6J^2)",
        "ramp_k3": "the ramp term delta w/(3J) instead of /(6J)",
        "hold_half": "the hold term v1^2/(-A)",
        "r_k1": "the ramp-stop root's square a^2 + J v",
        "stop_k3": "the ramp-stop form over 3 J^2",
        "peak_k1": "the peak v + a^2/J",
        "a1_k1": "a1^2 = a^2 - J (v_max - v)",
        "capped_k3": "the capped rise's term over 3J",
        "pinned_k2": "the pinned part 2 v_max a1/J",
    },
)
def stop_flow_invariant(variant: str | None) -> Outcome:
    J, A = T.J, T.A
    w = variant or ""
    # the closed forms, each possibly with a wrong constant (the variants)
    k_ramp = 3 if w == "ramp_k3" else 6
    k_hold = -1 if w == "hold_half" else -2
    k_stop = 3 if w == "stop_k3" else 6
    k_peak = 1 if w == "peak_k1" else 2
    k_a1 = 1 if w == "a1_k1" else 2
    k_cap = 3 if w == "capped_k3" else 6
    k_pin = 2 if w == "pinned_k2" else 1
    k_r = 1 if w == "r_k1" else 2

    def ramp_hold_form(vv: sp.Expr, aa: sp.Expr) -> sp.Expr:
        d = aa - A
        v1 = vv - d * (-(aa + A)) / (2 * J)
        return d / J * (v1 + d * (-aa - 2 * A) / (k_ramp * J)) + v1**2 / (k_hold * A)

    s, vv, aa = _after(T.v, T.a, -J)
    ramp_hold_next = ramp_hold_form(vv, aa)
    sh, vh, _ = _after(T.v, A, sp.Integer(0))
    hold_next = ramp_hold_form(vh, A)
    hold_now = ramp_hold_form(T.v, A)
    # ramp stop: with v = (r^2 - a^2)/(2J), the state after tau has the same r
    sub_r = {T.v: (r_**2 - T.a**2) / (2 * J)}
    stop_with_r = (T.a + r_) ** 2 * (2 * r_ - T.a) / (k_stop * J**2)
    stop_next = stop_with_r.subs(T.a, aa)
    rise = rise_for_flow(variant)
    rise_next = rise.subs({T.v: vv, T.a: aa}, simultaneous=True)
    peak = T.v + T.a**2 / (k_peak * J)
    peak_next = peak.subs({T.v: vv, T.a: aa}, simultaneous=True)
    capped_with_a1 = (
        T.v * (T.a - a1_) + (T.a - a1_) ** 2 * (2 * T.a + a1_) / (k_cap * J)
    ) / J + T.VMAX * a1_ / J
    sub_c = {T.v: T.VMAX - (T.a**2 - a1_**2) / (2 * J)}
    capped_next = capped_with_a1.subs({T.v: vv, T.a: aa}, simultaneous=True)
    pinned = k_pin * T.VMAX * a1_ / J  # capped rise from (v_max, a1): only the pinned part
    pinned_next = k_pin * T.VMAX * (a1_ - J * tau) / J
    return prove_all(
        {
            "ramp, ramp-and-hold form": lambda: sym_identity(
                ramp_hold_next + s, ramp_hold_form(T.v, T.a), _smp
            ),
            "hold at a_min": lambda: sym_identity(hold_next + sh, hold_now, _smp),
            "ramp: a^2 + 2Jv invariant": lambda: sym_identity(
                (aa**2 + k_r * J * vv).subs(sub_r), (T.a**2 + k_r * J * T.v).subs(sub_r), _smp
            ),
            "ramp, ramp-stop form": lambda: sym_identity((stop_next + s).subs(sub_r), stop_with_r, _smp),
            "rise: the peak invariant": lambda: sym_identity(peak_next, peak, _smp),
            "rise": lambda: sym_identity(rise_next + s, rise, _smp),
            "capped rise: a1 invariant": lambda: sym_identity(
                (aa**2 - k_a1 * J * (T.VMAX - vv)).subs(sub_c),
                (T.a**2 - k_a1 * J * (T.VMAX - T.v)).subs(sub_c),
                _smp,
            ),
            "capped rise": lambda: sym_identity(
                (capped_next + s).subs(sub_c), capped_with_a1.subs(sub_c), _smp
            ),
            "pinned": lambda: sym_identity(pinned_next + T.VMAX * tau, pinned, _smp),
        }
    )


@obligation(
    "step.arrival_shift",
    solver="z3",
    statement="arrival-shift identity: the worst case of H advanced by dt arrives exactly dt "
    "sooner: a track below its cap (accelerating the whole step; sqrt(u^2 + 2Ad) is "
    "invariant; both forms, and d - d_cap is invariant so the branch is the same), a track "
    "reaching its cap during the step, a track at its cap, the ghost; a track in the zone "
    "arrives at 0 before and after (its predicted distance d - covered <= 0: max(0, T - dt) = 0, "
    "with the piecewise arrival itself); with others.arrival_monotone any "
    "consistent new box arrives no sooner than T - dt",
    assumptions="dt > 0, A > 0, 0 <= u <= vc, vc > 0, the worst case not yet at the zone "
    "after the step (d' > 0), vl > 0",
    variants={
        "no_shift": "claims the arrival time is unchanged by the step",
        "stale_cap": "the distance to the cap not updated with the new speed",
        "no_clip": "a track in the zone predicted at T - dt (< 0), not max(0, T - dt) = 0",
    },
)
def arrival_shift(variant: str | None) -> Outcome:
    env = Z3Env()
    d, u, vc, Ao, h = env(T.d), env(T.u), env(T.vc), env(T.Ao), env(T.dt)
    shift = 0 if variant == "no_shift" else h
    sq = env(T.SQ)
    d2, u2, sq2 = z3.Reals("d2 u2 sq2")
    t_acc = lambda dd, uu, ss: 2 * dd / (uu + ss)  # noqa: E731
    t_cap = lambda dd, uu: dd / vc + (vc - uu) * (vc - uu) / (2 * Ao * vc)  # noqa: E731
    dom = [d > 0, u >= 0, vc > 0, u <= vc, Ao > 0, h > 0]
    below = dom + [
        u2 == u + Ao * h,
        u2 <= vc,
        d2 == d - (u * h + Ao * h * h / 2),
        d2 > 0,
        sq2 >= 0,
        sq2 * sq2 == u2 * u2 + 2 * Ao * d2,
    ]
    tc = (vc - u) / Ao
    dcap = (vc - u) * (vc + u) / (2 * Ao)
    reach = dom + [tc < h, d2 == d - dcap - vc * (h - tc), d2 > 0]
    vis, vl = z3.Reals("vis vl")
    cap_u = u if variant == "stale_cap" else u2

    def in_zone() -> Outcome:
        env2 = Z3Env()
        d_now = env2(T.d)
        covered, hh = z3.Reals("covered dt")
        code = _arrival_z3(env2)  # T(d) for the track now
        env2.side.append(env2.var(sp.Symbol("d_next", real=True)) == d_now - covered)
        nxt = _arrival_z3_at(env2, sp.Symbol("d_next", real=True))
        shifted = code - hh if variant == "no_clip" else z3.If(code - hh > 0, code - hh, 0)
        return prove(_arr_dom_z3(env2) + [d_now <= 0, covered >= 0, hh > 0], nxt == shifted, env2)

    return prove_all(
        {
            "below the cap, accelerating form": lambda: prove(
                below, t_acc(d2, u2, sq2) == t_acc(d, u, sq) - shift, env
            ),
            "below the cap, cruising form": lambda: prove(below, t_cap(d2, u2) == t_cap(d, u) - shift, env),
            "below the cap, d - d_cap invariant": lambda: prove(
                below, (d2 - (vc - cap_u) * (vc + cap_u) / (2 * Ao)) == d - dcap, env
            ),
            "reaching the cap in the step": lambda: prove(reach, d2 / vc == t_cap(d, u) - shift, env),
            "at the cap": lambda: prove(
                dom + [u == vc, d2 == d - vc * h, d2 > 0], d2 / vc == d / vc - shift, env
            ),
            "the ghost": lambda: prove(
                [vis > 0, vl > 0, h > 0, vis - vl * h > 0], (vis - vl * h) / vl == vis / vl - shift
            ),
            "a track in the zone": in_zone,
        }
    )


def _arrival_z3_at(env: Z3Env, dsym: sp.Symbol) -> Any:
    """earliest_arrival's exact value at the distance ``dsym`` (see _arrival_z3)."""
    d = env(dsym)
    dpos = sp.Symbol(f"{dsym}_pos", real=True)
    env.side.append(env.var(dpos) == z3.If(d > 0, d, 0))
    acc = env(T.T_ACC.subs(T.d, dpos))
    return z3.If(d <= 0, z3.RealVal(0), z3.If(d <= env(T.D_CAP), acc, env(T.T_CAP.subs(T.d, dsym))))


@obligation(
    "step.switch_invariance",
    solver="z3",
    statement="the leave-then-brake switch n = ceil(T_clear_last / dt) is invariant under one "
    "step of +j_emg: after the step T' = T - dt and n' = n - 1 (or n' = 0 once the last zone "
    "is cleared within the step), so the braking starts at the same time n dt; and it is a "
    "step boundary no earlier than T and less than one step later; the code's ceiling of an "
    "outward-rounded T/dt is such an n (n dt >= T: the brake never starts before the last zone "
    "is cleared; in floats n may exceed ceil(T/dt) by one near an integer, E6)",
    assumptions="dt > 0, T > 0 measured from the current state, n a positive integer",
    variants={
        "instant": "braking starts at the instant T the last zone is cleared (not a "
        "step boundary, not executable with one constant jerk per step)",
        "floor": "the step count rounded down (floor of the upper bound)",
    },
)
def switch_invariance(variant: str | None) -> Outcome:
    h, Tl = z3.Reals("dt T")
    n = z3.Int("n")
    nr = z3.ToReal(n)
    ceil_def = [h > 0, Tl > 0, n >= 1, (nr - 1) * h < Tl, Tl <= nr * h]
    sw = Tl if variant == "instant" else nr * h

    def p(hyps, goal):
        return prove(hyps, goal, logic=None)

    # the code: n = ceil(up(up(T_last - t_start)/dt)): the ceiling of an upper bound of T/dt
    q, m = z3.Real("q"), z3.Int("m")
    mr = z3.ToReal(m)
    rounding = [mr <= q, mr > q - 1] if variant == "floor" else [mr >= q, mr < q + 1]
    return prove_all(
        {
            "after a step before the last clearing": lambda: p(
                ceil_def + [Tl > h],
                z3.And((nr - 2) * h < Tl - h, Tl - h <= (nr - 1) * h, h + (nr - 1) * h == sw),
            ),
            "the last clearing within the step": lambda: p(ceil_def + [Tl <= h], z3.And(n == 1, h == sw)),
            "a step boundary in [T, T + dt)": lambda: p(
                ceil_def, z3.And(sw >= Tl, sw < Tl + h, sw == nr * h)
            ),
            "the ceiling of an upper bound": lambda: p([h > 0, Tl > 0, q >= Tl / h, *rounding], mr * h >= Tl),
        }
    )


def _reals(names: str) -> dict[str, Any]:
    return {k: z3.Real(k) for k in names.split()}


@obligation(
    "step.one_step_soundness",
    solver="z3",
    statement="PSA(s, j) as coded implies, for an arbitrary zone not yet cleared, an arbitrary "
    "instant t of [0, dt] and any vehicle H allows (its arrival T_v >= the zone's T_arr: "
    "others.*): (Z1) a zone the ego leaves during the step with a certified t_c <= dt "
    "(t_out = min(t_c, dt) = t_c) has every vehicle arrive more than sg_t after the ego's rear "
    "left it; (Z1') with t_c > dt (t_out clipped to dt) the same for the zone's exit less "
    "eps_s, the float error of the step's end position s1; (Z2) a zone still ahead with the "
    "stop held at dt is never entered and never approached closer than sg_d (less eps_s), "
    "now or along the stop from dt; (Z3) a zone not left with the leave held at dt has no "
    "vehicle in it during the step, every one arriving after the certified clearing time + "
    "sg_t; (F1) on every checked interval [p, q] of the step the true gap to the front vehicle "
    "exceeds sg_d at every instant (front.interpolation with front.curvature's M = -a_min, node "
    "values below the exact gap: front.plumbing, the true front behind the worst case: "
    "others.front_worst); (F2) on a standing segment preceded by a checked one as well. PSS "
    "at dt is part of PSA's definition",
    assumptions="dt > 0, sg_t, sg_d >= 0; ego positions nondecreasing and continuous; eps_s >= 0 "
    "bounds |s1 - x(dt)| (engineering bound E1, README: 0 when the world is run itself); the "
    "code's outward-rounded values are below (above) the exact ones they bound; a standing "
    "segment is never the first of a maneuver that moves later (else finding 5, README: the "
    "gap at t = 0 is not checked)",
    variants={
        "no_sg_t": "(Z1), (Z1') the in-step check T_arr - t_out > 0 (sg_t dropped)",
        "t_out_zero": "(Z1) t_out taken as 0 (the start of the step, not the certified time)",
        "exact_exit_in_clip": "(Z1') claims the exact exit in the clipped case (eps_s ignored)",
        "no_sg_d": "(Z2) the stop margin checked against 0 (sg_d dropped)",
        "nearest_by_exit": "(Z2) the stop margin taken against the zone with the nearest exit",
        "clear_from_dt": "(Z3) the clearing time measured from dt, not from now",
        "no_sg_d_front": "(F1) the branch and bound decides gap > 0 (sg_d dropped)",
        "curvature_a_max": "(F1) the interpolation bound with M = a_max instead of -a_min",
        "standing_first": "(F2) a standing first segment, its start never a checked node (finding 5)",
    },
)
def one_step_soundness(variant: str | None) -> Outcome:
    x = _reals(
        "dt sg_t sg_d eps_s exit enter s1 t_c t_out T_arr T_v t_exit x_tc x_dt t x_t "
        "enter_n exit_n d1 D1 margin t_clear p q M a_min a_max n_p n_q g_p g_q g_t G_t bound "
        "Fw_p Fw_t x_p"
    )
    base = [x["dt"] > 0, x["sg_t"] >= 0, x["sg_d"] >= 0, x["eps_s"] >= 0, x["T_v"] >= x["T_arr"]]
    thr_t = 0 if variant == "no_sg_t" else x["sg_t"]

    def z1() -> Outcome:
        t_out = 0 if variant == "t_out_zero" else z3.If(x["t_c"] <= x["dt"], x["t_c"], x["dt"])
        hyps = base + [
            x["exit"] <= x["s1"],  # the code: the zone is left during the step
            x["t_c"] >= 0,
            x["t_c"] <= x["dt"],
            x["x_tc"] >= x["exit"],  # step.in_step_zone: the certified t_c has the rear out
            z3.Implies(x["x_tc"] >= x["exit"], x["t_exit"] <= x["t_c"]),  # t_exit: the first such time
            x["T_arr"] - t_out > thr_t,  # the code's in-step check (dn(): below the exact value)
        ]
        return prove(hyps, x["T_v"] - x["t_exit"] > x["sg_t"])

    def z1_clip() -> Outcome:
        out_exit = x["exit"] if variant == "exact_exit_in_clip" else x["exit"] - x["eps_s"]
        hyps = base + [
            x["exit"] <= x["s1"],
            x["t_c"] > x["dt"],  # no certified time within the step: t_out = dt
            x["x_dt"] - x["s1"] <= x["eps_s"],
            x["s1"] - x["x_dt"] <= x["eps_s"],  # E1
            z3.Implies(x["x_dt"] >= out_exit, x["t_exit"] <= x["dt"]),
            x["T_arr"] - x["dt"] > thr_t,
        ]
        return prove(hyps, z3.And(x["x_dt"] >= out_exit, x["T_v"] - x["t_exit"] > x["sg_t"]))

    def z2() -> Outcome:
        thr_d = 0 if variant == "no_sg_d" else x["sg_d"]
        nearest = x["exit"] >= x["exit_n"] if variant == "nearest_by_exit" else x["enter"] >= x["enter_n"]
        hyps = base + [
            x["exit"] > x["s1"],
            x["enter"] > x["s1"],  # not inside at dt (else the code's stop check fails)
            x["exit"] > x["enter"],
            x["exit_n"] > x["enter_n"],
            x["enter_n"] > x["s1"],
            nearest,  # the code's margin is against the nearest zone by entry
            x["margin"] == x["enter_n"] - x["s1"] - x["d1"],  # the code (dn(): below the exact)
            x["margin"] > thr_d,
            x["d1"] >= x["D1"],
            x["D1"] >= 0,  # stop.*: stopping_distance bounds the exact distance
            x["t"] >= 0,
            x["t"] <= x["dt"],
            x["x_t"] <= x["x_dt"],  # positions nondecreasing
            x["x_dt"] - x["s1"] <= x["eps_s"],
            x["s1"] - x["x_dt"] <= x["eps_s"],
        ]
        goal = z3.And(
            x["x_t"] < x["enter"] + x["eps_s"],
            x["enter"] - x["x_t"] > x["sg_d"] - x["eps_s"],
            x["enter"] - (x["x_dt"] + x["D1"]) > x["sg_d"] - x["eps_s"],
        )
        return prove(hyps, goal)

    def z3_leave() -> Outcome:
        clear = x["t_clear"] - x["dt"] if variant == "clear_from_dt" else x["t_clear"]
        hyps = base + [
            x["exit"] > x["s1"],
            x["t_clear"] >= x["dt"],  # the leave from dt: a certified time measured from now
            x["T_arr"] - clear > x["sg_t"],  # the code's leave check at dt
            x["t"] >= 0,
            x["t"] <= x["dt"],
        ]
        return prove(hyps, z3.And(x["T_v"] > x["t"], x["T_v"] > x["t_clear"] + x["sg_t"]))

    def f1() -> Outcome:
        m_code = x["a_max"] if variant == "curvature_a_max" else x["M"]
        thr_d = 0 if variant == "no_sg_d_front" else x["sg_d"]
        w = x["q"] - x["p"]
        mn = z3.If(x["g_p"] <= x["g_q"], x["g_p"], x["g_q"])
        mn_n = z3.If(x["n_p"] <= x["n_q"], x["n_p"], x["n_q"])
        hyps = base + [
            x["a_min"] < 0,
            x["a_max"] > 0,
            x["M"] == -x["a_min"],  # front.curvature
            x["p"] >= 0,
            x["p"] <= x["t"],
            x["t"] <= x["q"],
            x["g_t"] >= mn - x["M"] * w * w / 8,  # front.interpolation on [p, q]
            x["n_p"] <= x["g_p"],
            x["n_q"] <= x["g_q"],  # front.plumbing: node values below the exact gap
            x["bound"] <= mn_n - m_code * w * w / 8,  # the code's bound, rounded down
            x["bound"] > thr_d,  # decided
            x["G_t"] >= x["g_t"],  # others.front_worst: the true front is behind no worst case
        ]
        return prove(hyps, x["G_t"] > x["sg_d"])

    def f2() -> Outcome:
        hyps = base + [
            x["p"] <= x["t"],
            x["x_t"] == x["x_p"],  # standing on [p, q]
            x["Fw_t"] >= x["Fw_p"],  # the worst front never goes back (front.after_standstill)
            x["G_t"] >= x["Fw_t"] - x["x_t"],  # others.front_worst
        ]
        if variant != "standing_first":
            hyps.append(x["Fw_p"] - x["x_p"] > x["sg_d"])  # (F1) at p, the end of the checked interval
        return prove(hyps, x["G_t"] > x["sg_d"])

    return prove_all(
        {
            "(Z1) left in the step, certified": z1,
            "(Z1') left in the step, clipped": z1_clip,
            "(Z2) ahead, stop held": z2,
            "(Z3) not left, leave held": z3_leave,
            "(F1) front, checked interval": f1,
            "(F2) front, standing segment": f2,
        }
    )


@obligation(
    "step.in_step_zone",
    solver="z3",
    statement="a zone the ego leaves during the step is clear of every worst-case vehicle "
    "until the ego is out, with the margin: the certified t_out (evaluated position - "
    "POSITION_SLACK >= exit, evaluation error <= POSITION_SLACK) has the true rear out at "
    "t_out and at every later time, and every vehicle arrives after t_out + sg_t; on an endless "
    "segment of constant speed (pinned or cruising) the cruise form t0 + (goal - s0)/v0 is the "
    "first crossing",
    assumptions="|float position - true position| <= POSITION_SLACK; positions nondecreasing; "
    "T_v >= T_arr (others.*)",
    variants={
        "uncertified": "t_out a float root with position >= exit - slack (no margin)",
        "cruise_from_zero": "the cruise form (goal - s0)/v0 without the segment's start t0",
    },
)
def in_step_zone(variant: str | None) -> Outcome:
    slack, pf, pt, ext, tout, t, xt, tarr, tv, sgt = z3.Reals(
        "slack p_float p_true exit t_out t x_t T_arr T_v sg_t"
    )
    cert = pf + slack >= ext if variant == "uncertified" else pf - slack >= ext
    hyps = [
        slack > 0,
        pt - pf <= slack,
        pf - pt <= slack,
        cert,
        t >= tout,
        xt >= pt,
        tarr - tout > sgt,
        sgt >= 0,
        tv >= tarr,
    ]
    # _time_to_reach on an endless segment of constant speed v0 > 0 (pinned, or cruising: see
    # ego.never_settles): the crossing of goal is t0 + (goal - s0)/v0, and none is earlier
    t0, s0, v0, goal, tc, y = z3.Reals("t0 s0 v0 goal t_cruise y")
    t_cruise = (goal - s0) / v0 if variant == "cruise_from_zero" else t0 + (goal - s0) / v0
    cruise = [v0 > 0, goal > s0, tc == t_cruise]
    return prove_all(
        {
            "certified t_out": lambda: prove(hyps, z3.And(xt >= ext, tv > tout + sgt)),
            "cruise form": lambda: prove(
                cruise + [y >= t0, y < tc], z3.And(s0 + v0 * (tc - t0) == goal, s0 + v0 * (y - t0) < goal)
            ),
        }
    )


@obligation(
    "step.zone_classes",
    solver="z3",
    statement="which zones the verifier drops, skips or counts as inside: (a) a zone with "
    "exit <= 0 (dropped by _prepare) has the ego rear out now and at every later time "
    "(positions nondecreasing); (b) at the predicted position s1 every zone not dropped is "
    "exactly one of left (exit <= s1: the in-step check covers it), inside (enter <= s1 < "
    "exit: the stop is infeasible) or ahead (s1 < enter); (c) a stop margin above sg_d against "
    "the zone ahead with the nearest entry is one against every zone ahead",
    assumptions="enter < exit for every zone; x(t) >= x(0) = 0 for t >= 0",
    variants={
        "drop_below_1": "(a) zones with exit <= 1 m dropped",
        "inside_strict": "(b) inside taken as enter < s1 < exit (the ego front at the entry "
        "counted as neither inside nor ahead)",
        "nearest_by_exit": "(c) the nearest zone taken by exit",
    },
)
def zone_classes(variant: str | None) -> Outcome:
    ext, ent, xt, s1, en, xn, D, sgd = z3.Reals("exit enter x_t s1 enter_n exit_n D sg_d")
    behind = ext <= 1 if variant == "drop_below_1" else ext <= 0
    inside = z3.And(ent < s1, s1 < ext) if variant == "inside_strict" else z3.And(ent <= s1, s1 < ext)
    left, ahead = ext <= s1, s1 < ent
    one = z3.Or(
        z3.And(left, z3.Not(inside), z3.Not(ahead)),
        z3.And(inside, z3.Not(left), z3.Not(ahead)),
        z3.And(ahead, z3.Not(left), z3.Not(inside)),
    )
    nearest = xn <= ext if variant == "nearest_by_exit" else en <= ent
    return prove_all(
        {
            "(a) behind stays behind": lambda: prove([behind, xt >= 0], xt >= ext),
            "(b) left, inside or ahead": lambda: prove([ent < ext], one),
            "(c) the nearest zone decides": lambda: prove(
                [sgd >= 0, D >= 0, ahead, s1 < en, en < xn, nearest, en - s1 - D > sgd], ent - s1 - D > sgd
            ),
        }
    )


def _stop_phase_invariance(variant: str | None) -> dict[str, Callable[[], Outcome]]:
    """recursive_feasibility, stop branch: along each phase of the stop profile the code's
    stopping distance from the state after tau, plus the distance covered, is at most the one
    from the state before (so the stop margin enter - s - D does not fall), and the code's
    branch is the same at both states. The closed forms are proofs/terms.py's, instantiated."""
    J, A, VM = T.J, T.A, T.VMAX
    k = 2 if variant == "double_shift" else 1

    def part(hyps_fn, state0, D_of, phase_len, decide, branch=None):
        """``decide(v, a)``: the quantity the code's branch choice depends on (invariant)."""

        def run() -> Outcome:
            env = Z3Env()
            v0, a0 = state0
            tt = env(tau)
            sv, vv, aa = _after(v0, a0, -J)
            if branch is not None:
                sv, vv, aa = branch(v0, a0)
            before, after = env(D_of(v0, a0)), env(D_of(vv, aa))
            hyps = hyps_fn(env) + [tt >= 0, tt <= env(phase_len)]
            same_branch = env(decide(vv, aa)) == env(decide(v0, a0))
            return prove(hyps, z3.And(after + k * env(sv) <= before, same_branch), env)

        return run

    def v1_of(vv: sp.Expr, aa: sp.Expr) -> sp.Expr:
        return T.V1.subs({T.v: vv, T.a: aa}, simultaneous=True)

    def r2_of(vv: sp.Expr, aa: sp.Expr) -> sp.Expr:
        return aa**2 + 2 * J * vv

    def peak_of(vv: sp.Expr, aa: sp.Expr) -> sp.Expr:
        return T.PEAK.subs({T.v: vv, T.a: aa}, simultaneous=True)

    def a1sq_of(vv: sp.Expr, aa: sp.Expr) -> sp.Expr:
        return aa**2 - 2 * J * (VM - vv)

    def ramp_dom(env: Z3Env) -> list[Any]:
        return [env(J) > 0, env(A) < 0, env(T.a) >= env(A), env(T.a) <= 0, env(T.v) >= 0, env(T.V1) > 0]

    def hold_form(vv: sp.Expr, aa: sp.Expr) -> sp.Expr:
        return T.RAMP_HOLD.subs({T.v: vv, T.a: aa}, simultaneous=True)

    def hold_piece(v0: sp.Expr, a0: sp.Expr) -> tuple[sp.Expr, sp.Expr, sp.Expr]:
        return T.phase_s(v0, A, 0, tau), T.phase_v(v0, A, 0, tau), A

    sub_r = {T.v: (r_**2 - T.a**2) / (2 * J)}

    def stop_form(vv: sp.Expr, aa: sp.Expr) -> sp.Expr:
        # (a + r)^2 (2r - a)/(6J^2) with r = sqrt(a^2 + 2Jv), written with r's invariant square
        rr = sp.sqrt(sp.expand(aa**2 + 2 * J * vv))
        return (aa + rr) ** 2 * (2 * rr - aa) / (6 * J**2)

    def stop_dom(env: Z3Env) -> list[Any]:
        aa, r = env(T.a), env(r_)
        return [env(J) > 0, env(A) < 0, aa >= env(A), aa <= 0, r > 0, r * r >= aa * aa]

    def rise_dom(env: Z3Env) -> list[Any]:
        return [env(J) > 0, env(T.a) > 0, env(T.v) >= 0]

    def rise_form(vv: sp.Expr, aa: sp.Expr) -> sp.Expr:
        return T.RISE.subs({T.v: vv, T.a: aa}, simultaneous=True)

    sub_c = {T.v: VM - (T.a**2 - a1_**2) / (2 * J)}

    def capped_form(vv: sp.Expr, aa: sp.Expr) -> sp.Expr:
        a1 = sp.sqrt(sp.expand(aa**2 - 2 * J * (VM - vv)))
        return (vv * (aa - a1) + (aa - a1) ** 2 * (2 * aa + a1) / (6 * J)) / J + VM * a1 / J

    def capped_dom(env: Z3Env) -> list[Any]:
        aa, a1 = env(T.a), env(a1_)
        return [env(J) > 0, aa > 0, a1 > 0, a1 <= aa, env(sub_c[T.v]) >= 0]

    def pinned_piece(v0: sp.Expr, a0: sp.Expr) -> tuple[sp.Expr, sp.Expr, sp.Expr]:
        return VM * tau, VM, a0 - J * tau

    def pinned_dom(env: Z3Env) -> list[Any]:
        return [env(J) > 0, env(VM) > 0, env(T.a) > 0]

    def pinned_form(vv: sp.Expr, aa: sp.Expr) -> sp.Expr:
        return VM * aa / J  # the capped rise from (v_max, a): only its pinned part

    return {
        "(S1) ramp, then hold": part(ramp_dom, (T.v, T.a), hold_form, (T.a - A) / J, v1_of),
        "(S1) hold at a_min": part(
            lambda env: [env(A) < 0, env(T.v) >= 0],
            (T.v, A),
            hold_form,
            T.v / (-A),
            lambda vv, aa: aa,
            hold_piece,
        ),
        "(S1) ramp, stops in it": part(stop_dom, (sub_r[T.v], T.a), stop_form, (T.a + r_) / J, r2_of),
        "(S1) rise": part(rise_dom, (T.v, T.a), rise_form, T.a / J, peak_of),
        "(S1) capped rise": part(capped_dom, (sub_c[T.v], T.a), capped_form, (T.a - a1_) / J, a1sq_of),
        "(S1) pinned": part(pinned_dom, (VM, T.a), pinned_form, T.a / J, lambda vv, aa: vv, pinned_piece),
    }


@obligation(
    "step.recursive_feasibility",
    solver="z3",
    statement="PSS(s) implies that the first step of the maneuver that held is PSA, per branch. "
    "Stop (jerk -j_emg): (S1) along every phase of the stop profile the code's closed form "
    "D(state after tau) + s(tau) <= D(state before), instantiated on proofs/terms.py's terms "
    "(ramp-and-hold, hold, ramp-stop, rise, capped rise, pinned; the branch is the same at "
    "both states: its deciding quantity V1, r, the peak or a1 is invariant), so the stop "
    "margin never falls (by induction over the <= 5 phases of a step, ego.phase_orders); (S2) "
    "then no zone is left or entered during the step and the margin at dt exceeds sg_d "
    "provided the PSS margin exceeds sg_d by the reserve eps_s + delta_1 (the float error of "
    "s1 and of the bound D at dt). Leave (jerk +j_emg): the clearing times from now are "
    "unchanged (ego.phase_flow), the braking switch too (step.switch_invariance); (L1) a zone "
    "left during the step passes the in-step check when its PSS headway exceeds sg_t by the "
    "certified-time float gap gamma (t_out <= T_clear + gamma, engineering bound E5); (L2) a "
    "zone still ahead passes the leave check at dt likewise. (F) the front check sees the same "
    "trajectory against the same worst case: it passes when the PSS bound exceeds sg_d by "
    "the trajectory's float drift and the branch and bound's resolution eta. (C) a consistent "
    "next observation (arrivals >= T - dt, front no further back: step.arrival_shift, "
    "step.front_shift, others.arrival_monotone, others.front_worst) keeps every margin (>=). "
    "(D) within the reserve, DESIGN.md's float-drift continuation: a margin that falls by at "
    "most verifier.DRIFT_STEP (1e-12) per step stays within verifier.DRIFT_FLOOR (1e-9) of its "
    "threshold for 1000 steps (the code's constants, read from shield; the continuation accepts "
    "a loss of DRIFT_STEP (1 + scale) per step, scale = the margin's distance or arrival time, "
    "and checks the floor at every step, so a larger drift ends the continuation, never the "
    "floor)",
    assumptions="exact reals for (S1); floats through the stated bounds: eps_s (E1), delta_1 "
    "(E9), gamma (E5), the front resolution eta with the branch and bound's budget not exhausted "
    "(E7; exhausting it fails closed), the drift of 1e-12 per step (E10)",
    variants={
        "double_shift": "(S1) the distance covered counted twice",
        "no_reserve": "(S2), (L1), (L2), (F) the PSS margins without the float reserve",
        "reversed": "(C) a next observation with arrivals <= the predicted ones",
        "drift_1e-11": "(D) a drift of 10 DRIFT_STEP = 1e-11 per step",
    },
)
def recursive_feasibility(variant: str | None) -> Outcome:
    parts: dict[str, Callable[[], Outcome]] = dict(_stop_phase_invariance(variant))
    x = _reals(
        "enter exit enter_n D0 D1 s1 s1c d0 d1 eps_s delta1 sg_d sg_t T_arr T_clear T_clear1 t_c t_out "
        "gamma dt b0 gmin0 gmin1 b1 eps_traj eta T_new T_pred F_new F_pred x_t m0 m_k eps thr"
    )
    reserve = variant != "no_reserve"

    def s2() -> Outcome:
        margin0 = x["enter_n"] - x["d0"]
        hyps = [
            x["sg_d"] >= 0,
            x["eps_s"] >= 0,
            x["delta1"] >= 0,
            x["enter"] >= x["enter_n"],
            x["exit"] > x["enter"],  # nearest by entry; any zone
            x["enter_n"] > 0,  # PSS stop: the ego is inside no zone
            x["d0"] >= x["D0"],
            x["D1"] >= 0,  # stop.*: the code's bounds
            x["D1"] + x["s1"] <= x["D0"],
            x["s1"] >= 0,  # (S1)
            x["s1c"] - x["s1"] <= x["eps_s"],
            x["s1"] - x["s1c"] <= x["eps_s"],  # E1
            x["d1"] >= x["D1"],
            x["d1"] <= x["D1"] + x["delta1"],  # E9: tight outward bound
            margin0 > x["sg_d"] + (x["eps_s"] + x["delta1"] if reserve else 0),
        ]
        goal = z3.And(
            x["exit"] > x["s1c"],
            x["enter"] > x["s1c"],  # no zone left or entered in the step
            x["enter_n"] - x["s1c"] - x["d1"] > x["sg_d"],  # the code's margin at dt
        )
        return prove(hyps, goal)

    def l1() -> Outcome:
        hyps = [
            x["sg_t"] >= 0,
            x["gamma"] >= 0,
            x["dt"] > 0,
            x["T_arr"] - x["T_clear"] > x["sg_t"] + (x["gamma"] if reserve else 0),  # PSS leave
            x["t_out"] == z3.If(x["t_c"] <= x["dt"], x["t_c"], x["dt"]),
            x["t_out"] <= x["T_clear"] + x["gamma"],  # E5
        ]
        return prove(hyps, x["T_arr"] - x["t_out"] > x["sg_t"])

    def l2() -> Outcome:
        hyps = [
            x["sg_t"] >= 0,
            x["gamma"] >= 0,
            x["T_arr"] - x["T_clear"] > x["sg_t"] + (x["gamma"] if reserve else 0),
            x["T_clear1"] <= x["T_clear"] + x["gamma"],  # the same first time (ego.phase_flow), E5
        ]
        return prove(hyps, x["T_arr"] - x["T_clear1"] > x["sg_t"])

    def front() -> Outcome:
        hyps = [
            x["sg_d"] >= 0,
            x["eps_traj"] >= 0,
            x["eta"] >= 0,
            x["b0"] <= x["gmin0"],  # one_step_soundness (F1), (F2): the PSS bound is sound
            x["b0"] > x["sg_d"] + (x["eps_traj"] + x["eta"] if reserve else 0),
            x["gmin1"] >= x["gmin0"] - x["eps_traj"],  # the same trajectory (ego.phase_flow), E1
            x["b1"] >= x["gmin1"] - x["eta"],  # E7: the branch and bound resolves to eta
        ]
        return prove(hyps, x["b1"] > x["sg_d"])

    def consistent() -> Outcome:
        newer = x["T_new"] <= x["T_pred"] if variant == "reversed" else x["T_new"] >= x["T_pred"]
        hyps = [
            x["T_pred"] - x["T_clear"] > x["sg_t"],
            x["F_pred"] - x["x_t"] > x["sg_d"],  # the PSS margins on the prediction
            newer,
            x["F_new"] >= x["F_pred"],
        ]
        return prove(hyps, z3.And(x["T_new"] - x["T_clear"] > x["sg_t"], x["F_new"] - x["x_t"] > x["sg_d"]))

    def drift() -> Outcome:
        k = z3.Int("k")
        step = Fraction(DRIFT_STEP) * (10 if variant == "drift_1e-11" else 1)  # the code's constants
        eps_max = z3.RealVal(step)
        hyps = [
            k >= 0,
            k <= 1000,
            x["eps"] >= 0,
            x["eps"] <= eps_max,
            x["m0"] > x["thr"],  # a margin reached through PSA jerks
            x["m_k"] >= x["m0"] - z3.ToReal(k) * x["eps"],  # at most eps lost per step
        ]
        return prove(hyps, x["m_k"] >= x["thr"] - z3.RealVal(Fraction(DRIFT_FLOOR)), logic=None)

    parts["(S2) zones and margin at dt"] = s2
    parts["(L1) zones left in the step"] = l1
    parts["(L2) zones still ahead"] = l2
    parts["(F) front, same trajectory"] = front
    parts["(C) consistent next observation"] = consistent
    parts["(D) float-drift continuation"] = drift
    return prove_all(parts)


def design_fallback_commits(
    zones: Sequence[tuple[float, float]], stop_distance: float, front_ok: bool
) -> bool:
    """DESIGN.md's fallback rule, read soundly, literally over the zones not yet cleared
    ``(enter, T_arr)``: commit to +j_emg when the stop cannot end short of some zone (ignoring
    sg_d), no worst-case vehicle is in any zone not yet cleared now (T_arr > 0), and the front
    gap under the leave stays positive. The drift test compares verifier._fallback with it;
    step.fallback_rule proves the code's form (the nearest zone, then every zone) equal to it."""
    if not zones:
        return False
    cannot = any(stop_distance >= e for e, _ in zones)
    return cannot and all(t_arr > 0 for _, t_arr in zones) and front_ok


@obligation(
    "step.fallback_rule",
    solver="z3",
    statement="emergency_action's fallback is DESIGN.md's rule, read soundly, for any number of "
    "zones not yet cleared: (a) the code's test on the nearest zone by entry (enter_n <= 0 or "
    "D >= enter_n) holds exactly when some zone cannot be stopped short of (D >= its entry; "
    "an arbitrary zone c, the nearest n with enter_n <= enter_c); (b) the code commits only if "
    "every zone not yet cleared is free now (an arbitrary zone z: T_arr_z > 0), and T_arr > 0 "
    "is 'no worst-case vehicle in the zone now': earliest_arrival is > 0 exactly when d_lo > 0 "
    "(and the ghost's when visible_until > 0); (c) it commits only with a positive certified "
    "front gap under the leave (one_step_soundness (F1) with sg_d = 0). tests/test_proofs_drift.py "
    "compares _fallback with design_fallback_commits on random zone lists",
    assumptions="zones listed are those with exit > 0; D = stopping_distance >= 0; A > 0, "
    "0 <= u <= vc, vc > 0 for the arrivals; front_gap a certified lower bound "
    "(_leave_front_positive, required = 0); the last clearing time finite (the leave reaches "
    "v_max > 0)",
    variants={
        "nearest_by_exit": "(a) the nearest zone taken by exit",
        "with_sg_d": "(a) a stop ending within sg_d before the zone counted as failing "
        "(DESIGN: ignoring sg_d)",
        "only_that_zone": "(b) the zone-free test applied to the nearest zone only (the unsound reading)",
        "in_zone_reads_free": "(b) a zone counted free when T_arr >= 0",
        "front_nonnegative": "(c) a front gap >= 0 accepted",
    },
)
def fallback_rule(variant: str | None) -> Outcome:
    D, en, ec, ez, xn, xc, tn, tz, fg, G = z3.Reals(
        "D enter_n enter_c enter_z exit_n exit_c T_n T_z front_gap G"
    )
    nearest = xn <= xc if variant == "nearest_by_exit" else en <= ec
    sgd = z3.Real("sg_d")
    code_cannot = z3.Or(en <= 0, en - sgd <= D) if variant == "with_sg_d" else z3.Or(en <= 0, en <= D)
    # the code's zone_free: all(z.t_arr > 0 for z in ahead), instantiated at the arbitrary zone z
    free_z = tn > 0 if variant == "only_that_zone" else tz > 0
    free_test = (lambda x: x >= 0) if variant == "in_zone_reads_free" else (lambda x: x > 0)
    front_test = fg >= 0 if variant == "front_nonnegative" else fg > 0

    def arrival_positive() -> Outcome:
        env = Z3Env()
        dom = _arr_dom_z3(env)
        code = _arrival_z3(env)
        d = env(T.d)
        return prove(dom, z3.And(free_test(code) == (d > 0)), env)

    return prove_all(
        {
            "(a) some zone cannot be stopped short of => the nearest": lambda: prove(
                [D >= 0, nearest, xn > en, xc > ec, ec <= D], code_cannot
            ),
            "(a) the nearest is such a zone": lambda: prove([D >= 0, sgd > 0, code_cannot], en <= D),
            "(b) commits only if every zone is free": lambda: prove([D >= 0, code_cannot, free_z], tz > 0),
            "(b) T_arr > 0 iff d_lo > 0": arrival_positive,
            "(b) the ghost likewise": lambda: _ghost_positive(free_test),
            "(c) commits only with a positive front gap": lambda: prove([front_test, fg <= G], G > 0),
        }
    )


def _arr_dom_z3(env: Z3Env) -> list[Any]:
    d, u, vc, Ao = env(T.d), env(T.u), env(T.vc), env(T.Ao)
    return [u >= 0, vc >= u, vc > 0, Ao > 0, d > -1000, d < 1000]


def _arrival_z3(env: Z3Env) -> Any:
    """earliest_arrival's exact value (0 for d <= 0; accelerating form up to d_cap, evaluated
    at max(d, 0) so that its root is defined everywhere; cruising form beyond)."""
    d = env(T.d)
    dpos = sp.Symbol("d_pos", real=True)
    env.side.append(env.var(dpos) == z3.If(d > 0, d, 0))
    acc = env(T.T_ACC.subs(T.d, dpos))
    return z3.If(d <= 0, z3.RealVal(0), z3.If(d <= env(T.D_CAP), acc, env(T.T_CAP)))


def _ghost_positive(free_test: Callable[[Any], Any]) -> Outcome:
    env = Z3Env()
    vis, vl = env(T.vis), env(T.vl)
    ghost = z3.If(vis <= 0, z3.RealVal(0), vis / vl)
    return prove([vl > 0], free_test(ghost) == (vis > 0), env)


@obligation(
    "step.front_shift",
    solver="z3",
    statement="the front worst case advanced by dt is the worst case from its predicted state "
    "(it keeps braking): from (F(dt), max(v - b dt, 0)) the worst position after tau equals "
    "F(dt + tau), in the braking phase and after the standstill; with others.front_worst's "
    "monotonicity, a consistent new box (gap' >= its predicted position, v' >= its predicted "
    "speed) gives a worst case no further back, so the front-gap minimum over the rest of "
    "the maneuver after a step is at least the one checked before it, phase by phase",
    assumptions="b > 0, v >= 0, dt >= 0, tau >= 0",
    variants={"no_speed_shift": "the predicted front vehicle restarts braking from its old speed"},
)
def front_shift(variant: str | None) -> Outcome:
    g, vf, b, h, t = z3.Reals("gap vf b dt tau")

    def worst(gg, vv, tt):
        return z3.If(tt <= vv / b, gg + vv * tt - b * tt * tt / 2, gg + vv * vv / (2 * b))

    v_next = vf if variant == "no_speed_shift" else z3.If(vf - b * h > 0, vf - b * h, 0)
    dom = [b > 0, vf >= 0, h >= 0, t >= 0]
    return prove(dom, worst(worst(g, vf, h), v_next, t) == worst(g, vf, h + t))
