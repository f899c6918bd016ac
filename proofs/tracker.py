"""The stateful shield (``shield.tracker``, DESIGN.md "Tracking across steps"): the formulas the
tracker propagates with, and the composition that makes it keep the promise.

Terms (sympy, used by the obligations and lambdified by ``tests/test_tracker_props.py``):
``REACH_BELOW`` / ``REACH_CAPPED``, the distance the worst case of H covers in ``dt`` from
``v_hi = u`` accelerating at ``A`` up to ``vc`` (``tracker.reach_distance``); ``TRAVEL_BRAKING`` /
``TRAVEL_STOPPED``, the distance the worst-case front vehicle covers in ``dt`` braking at ``b``
from ``v_lo = vf`` (``kinematics.front_position`` at ``dt``, which ``tracker.front_box_after``
uses). They live here, not in ``proofs/terms.py``, because they are the tracker's alone.

Histories. The claims about "every admissible history" rest on the comparison lemma (Lemma C
of proofs/README.md): for absolutely continuous ``x``, ``y`` on ``[0, T]`` with ``x(0) <= y(0)``
and ``x' <= y'`` almost everywhere where ``x > y``, ``x <= y`` on ``[0, T]`` (if ``x > y``
somewhere, take the last time before it with ``x = y``: on the interval after it ``x' <= y'``,
so ``x - y`` cannot grow, a contradiction). The envelope is explicit (its pieces integrated by
sympy); z3 checks the lemma's hypothesis on each piece with the time a free variable, and the
inequality the claim needs. Every part has a wrong variant that changes the claim.
"""

from __future__ import annotations

import random
from collections.abc import Callable
from fractions import Fraction
from typing import Any

import sympy as sp
import z3

from .core import Outcome, obligation, prove, prove_all, sym_identity

u, vc, Ao, h, x = sp.symbols("u vc Ao h x", real=True)  # v_hi, cap, other_a_max, dt
vf, b = sp.symbols("vf b", real=True)  # front v_lo, front_b_max
TC = (vc - u) / Ao  # the worst case reaches its cap
REACH_BELOW = u * h + Ao * h**2 / 2  # A dt <= vc - u: below the cap all step
REACH_CAPPED = vc * h - (vc - u) ** 2 / (2 * Ao)  # A dt > vc - u
TF = vf / b  # the worst-case front vehicle stops
TRAVEL_BRAKING = vf * h - b * h**2 / 2  # vf >= b dt: still moving at dt
TRAVEL_STOPPED = vf**2 / (2 * b)  # vf < b dt: stopped within the step


def reach_terms(variant: str | None = None) -> tuple[sp.Expr, sp.Expr]:
    if variant == "no_accel":
        return u * h, u * h
    if variant == "cap_sign":
        return REACH_BELOW, vc * h + (vc - u) ** 2 / (2 * Ao)
    return REACH_BELOW, REACH_CAPPED


def travel_terms(variant: str | None = None) -> tuple[sp.Expr, sp.Expr]:
    if variant == "no_braking":
        return vf * h, vf * h
    return TRAVEL_BRAKING, TRAVEL_STOPPED


def _rational_sample(rng: random.Random) -> dict[sp.Symbol, sp.Rational]:
    return {
        u: sp.Rational(rng.randint(0, 40), 3),
        vc: sp.Rational(rng.randint(41, 90), 3),
        Ao: sp.Rational(rng.randint(1, 12), 4),
        h: sp.Rational(rng.randint(1, 30), 7),
        vf: sp.Rational(rng.randint(1, 40), 3),
        b: sp.Rational(rng.randint(1, 40), 4),
    }


