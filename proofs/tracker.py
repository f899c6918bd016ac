"""The stateful shield (``shield.tracker``, DESIGN.md "Tracking across steps"): the formulas the
tracker propagates with, and the composition that makes it keep the promise.

Terms (sympy, used by the obligations and lambdified by ``tests/test_tracker_props.py``):
``REACH_BELOW`` / ``REACH_CAPPED``, the distance the worst case of H covers in ``dt`` from
``v_hi = u`` accelerating at ``A`` up to ``vc`` (``tracker.reach_distance``); ``TRAVEL_BRAKING`` /
``TRAVEL_STOPPED``, the distance the worst-case front vehicle covers in ``dt`` braking at ``b``
from ``v_lo = vf`` (``kinematics.front_position`` at ``dt``, which ``tracker.front_box_after``
uses). They live here, not in ``proofs/terms.py``, because they are the tracker's alone.

Histories. The claims about "every admissible history" rest on the comparison lemma (Lemma C
of proofs/README.md: ``x(0) <= y(0)`` and ``x' <= y'`` almost everywhere where ``x > y`` give
``x <= y``). The envelope is explicit (its pieces integrated by sympy); z3 checks the lemma's
hypothesis on each piece with the time a free variable (as an implication, so that a piece
where it cannot apply proves rather than reads as vacuous), and the inequality the claim needs.
Every part is named and refuted by a named wrong variant that changes the claim.
"""

from __future__ import annotations

import random
from collections.abc import Callable, Mapping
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
    "form (the branch tc >= h being the code's A h <= vc - u); (2) Lemma C's hypothesis, t free: "
    "U(0) = u >= the speed at 0; on the ramp, where the speed exceeds U, its derivative is <= U' "
    "= A; on the cruise likewise (U' = 0: it cannot exceed vc); (3) the worst case is admissible "
    "(0 <= U <= vc); (4) the uncapped form bounds the capped one, so the code may use it whenever "
    "the branch is uncertain",
    assumptions="A = other_a_max > 0, h = dt > 0, 0 <= u <= vc; speeds absolutely continuous, "
    "acceleration <= A a.e. (H), no reversing; Lemma C",
    variants={
        "no_accel": "(1) the reach u h (the acceleration term dropped)",
        "cap_sign": "(1) the capped form vc h + (vc - u)^2/(2A) (its sign flipped)",
        "from_half": "(2) an envelope that starts at u/2",
        "slow_envelope": "(2) an envelope that accelerates at A/2",
        "early_cap": "(2) an envelope that reaches the cap at (vc - u)/(2A)",
        "late_cap": "(3) an envelope that reaches the cap at 2 (vc - u)/A (it overshoots vc)",
        "capped_bounds": "(4) claims the capped form bounds the uncapped one",
    },
)
def reach_distance(variant: str | None) -> Outcome:
    below, capped = reach_terms(variant)
    tc = TC / 2 if variant == "early_cap" else 2 * TC if variant == "late_cap" else TC
    start = u / 2 if variant == "from_half" else u
    slope = Ao / 2 if variant == "slow_envelope" else Ao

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
    tcz, u0, slz = _z(tc, r), _z(start, r), _z(slope, r)

    def ramp(tt: Any) -> Any:  # the envelope's speed on its ramp
        return u0 + slz * tt

    def ramp_barrier() -> Outcome:  # on [0, tc): U = u0 + slope t
        hyp = [*dom, t_ >= 0, t_ < tcz, dw <= r["Ao"], w >= 0, w <= r["vc"]]
        return prove(hyp, z3.Implies(w > ramp(t_), slz - dw >= 0))

    def cruise_barrier() -> Outcome:  # on [tc, oo): U = its value at tc, U' = 0
        hyp = [*dom, t_ >= tcz, dw <= r["Ao"], w >= 0, w <= r["vc"]]
        return prove(hyp, z3.Implies(w > ramp(tcz), 0 - dw >= 0))

    def admissible() -> Outcome:
        env_u = z3.If(t_ < tcz, ramp(t_), ramp(tcz))
        return prove([*dom, t_ >= 0], z3.And(env_u <= r["vc"], env_u >= 0))

    uncapped, capped_z = _z(REACH_BELOW, r), _z(REACH_CAPPED, r)
    parts: Mapping[str, Callable[[], Outcome]] = {
        "(1) integral below the cap": lambda: sym_identity(integral_below, below, sample),
        "(1) integral capped": lambda: sym_identity(integral_capped, capped, sample_capped),
        "(2) U(0) >= speed(0)": lambda: prove([*dom, w0 >= 0, w0 <= r["u"]], u0 >= w0),
        "(2) ramp": ramp_barrier,
        "(2) cruise": cruise_barrier,
        "(3) admissible": admissible,
        "(4) uncapped bounds capped": lambda: prove(
            dom, (uncapped <= capped_z) if variant == "capped_bounds" else (capped_z <= uncapped)
        ),
    }
    return prove_all(parts)


