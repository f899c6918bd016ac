"""Ego kinematics: the phases of shield.dynamics.run, their event times and phase orders."""

from __future__ import annotations

import random

import sympy as sp
import z3

from . import terms as T
from .core import Outcome, _part, exact_fact, obligation, prove, prove_all, sym_identity

t1, t2 = sp.symbols("t1 t2", real=True)
s0 = sp.Symbol("s0", real=True)


def _rand_point(rng: random.Random, *syms: sp.Symbol) -> dict[sp.Symbol, sp.Rational]:
    return {s: sp.Rational(rng.randint(1, 97), rng.randint(1, 13)) for s in syms}


@obligation(
    "ego.phase_ode",
    solver="sympy",
    statement="each phase's closed form solves s' = v, v' = a, a' = j: the free phase "
    "(s = v0 t + a0 t^2/2 + j t^3/6), the pinned phase (s' = v_max, v' = 0, the acceleration "
    "state follows j) and the standing phase (s' = v = a = 0)",
    assumptions="none (identities of polynomials in t)",
    variants={
        "k2": "s = v0 t + a0 t^2/2 + j t^3/2 (factorial dropped)",
        "v_k1": "v = v0 + a0 t + j t^2 (the 1/2 dropped)",
        "a_sign": "a = a0 - j t",
        "time_shift": "the forms evaluated at t - 1 (a wrong time origin)",
        "pinned_accelerates": "pinned: s = s0 + v_max t + a t^2/2 (the limiter ignored in s)",
        "pinned_acc_frozen": "pinned: the acceleration state frozen (a' = 0)",
    },
)
def phase_ode(variant: str | None) -> Outcome:
    tt = T.t - 1 if variant == "time_shift" else T.t  # a wrong time origin
    s = T.phase_s(T.v, T.a, T.j, tt)
    if variant == "k2":
        s = T.v * tt + T.a * tt**2 / 2 + T.j * tt**3 / 2
    vv = T.phase_v(T.v, T.a, T.j, tt)
    if variant == "v_k1":
        vv = T.v + T.a * tt + T.j * tt**2
    aa = T.phase_a(T.a, -T.j if variant == "a_sign" else T.j, tt)
    smp = lambda r: _rand_point(r, T.v, T.a, T.j, T.t)  # noqa: E731
    pin_s = s0 + T.VMAX * T.t + (T.a * T.t**2 / 2 if variant == "pinned_accelerates" else 0)
    pin_acc = T.a + (0 if variant == "pinned_acc_frozen" else T.j) * T.t
    return prove_all(
        {
            "s' = v": lambda: sym_identity(sp.diff(s, T.t), vv, smp),
            "v' = a": lambda: sym_identity(sp.diff(vv, T.t), aa, smp),
            "a' = j": lambda: sym_identity(sp.diff(aa, T.t), T.j, smp),
            "initial values": lambda: sym_identity(
                s.subs(T.t, 0) ** 2 + (vv.subs(T.t, 0) - T.v) ** 2 + (aa.subs(T.t, 0) - T.a) ** 2,
                sp.Integer(0),
                smp,
            ),
            "pinned: s'' = 0": lambda: sym_identity(sp.diff(pin_s, T.t, 2), sp.Integer(0), smp),
            "pinned: the acceleration state follows j": lambda: sym_identity(sp.diff(pin_acc, T.t), T.j, smp),
        }
    )