def _z(e: Any, names: dict[str, Any]) -> Any:
    """A sympy term (no square roots) as a z3 expression, each symbol replaced by the z3
    expression ``names[symbol name]``; rationals exact."""
    e = sp.sympify(e)
    if isinstance(e, sp.Symbol):
        return names[str(e)]
    if e.is_Rational:
        return z3.RealVal(Fraction(int(e.p), int(e.q)))
    if isinstance(e, sp.Add | sp.Mul):
        parts = [_z(a, names) for a in e.args]
        out = parts[0]
        for p in parts[1:]:
            out = out + p if isinstance(e, sp.Add) else out * p
        return out
    if isinstance(e, sp.Pow) and e.args[1].is_Integer:
        base, n = _z(e.args[0], names), int(e.args[1])
        out = base
        for _ in range(abs(n) - 1):
            out = out * base
        return out if n > 0 else 1 / out
    raise TypeError(f"_z: unsupported term {e!r}")


def _reals(*names: str) -> dict[str, Any]:
    return {n: z3.Real(n) for n in names}


def _reach_z3(r: dict[str, Any], uu: Any, cc: Any, hh: Any, variant: str | None = None) -> Any:
    """``reach_distance``'s exact value for speed ``uu``, cap ``cc`` over ``hh`` (z3)."""
    below, capped = reach_terms(variant)
    env = {"u": uu, "vc": cc, "Ao": r["Ao"], "h": hh}
    return z3.If(r["Ao"] * hh <= cc - uu, _z(below, env), _z(capped, env))


def _worst_distance(r: dict[str, Any], uu: Any, cc: Any, tt: Any) -> Any:
    """W(t): the distance the worst case of H covers by time ``tt`` (accelerate at A to the
    cap, then cruise); ``W(dt) = reach`` by ``tracker.reach_distance``."""
    return _reach_z3(r, uu, cc, tt)


@obligation(
    "tracker.reach_distance",
    solver="z3+sympy",
    statement="the distance tracker.reach_distance bounds is the maximum over admissible histories: "
    "a vehicle starting at a speed <= v_hi = u, accelerating with at most A, its speed in [0, vc], "
    "covers in dt = h at most u h + A h^2/2 when A h <= vc - u, else vc h - (vc - u)^2/(2A), and "
    "the worst case (accelerate at A to vc, then cruise) covers exactly that. Machine-checked: "
    "(1) sympy integrates the envelope U = u + A t until tc = (vc - u)/A, then vc, to each closed "
    "form (the branch tc >= h being the code's A h <= vc - u); (2) Lemma C's hypothesis on each "
    "piece, t free: U(0) = u >= the speed at 0, and where the speed exceeds U its derivative is "
    "<= U' (<= A on the ramp; above vc impossible on the cruise); (3) the worst case is "
    "admissible (U <= vc, U' <= A); (4) the uncapped form bounds the capped one, so the code may "
    "use it whenever the branch is uncertain",
    assumptions="A = other_a_max > 0, h = dt > 0, 0 <= u <= vc; speeds absolutely continuous, "
    "acceleration <= A a.e. (H), no reversing; Lemma C (module docstring)",
    variants={
        "no_accel": "(1) the reach u h (the acceleration term dropped)",
        "cap_sign": "(1) the capped form vc h + (vc - u)^2/(2A) (its sign flipped)",
        "early_cap": "(2) an envelope that reaches the cap at (vc - u)/(2A)",
    },
)
def reach_distance(variant: str | None) -> Outcome:
    below, capped = reach_terms(variant)
    tc = TC / 2 if variant == "early_cap" else TC

    def sample(rng: random.Random) -> dict[sp.Symbol, sp.Rational]:
        p = _rational_sample(rng)
        p[h] = min(p[h], (p[vc] - p[u]) / p[Ao] / 2) if rng.random() < 0.5 else p[h]
        return p

    def sample_capped(rng: random.Random) -> dict[sp.Symbol, sp.Rational]:
        p = _rational_sample(rng)
        p[h] = (p[vc] - p[u]) / p[Ao] + p[h]
        return p

    integral_below = sp.integrate(u + Ao * x, (x, 0, h))
    integral_capped = sp.integrate(u + Ao * x, (x, 0, TC)) + vc * (h - TC)
    r = _reals("u", "vc", "Ao", "h", "t", "w", "dw", "w0")
    dom = [r["Ao"] > 0, r["h"] > 0, r["u"] >= 0, r["u"] <= r["vc"]]
    t_, w, dw, w0 = r["t"], r["w"], r["dw"], r["w0"]
    tcz = _z(tc, r)

    def ramp_barrier() -> Outcome:  # on [0, tc): U = u + A t, U' = A
        env_u = r["u"] + r["Ao"] * t_
        hyp = [*dom, t_ >= 0, t_ < tcz, dw <= r["Ao"], w >= 0, w <= r["vc"]]
        return prove(hyp, z3.Implies(w > env_u, r["Ao"] - dw >= 0))

    def cruise_barrier() -> Outcome:  # on [tc, oo): U = its value at tc (vc at the true cap), U' = 0
        env_u = r["u"] + r["Ao"] * tcz
        hyp = [*dom, t_ >= tcz, dw <= r["Ao"], w >= 0, w <= r["vc"]]
        return prove(hyp, z3.Implies(w > env_u, 0 - dw >= 0))

    def admissible() -> Outcome:
        env_u = z3.If(t_ < tcz, r["u"] + r["Ao"] * t_, r["vc"])
        return prove([*dom, t_ >= 0], z3.And(env_u <= r["vc"], env_u >= 0))

    parts: list[Callable[[], Outcome]] = [
        lambda: sym_identity(integral_below, below, sample),
        lambda: sym_identity(integral_capped, capped, sample_capped),
        lambda: prove([*dom, w0 >= 0, w0 <= r["u"]], r["u"] >= w0),
        ramp_barrier,
        cruise_barrier,
        admissible,
        lambda: prove(dom, _z(REACH_CAPPED, r) <= _z(REACH_BELOW, r)),
    ]
    return prove_all(parts)


