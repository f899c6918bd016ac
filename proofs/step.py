"""One-step soundness, recursive feasibility and their lemmas; the fallback rule."""

from __future__ import annotations

import random

import sympy as sp
import z3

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
    variants={"k6": "the rise distance with a^3/(6J^2)"},
)
def stop_flow_invariant(variant: str | None) -> Outcome:
    J, A = T.J, T.A
    s, vv, aa = _after(T.v, T.a, -J)
    ramp_hold_next = T.RAMP_HOLD.subs({T.v: vv, T.a: aa}, simultaneous=True)
    sh, vh, _ = _after(T.v, A, sp.Integer(0))
    hold_next = T.RAMP_HOLD.subs({T.v: vh, T.a: A}, simultaneous=True)
    hold_now = T.RAMP_HOLD.subs(T.a, A)
    # ramp stop: with v = (r^2 - a^2)/(2J), the state after tau has the same r
    sub_r = {T.v: (r_**2 - T.a**2) / (2 * J)}
    stop_with_r = (T.a + r_) ** 2 * (2 * r_ - T.a) / (6 * J**2)
    stop_next = stop_with_r.subs(T.a, aa)
    rise = rise_for_flow(variant)
    rise_next = rise.subs({T.v: vv, T.a: aa}, simultaneous=True)
    peak_next = T.PEAK.subs({T.v: vv, T.a: aa}, simultaneous=True)
    capped_with_a1 = T.RISE_CAPPED.subs(T.A1, a1_)
    sub_c = {T.v: T.VMAX - (T.a**2 - a1_**2) / (2 * J)}
    capped_next = capped_with_a1.subs({T.v: vv, T.a: aa}, simultaneous=True)
    pinned = T.VMAX * a1_ / J  # capped rise from (v_max, a1): only the pinned part
    pinned_next = T.VMAX * (a1_ - J * tau) / J
    return prove_all(
        [
            lambda: sym_identity(ramp_hold_next + s, T.RAMP_HOLD, _smp),
            lambda: sym_identity(hold_next + sh, hold_now, _smp),
            lambda: sym_identity((aa**2 + 2 * J * vv).subs(sub_r), r_**2, _smp),
            lambda: sym_identity((stop_next + s).subs(sub_r), stop_with_r, _smp),
            lambda: sym_identity(peak_next, T.PEAK, _smp),
            lambda: sym_identity(rise_next + s, rise, _smp),
            lambda: sym_identity((aa**2 - 2 * J * (T.VMAX - vv)).subs(sub_c), a1_**2, _smp),
            lambda: sym_identity((capped_next + s).subs(sub_c), capped_with_a1.subs(sub_c), _smp),
            lambda: sym_identity(pinned_next + T.VMAX * tau, pinned, _smp),
        ]
    )