@obligation(
    "ego.phase_flow",
    solver="z3+sympy",
    statement="flow property of one phase: advancing t1 then t2 from the state reached at t1 "
    "equals advancing t1 + t2 (position, speed and acceleration); since the event "
    "polynomials (v, v - v_max, a - bound) from the intermediate state are the shifted ones, "
    "each event comes tau - t1 later from there, and with ego.phase_orders (the next phase "
    "depends only on the state) the flow property holds over every phase order: a maneuver "
    "of one constant jerk is attainable as whole steps of step_ego",
    assumptions="none (identities); across events see ego.events_first_root and "
    "ego.phase_orders: the phase that follows an event is the same from either start",
    variants={
        "stale_a": "the second leg starts from the old acceleration a0 (not a0 + j t1)",
        "linear_stale": "the linear event polynomial not shifted to the intermediate state",
    },
)
def phase_flow(variant: str | None) -> Outcome:
    v1 = T.phase_v(T.v, T.a, T.j, t1)
    a1 = T.phase_a(T.a, T.j, t1)
    if variant == "stale_a":
        a1 = T.a
    smp = lambda r: _rand_point(r, T.v, T.a, T.j, t1, t2)  # noqa: E731
    # events shift: if tau is the first positive root of p0 + p1 x + (j/2) x^2 and
    # 0 < t1 < tau, then tau - t1 is the first positive root of the polynomial from t1
    p0, p1, jz, tau, s1 = z3.Reals("p0 p1 j tau t1")
    q0 = p0 + p1 * s1 + jz * s1 * s1 / 2
    q1 = p1 + jz * s1 if variant != "stale_a" else p1
    root_p = [jz != 0, p0 + p1 * tau + jz * tau * tau / 2 == 0, s1 > 0, s1 < tau]
    other_p = -2 * p1 / jz - tau
    other_q = -2 * q1 / jz - (tau - s1)
    first_p = z3.Or(other_p <= 0, other_p >= tau)
    shifted_root = q0 + q1 * (tau - s1) + jz * (tau - s1) * (tau - s1) / 2 == 0
    lin_shift = q0 if variant == "linear_stale" else q0 + q1 * (tau - s1)
    return prove_all(
        {
            "the first root shifts": lambda: prove(
                root_p + [first_p], z3.And(shifted_root, z3.Or(other_q <= 0, other_q >= tau - s1))
            ),
            "the linear root shifts": lambda: prove(
                [jz == 0, p1 != 0, p0 + p1 * tau == 0, s1 > 0, s1 < tau], lin_shift == 0
            ),
            "position": lambda: sym_identity(
                T.phase_s(T.v, T.a, T.j, t1) + T.phase_s(v1, a1, T.j, t2),
                T.phase_s(T.v, T.a, T.j, t1 + t2),
                smp,
            ),
            "speed": lambda: sym_identity(T.phase_v(v1, a1, T.j, t2), T.phase_v(T.v, T.a, T.j, t1 + t2), smp),
            "acceleration": lambda: sym_identity(T.phase_a(a1, T.j, t2), T.phase_a(T.a, T.j, t1 + t2), smp),
        }
    )


@obligation(
    "ego.first_positive_root",
    solver="z3",
    statement="dynamics.first_positive_root's cancellation-free form: with q = -(p1 + "
    "sign(p1) sqrt(p1^2 - 4 p2 p0))/2, q/p2 and p0/q are roots of p0 + p1 x + p2 x^2, every "
    "real root is one of them, the smaller positive one is the first positive root, and no "
    "real root exists when the discriminant is negative; the degenerate forms (p2 = 0: "
    "-p0/p1; p0 = 0: 0 and -p1/p2) likewise; scaling the coefficients by c > 0 (the code's "
    "power of two against underflow) keeps the roots",
    assumptions="p2 != 0 and p0 != 0 for the main form (the code branches on exact zeros)",
    variants={
        "vieta": "second root q/p0 instead of p0/q",
        "drop_root": "q = -p1/2 (the square root dropped)",
        "largest_root": "the larger positive root chosen",
        "tangent_no_root": "no real root claimed for a zero discriminant (the tangent double root)",
        "p0_zero_root": "for p0 = 0 the roots 0 and p1/p2",
        "linear_sign": "for p2 = 0 the root p0/p1",
        "scale_p1_only": "the rescaling applied to p1 only",
    },
)
def first_positive_root(variant: str | None) -> Outcome:
    p0, p1, p2, x, sq, q, c = z3.Reals("p0 p1 p2 x sq q c")
    disc = p1 * p1 - 4 * p2 * p0
    sgn = z3.If(p1 >= 0, z3.RealVal(1), z3.RealVal(-1))  # copysign(., 0.0) is +
    q_def = q == -p1 / 2 if variant == "drop_root" else q == -(p1 + sgn * sq) / 2
    base = [p2 != 0, p0 != 0, disc >= 0, sq >= 0, sq * sq == disc, q_def]
    r1 = q / p2
    r2 = (q / p0) if variant == "vieta" else (p0 / q)
    poly = lambda y: p0 + p1 * y + p2 * y * y  # noqa: E731
    # the code's choice: the smaller of the positive ones among r1, r2
    pos1, pos2 = r1 > 0, z3.And(q != 0, r2 > 0)
    if variant == "largest_root":
        best = z3.If(z3.And(pos1, z3.Or(z3.Not(pos2), r1 >= r2)), r1, r2)
    else:
        best = z3.If(z3.And(pos1, z3.Or(z3.Not(pos2), r1 <= r2)), r1, r2)
    no_root = disc <= 0 if variant == "tangent_no_root" else disc < 0
    lin = -p0 / p1 if variant != "linear_sign" else p0 / p1
    zero_root = -p1 / p2 if variant != "p0_zero_root" else p1 / p2
    # the rescaling by a power of two: c p(x) has the roots of p(x)
    scaled = c * p0 + (p1 if variant == "scale_p1_only" else c * p1) * x + c * p2 * x * x
    return prove_all(
        {
            "q != 0": lambda: prove(base, q != 0),
            "both are roots": lambda: prove(base, z3.And(poly(r1) == 0, poly(r2) == 0)),
            "every root is one of them": lambda: prove(base + [poly(x) == 0], z3.Or(x == r1, x == r2)),
            "the smallest positive one is chosen": lambda: prove(
                base + [poly(x) == 0, x > 0], z3.And(best > 0, best <= x, poly(best) == 0)
            ),
            "no real root when the discriminant is negative": lambda: prove([p2 != 0, no_root], poly(x) != 0),
            "p0 = 0: the roots 0 and -p1/p2": lambda: prove(
                [p2 != 0, p0 == 0, poly(x) == 0], z3.Or(x == 0, x == zero_root)
            ),
            "p2 = 0: the root -p0/p1": lambda: prove([p2 == 0, p1 != 0, poly(x) == 0], x == lin),
            "rescaling keeps the roots": lambda: prove([c > 0], (scaled == 0) == (poly(x) == 0)),
        }
    )