@obligation(
    "tracker.front_min_travel",
    solver="z3+sympy",
    statement="the front vehicle's minimum travel: starting at a speed >= v_lo = vf, braking with "
    "at most b, never reversing, it covers in dt = h at least vf h - b h^2/2 when vf >= b h, else "
    "vf^2/(2b), and ends no slower than max(0, vf - b h); the worst case (brake at b to "
    "standstill) attains both. So front_box_after's gap_lo' = gap_lo + travel - (ego's "
    "displacement) bounds the rear after the step. Machine-checked: (1) sympy integrates the "
    "envelope L = vf - b t until vf/b, then 0, to each form; (2) Lemma C on each piece, t free: "
    "L(0) <= the speed at 0; where the speed is below L, its derivative is >= L' = -b (the "
    "standing piece: L = 0 <= the speed); (3) the braking parabola bounds the stopped form "
    "below (kinematics.front_position's uncertain branch); (4) the gap after the step",
    assumptions="b = front_b_max > 0, h = dt > 0, vf >= 0; the front vehicle's speed absolutely "
    "continuous, >= 0, its derivative >= -b a.e. (H); Lemma C (module docstring)",
    variants={
        "no_braking": "(1) the travel vf h (the front vehicle never brakes)",
        "soft_envelope": "(2) an envelope braking at b/2 (not a lower bound: harder braking is admissible)",
    },
)
def front_min_travel(variant: str | None) -> Outcome:
    braking, stopped = travel_terms(variant)

    def sample(rng: random.Random) -> dict[sp.Symbol, sp.Rational]:
        p = _rational_sample(rng)
        p[h] = p[vf] / p[b] * sp.Rational(rng.randint(1, 9), 10)
        return p

    def sample_stopped(rng: random.Random) -> dict[sp.Symbol, sp.Rational]:
        p = _rational_sample(rng)
        p[h] = p[vf] / p[b] + p[h]
        return p

    r = _reals("vf", "b", "h", "t", "w", "dw", "w0", "g", "s", "travel")
    dom = [r["b"] > 0, r["h"] > 0, r["vf"] >= 0]
    t_, w, dw = r["t"], r["w"], r["dw"]

    def braking_barrier() -> Outcome:  # on [0, vf/b): L = vf - b t, L' = -b
        s_ = r["b"] / 2 if variant == "soft_envelope" else r["b"]
        env_now = r["vf"] - s_ * t_
        hyp = [*dom, t_ >= 0, t_ < r["vf"] / s_, dw >= -r["b"], w >= 0]
        return prove(hyp, z3.Implies(w < env_now, dw - (-s_) >= 0))

    def standing_barrier() -> Outcome:  # on [vf/b, oo): L = 0
        hyp = [*dom, t_ >= r["vf"] / r["b"], w >= 0, dw >= -r["b"]]
        return prove(hyp, z3.Implies(w < 0, dw >= 0))

    travel = z3.If(r["vf"] >= r["b"] * r["h"], _z(braking, r), _z(stopped, r))
    parts: list[Callable[[], Outcome]] = [
        lambda: sym_identity(sp.integrate(vf - b * x, (x, 0, h)), braking, sample),
        lambda: sym_identity(sp.integrate(vf - b * x, (x, 0, TF)), stopped, sample_stopped),
        lambda: prove([*dom, r["w0"] >= r["vf"]], r["vf"] <= r["w0"]),
        braking_barrier,
        standing_barrier,
        lambda: prove(dom, _z(TRAVEL_BRAKING, r) <= _z(TRAVEL_STOPPED, r)),
        lambda: prove(
            [*dom, r["travel"] >= travel],  # any admissible travel (by (1), (2))
            r["g"] + r["travel"] - r["s"] >= r["g"] + travel - r["s"],
        ),
    ]
    return prove_all(parts)


