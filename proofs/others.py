"""Other vehicles (H1-H3): earliest_arrival, ghost_arrival, front_position, has_left_zone."""

from __future__ import annotations

import random
from collections.abc import Callable
from typing import Any

import sympy as sp
import z3

from . import terms as T
from .core import Outcome, Z3Env, obligation, prove, prove_all, sym_identity
from .profiles import Piece, integrate_phases, piece_checks, t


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
    # fresh names (a name shared with a z3 variable of the caller would identify the two: an
    # earlier version named these d1 u1 c1 and so proved the u and cap parts only for u1 = u2)
    n = len(env.side)
    syms = sp.symbols(f"pw{n}_d pw{n}_u pw{n}_c", real=True)
    for s_new, s_old, val in zip(syms, (T.d, T.u, T.vc), (dd, uu, cc), strict=True):
        sub[s_old] = s_new
        env.side.append(env.var(s_new) == val)
    # The accelerating form is used only for d > 0; it is evaluated at max(d, 0) so that its
    # square root is defined at every point (no point may drop out of the claim: core.prove).
    dpos = sp.Symbol(f"pw{n}_dpos", real=True)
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
    variants={
        "cap_minus": "cruising form with the sign of its second term flipped",
        "reversed_u": "claims T nondecreasing in the speed u",
        "reversed_c": "claims T nondecreasing in the cap",
    },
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
                if variant == "reversed_u":
                    lhs, rhs = rhs, lhs
            else:
                hyps = base + [d1 > 0, u1 >= 0, u1 <= c1, c1 <= c2, c1 > 0]
                lhs, rhs = (
                    _arrival_piecewise(env, d1, u1, c2, variant),
                    _arrival_piecewise(env, d1, u1, c1, variant),
                )
                if variant == "reversed_c":
                    lhs, rhs = rhs, lhs
            return prove(hyps, lhs <= rhs, env)

        return run

    return prove_all(
        {
            "nondecreasing in d": part("d"),
            "nonincreasing in u": part("u"),
            "nonincreasing in the cap": part("c"),
        }
    )


def _arrival_envelope(variant: str | None) -> list[Piece]:
    """The speed envelope min(v_hi + A t, vc) of H2 and the distance it covers, integrated
    piece by piece: accelerating until tc = (vc - v_hi)/A, then at the cap."""
    slope = {"slow_envelope": T.Ao / 2, "accel_2A": 2 * T.Ao}.get(variant or "", T.Ao)
    u0 = T.vl if variant == "from_v_lo" else T.u  # vl stands for the box's v_lo here
    tc = (T.vc - u0) / (2 * slope if variant == "early_cap" else slope)
    return integrate_phases(u0, slope, [("accelerating", tc, "free", 0), ("capped", sp.oo, "pinned", 0)])


def _arrival_code(env: Z3Env, variant: str | None) -> Any:
    """kinematics.earliest_arrival's exact value for d > 0, u <= vc: the accelerating form up
    to d_cap, the cruising form beyond (d/vc when u = vc: d_cap = 0)."""
    dd = env(T.d)
    return z3.If(dd <= env(T.D_CAP), env(t_acc_expr(variant)), env(t_cap_expr(variant)))