def _below_first_positive_root(p0, p1, p2, tt, tag):
    """``tt`` is below every positive root of p0 + p1 x + p2 x^2 (explicit root formulas)."""
    sq = z3.Real(f"sq_{tag}")
    rp, rm = z3.Real(f"rp_{tag}"), z3.Real(f"rm_{tag}")
    disc = p1 * p1 - 4 * p2 * p0
    defs = [sq >= 0, z3.Implies(disc >= 0, sq * sq == disc)]
    quad = z3.And(
        p2 != 0,
        z3.Or(
            disc < 0,
            z3.And(
                2 * p2 * rp == -p1 + sq,
                2 * p2 * rm == -p1 - sq,
                z3.Or(rp <= 0, tt < rp),
                z3.Or(rm <= 0, tt < rm),
            ),
        ),
    )
    lin = z3.And(p2 == 0, z3.Or(p1 == 0, z3.Or(-p0 / p1 <= 0, tt < -p0 / p1)))
    return defs + [z3.Or(quad, lin)]


@obligation(
    "ego.events_first_root",
    solver="z3",
    statement="in a free phase the state stays admissible until the first event: for "
    "0 < t < tau with tau below the first positive root of v(t) = 0 and of v(t) = v_max and "
    "of a(t) = a bound, 0 < v(t) <= v_max and a_min <= a(t) <= a_max; at the event v = 0 the "
    "speed falls (a <= 0, so the reset to a = 0 only raises a) and at v = v_max it rises "
    "(a >= 0, the limiter engages with a >= 0)",
    assumptions="free mode of run: 0 <= v <= v_max, a_min <= a <= a_max, not standing "
    "(v = 0, a <= 0, j <= 0), not pinned (v = v_max and (a > 0 or a = 0 < j)); the held "
    "acceleration uses j = 0",
    variants={
        "no_vmax_event": "the v_max event is forgotten (only v = 0 and a bounds)",
        "no_zero_event": "the standstill event is forgotten",
        "no_a_event": "the events at the acceleration bounds are forgotten",
        "tangent_ignored": "a < 0 (> 0) claimed at every standstill (limiter) event: the tangent "
        "touch with a = 0 forgotten",
    },
)
def events_first_root(variant: str | None) -> Outcome:
    v, a, jj, tt, vm, amin, amax = z3.Reals("v a j t vmax amin amax")
    dom = [
        vm > 0,
        amin < 0,
        amax > 0,
        v >= 0,
        v <= vm,
        a >= amin,
        a <= amax,
        z3.Not(z3.And(v == 0, a <= 0, jj <= 0)),
        z3.Not(z3.And(v == vm, z3.Or(a > 0, z3.And(a == 0, jj > 0)))),
        z3.Implies(a == amax, jj <= 0),
        z3.Implies(a == amin, jj >= 0),  # held: j = 0 there
        z3.Implies(v == 0, a >= 0),  # run reads (v = 0, a < 0) as (0, 0)
        tt > 0,
    ]
    vt = v + a * tt + jj * tt * tt / 2
    at = a + jj * tt
    ev0 = _below_first_positive_root(v, a, jj / 2, tt, "0")
    evm = _below_first_positive_root(v - vm, a, jj / 2, tt, "m")
    eva = [z3.Implies(jj > 0, tt <= (amax - a) / jj), z3.Implies(jj < 0, tt <= (amin - a) / jj)]
    evm_used = [] if variant == "no_vmax_event" else evm
    ev0_used = [] if variant == "no_zero_event" else ev0
    eva_used = [] if variant == "no_a_event" else eva
    # event claims: at a root of v(t) = 0 reached first, a(t) <= 0 (= 0 at a tangent touch); at
    # v_max, a(t) >= 0 (= 0 at a tangent limiter event, which brakes from v_max at once)
    vr = v + a * tt + jj * tt * tt / 2
    at_stand = at < 0 if variant == "tangent_ignored" else at <= 0
    at_limit = at > 0 if variant == "tangent_ignored" else at >= 0
    return prove_all(
        {
            "v > 0 before the first standstill event": lambda: prove(dom + ev0_used + eva, vt > 0),
            "v <= v_max before the first limiter event": lambda: prove(dom + evm_used + eva, vt <= vm),
            "a within its bounds before an a-event": lambda: prove(
                dom + eva_used, z3.And(at >= amin, at <= amax)
            ),
            "a <= 0 at the standstill event": lambda: prove(
                dom + [vr == 0] + _strictly_first(v, a, jj, tt, "z"), at_stand
            ),
            "a >= 0 at the limiter event": lambda: prove(
                dom + [vr == vm] + _strictly_first(v - vm, a, jj, tt, "w"), at_limit
            ),
        }
    )


