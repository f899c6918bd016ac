"""Other vehicles (H1-H3): earliest_arrival, ghost_arrival, front_position, has_left_zone."""

from __future__ import annotations

import random

import sympy as sp
import z3

from . import terms as T
from .core import Outcome, Z3Env, obligation, prove, prove_all, sym_identity


def t_acc_expr(variant: str | None = None) -> sp.Expr:
    if variant == "half_root":
        return 2 * T.d / (T.u + sp.sqrt(T.u**2 + T.Ao * T.d))
    return T.T_ACC


def t_cap_expr(variant: str | None = None) -> sp.Expr:
    if variant == "k1":
        return T.d / T.vc + (T.vc - T.u) ** 2 / (T.Ao * T.vc)
    if variant == "cap_minus":
        return T.d / T.vc - (T.vc - T.u) ** 2 / (2 * T.Ao * T.vc)
    return T.T_CAP


def _arr_sample(rng: random.Random) -> dict[sp.Symbol, sp.Rational]:
    u = sp.Rational(rng.randint(0, 40), 3)
    return {
        T.u: u,
        T.vc: u + sp.Rational(rng.randint(1, 30), 3),
        T.Ao: sp.Rational(rng.randint(1, 12), 4),
        T.d: sp.Rational(rng.randint(1, 900), 7),
    }


def _arr_dom(env: Z3Env) -> list:
    d, u, vc, Ao = env(T.d), env(T.u), env(T.vc), env(T.Ao)
    return [d >= 0, u >= 0, vc >= u, vc > 0, Ao > 0]


@obligation(
    "others.arrival_accel",
    solver="z3",
    statement="accelerating with A from speed u, the distance d is first covered at "
    "t = 2d/(u + sqrt(u^2 + 2Ad)): u t + A t^2/2 = d and u y + A y^2/2 < d for 0 <= y < t",
    assumptions="d > 0, u >= 0, A > 0 (the cap is ignored: others.accel_form_lower_bound)",
    variants={"half_root": "sqrt(u^2 + A d) (the factor 2 under the root dropped)"},
)
def arrival_accel(variant: str | None) -> Outcome:
    env = Z3Env()
    d, u, Ao = env(T.d), env(T.u), env(T.Ao)
    tt = env(t_acc_expr(variant))
    y = z3.Real("y")
    dom = [d > 0, u >= 0, Ao > 0]
    return prove_all(
        [
            lambda: prove(dom, z3.And(tt > 0, u * tt + Ao * tt * tt / 2 == d), env),
            lambda: prove(dom + [y >= 0, y < tt], u * y + Ao * y * y / 2 < d, env),
        ]
    )


@obligation(
    "others.arrival_cap",
    solver="z3+sympy",
    statement="past the distance d_cap = (vc - u)(vc + u)/(2A) the worst case cruises at vc: "
    "(vc - u)/A + (d - d_cap)/vc = d/vc + (vc - u)^2/(2 A vc), and the two forms agree at "
    "d = d_cap (the arrival time is continuous in d)",
    assumptions="A > 0, vc > 0, 0 <= u <= vc, d >= d_cap",
    variants={"k1": "(vc - u)^2/(A vc) (factor 2 dropped)"},
)
def arrival_cap(variant: str | None) -> Outcome:
    lhs = (T.vc - T.u) / T.Ao + (T.d - T.D_CAP) / T.vc
    env = Z3Env()
    dom = _arr_dom(env) + [env(T.d) == env(T.D_CAP)]
    return prove_all(
        [
            lambda: sym_identity(lhs, t_cap_expr(variant), _arr_sample),
            lambda: prove(dom, env(T.T_ACC) == env(t_cap_expr(variant)), env),
        ]
    )


@obligation(
    "others.accel_form_lower_bound",
    solver="z3",
    statement="2d/(u + sqrt(u^2 + 2Ad)) <= d/vc + (vc - u)^2/(2 A vc) for every d >= 0: the "
    "form that ignores the cap is a lower bound everywhere, so earliest_arrival may use it "
    "whenever the branch is uncertain",
    assumptions="d >= 0, 0 <= u <= vc, vc > 0, A > 0",
    variants={"reversed": "claims the cap form is the smaller one"},
)
def accel_form_lower_bound(variant: str | None) -> Outcome:
    env = Z3Env()
    a, c = env(T.T_ACC), env(T.T_CAP)
    return prove(_arr_dom(env), (c <= a) if variant == "reversed" else (a <= c), env)