@obligation(
    "step.arrival_shift",
    solver="z3",
    statement="arrival-shift identity: the worst case of H advanced by dt arrives exactly dt "
    "sooner: a track below its cap (accelerating the whole step; sqrt(u^2 + 2Ad) is "
    "invariant; both forms, and d - d_cap is invariant so the branch is the same), a track "
    "reaching its cap during the step, a track at its cap, the ghost; a track in the zone "
    "arrives at 0 before and after (max(0, T - dt)); with others.arrival_monotone any "
    "consistent new box arrives no sooner than T - dt",
    assumptions="dt > 0, A > 0, 0 <= u <= vc, vc > 0, the worst case not yet at the zone "
    "after the step (d' > 0), vl > 0",
    variants={"no_shift": "claims the arrival time is unchanged by the step"},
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
    return prove_all(
        [
            lambda: prove(below, t_acc(d2, u2, sq2) == t_acc(d, u, sq) - shift, env),
            lambda: prove(below, t_cap(d2, u2) == t_cap(d, u) - shift, env),
            lambda: prove(below, (d2 - (vc - u2) * (vc + u2) / (2 * Ao)) == d - dcap, env),
            lambda: prove(reach, d2 / vc == t_cap(d, u) - shift, env),
            lambda: prove(dom + [u == vc, d2 == d - vc * h, d2 > 0], d2 / vc == d / vc - shift, env),
            lambda: prove(
                [vis > 0, vl > 0, h > 0, vis - vl * h > 0], (vis - vl * h) / vl == vis / vl - shift
            ),
            lambda: prove([h > 0], z3.If(0 - h > 0, 0 - h, 0) == 0),
        ]
    )


@obligation(
    "step.switch_invariance",
    solver="z3",
    statement="the leave-then-brake switch n = ceil(T_clear_last / dt) is invariant under one "
    "step of +j_emg: after the step T' = T - dt and n' = n - 1 (or n' = 0 once the last zone "
    "is cleared within the step), so the braking starts at the same time n dt; and it is a "
    "step boundary no earlier than T and less than one step later",
    assumptions="dt > 0, T > 0 measured from the current state, n a positive integer",
    variants={
        "instant": "braking starts at the instant T the last zone is cleared (not a "
        "step boundary, not executable with one constant jerk per step)"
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

    return prove_all(
        [
            lambda: p(
                ceil_def + [Tl > h],
                z3.And((nr - 2) * h < Tl - h, Tl - h <= (nr - 1) * h, h + (nr - 1) * h == sw),
            ),
            lambda: p(ceil_def + [Tl <= h], z3.And(n == 1, h == sw)),
            lambda: p(ceil_def, z3.And(sw >= Tl, sw < Tl + h, sw == nr * h)),
        ]
    )


def _zone_step_hyps(variant: str | None):
    names = ["t", "dt", "x_t", "x_dt", "x_out", "t_out", "enter", "exit", "T_arr", "T_v", "T_clear", "sg_t"]
    x = {k: z3.Real(k) for k in names}
    hyps = [
        x["dt"] > 0,
        x["t"] >= 0,
        x["t"] <= x["dt"],
        x["sg_t"] >= 0,
        x["x_t"] <= x["x_dt"],  # ego positions nondecreasing (v >= 0)
        x["T_v"] >= x["T_arr"],  # others.arrival_lower_bound / ghost: every vehicle arrives no sooner
        x["exit"] > x["enter"],
    ]
    return x, hyps


@obligation(
    "step.one_step_soundness",
    solver="z3",
    kind="semi-formal",
    statement="PSA(s, j) implies no collision during [0, dt] and PSS at dt: for every zone "
    "and every instant t of the step, the ego (enter <= x(t) < exit) and any worst-case-"
    "bounded vehicle (in the zone only from its arrival T_v >= T_arr on) are not in the zone "
    "together, whichever way PSA held: the zone was left during the step (in-step check "
    "T_arr - t_out > sg_t with x(t_out) >= exit), or it is still ahead and the stop held at "
    "dt (enter > x(dt)), or the leave held at dt (T_arr - T_clear > sg_t, T_clear >= dt); "
    "the front gap over the step is > sg_d by the branch and bound (front.*); PSS at dt is "
    "part of PSA's definition",
    assumptions="ego positions nondecreasing; vehicles bounded by H (others.*); times from "
    "the start of the step",
    variants={"no_in_step_check": "the in-step zone check is dropped (PSS at dt alone)"},
)
def one_step_soundness(variant: str | None) -> Outcome:
    x, hyps = _zone_step_hyps(variant)
    left = [
        x["exit"] <= x["x_dt"],
        x["t_out"] <= x["dt"],
        x["x_out"] >= x["exit"],
        z3.Implies(x["t"] >= x["t_out"], x["x_t"] >= x["x_out"]),
    ]
    if variant != "no_in_step_check":
        left.append(x["T_arr"] - x["t_out"] > x["sg_t"])
    stop_held = [x["exit"] > x["x_dt"], x["enter"] > x["x_dt"]]
    leave_held = [x["exit"] > x["x_dt"], x["T_clear"] >= x["dt"], x["T_arr"] - x["T_clear"] > x["sg_t"]]
    case = z3.Or(z3.And(*left), z3.And(*stop_held), z3.And(*leave_held))
    ego_in = z3.And(x["enter"] <= x["x_t"], x["x_t"] < x["exit"])
    veh_in = x["t"] >= x["T_v"]
    return prove(hyps + [case], z3.Not(z3.And(ego_in, veh_in)))


@obligation(
    "step.in_step_zone",
    solver="z3",
    statement="a zone the ego leaves during the step is clear of every worst-case vehicle "
    "until the ego is out, with the margin: the certified t_out (evaluated position - "
    "POSITION_SLACK >= exit, evaluation error <= POSITION_SLACK) has the true rear out at "
    "t_out and at every later time, and every vehicle arrives after t_out + sg_t",
    assumptions="|float position - true position| <= POSITION_SLACK; positions nondecreasing; "
    "T_v >= T_arr (others.*)",
    variants={"uncertified": "t_out a float root with position >= exit - slack (no margin)"},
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
    return prove(hyps, z3.And(xt >= ext, tv > tout + sgt))


@obligation(
    "step.recursive_feasibility",
    solver="z3",
    kind="semi-formal",
    statement="PSS(s) implies that the first step of the maneuver that held is PSA. Stop: "
    "with step.stop_flow_invariant the margin enter - s(dt) - D(dt) equals enter - D, no "
    "zone is left or entered during the step (exit > enter > D >= s(dt)), and the front gap "
    "is taken over the same trajectory (ego.phase_flow); leave: clearing times measured "
    "from now are unchanged (flow), the zones cleared during the step are cleared at "
    "t_out = T_clear, so the in-step check is the PSS headway, and the braking switch is the "
    "same (step.switch_invariance); arrivals of a consistent next observation are >= T - dt "
    "(step.arrival_shift), which is what the next PSS compares with times from then",
    assumptions="exact reals (floating point: outward rounding can only move a verdict to "
    "'unsafe' by ulps, see README); the front branch and bound does not exhaust its budget",
    variants={"double_shift": "the in-step check compares T_arr - dt - t_out (the shift counted twice)"},
)
def recursive_feasibility(variant: str | None) -> Outcome:
    enter, ext, D0, D1, s1, sgd, G0, G1 = z3.Reals("enter exit D0 D1 s1 sg_d G0 G1")
    stop_pss = [ext > enter, enter > 0, enter - D0 > sgd, sgd >= 0, sgd < G0, s1 >= 0, s1 <= D0]
    lemmas = [D0 - s1 == D1, G1 == G0]
    stop_psa = z3.And(ext > s1, enter > s1, enter - s1 - D1 > sgd, sgd < G1)
    tarr, tclr, sgt, h, tout, tclr2, H0, H1 = z3.Reals("T_arr T_clear sg_t dt t_out T_clear_next H0 H1")
    leave_pss = [tarr - tclr > sgt, sgt >= 0, h > 0, tclr > 0, sgd < H0]
    leave_lem = [z3.Implies(tclr <= h, tout == tclr), tclr2 == tclr, H1 == H0]
    shift = h if variant == "double_shift" else 0
    leave_psa = z3.And(
        z3.Implies(tclr <= h, tarr - shift - tout > sgt), z3.Implies(tclr > h, tarr - tclr2 > sgt), sgd < H1
    )
    return prove_all(
        [
            lambda: prove(stop_pss + lemmas, stop_psa),
            lambda: prove(leave_pss + leave_lem + [sgd >= 0], leave_psa),
        ]
    )


def fallback_terms(variant: str | None = None):
    """The z3 variables and the code's and DESIGN.md's fallback conditions (two zones)."""
    e1, e2, D, a1, a2, fg = z3.Reals("enter1 enter2 D T_arr1 T_arr2 front_gap")
    has_front = z3.Bool("has_front")
    # code: nxt = min(zones, key=enter); cannot_stop = nxt.enter <= 0 or D >= nxt.enter
    nxt_e = z3.If(e1 <= e2, e1, e2)
    nxt_a = z3.If(e1 <= e2, a1, a2)
    # code: zone_free = every zone not yet cleared has its earliest arrival > 0
    code = z3.And(
        z3.Or(nxt_e <= 0, nxt_e <= D),
        (nxt_a > 0) if variant == "only_that_zone" else z3.And(a1 > 0, a2 > 0),
        z3.Or(z3.Not(has_front), fg > 0),
    )
    # DESIGN: some zone not yet cleared cannot be stopped short of (D >= its entry, or the
    # ego is already in it); "that zone" = the first such zone along the path; no worst-case
    # vehicle in that zone now - read soundly as: nor in any further zone the leave drives
    # through (DESIGN.md ranks driving into an occupied zone worst of all)
    cant1, cant2 = e1 <= D, e2 <= D
    that_a = z3.If(z3.And(cant1, z3.Or(z3.Not(cant2), e1 <= e2)), a1, a2)
    design = z3.And(z3.Or(cant1, cant2), that_a > 0, a1 > 0, a2 > 0, z3.Or(z3.Not(has_front), fg > 0))
    names = {
        "enter1": e1,
        "enter2": e2,
        "D": D,
        "T_arr1": a1,
        "T_arr2": a2,
        "front_gap": fg,
        "has_front": has_front,
    }
    return names, code, design


@obligation(
    "step.fallback_rule",
    solver="z3",
    statement="emergency_action's fallback is DESIGN.md's rule, read soundly: commit to "
    "+j_emg exactly when the stop cannot end short of a zone not yet cleared (ignoring sg_d) "
    "- the nearest such zone by entry -, no worst-case vehicle is in that zone nor in any "
    "further zone not yet cleared now (earliest arrivals > 0), and the front gap under the "
    "leave stays positive; otherwise brake at -j_emg. Checked for two zones not yet cleared",
    assumptions="zones listed are those with exit > 0; D = stopping_distance >= 0; front_gap is "
    "a certified lower bound of the leave's smallest gap (_leave_front_positive, required = 0; "
    "it was not before shield 2f6b1b6, see README Findings); the last clearing time is finite "
    "(the leave reaches v_max > 0)",
    variants={
        "only_that_zone": "the zone-free test applied to the nearest zone only (the rule before "
        "the sound reading)"
    },
)
def fallback_rule(variant: str | None) -> Outcome:
    names, code, design = fallback_terms(variant)
    return prove([names["D"] >= 0, names["T_arr1"] >= 0, names["T_arr2"] >= 0], code == design)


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