def _strictly_first(p0, a, jj, tt, tag):
    """``tt`` is a root of p0 + a x + j/2 x^2 and no smaller positive root exists."""
    p1, p2 = a, jj / 2
    sq = z3.Real(f"sf_{tag}")
    disc = p1 * p1 - 4 * p2 * p0
    other = z3.Real(f"ot_{tag}")
    return [
        sq >= 0,
        z3.Implies(disc >= 0, sq * sq == disc),
        z3.Or(
            z3.And(p2 == 0, p1 != 0),
            z3.And(
                p2 != 0,
                # the other root (sum of roots = -p1/p2) is not a smaller positive root
                other == -p1 / p2 - tt,
                z3.Or(other <= 0, other >= tt),
            ),
        ),
    ]


# Phase orders of run under a constant jerk (abstract modes). FREE = free motion with the
# acceleration inside its bounds, HMAX / HMIN = free motion with the acceleration held at a
# bound, PIN = pinned at v_max, STAND = standing.  (mode, jerk sign) -> successors.
PHASE_GRAPH: dict[tuple[str, str], tuple[str, ...]] = {
    # a reaches a_max, v reaches v_max (a < a_max, or = a_max at the same instant), v reaches 0
    ("FREE", "+"): ("HMAX", "PIN", "PINMAX", "FREE0"),
    ("FREE0", "+"): ("HMAX", "PIN", "PINMAX"),  # after the reset at standstill: moving off
    ("HMAX", "+"): ("PINMAX",),
    ("PIN", "+"): ("PINMAX",),
    ("PINMAX", "+"): (),
    # a reaches a_min, v reaches v_max (pinned if a > 0; tangent with a = 0: braking from
    # v_max at once), v reaches 0
    ("FREE", "-"): ("HMIN", "PIN", "FREEB", "STAND"),
    ("PIN", "-"): ("FREEB",),  # the acceleration falls to 0: braking starts from v_max
    ("FREEB", "-"): ("HMIN", "STAND"),  # a <= 0 from v_max: v falls, never pinned again
    ("HMIN", "-"): ("STAND",),
    ("STAND", "-"): (),
    ("FREE", "0"): ("PIN", "STAND"),
    ("PIN", "0"): (),
    ("STAND", "0"): (),
}


def longest_phase_order(sign: str, graph: dict[tuple[str, str], tuple[str, ...]] | None = None) -> int:
    g = PHASE_GRAPH if graph is None else graph

    def depth(m: str, seen: tuple[str, ...]) -> int:
        if m in seen:
            raise AssertionError(f"cycle through {m}")
        return 1 + max((depth(n, seen + (m,)) for n in g.get((m, sign), ())), default=0)

    return max(depth(m, ()) for (m, s) in g if s == sign)