def _arrival_piecewise(env: Z3Env, dd, uu, cc, variant: str | None):
    sub = {}
    syms = sp.symbols(f"d{len(env.vars)} u{len(env.vars)} c{len(env.vars)}", real=True)
    for s_new, s_old, val in zip(syms, (T.d, T.u, T.vc), (dd, uu, cc), strict=True):
        sub[s_old] = s_new
        env.side.append(env.var(s_new) == val)
    # The accelerating form is used only for d > 0; it is evaluated at max(d, 0) so that its
    # square root is defined at every point (no point may drop out of the claim: core.prove).
    dpos = sp.Symbol(f"dpos{len(env.vars)}", real=True)
    env.side.append(env.var(dpos) == z3.If(dd > 0, dd, 0))
    acc = env(t_acc_expr().subs({T.d: dpos, T.u: sub[T.u]}, simultaneous=True))
    cap = env(t_cap_expr(variant).subs(sub, simultaneous=True))
    dcap = env(T.D_CAP.subs(sub, simultaneous=True))
    return z3.If(dd <= 0, z3.RealVal(0), z3.If(dd <= dcap, acc, cap))


@obligation(
    "others.arrival_monotone",
    solver="z3",
    statement="the earliest arrival T(d, u, vc) (0 for d <= 0, the accelerating form up to "
    "d_cap, the cruising form beyond) is nondecreasing in d and nonincreasing in u and in "
    "vc, so over the box [d_lo, d_hi] x [v_lo, v_hi] it is smallest at (d_lo, v_hi) with the "
    "largest cap",
    assumptions="A > 0; 0 <= u1 <= u2 <= vc; 0 < vc1 <= vc2; the cap of a slower vehicle is "
    "max(lane v_max, its speed) <= max(lane v_max, v_hi)",
    variants={"cap_minus": "cruising form with the sign of its second term flipped"},
)
def arrival_monotone(variant: str | None) -> Outcome:
    def part(which: str):
        def run() -> Outcome:
            env = Z3Env()
            Ao = env(T.Ao)
            d1, d2, u1, u2, c1, c2 = z3.Reals("d1 d2 u1 u2 c1 c2")
            base = [Ao > 0]
            if which == "d":
                hyps = base + [d1 <= d2, u1 >= 0, c1 >= u1, c1 > 0]
                lhs, rhs = (
                    _arrival_piecewise(env, d1, u1, c1, variant),
                    _arrival_piecewise(env, d2, u1, c1, variant),
                )
            elif which == "u":
                hyps = base + [d1 > 0, u1 >= 0, u1 <= u2, u2 <= c1, c1 > 0]
                lhs, rhs = (
                    _arrival_piecewise(env, d1, u2, c1, variant),
                    _arrival_piecewise(env, d1, u1, c1, variant),
                )
            else:
                hyps = base + [d1 > 0, u1 >= 0, u1 <= c1, c1 <= c2, c1 > 0]
                lhs, rhs = (
                    _arrival_piecewise(env, d1, u1, c2, variant),
                    _arrival_piecewise(env, d1, u1, c1, variant),
                )
            return prove(hyps, lhs <= rhs, env)

        return run

    return prove_all([part("d"), part("u"), part("c")])


@obligation(
    "others.arrival_lower_bound",
    solver="z3",
    kind="semi-formal",
    statement="no admissible trajectory from the box (front at distance >= d_lo, speed <= "
    "v_hi, acceleration <= A, speed <= vc) reaches the zone before T(d_lo, v_hi, vc). "
    "Pointwise steps checked: (1) where v > v_w = min(v_hi + A t, vc), v_w < vc so "
    "(v - v_w)' = v' - A <= 0; (2) hence the distance covered by time y is at most the worst "
    "case's; (3) the worst case covers less than d_lo before T (others.arrival_accel, "
    "others.arrival_cap). The integration that lifts (1)-(2) is in proofs/README.md",
    assumptions="the true state lies in the box; A = other_a_max > 0; vc = max(lane v_max, "
    "v_hi); vehicles do not reverse",
    variants={"accel_unbounded": "vehicles may accelerate with 2A"},
)
def arrival_lower_bound(variant: str | None) -> Outcome:
    Ao, vc, v, vw, acc, cov, covw, dlo = z3.Reals("Ao vc v v_w acc covered covered_w d_lo")
    amax = 2 * Ao if variant == "accel_unbounded" else Ao
    return prove_all(
        [
            lambda: prove([Ao > 0, v <= vc, acc <= amax, v > vw, vw <= vc], z3.And(vw < vc, acc - Ao <= 0)),
            lambda: prove([cov <= covw, covw < dlo], cov < dlo),
        ]
    )