@obligation(
    "tracker.occlusion_bound",
    solver="z3",
    statement="the occlusion memory: a vehicle hidden now that was hidden last step too (beyond "
    "last step's returned visible_until V) and drives at most the lane's v_max lies beyond "
    "max(M, V - v_max dt) now, M the measured visible_until (it is hidden: d >= M); and the ghost "
    "there arrives no sooner than last step's ghost less dt: max(M, V - v_max dt)/v_max >= "
    "V/v_max - dt. Machine-checked with the covered distance bounded by v_max dt (Lemma C with "
    "the envelope v_max, as others.ghost)",
    assumptions="vl = lane v_max > 0, h = dt > 0; d_prev >= V; covered distance in [0, vl h]; "
    "hidden now: d >= M",
    variants={
        "no_shift": "claims the vehicle is beyond max(M, V) (the v_max dt dropped)",
        "ghost_no_shift": "claims the ghost arrives no sooner than last step's (the - dt dropped)",
    },
)
def occlusion_bound(variant: str | None) -> Outcome:
    V, M, vl, hh, dprev, cov, dd = z3.Reals("V M vl h d_prev covered d")
    carried = V if variant == "no_shift" else V - vl * hh
    returned = z3.If(carried <= M, M, carried)
    hyp = [vl > 0, hh > 0, dprev >= V, cov >= 0, cov <= vl * hh, dd == dprev - cov, dd >= M]
    true_returned = z3.If(V - vl * hh <= M, M, V - vl * hh)
    shift = 0 if variant == "ghost_no_shift" else hh
    return prove_all(
        [
            lambda: prove(hyp, dd >= returned),
            lambda: prove([vl > 0, hh > 0], true_returned / vl >= V / vl - shift),
        ]
    )


