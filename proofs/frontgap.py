"""The front gap: verifier._front_gap's branch and bound."""

from __future__ import annotations

from fractions import Fraction

import z3

from .core import Outcome, obligation, prove, prove_all, satisfiable


def _cubic(c0, c1, c2, c3, x):
    return c0 + x * (c1 + x * (c2 + x * c3))


def _cubic2(c2, c3, x):  # second derivative
    return 2 * c2 + 6 * c3 * x


@obligation(
    "front.interpolation",
    solver="z3",
    statement="interpolation lemma on one piece: if g is a polynomial of degree <= 3 on "
    "[p, q] with g'' <= M there, then g(t) >= min(g(p), g(q)) - M (q - p)^2/8 for all t in "
    "[p, q]; also across a C^1 joint of two such pieces at c in (p, q) (the front vehicle's "
    "stop time, when the float cut and the branch of front_position fall on different sides)",
    assumptions="p < q, M >= 0; between the verifier's nodes the gap is such a piece "
    "(ego: a cubic per segment; front: a quadratic or a constant)",
    variants={"k16": "M (q - p)^2/16 instead of /8"},
)
def interpolation(variant: str | None) -> Outcome:
    # On [0, w]: the claim is invariant under a shift of time (a cubic of t - p is a cubic)
    # and, for the two-piece case, under adding a constant to g (both sides move with it).
    t, M, w, c0, c1, c2, c3 = z3.Reals("t M w c0 c1 c2 c3")
    k = 16 if variant == "k16" else 8
    g = lambda x: _cubic(c0, c1, c2, c3, x)  # noqa: E731
    hyp = [w > 0, M >= 0, _cubic2(c2, c3, 0) <= M, _cubic2(c2, c3, w) <= M, t >= 0, t <= w]
    lo = z3.If(g(0) <= g(w), g(0), g(w))
    one = lambda: prove(hyp, g(t) >= lo - M * w * w / k)  # noqa: E731
    # two pieces joined C^1 at c in (0, w)
    c, e0, e1, e2, e3 = z3.Reals("c e0 e1 e2 e3")
    g1 = lambda x: _cubic(0, c1, c2, c3, x)  # noqa: E731
    g2 = lambda x: _cubic(e0, e1, e2, e3, x)  # noqa: E731
    hyp2 = [
        w > 0,
        M >= 0,
        c > 0,
        c < w,
        g1(c) == g2(c),
        c1 + 2 * c2 * c + 3 * c3 * c * c == e1 + 2 * e2 * c + 3 * e3 * c * c,
        _cubic2(c2, c3, 0) <= M,
        _cubic2(c2, c3, c) <= M,
        _cubic2(e2, e3, c) <= M,
        _cubic2(e2, e3, w) <= M,
        t >= 0,
        t <= w,
    ]
    lo2 = z3.If(g1(0) <= g2(w), g1(0), g2(w))
    left = lambda: prove(hyp2 + [t <= c], g1(t) >= lo2 - M * w * w / k)  # noqa: E731
    right = lambda: prove(hyp2 + [t >= c], g2(t) >= lo2 - M * w * w / k)  # noqa: E731
    return prove_all([one, left, right])


@obligation(
    "front.curvature",
    solver="z3",
    statement="g = x_front - x_ego has g'' = a_front - a_ego <= -a_min: the worst-case front "
    "vehicle's acceleration is -b while braking and 0 standing, the ego's kinematic "
    "acceleration is a_min <= a <= a_max in free motion and 0 pinned or standing",
    assumptions="b > 0, a_min < 0 < a_max",
    variants={"front_accelerates": "the front vehicle may accelerate with +1 m/s^2"},
)
def curvature(variant: str | None) -> Outcome:
    b, amin, amax, af, ae = z3.Reals("b amin amax a_front a_ego")
    front_ok = z3.Or(af == -b, af == 0)
    if variant == "front_accelerates":
        front_ok = z3.Or(front_ok, af == 1)
    ego_ok = z3.Or(z3.And(ae >= amin, ae <= amax), ae == 0)
    return prove([b > 0, amin < 0, amax > 0, front_ok, ego_ok], af - ae <= -amin)


@obligation(
    "front.min_before_standstill",
    solver="z3",
    statement="when front_b_max < |a_min| the smallest gap can come before either vehicle "
    "stops and be smaller than the gap at both ends of the interval (witness found, so a "
    "check at standstill or at nodes alone would be unsound); the lemma's bound with "
    "M = -a_min still holds there (ego holding a_min, front braking with b)",
    assumptions="b < -a_min, ego faster than the front vehicle, both still moving on [0, w]",
    variants={
        "nodes_only": "M = 0: the minimum of the two node values taken as the bound",
        "front_brakes_harder": "the witness sought with b >= |a_min| (there the gap is concave: "
        "its minimum is at an end)",
    },
)
def min_before_standstill(variant: str | None) -> Outcome:
    b, A, v0, vf, gap, w, t = z3.Reals("b A v_ego v_front gap w t")
    g = lambda x: gap + vf * x - b * x * x / 2 - (v0 * x + A * x * x / 2)  # noqa: E731
    M = 0 if variant == "nodes_only" else -A
    moving = [b > 0, A < 0, vf > 0, v0 > vf, w > 0, w <= vf / b, w <= v0 / -A, t >= 0, t <= w]
    lo = z3.If(g(0) <= g(w), g(0), g(w))
    # witness: with the front vehicle braking more gently than the ego, an interior minimum
    # below both ends exists (a variant with b >= -a_min has none: no witness, refuted)
    gentle = [b >= -A] if variant == "front_brakes_harder" else [b < -A]
    return prove_all(
        {
            "witness: interior minimum below both ends": lambda: satisfiable(moving + gentle + [g(t) < lo]),
            "the lemma's bound holds there": lambda: prove(moving + [b < -A], g(t) >= lo - M * w * w / 8),
        }
    )