@obligation(
    "others.ghost",
    solver="z3",
    kind="semi-formal",
    statement="a hidden vehicle (front beyond visible_until, speed <= lane v_max) reaches "
    "the zone no sooner than visible_until / v_max (0 when visible_until <= 0): pointwise "
    "its distance covered by time y is <= v_max y < visible_until for y < T; and the ghost "
    "is itself admissible (it attains the bound)",
    assumptions="vl = lane v_max > 0; hidden vehicles obey it; visible_until > 0",
    variants={"double": "claims 2 visible_until / v_max"},
)
def ghost(variant: str | None) -> Outcome:
    env = Z3Env()
    vis, vl = env(T.vis), env(T.vl)
    tg = env(2 * T.T_GHOST if variant == "double" else T.T_GHOST)
    y, dist, spd = z3.Reals("y dist spd")
    return prove_all(
        [
            lambda: prove(
                [vis > 0, vl > 0, y >= 0, y < tg, dist >= vis, spd <= vl, spd >= 0], spd * y < dist, env
            ),
            lambda: prove([vis > 0, vl > 0], vl * tg == vis, env),
        ]
    )


def f_para_expr(variant: str | None = None) -> sp.Expr:
    if variant == "sign":
        return T.gap + T.vf * T.t + T.b * T.t**2 / 2
    return T.F_PARA


@obligation(
    "others.front_worst",
    solver="z3",
    kind="semi-formal",
    statement="the worst-case front vehicle (at gap_lo, speed v_lo, braking b to standstill) "
    "is the furthest back admissible one: pointwise, where v_f < v_w = max(v_lo - b t, 0) the "
    "worst case still brakes and (v_f - v_w)' = a_f + b >= 0; and front_position's two forms "
    "are lower bounds of it: gap + v t - b t^2/2 <= gap + v^2/(2b) at every t (equal at "
    "t = v/b), the parabola is exact for t <= v/b; the worst position is nondecreasing in "
    "gap and v",
    assumptions="b = front_b_max > 0, v_lo >= 0, t >= 0; the front vehicle does not reverse",
    variants={"sign": "gap + v t + b t^2/2 (braking sign flipped)"},
)
def front_worst(variant: str | None) -> Outcome:
    env = Z3Env()
    g, vf, b, t = env(T.gap), env(T.vf), env(T.b), env(T.t)
    para, stand = env(f_para_expr(variant)), env(T.F_STAND)
    af, v, vw, g2, vf2 = z3.Reals("a_f v v_w gap2 vf2")
    dom = [b > 0, vf >= 0, t >= 0]
    worst = lambda gg, vv: z3.If(t <= vv / b, gg + vv * t - b * t * t / 2, gg + vv * vv / (2 * b))  # noqa: E731
    return prove_all(
        [
            lambda: prove(dom, para <= stand, env),
            lambda: prove(dom + [t >= vf / b], stand == worst(g, vf), env),
            lambda: prove(dom + [af >= -b, v >= 0, v < vw, vw > 0], af + b >= 0, env),
            lambda: prove(dom + [g <= g2, vf <= vf2], worst(g, vf) <= worst(g2, vf2), env),
        ]
    )


@obligation(
    "others.left_zone",
    solver="z3",
    statement="a track with d_hi < -(length_on_lane + length) has its rear past the zone's "
    "far end, and it stays out for good (vehicles do not reverse: d only decreases), so "
    "ignoring it is sound",
    assumptions="the true front distance d <= d_hi; zone [0, L] along the lane beyond the entry; "
    "vehicle length len > 0, L > 0; later distance d' <= d",
    variants={"no_length": "threshold -length_on_lane (the vehicle's own length dropped)"},
)
def left_zone(variant: str | None) -> Outcome:
    dd, dhi, L, ln, d2 = z3.Reals("d d_hi L len d_later")
    thr = -L if variant == "no_length" else -(L + ln)
    rear_past = -d2 - ln > L  # rear position beyond the entry, past the far end
    return prove([L > 0, ln > 0, dd <= dhi, dhi < thr, d2 <= dd], rear_past)