@obligation(
    "others.arrival_lower_bound",
    solver="z3+sympy",
    statement="no admissible trajectory from the box (front at distance >= d_lo, speed <= v_hi "
    "at the start, acceleration <= A, speed in [0, vc]) reaches the zone before earliest_arrival's "
    "T(d_lo, v_hi, vc). The envelope U = min(v_hi + A t, vc) is explicit: sympy integrates its "
    "two pieces (accelerating until tc = (vc - v_hi)/A, then capped) into the distance "
    "W(t) it covers. Machine-checked: (1) U(0) = v_hi >= u(0), and on each piece, t "
    "universally quantified, where u > U(t): U'(t) - u' >= 0 (u' <= A; u <= vc); (2) the "
    "distance at the cap W(tc) is D_CAP, the code's branch point; (3) on each piece, for every "
    "y < T: W(y) < d_lo. Lemma C gives u <= U and, integrating (s' = u <= U = W'), covered "
    "distance <= W, which is < d_lo before T",
    assumptions="A = other_a_max > 0, 0 <= v_hi <= vc, d_lo > 0; the true state in the box; "
    "vehicles' speed absolutely continuous, u' <= A a.e., 0 <= u <= vc (H: no reversing; vc = "
    "max(lane v_max, v_hi), others.zone_arrival); Lemma C (proofs/README.md)",
    variants={
        "from_v_lo": "(1) the envelope starts from the box's v_lo (the wrong corner)",
        "slow_envelope": "(1) the envelope accelerates with A/2",
        "early_cap": "(1), (2) the envelope reaches the cap at (vc - v_hi)/(2A)",
        "accel_2A": "(3) the 2A envelope (vehicles accelerating with 2A: arrives before T)",
        "half_root": "(3) T_acc with sqrt(u^2 + A d) (the factor 2 under the root dropped)",
        "k1": "(3) the cruising form with (vc - u)^2/(A vc) (factor 2 dropped: too late)",
    },
)
def arrival_lower_bound(variant: str | None) -> Outcome:
    pieces = _arrival_envelope(variant)

    def base(env: Z3Env) -> list[Any]:
        u, vc, Ao, vlo = env(T.u), env(T.vc), env(T.Ao), env(T.vl)
        return [Ao > 0, u >= 0, u <= vc, vc > 0, vlo >= 0, vlo <= u]

    def speed(p: Piece, env: Z3Env) -> tuple[list[Any], Any]:
        uu, du = z3.Reals("u_true du_true")
        # Lemma C's hypothesis on this piece: where u > U (E = U - u < 0), E' >= 0
        barrier = z3.Implies(uu > env(p.v), env(sp.diff(p.v, t)) - du >= 0)
        return [du <= env(T.Ao), uu >= 0, uu <= env(T.vc)], barrier

    def final(p: Piece, env: Z3Env) -> tuple[list[Any], Any]:
        dd = env(T.d)
        return [dd > 0, env(t) >= 0, env(t) < _arrival_code(env, variant)], env(p.s) < dd

    def start() -> Outcome:
        env = Z3Env()
        u0 = z3.Real("u_true_0")
        return prove(base(env) + [u0 >= 0, u0 <= env(T.u)], env(pieces[0].v.subs(t, 0)) >= u0, env)

    def at_cap() -> Outcome:
        env = Z3Env()
        return prove(base(env), env(pieces[0].s.subs(t, pieces[0].hi)) == env(T.D_CAP), env)

    parts: dict[str, Callable[[], Outcome]] = {"(1) U(0) >= u(0)": start}
    parts.update(piece_checks(pieces, speed, base, "(1) speed"))
    parts["(2) W(tc) = D_CAP"] = at_cap
    parts.update(piece_checks(pieces, final, base, "(3) W < d_lo before T"))
    return prove_all(parts)


@obligation(
    "others.ghost",
    solver="z3",
    statement="a hidden vehicle (front beyond visible_until > 0, speed in [0, lane v_max]) "
    "reaches the zone no sooner than ghost_arrival's visible_until / v_max, which the ghost "
    "attains. Machine-checked: (1) where its speed u exceeds the envelope U = v_max, "
    "U' - u' >= 0 (it cannot: u <= v_max); (2) for every y < T the envelope's distance "
    "v_max y is < visible_until; (3) the ghost, at visible_until driving at v_max, arrives at "
    "T exactly. Lemma C: covered distance <= v_max y",
    assumptions="vl = lane v_max > 0; hidden vehicles obey it, speed absolutely continuous; "
    "visible_until > 0 (<= 0: the ghost is at the zone, arrival 0); Lemma C (proofs/README.md)",
    variants={
        "slow_ghost": "(1) the envelope v_max/2",
        "double": "(2), (3) claims 2 visible_until / v_max",
    },
)
def ghost(variant: str | None) -> Outcome:
    env = Z3Env()
    vis, vl = env(T.vis), env(T.vl)
    tg = env(2 * T.T_GHOST if variant == "double" else T.T_GHOST)
    speed_env = vl / 2 if variant == "slow_ghost" else vl
    y, u, du = z3.Reals("y u du")
    return prove_all(
        {
            "(1) speed": lambda: prove([vl > 0, u >= 0, u <= vl], z3.Implies(u > speed_env, 0 - du >= 0)),
            "(2) before T": lambda: prove([vis > 0, vl > 0, y >= 0, y < tg], vl * y < vis, env),
            "(3) attained": lambda: prove([vis > 0, vl > 0], vl * tg == vis, env),
        }
    )