@obligation(
    "front.after_standstill",
    solver="z3",
    statement="(a) while the ego stands the gap to the worst-case front vehicle cannot shrink: "
    "the worst front position (the parabola until v/b, the standstill form after) is "
    "nondecreasing in t, so a standing segment's smallest gap is at its start and the branch "
    "and bound may stop at the last moving segment; (b) the quick bound gap_lo - x_ego(end) "
    "is a lower bound of the gap everywhere (the worst front position is >= gap_lo, the ego "
    "never passes its final position); both need the standstill form: the parabola alone "
    "bends back below gap_lo after v/b",
    assumptions="b > 0, v_lo >= 0, t >= 0; ego positions nondecreasing up to x_end",
    variants={"parabola_forever": "the front position taken as gap + v t - b t^2/2 at all t"},
)
def after_standstill(variant: str | None) -> Outcome:
    b, vf, g0, t, t2, xe, xend = z3.Reals("b vf gap_lo t t2 x_ego x_end")

    def fpos(tt):
        if variant == "parabola_forever":
            return g0 + vf * tt - b * tt * tt / 2
        return z3.If(tt <= vf / b, g0 + vf * tt - b * tt * tt / 2, g0 + vf * vf / (2 * b))

    dom = [b > 0, vf >= 0, t >= 0]
    return prove_all(
        {
            "(a) nondecreasing while the ego stands": lambda: prove(
                dom + [t2 >= t], fpos(t2) - xe >= fpos(t) - xe
            ),
            "(b) the quick bound": lambda: prove(dom + [xe <= xend], fpos(t) - xe >= g0 - xend),
        }
    )


@obligation(
    "front.node_values",
    solver="z3",
    statement="the branch and bound's node values are below the exact gap g = F_w - x_ego: "
    "node = front_position(t) - (position(t) + POSITION_SLACK), rounded down, with "
    "front_position a lower bound of the worst front F_w (others.front_worst, outward "
    "rounding) and the evaluated ego position within POSITION_SLACK of the exact one; and the "
    "interval bound min(nodes) - M w^2/8 rounded down is then below min(g(p), g(q)) - M w^2/8, "
    "which front.interpolation bounds g by on the interval",
    assumptions="|evaluated position - exact position| <= POSITION_SLACK (engineering bound E2); "
    "the code's dn/up roundings move each value in the stated direction (E3)",
    variants={
        "slack_subtracted": "node = front_position - (position - POSITION_SLACK)",
        "bound_from_max": "the interval bound from the larger node",
    },
)
def node_values(variant: str | None) -> Outcome:
    slack, Fc, Fw, pos, x, node, np_, nq, gp, gq, w, M, bound = z3.Reals(
        "slack F_code F_w pos x node n_p n_q g_p g_q w M bound"
    )
    padded = pos - slack if variant == "slack_subtracted" else pos + slack
    pick = z3.If(np_ >= nq, np_, nq) if variant == "bound_from_max" else z3.If(np_ <= nq, np_, nq)
    return prove_all(
        {
            "node below the exact gap": lambda: prove(
                [slack > 0, Fc <= Fw, pos - x <= slack, x - pos <= slack, node <= Fc - padded], node <= Fw - x
            ),
            "interval bound below the lemma's": lambda: prove(
                [M >= 0, w > 0, np_ <= gp, nq <= gq, bound <= pick - M * w * w / 8],
                bound <= z3.If(gp <= gq, gp, gq) - M * w * w / 8,
            ),
        }
    )