@obligation(
    "ego.phase_orders",
    solver="z3",
    statement="every phase order is covered: run's case split (stand / pinned / held at a "
    "bound / free; exhaustive and disjoint by construction: the modes are the branches of "
    "run's if-chain, in its order) obeys DESIGN.md's rules (stand only at v = 0 with a <= 0 "
    "while j <= 0, so a positive jerk moves off at once; pinned only at v_max with a >= 0, "
    "and always while a > 0: the limiter holds v_max "
    "while a > 0 and lets a follow j; braking starts once a < 0); PHASE_GRAPH, the "
    "successor modes of each event, is acyclic for each jerk sign, so a step has at most 5 "
    "phases (< _MAX_PHASES = 16). tests/test_proofs_drift.py checks that every segment "
    "sequence run produces is a path of PHASE_GRAPH",
    assumptions="0 <= v <= v_max, a_min <= a <= a_max, constant j; run reads (v = 0, a < 0) as (0, 0)",
    variants={
        "stand_ignores_jerk": "standing decided by v = 0 and a <= 0 alone (a positive "
        "jerk would not move the car off)",
        "pin_below_vmax": "pinned from 0.9 v_max",
        "pin_needs_jerk": "pinned only under a positive jerk (the limiter released by braking jerk)",
        "pin_while_braking": "pinned at v_max whatever a (braking blocked by the limiter)",
        "hmax_strict": "held at a_max only above a_max (a = a_max under j > 0 counted interior)",
        "graph_with_cycle": "PHASE_GRAPH with braking from v_max back into the pinned phase",
    },
)
def phase_orders(variant: str | None) -> Outcome:
    v, a, jj, vm, amin, amax = z3.Reals("v a j vmax amin amax")
    dom = [vm > 0, amin < 0, amax > 0, v >= 0, v <= vm, a >= amin, a <= amax, z3.Implies(v == 0, a >= 0)]
    if variant == "stand_ignores_jerk":
        stand = z3.And(v <= 0, a <= 0)
    else:
        stand = z3.And(v <= 0, a <= 0, jj <= 0)
    if variant == "pin_below_vmax":
        pin = z3.And(z3.Not(stand), v >= vm * 9 / 10, z3.Or(a > 0, z3.And(a == 0, jj > 0)))
    elif variant == "pin_needs_jerk":
        pin = z3.And(z3.Not(stand), v >= vm, jj > 0, a >= 0)
    elif variant == "pin_while_braking":
        pin = z3.And(z3.Not(stand), v >= vm)
    else:
        pin = z3.And(z3.Not(stand), v >= vm, z3.Or(a > 0, z3.And(a == 0, jj > 0)))
    free = z3.And(z3.Not(stand), z3.Not(pin))
    hmax = z3.And(free, jj > 0, a > amax if variant == "hmax_strict" else a >= amax)
    hmin = z3.And(free, jj < 0, a <= amin)
    interior = z3.And(free, z3.Not(hmax), z3.Not(hmin))
    o = prove_all(
        {
            "stand: v = 0, a = 0, j <= 0": lambda: prove(dom + [stand], z3.And(v == 0, a == 0, jj <= 0)),
            "a positive jerk moves off at once": lambda: prove(dom + [v == 0, jj > 0], z3.Not(stand)),
            "pinned only at v_max with a >= 0": lambda: prove(dom + [pin], z3.And(v == vm, a >= 0)),
            "pinned while a > 0 whatever the jerk": lambda: prove(dom + [v == vm, a > 0], pin),
            "braking from v_max is free": lambda: prove(dom + [v == vm, a < 0], free),
            "the jerk acts in the interior": lambda: prove(
                dom + [interior], z3.And(z3.Implies(jj > 0, a < amax), z3.Implies(jj < 0, a > amin))
            ),
        }
    )
    graph = dict(PHASE_GRAPH)
    if variant == "graph_with_cycle":  # braking from v_max back into the pinned phase
        graph[("FREEB", "-")] = (*graph[("FREEB", "-")], "PIN")
    try:
        longest = {s: longest_phase_order(s, graph) for s in "+-0"}
        acyclic = max(longest.values()) <= 5
        detail = f"longest phase orders {longest}"
    except AssertionError as exc:
        acyclic, detail = False, str(exc)
    with _part("PHASE_GRAPH acyclic, at most 5 phases"):
        g = exact_fact(acyclic, detail, {"graph": detail})
    if not o.proved:
        return o
    return g if not g.proved else Outcome("proved", f"7 parts; {detail}")