@obligation(
    "tracker.front_min_travel",
    solver="z3+sympy",
    statement="the front vehicle's minimum travel: starting at a speed >= v_lo = vf, braking with "
    "at most b, never reversing, it covers in dt = h at least vf h - b h^2/2 when vf >= b h, else "
    "vf^2/(2b), and ends no slower than max(0, vf - b h); the worst case (brake at b to "
    "standstill) attains both. So front_box_after's gap_lo' = gap_lo + travel - (the ego's "
    "displacement) bounds the rear after the step. Machine-checked: (1) sympy integrates the "
    "envelope L = vf - b t until vf/b, then 0, to each form; (2) Lemma C, t free: L(0) <= the "
    "speed at 0; while braking, where the speed is below L its derivative is >= L' = -b; "
    "standing, where the speed is below L = 0 (impossible) likewise; (3) the braking parabola "
    "bounds the stopped form below (kinematics.front_position's uncertain branch)",
    assumptions="b = front_b_max > 0, h = dt > 0, vf >= 0; the front vehicle's speed absolutely "
    "continuous, >= 0, its derivative >= -b a.e. (H); Lemma C",
    variants={
        "no_braking": "(1) the travel vf h (the front vehicle never brakes)",
        "from_double": "(2) an envelope that starts at 2 vf",
        "soft_envelope": "(2) an envelope braking at b/2 (harder braking is admissible)",
        "creeps": "(2) an envelope that moves off again after its stop, at b",
        "parabola_above": "(3) claims the parabola bounds the stopped form above",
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

    r = _reals("vf", "b", "h", "t", "w", "dw", "w0")
    dom = [r["b"] > 0, r["h"] > 0, r["vf"] >= 0]
    t_, w, dw = r["t"], r["w"], r["dw"]
    start = 2 * r["vf"] if variant == "from_double" else r["vf"]
    slope = r["b"] / 2 if variant == "soft_envelope" else r["b"]
    t_stop = start / slope

    def braking_barrier() -> Outcome:  # on [0, t_stop): L = start - slope t, L' = -slope
        hyp = [*dom, t_ >= 0, t_ < t_stop, dw >= -r["b"], w >= 0]
        return prove(hyp, z3.Implies(w < start - slope * t_, dw + slope >= 0))

    def standing_barrier() -> Outcome:  # on [t_stop, oo): L = 0 (creeps: b (t - t_stop), L' = b)
        rate = r["b"] if variant == "creeps" else z3.RealVal(0)
        hyp = [*dom, t_ >= t_stop, w >= 0, dw >= -r["b"]]
        return prove(hyp, z3.Implies(w < rate * (t_ - t_stop), dw - rate >= 0))

    para, stand = _z(TRAVEL_BRAKING, r), _z(TRAVEL_STOPPED, r)
    parts: Mapping[str, Callable[[], Outcome]] = {
        "(1) integral braking": lambda: sym_identity(sp.integrate(vf - b * x, (x, 0, h)), braking, sample),
        "(1) integral stopped": lambda: sym_identity(
            sp.integrate(vf - b * x, (x, 0, TF)), stopped, sample_stopped
        ),
        "(2) L(0) <= speed(0)": lambda: prove([*dom, r["w0"] >= r["vf"]], start <= r["w0"]),
        "(2) braking": braking_barrier,
        "(2) standing": standing_barrier,
        "(3) parabola below": lambda: prove(
            dom, (stand <= para) if variant == "parabola_above" else (para <= stand)
        ),
    }
    return prove_all(parts)


@obligation(
    "tracker.occlusion_bound",
    solver="z3",
    statement="the occlusion memory: a vehicle hidden now that was hidden last step too (beyond "
    "last step's returned visible_until V) and drives at most the lane's v_max lies beyond "
    "max(M, V - v_max dt) now, M the measured visible_until (it is hidden: d >= M); and the ghost "
    "there arrives no sooner than last step's ghost less dt: max(M, V - v_max dt)/v_max >= "
    "V/v_max - dt. The covered distance is bounded by v_max dt (Lemma C with the envelope v_max, "
    "as others.ghost)",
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
        {
            "the vehicle is beyond the returned visibility": lambda: prove(hyp, dd >= returned),
            "the ghost there arrives no sooner than the last one less dt": lambda: prove(
                [vl > 0, hh > 0], true_returned / vl >= V / vl - shift
            ),
        }
    )


@obligation(
    "tracker.new_id_bound",
    solver="z3",
    statement="the new-id bound: a vehicle measured now under an id that was not in last step's "
    "returned scene was hidden then (beyond V) or it is one of last step's tracks x not measured "
    "now under its own id (its front at >= d_x, its speed <= u_x); so its front is now at >= "
    "min(V - v_max dt, d_x - reach(u_x, vc_x, A, dt)) (the reach bounds its distance: "
    "tracker.reach_distance)",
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
    least = z3.If(ghost_side <= track_side, ghost_side, track_side)
    bound = ghost_side if variant == "without_vanished" else least
    hidden = z3.And(dprev >= V, cov >= 0, cov <= vl * r["h"])
    vanished = z3.And(dprev >= dx, cov >= 0, cov <= reach)
    hyp = [vl > 0, r["Ao"] > 0, r["h"] > 0, r["u"] >= 0, r["u"] <= r["vc"], dd == dprev - cov]
    return prove([*hyp, z3.Or(hidden, vanished)], dd >= bound)


@obligation(
    "tracker.composition",
    solver="z3",
    statement="tracked successor inside the set the previous box could reach => PSA implies the "
    "successor is PSS, and the float-drift continuation carries over. Machine-checked, with W(u, "
    "vc, t) the worst case's distance by t (accelerate at A to vc, then cruise): (a) a track's new "
    "box (d' >= d - reach, v_hi' <= min(u + A dt, vc), cap vc' <= vc: the same id, a hidden "
    "track, or a new id bounded by it) has W(v_hi', vc', t) < d' for every t >= 0 with W(u, vc, t "
    "+ dt) < d, i.e. it arrives no sooner than the previous worst case less dt (three cases: the "
    "previous worst case below its cap at t + dt, capped by then but not within the step, capped "
    "within the step); (b) the ghost at max(M, V - v_max dt) and a new id bounded by V - v_max dt "
    "likewise against the previous ghost; (c) the minimum over a zone's sources (each no sooner "
    "than the previous zone arrival less dt) likewise; (d) the front box after the step (gap' >= "
    "gap + travel - s, v_lo' >= max(0, vf - b dt)): its worst-case rear at every t >= 0 is no "
    "closer than the previous worst case's at t + dt less s. So the tracked successor is a "
    "consistent next observation (arrivals >= those PSA predicted, the front no closer), and "
    "step.recursive_feasibility's (C) (a consistent observation keeps every margin of the "
    "predicted state: PSA => PSS) and (D) (the float-drift continuation) apply to it; the "
    "tracker's own outward rounding moves a bound by at most 1e-12 relative (tests/"
    "test_tracker_props.py), within (D)'s allowance of 1e-12 (1 + scale) per step",
    assumptions="A = other_a_max > 0, dt > 0, 0 <= u <= vc, b = front_b_max > 0, vl = lane v_max > 0; "
    "the successor's ego is step_ego's (the tracker checks it within 1e-6; the verifier's margins "
    "are on that ego); tracker.reach_distance, tracker.front_min_travel, tracker.occlusion_bound, "
    "tracker.new_id_bound give the hypotheses; step.recursive_feasibility (C), (D)",
    variants={
        "no_shift": "(a) claims the new worst case arrives no sooner than the previous one (no - dt)",
        "hidden_as_ghost": "(a) a hidden track returned as a ghost at the measured visibility M "
        "(driving at v_max): claims it arrives no sooner than its own prediction less dt",
        "no_memory": "(b) the ghost at the measured visibility M (no occlusion memory)",
        "min_no_shift": "(c) claims the zone's minimum no sooner than the previous one (no - dt)",
        "front_no_shift": "(d) claims the rear no closer than the previous worst case's (the ego's "
        "displacement dropped)",
    },
)
def composition(variant: str | None) -> Outcome:
    r = _reals("Ao", "u", "vc", "h")
    A_, uu, cc, hh = r["Ao"], r["u"], r["vc"], r["h"]
    t_, dd, d2, u2, c2, M, vl, V = z3.Reals("t d d2 u2 c2 M vl V")
    dom = [A_ > 0, hh > 0, uu >= 0, uu <= cc, t_ >= 0]
    reach = _reach_z3(r, uu, cc, hh)
    tc = (cc - uu) / A_
    cases = {
        "below the cap at t + dt": [tc >= t_ + hh],
        "capped by t + dt, not within the step": [tc < t_ + hh, tc >= hh],
        "capped within the step": [tc < hh],
    }

    def track_case(case: list[Any]) -> Callable[[], Outcome]:
        def run() -> Outcome:
            u_next = z3.If(uu + A_ * hh <= cc, uu + A_ * hh, cc)
            box = [d2 >= dd - reach, u2 >= 0, u2 <= u_next, c2 >= u2, c2 <= cc]
            when = t_ if variant == "no_shift" else t_ + hh  # no_shift: before the previous arrival
            before = _worst_distance(r, uu, cc, when) < dd
            if variant == "hidden_as_ghost":  # the vanished track replaced by a ghost at M >= 0
                hyp = [*dom, *case, vl > 0, vl >= cc, M >= 0, dd - reach >= M, before]
                return prove(hyp, vl * t_ < M)
            return prove([*dom, *case, *box, before], _worst_distance(r, u2, c2, t_) < d2)

        return run

    def ghost_part() -> Outcome:
        carried = V - vl * hh
        returned = M if variant == "no_memory" else z3.If(carried <= M, M, carried)
        # t + dt before the previous ghost arrives; a new id's box: d2 >= carried, speeds <= vl
        hyp = [*dom, vl > 0, vl * (t_ + hh) < V, M <= V, d2 >= carried, u2 >= 0, u2 <= c2, c2 <= vl]
        return prove(hyp, z3.And(vl * t_ < returned, _worst_distance(r, u2, c2, t_) < d2))

    def min_part() -> Outcome:
        n1, n2, o1, o2 = z3.Reals("new1 new2 old1 old2")
        least = z3.If(o1 <= o2, o1, o2)
        shift = 0 if variant == "min_no_shift" else hh
        hyp = [hh > 0, n1 >= least - hh, n2 >= least - hh]
        return prove(hyp, z3.If(n1 <= n2, n1, n2) >= least - shift)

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

    parts: dict[str, Callable[[], Outcome]] = {f"(a) {k}": track_case(c) for k, c in cases.items()}
    parts["(b) ghost and new id"] = ghost_part
    parts["(c) minimum over sources"] = min_part
    parts["(d) front vehicle"] = front_part
    return prove_all(parts)