@obligation(
    "tracker.new_id_bound",
    solver="z3",
    statement="the new-id bound: a vehicle measured now under an id that was not in last step's "
    "returned scene was hidden then (beyond V) or it is one of last step's tracks x not measured "
    "now under its own id (its front at >= d_x, its speed <= u_x); so its front is now at >= "
    "min(V - v_max dt, d_x - reach(u_x, vc_x, A, dt)) (reach: tracker.reach_distance's bound, "
    "tracker.reach_distance); an id from another lane is excluded from it (its premise fails)",
    assumptions="vl = lane v_max > 0, A > 0, h = dt > 0, 0 <= u_x <= vc_x; either d_prev >= V and "
    "covered in [0, vl h], or d_prev >= d_x and covered in [0, reach] (tracker.reach_distance)",
    variants={"without_vanished": "claims d >= V - v_max dt (the vanished tracks left out)"},
)
def new_id_bound(variant: str | None) -> Outcome:
    r = _reals("Ao", "u", "vc", "h")
    V, vl, dx, dprev, cov, dd = z3.Reals("V vl d_x d_prev covered d")
    reach = _reach_z3(r, r["u"], r["vc"], r["h"])
    ghost_side = V - vl * r["h"]
    track_side = dx - reach
    bound = (
        ghost_side
        if variant == "without_vanished"
        else z3.If(ghost_side <= track_side, ghost_side, track_side)
    )
    hidden = z3.And(dprev >= V, cov >= 0, cov <= vl * r["h"])
    vanished = z3.And(dprev >= dx, cov >= 0, cov <= reach)
    hyp = [
        vl > 0,
        r["Ao"] > 0,
        r["h"] > 0,
        r["u"] >= 0,
        r["u"] <= r["vc"],
        dd == dprev - cov,
        z3.Or(hidden, vanished),
    ]
    return prove(hyp, dd >= bound)