@obligation(
    "ego.pinned_phase",
    solver="z3",
    statement="run's pinned phase (v held at v_max, the acceleration state following the jerk): "
    "under j > 0 from a < a_max the state reaches a_max at tau = (a_max - a)/j and stays in "
    "[a, a_max) before, so the car stays pinned (a > 0, or a = 0 under j > 0), then holds "
    "a_max pinned; under j < 0 it reaches 0 at tau = a/(-j) with a > 0 before (still "
    "pinned), and from (v_max, 0) under j < 0 the car is free and brakes (a < 0 after); "
    "s advances by v_max per second throughout",
    assumptions="v = v_max, 0 <= a <= a_max, a > 0 or j > 0 (pinned: ego.phase_orders)",
    variants={
        "pinned_until_a_min": "under j < 0 the phase lasts until a_min: (a - a_min)/(-j)",
        "late_a_max": "under j > 0 the event at 2 (a_max - a)/j",
        "pinned_at_zero": "(v_max, 0) under j < 0 claimed still pinned",
    },
)
def pinned_phase(variant: str | None) -> Outcome:
    a, j, amax, amin, vm, tau, y = z3.Reals("a j amax amin vmax tau y")
    dom = [vm > 0, amin < 0, amax > 0, a >= 0, a <= amax]
    up_tau = 2 * (amax - a) / j if variant == "late_a_max" else (amax - a) / j
    down_tau = (a - amin) / (-j) if variant == "pinned_until_a_min" else a / (-j)

    def pinned(acc, jj):
        return z3.Or(acc > 0, z3.And(acc == 0, jj > 0))

    at_zero = pinned(z3.RealVal(0), j)
    braking = z3.And(at_zero if variant == "pinned_at_zero" else z3.Not(at_zero), j * y < 0)
    return prove_all(
        {
            "j > 0: a_max at (a_max - a)/j": lambda: prove(
                dom + [j > 0, a < amax, tau == up_tau, y >= 0, y < tau],
                z3.And(a + j * tau == amax, a + j * y < amax, pinned(a + j * y, j)),
            ),
            "j < 0: a = 0 at a/(-j)": lambda: prove(
                dom + [j < 0, a > 0, tau == down_tau, y >= 0, y < tau],
                z3.And(a + j * tau == 0, pinned(a + j * y, j)),
            ),
            "j < 0 from (v_max, 0): free, braking": lambda: prove(dom + [j < 0, y > 0], braking),
        }
    )


@obligation(
    "ego.never_settles",
    solver="z3",
    statement="the value run returns for a motion that never settles: in free motion with no "
    "event ever (no a-bound event: jk = 0; first_positive_root of v(t) = 0 and of "
    "v(t) = v_max both infinite) on an admissible state that neither stands nor is pinned, the "
    "motion is a cruise a = jk = 0 at v > 0, so its position grows without bound and run's "
    "INF (v > 0) is exact; _time_to_reach's cruise form then applies (step.in_step_zone)",
    assumptions="0 <= v <= v_max, a_min <= a <= a_max, v = 0 => a >= 0 (run's reading), "
    "the commanded jerk j, jk = 0 the free phase's jerk",
    variants={"forgets_limiter": "the v_max event ignored (a > 0 would never settle either)"},
)
def never_settles(variant: str | None) -> Outcome:
    v, a, j, vm, amin, amax = z3.Reals("v a j vmax amin amax")
    dom = [vm > 0, amin < 0, amax > 0, v >= 0, v <= vm, a >= amin, a <= amax, z3.Implies(v == 0, a >= 0)]
    stand = z3.And(v <= 0, a <= 0, j <= 0)
    pinned = z3.And(v >= vm, z3.Or(a > 0, z3.And(a == 0, j > 0)))
    # jk = 0 (no a-bound event): j = 0, or held at a bound it pushes against
    jk_zero = z3.Or(j == 0, z3.And(j > 0, a >= amax), z3.And(j < 0, a <= amin))

    def no_root(p0, p1):  # first_positive_root(p0, p1, 0) is INF
        return z3.Or(p1 == 0, -p0 / p1 <= 0)

    events = [no_root(v, a)] if variant == "forgets_limiter" else [no_root(v, a), no_root(v - vm, a)]
    return prove(dom + [z3.Not(stand), z3.Not(pinned), jk_zero, *events], z3.And(a == 0, v > 0))