@obligation(
    "front.within_sg_d_now",
    solver="z3",
    statement="when the worst-case front vehicle's gap lower bound gap_lo is <= sg_d now, no "
    "jerk is PSA, so emergency_action skips its PSA search (verifier._front_within_sg_d): "
    "every front check starts at time 0, where every trajectory is at position 0, and the "
    "fast front check passes only through a value above sg_d among the stop's quick bound "
    "gap_lo - (s1 + D + POSITION_SLACK), the branch and bound's quick bound gap_lo - (P + "
    "POSITION_SLACK) with P the maneuver's final position, and its first node front_position(0) "
    "- (position(0) + POSITION_SLACK), each rounded outward; every one of them is at most "
    "gap_lo, because the evaluated positions are >= -POSITION_SLACK, D >= 0 and "
    "front_position(0) <= gap_lo",
    assumptions="|evaluated position - exact position| <= POSITION_SLACK (E2) with exact "
    "positions >= 0 (the ego never goes back from 0); the code's dn/up roundings move each "
    "value in the stated direction (E3); D = stopping_distance >= 0; front_position(0) <= "
    "gap_lo (its rounding is down); the fast front check passes only through those three values "
    "(verifier._stop_check, _front_gap: the other exits fail)",
    variants={
        "within_sg_d_plus_slack": "the skip taken for gap_lo <= sg_d + POSITION_SLACK (a first "
        "node at an evaluated position of -POSITION_SLACK is then above sg_d)",
        "positions_unbounded_below": "the evaluated positions only bounded above by the exact "
        "ones plus the slack (E2 read one way)",
    },
)
def within_sg_d_now(variant: str | None) -> Outcome:
    g, sgd, S, D = z3.Reals("gap_lo sg_d slack D")
    s1, s1x, P, Px, p0, p0x, f0 = z3.Reals("s1 s1_exact P P_exact pos0 pos0_exact F0")
    quick_stop, quick_front, node0 = z3.Reals("quick_stop quick_front node0")
    limit = sgd + S if variant == "within_sg_d_plus_slack" else sgd
    hyps = [S > 0, D >= 0, g <= limit, f0 <= g, s1x >= 0, Px >= 0, p0x >= 0]
    for ev, ex in ((s1, s1x), (P, Px), (p0, p0x)):
        hyps.append(ev - ex <= S)
        if variant != "positions_unbounded_below":
            hyps.append(ex - ev <= S)
    # E3: each value rounded outward below its exact form
    hyps += [quick_stop <= g - (s1 + D + S), quick_front <= g - (P + S), node0 <= f0 - (p0 + S)]
    passes = z3.Or(quick_stop > sgd, quick_front > sgd, node0 > sgd)
    return prove(hyps, z3.Not(passes))


@obligation(
    "front.brake_end",
    solver="z3",
    statement="the leave's front check skips building its brake (verifier._brake_clear_of_front) "
    "only with the verdict of the branch and bound's quick bound on the brake's segments: when "
    "dn(gap_lo - up(s + D) + 4 POSITION_SLACK) > sg_d with D = stopping_distance(v, a) from the "
    "state (s, v, a) where the brake begins, then dn(gap_lo - up(P + POSITION_SLACK)) > sg_d for "
    "the brake's evaluated final position P, since P <= s + D + POSITION_SLACK (D bounds the "
    "exact brake, the evaluated end is within the slack of the exact one) and every rounding of "
    "the quick bound errs by at most 2 ulps of a value below 2^20 m; where no segment moves (the "
    "ego stands throughout), the check's value is its first node dn(front_position(0) - up(0 + "
    "POSITION_SLACK)), with front_position(0) within 2 ulps below gap_lo: above sg_d too",
    assumptions="E2: |evaluated position - exact position| <= POSITION_SLACK; D >= the exact "
    "distance of the brake from (v, a) (stop.* obligations: the stop check's margin rests on "
    "it) and D >= 0; gap_lo <= 1e6 m (types.LIMITS, validated) and sg_d >= 0, so where the bound holds "
    "every value is below 2^20 m and each rounded operation errs by at most 2 ulps <= 2^-32 m "
    "in the stated direction; 4 POSITION_SLACK rounded by at most a relative 2^-52",
    variants={
        "slack_once": "the brake's end bounded by s + D + POSITION_SLACK (the evaluated end's "
        "own slack spent, none left for the roundings)",
        "ulps_unbounded": "roundings of up to 1e-8 m (values of any magnitude)",
    },
)
def brake_end(variant: str | None) -> Outcome:
    g, sgd, slack, s, d, p, end, new, inner, old, u = z3.Reals("gap_lo sg_d slack s D P end new inner old u")
    four = Fraction(4) * (1 - Fraction(1, 2**52))  # 4 POSITION_SLACK, rounded
    spare = z3.RealVal(Fraction(1) if variant == "slack_once" else four)
    ulp = Fraction(1, 10**8) if variant == "ulps_unbounded" else Fraction(1, 2**32)
    hyps = [slack == z3.RealVal(Fraction(1, 10**9)), u > 0, u <= z3.RealVal(ulp)]
    hyps += [p <= s + d + slack]  # E2 with D >= the exact brake's distance
    hyps += [end >= s + d + spare * slack, new <= g - end, new > sgd]  # the skip's bound, rounded up / down
    hyps += [inner <= p + slack + u, old >= g - inner - u]  # the quick bound on the segments, rounded
    f0, node0 = z3.Reals("front_position_0 node0")
    # the first node at position 0, rounded; the brake's start s an evaluated position (E2), D >= 0
    standing = [f0 >= g - u, node0 >= f0 - (slack + u) - u, s >= -slack, d >= 0]
    return prove_all(
        {
            "the quick bound on the brake's segments": lambda: prove(hyps, old > sgd),
            "the first node where nothing moves": lambda: prove([*hyps, *standing], node0 > sgd),
        }
    )