def f_para_expr(variant: str | None = None) -> sp.Expr:
    if variant == "sign":
        return T.gap + T.vf * T.t + T.b * T.t**2 / 2
    return T.F_PARA


def f_stand_expr(variant: str | None = None) -> sp.Expr:
    if variant == "stand_k1":
        return T.gap + T.vf**2 / T.b
    return T.F_STAND


def _front_sample(rng: random.Random) -> dict[sp.Symbol, sp.Rational]:
    return {
        T.gap: sp.Rational(rng.randint(-20, 80), 3),
        T.vf: sp.Rational(rng.randint(0, 40), 3),
        T.b: sp.Rational(rng.randint(1, 40), 4),
        t: sp.Rational(rng.randint(0, 30), 7),
    }


@obligation(
    "others.front_worst",
    solver="z3+sympy",
    statement="the worst-case front vehicle (at gap_lo, speed v_lo, braking b to standstill) is "
    "the furthest back admissible one, and front_position's forms bound it: the speed envelope "
    "V = max(v_lo - b t, 0) starts at v_lo <= the true speed, and where w < V, V > 0 (w >= 0) so "
    "V' = -b <= w' (1); sympy integrates V piece by piece from gap_lo into F_PARA before v/b "
    "and F_STAND after (2); z3: the parabola is below the worst position at every t >= 0, and "
    "the worst position is nondecreasing in gap_lo and v_lo (3). Lemma C: w >= V, then x_f >= F",
    assumptions="b = front_b_max > 0, v_lo >= 0, t >= 0; the front vehicle's speed w absolutely "
    "continuous, w' >= -b a.e., w >= 0 (no reversing), w(0) >= v_lo, x_f(0) >= gap_lo; Lemma C",
    variants={
        "from_v_hi": "(1) the envelope starts from the box's v_hi (the wrong corner)",
        "brake_half": "(1) the envelope brakes with b/2",
        "sign": "(2), (3) gap + v t + b t^2/2 (braking sign flipped)",
        "stand_k1": "(2) the standstill position gap + v^2/b (factor 2 dropped)",
        "monotone_reversed": "(3) claims the worst position nonincreasing in v_lo",
    },
)
def front_worst(variant: str | None) -> Outcome:
    b, vlo, vhi = T.b, T.vf, sp.Symbol("v_hi", real=True)
    decel = b / 2 if variant == "brake_half" else b
    start_speed = vhi if variant == "from_v_hi" else vlo
    phases = [("braking", vlo / b, "free", 0), ("standing", sp.oo, "stand", 0)]
    pieces = integrate_phases(vlo, -b, phases, s0=T.gap)
    env = Z3Env()
    g, vf, bb, tt = env(T.gap), env(T.vf), env(T.b), env(T.t)
    para = env(f_para_expr(variant))
    w0, w, dw, V, dV, g2, vf2 = z3.Reals("w0 w dw V dV gap2 vf2")
    dom = [bb > 0, vf >= 0, tt >= 0]

    def worst(gg: Any, vv: Any) -> Any:
        return z3.If(tt <= vv / bb, gg + vv * tt - bb * tt * tt / 2, gg + vv * vv / (2 * bb))

    mono = [g <= g2, vf2 <= vf, vf2 >= 0] if variant == "monotone_reversed" else [g <= g2, vf <= vf2]
    return prove_all(
        {
            "(1) V(0) <= w(0)": lambda: prove(dom + [env(vhi) >= vf, w0 >= vf], env(start_speed) <= w0, env),
            "(1) speed": lambda: prove(
                dom + [w >= 0, dw >= -bb, V >= 0, dV == z3.If(V > 0, -env(decel), 0)],
                z3.Implies(w < V, dw - dV >= 0),
                env,
            ),
            "(2) position [braking]": lambda: sym_identity(
                pieces[0].s.subs(t, T.t), f_para_expr(variant), _front_sample
            ),
            "(2) position [standing]": lambda: sym_identity(
                pieces[1].s, f_stand_expr(variant), _front_sample
            ),
            "(3) the parabola is below": lambda: prove(dom, para <= worst(g, vf), env),
            "(3) monotone in gap_lo, v_lo": lambda: prove(dom + mono, worst(g, vf) <= worst(g2, vf2), env),
        }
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


@obligation(
    "others.perception_box",
    solver="z3",
    statement="perception_box's k-sigma box [d - k sd, d + k sd] x [max(0, v - k sv), v + k sv] "
    "holds every true state within k sigma of the measurement (H: the truncation k); the "
    "clip of v_lo at 0 drops no true state since vehicles do not reverse (true speed >= 0). "
    "Its worst corner for arrivals is (d_lo, v_hi) (others.arrival_monotone); the float "
    "bounds are rounded outward (tests/test_proofs_drift.py::test_perception_box_is_outward)",
    assumptions="sd, sv >= 0, k >= 0; |d_true - d| <= k sd, |v_true - v| <= k sv, v_true >= 0",
    variants={
        "sigma_without_k": "the box d +- sd, v +- sv (k dropped)",
        "clip_at_v": "v_lo clipped at the measured v (max(v, v - k sv))",
    },
)
def perception_box(variant: str | None) -> Outcome:
    d, v, sd, sv, k, dt_, vt = z3.Reals("d v sigma_d sigma_v k d_true v_true")
    kk = 1 if variant == "sigma_without_k" else k
    lo = v if variant == "clip_at_v" else z3.RealVal(0)
    v_lo = z3.If(v - kk * sv > lo, v - kk * sv, lo)
    hyps = [
        sd >= 0,
        sv >= 0,
        k >= 0,
        dt_ - d <= k * sd,
        d - dt_ <= k * sd,
        vt - v <= k * sv,
        v - vt <= k * sv,
        vt >= 0,
    ]
    goal = z3.And(d - kk * sd <= dt_, dt_ <= d + kk * sd, v_lo <= vt, vt <= v + kk * sv)
    return prove(hyps, goal)


@obligation(
    "others.zone_arrival",
    solver="z3",
    statement="verifier.zone_arrival's lower bound on a zone's earliest worst-case arrival: (a) "
    "the cap max(lane v_max, v_hi) is >= the box's v_hi and every speed H or the box allows, "
    "so others.arrival_lower_bound applies with it; (b) the pruning is sound: for d_lo > 0, "
    "T(d_lo, v_hi, cap) >= d_lo / cap (no vehicle arrives sooner than at its cap all the "
    "way), so a track with dn(d_lo / cap) >= best arrives no sooner than best; (c) the loop "
    "keeps best <= the bound of the ghost (others.ghost) and of every track processed (pruned "
    "or not; tracks that have surely left are skipped: others.left_zone), so by induction "
    "over the tracks the result is the minimum lower bound",
    assumptions="lane v_max > 0, v_hi >= 0, A > 0; H: true speeds <= lane v_max; the box's speeds <= v_hi",
    variants={
        "cap_lane_only": "(a) the cap taken as the lane's v_max even when v_hi exceeds it",
        "prune_with_v_hi": "(b) pruned when d_lo / v_hi >= best",
        "max_not_min": "(c) best updated with the larger bound",
    },
)
def zone_arrival(variant: str | None) -> Outcome:
    vl, vhi, u0, u, cap = z3.Reals("lane_vmax v_hi u0 u cap")
    cap_def = cap == (vl if variant == "cap_lane_only" else z3.If(vl >= vhi, vl, vhi))

    def pruning() -> Outcome:
        env = Z3Env()
        d, uu, vc = env(T.d), env(T.u), env(T.vc)
        code = _arrival_code(env, None)
        prune = d / uu if variant == "prune_with_v_hi" else d / vc
        return prove(_arr_dom(env) + [d > 0, uu > 0], code >= prune, env)

    best, best2, Ti, Tn, bnd = z3.Reals("best best_next T_i T_new prune_bound")
    pruned = z3.Bool("pruned")
    update = z3.If(best >= Tn, best, Tn) if variant == "max_not_min" else z3.If(best <= Tn, best, Tn)
    loop = [best <= Ti, bnd <= Tn, pruned == (bnd >= best), best2 == z3.If(pruned, best, update)]
    return prove_all(
        {
            "(a) the cap": lambda: prove(
                [vl > 0, vhi >= 0, u0 >= 0, u0 <= vhi, u >= 0, z3.Or(u <= vl, u <= vhi), cap_def],
                z3.And(vhi <= cap, u0 <= cap, u <= cap),
            ),
            "(b) pruning": pruning,
            "(c) the loop invariant": lambda: prove(loop, z3.And(best2 <= Ti, best2 <= Tn, best2 <= best)),
        }
    )