@obligation(
    "tracker.composition",
    solver="z3",
    statement="tracked successor inside the set the previous box could reach => PSA implies the successor "
    "is PSS. (a) a track's new box (d' >= d - reach, v_hi' <= min(u + A dt, vc), cap vc' <= vc, "
    "as the same id, a hidden track or a new id bounded by it gives): for every t >= 0 with W(u, "
    "vc, t + dt) < d (t + dt before the previous worst case arrives), W(v_hi', vc', t) < d', so "
    "its worst case arrives no sooner than the previous one less dt; (b) the ghost at max(M, V - "
    "v_max dt) and a new id bounded by V - v_max dt likewise against the previous ghost, and the "
    "min over a zone's sources (each new source no sooner than the previous zone arrival less dt)"
    " likewise; (c) the front box after the step (gap' >= gap + travel - s, v_lo' >= max(0, vf - "
    "b dt)): its worst-case rear at every t >= 0 is no closer than the previous worst case's at t"
    " + dt less s; (d) PSS is monotone in those: every leave headway T_arr - T_clear > sg_t and "
    "every front gap F - x > sg_d of the predicted state (PSA) holds on the tracked successor, "
    "the stop margin does not depend on them; (e) the float-drift continuation: margins of the "
    "tracked successor are >= the predicted successor's, so a continuation that kept every "
    "predicted margin >= this state's - 1e-12 and >= its threshold - 1e-9 keeps them on the "
    "tracked one. W(u, vc, t): the worst case's distance (accelerate at A to vc, then cruise)",
    assumptions="A = other_a_max > 0, dt > 0, 0 <= u <= vc, b = front_b_max > 0, vl = lane v_max > 0; "
    "the successor's ego is step_ego's (the tracker checks it within 1e-6; the verifier's margins "
    "are on that ego); tracker.reach_distance, tracker.front_min_travel, tracker.occlusion_bound, "
    "tracker.new_id_bound give the hypotheses",
    variants={
        "no_shift": "(a) claims the new worst case arrives no sooner than the previous one (no - dt)",
        "hidden_as_ghost": "(a) a hidden track returned as a ghost at the measured visibility M "
        "(driving at v_max): claims it arrives no sooner than its own prediction",
        "no_memory": "(b) the ghost at the measured visibility M (no occlusion memory)",
        "front_no_shift": "(c) claims the rear no closer than the previous worst case's (the ego's s dropped "
        "from it)",
        "drift_own": "(e) claims the tracked margins keep this state's own (no 1e-12 allowance)",
    },
)
def composition(variant: str | None) -> Outcome:
    r = _reals("Ao", "u", "vc", "h")
    A_, uu, cc, hh = r["Ao"], r["u"], r["vc"], r["h"]
    t_, dd, d2, u2, c2, M, vl, V = z3.Reals("t d d2 u2 c2 M vl V")
    dom = [A_ > 0, hh > 0, uu >= 0, uu <= cc, t_ >= 0]
    reach = _reach_z3(r, uu, cc, hh)
    before = _worst_distance(r, uu, cc, t_ + hh) < dd  # t + dt is before the previous arrival

    def track_part() -> Outcome:
        u_next = z3.If(uu + A_ * hh <= cc, uu + A_ * hh, cc)
        box = [d2 >= dd - reach, u2 >= 0, u2 <= u_next, c2 >= u2, c2 <= cc]
        if variant == "no_shift":  # the claim without - dt: for t before the previous arrival
            before_now = _worst_distance(r, uu, cc, t_) < dd
            return prove([*dom, *box, before_now], _worst_distance(r, u2, c2, t_) < d2)
        if variant == "hidden_as_ghost":  # the vanished track replaced by a ghost at M (M >= 0)
            hyp = [*dom, vl > 0, vl >= cc, M >= 0, dd - reach >= M, before]
            return prove(hyp, vl * t_ < M)
        return prove([*dom, *box, before], _worst_distance(r, u2, c2, t_) < d2)

    def ghost_part() -> Outcome:
        carried = V - vl * hh
        returned = M if variant == "no_memory" else z3.If(carried <= M, M, carried)
        # t + dt before the previous ghost arrives; a new id's box: d2 >= carried, speeds <= vl
        hyp = [*dom, vl > 0, vl * (t_ + hh) < V, M <= V, d2 >= carried, u2 >= 0, u2 <= c2, c2 <= vl]
        ghost = vl * t_ < returned
        return prove(hyp, z3.And(ghost, _worst_distance(r, u2, c2, t_) < d2))

    def min_part() -> Outcome:  # a zone's arrival is the min over its sources
        n1, n2, o1, o2 = z3.Reals("new1 new2 old1 old2")
        least = z3.If(o1 <= o2, o1, o2)
        hyp = [hh > 0, n1 >= least - hh, n2 >= least - hh]
        return prove(hyp, z3.If(n1 <= n2, n1, n2) >= least - hh)

    def front_part() -> Outcome:
        f = _reals("vf", "b", "h")
        vv, bb, hf = f["vf"], f["b"], f["h"]
        g, s, g2, v2, tt = z3.Reals("g s g2 v2 tf")
        travel = z3.If(vv >= bb * hf, vv * hf - bb * hf * hf / 2, vv * vv / (2 * bb))
        ego_moved = 0 if variant == "front_no_shift" else s

        def rear(gg: Any, v0: Any, time: Any) -> Any:  # the worst case's rear at time
            return gg + z3.If(time <= v0 / bb, v0 * time - bb * time * time / 2, v0 * v0 / (2 * bb))

        hyp = [bb > 0, hf > 0, vv >= 0, tt >= 0, s >= 0, g2 >= g + travel - s, v2 >= 0, v2 >= vv - bb * hf]
        return prove(hyp, rear(g2, v2, tt) >= rear(g, vv, tt + hf) - ego_moved)

    def pss_part() -> Outcome:
        T_pred, T_new, T_clear, sg_t, F_pred, F_new, xe, sg_d = z3.Reals(
            "T_pred T_new T_clear sg_t F_pred F_new x sg_d"
        )
        hyp = [
            sg_t >= 0,
            sg_d >= 0,
            T_new >= T_pred,
            F_new >= F_pred,
            T_pred - T_clear > sg_t,
            F_pred - xe > sg_d,
        ]
        return prove(hyp, z3.And(T_new - T_clear > sg_t, F_new - xe > sg_d))

    def drift_part() -> Outcome:
        m_own, m_pred, m_new, thr = z3.Reals("m_own m_pred m_new thr")
        eps = z3.RealVal("1/1000000000000")
        tol = z3.RealVal("1/1000000000")
        hyp = [m_new >= m_pred, m_pred >= m_own - eps, m_pred >= thr - tol]
        claim = m_new >= m_own if variant == "drift_own" else m_new >= m_own - eps
        return prove(hyp, z3.And(claim, m_new >= thr - tol))

    return prove_all([track_part, ghost_part, min_part, front_part, pss_part, drift_part])
