"""Monotonicity in the jerk: what the emergency grid search (``verifier._GridSearch``) relies on.

``emergency_action`` returns the first PSA jerk of the 0.01 grid without checking every one: it
skips an interval of jerks ``[ja, jb]`` (one side of 0) when a check fails on an *envelope* of
all the trajectories the interval's jerks produce. Every maneuver the verifier checks is a jerk
*program* (the step's jerk j, then -j_emg, +j_emg, or +j_emg for whole steps then -j_emg) that is
pointwise nondecreasing in j, so the envelopes come from one comparison lemma:

* ``monotone.comparison``: under DESIGN.md's rules, two histories with jerk programs
  ``j1 <= j2`` from ordered states keep ``a1 <= a2``, ``v1 <= v2``, ``x1 <= x2`` until the
  lower one first comes to a standstill (then the lower one stood first, nearer); after that,
  a lower one that stands forever stays behind. A lower one that *moves again* after its
  standstill (its acceleration was reset to 0 while the other's is negative) may overtake: the
  stop inside the step followed by a positive jerk, the leave's dip to a standstill from a
  hard-braking state. That is why the leave check is not monotone in the jerk.
* ``monotone.envelopes``: for those stand-then-go families, the lower envelope (the lowest
  member, standing from its standstill until the latest time any member moves again, then the
  lowest program from rest) and the upper envelope (the highest member until the lowest
  member's standstill, then the highest program from rest at the highest standstill
  position) bound every member at every instant.
* ``monotone.certificates``: each check the search certifies reads an envelope in the right
  direction (the first time a position is reached, the stopping point, the front gap, the
  clearing-time bound ``_clearing_time_lower``, the fewest whole steps of the leave's front
  check), and a margin that fails on an envelope by more than the band fails at every jerk
  between, given float errors below half the band (E11).

Lemma C (proofs/README.md) turns the pointwise facts checked here into the orderings.
"""

from __future__ import annotations

from fractions import Fraction
from typing import Any

import z3

from .core import Outcome, obligation, prove, prove_all
from .profiles import speed_rule


def _rate(a: Any, j: Any, amin: Any, amax: Any) -> Any:
    """The acceleration state's derivative: the jerk, 0 while held at a bound it pushes on."""
    return z3.If(z3.And(a >= amax, j > 0), z3.RealVal(0), z3.If(z3.And(a <= amin, j < 0), z3.RealVal(0), j))



@obligation(
    "monotone.comparison",
    solver="z3",
    statement="two ego histories under DESIGN.md's rules (acceleration held at a_min / a_max "
    "while the jerk pushes on it, the limiter at v_max, standstill with a = 0 while the jerk "
    "is <= 0) with jerk programs j1 <= j2 from ordered states keep a1 <= a2, v1 <= v2, "
    "x1 <= x2 until the lower one's first standstill: where an ordering is broken its "
    "derivative restores it (given the orderings before it), and the upper one's jumps (its "
    "reset to a = 0 at a standstill) go up; the lower one comes to a standstill no later and "
    "no further than the upper one; a lower one that then stands forever stays behind",
    assumptions="Lemma C (barrier form, with upward jumps); a_min < 0 < a_max, v_max > 0; "
    "a_min <= a <= a_max, 0 <= v <= v_max; the upper history may stand (v = 0, a = 0, j <= 0); "
    "the lower one moves until its standstill",
    variants={
        "reversed_jerks": "the programs ordered the other way (j1 >= j2)",
        "limiter_resets_a": "DESIGN.md's rejected world: the acceleration reset to 0 at v_max "
        "(the upper one's jump there goes down)",
        "speeds_unordered": "the speed ordering claimed without the acceleration ordering",
        "positions_unordered": "the position ordering claimed without the speed ordering",
        "lower_goes_again": "the lower one moves again after its standstill (the reset-then-go "
        "that breaks the ordering: a stop in the step, then a positive jerk; the leave's dip)",
        "upper_stands_first": "the upper one claimed to stand no later than the lower one",
    },
)
def comparison(variant: str | None) -> Outcome:
    amin, amax, vmax = z3.Reals("a_min a_max v_max")
    a1, a2, v1, v2, j1, j2, x1, x2 = z3.Reals("a1 a2 v1 v2 j1 j2 x1 x2")
    rules = [amin < 0, amax > 0, vmax > 0, amin <= a1, a1 <= amax, amin <= a2, a2 <= amax]
    rules += [v1 >= 0, v1 <= vmax, v2 >= 0, v2 <= vmax]
    jerks = [j1 >= j2] if variant == "reversed_jerks" else [j1 <= j2]
    stands2 = z3.And(v2 == 0, a2 <= 0, j2 <= 0)
    held = [z3.Implies(stands2, a2 == 0)]  # a standing car's acceleration is 0 (its reset)

    def accel() -> Outcome:
        rate2 = z3.If(stands2, z3.RealVal(0), _rate(a2, j2, amin, amax))
        return prove([*rules, *jerks, *held, a2 < a1, v1 > 0], rate2 - _rate(a1, j1, amin, amax) >= 0)

    def jumps() -> Outcome:
        # the upper one's jumps: at a standstill a (<= 0 there) is reset to 0; the rejected
        # world also resets a (> 0 there) to 0 where the limiter engages
        before, after = z3.Reals("a_before a_after")
        if variant == "limiter_resets_a":
            hyps = [v2 == vmax, before > 0, before <= amax, after == 0]
        else:
            hyps = [v2 == 0, before <= 0, before >= amin, after == 0]
        return prove([*rules, *hyps], after >= before)

    def speed() -> Outcome:
        f1 = speed_rule(v1, a1, vmax)
        f2 = z3.If(stands2, z3.RealVal(0), speed_rule(v2, a2, vmax))
        order = [] if variant == "speeds_unordered" else [a1 <= a2]
        return prove([*rules, *jerks, *held, *order, v2 < v1], f2 - f1 >= 0)

    def position() -> Outcome:
        order = [] if variant == "positions_unordered" else [v1 <= v2]
        return prove([*rules, *order, x2 < x1], v2 - v1 >= 0)

    def behind() -> Outcome:
        # the lower one stands forever from its standstill: x1' = 0, x2' = v2 >= 0
        speed1 = v1 if variant == "lower_goes_again" else z3.RealVal(0)
        return prove([*rules, x2 < x1], v2 - speed1 >= 0)

    def stands_first() -> Outcome:
        # v1 <= v2 (above): when the upper one stands, so does the lower one; its standstill
        # position is the upper one's position then, no further than the upper one's later
        t1, t2, p1, p2, x2_t1 = z3.Reals("T1 T2 P1 P2 x2_at_T1")
        order = [v1 <= v2, t1 <= t2, p1 <= x2_t1, x2_t1 <= p2]  # x2 nondecreasing
        if variant == "upper_stands_first":
            return prove([*rules, v1 <= v2, v1 == 0], v2 == 0)
        return prove([*rules, *order, v2 == 0], z3.And(v1 == 0, p1 <= p2))

    return prove_all(
        {
            "acceleration order": accel,
            "the upper one's jumps go up": jumps,
            "speed order": speed,
            "position order": position,
            "a lower one standing forever stays behind": behind,
            "the lower one stands first and nearer": stands_first,
        }
    )


@obligation(
    "monotone.envelopes",
    solver="z3",
    statement="for jerks ja <= j <= jb whose trajectories all come to a standstill (at T(j), "
    "position P(j), ordered by monotone.comparison) and move again (at G(j) >= T(j), G ordered "
    "like T): the upper envelope (jb's trajectory before T(ja), then from rest at P(jb) from "
    "T(ja) on under jb's program) is ahead of every member at every instant; the lower envelope "
    "(ja's trajectory until T(ja), standing at P(ja) until G(jb), then from rest under ja's "
    "program) is behind every member at every instant; a member that never moves again stands "
    "at P(j) >= P(ja), and then the lower envelope, whose program is by then no higher, does "
    "not move either; without a standstill followed by a move, ja's and jb's own trajectories "
    "are the envelopes",
    assumptions="monotone.comparison's conclusions as instances: members ordered before their "
    "standstills, a from-rest motion started earlier under a higher program ahead of one "
    "started later (its state is then >= (0, 0)), positions nondecreasing; go displacements "
    ">= 0",
    variants={
        "upper_from_own_stand": "the upper envelope starts its from-rest motion at jb's own "
        "standstill T(jb), not T(ja)",
        "lower_goes_at_own_time": "the lower envelope moves again at ja's own go time G(ja), "
        "not the latest G(jb)",
        "lower_keeps_going": "the lower envelope moves again although a member stands forever",
    },
)
def envelopes(variant: str | None) -> Outcome:
    t, ta, tj, tb, gj, ga, gb = z3.Reals("t T_a T_j T_b G_j G_a G_b")
    pa, pj, pb = z3.Reals("P_a P_j P_b")
    xj, xa, xb = z3.Reals("x_j x_a x_b")  # positions at t
    base = [ta <= tj, tj <= tb, pa <= pj, pj <= pb, tj <= gj, ta <= ga, ga <= gj, gj <= gb, t >= 0]

    def upper() -> Outcome:
        g_up, g_j = z3.Reals("go_up go_j")  # from-rest displacements up to t
        start = tb if variant == "upper_from_own_stand" else ta
        hyps = [
            *base,
            g_up >= 0,
            g_j >= 0,
            z3.Implies(t < ta, xj <= xb),  # no member has stood yet: ordered
            z3.Implies(z3.And(t >= ta, t <= gj), xj <= pj),  # before its own move again
            z3.Implies(t > gj, xj == pj + g_j),
            z3.Implies(z3.And(t > gj, t >= start), g_up >= g_j),  # earlier start, higher program
            z3.Implies(t >= tj, xb >= pj),  # x_b nondecreasing, x_b(T_j) >= P_j
            z3.Implies(z3.And(t >= ta, t < start), xb <= pb),
        ]
        envelope = z3.If(t < start, xb, pb + g_up)
        return prove(hyps, xj <= envelope)

    def lower() -> Outcome:
        g_lo, g_j = z3.Reals("go_lo go_j")
        go = ga if variant == "lower_goes_at_own_time" else gb
        hyps = [
            *base,
            g_lo >= 0,
            g_j >= 0,
            z3.Implies(t <= ta, xa <= xj),  # ordered until the lower one's standstill
            z3.Implies(t >= ta, xj >= pa),  # x_j(t) >= x_j(T_a) >= x_a(T_a) = P_a
            z3.Implies(t > gj, xj == pj + g_j),
            z3.Implies(z3.And(t > gj, t >= go), g_j >= g_lo),  # j started earlier, higher program
            z3.Implies(z3.And(t > go, t <= gj), g_lo <= pj - pa),  # only the latest mover is later
        ]
        envelope = z3.If(t <= ta, xa, z3.If(t <= go, pa, pa + g_lo))
        return prove(hyps, envelope <= xj)

    def standing_member() -> Outcome:
        # a member whose program turns to braking (switch at s_j) before it can move again
        # (G_j >= s_j) stands at P_j for ever; the lower one's switch s_lo <= s_j: when the
        # lower envelope would move (at G_b >= G_j) its program is braking, so it stands too
        s_lo, s_j, g_lo = z3.Reals("switch_lo switch_j go_lo")
        moves = [g_lo > 0] if variant == "lower_keeps_going" else [z3.Implies(gb >= s_lo, g_lo == 0)]
        hyps = [*base, s_lo <= s_j, s_j <= gj, g_lo >= 0, *moves, t > gb]
        return prove(hyps, pa + g_lo <= pj)

    return prove_all(
        {
            "the upper envelope is ahead": upper,
            "the lower envelope is behind": lower,
            "a member that stands for ever keeps the lower envelope standing": standing_member,
        }
    )


SEARCH_BAND = Fraction(1, 10**6)
SEARCH_BAND_TIGHT = Fraction(1, 10**9)


@obligation(
    "monotone.certificates",
    solver="z3",
    statement="each certificate of the grid search reads its envelope in the sound direction: a "
    "trajectory ahead at every instant reaches a position no later (step and leave headways "
    "from the upper envelope); the lower envelope's stopping point is no further (the stop "
    "margin); the lower envelope's front gap is no smaller at every instant, and a node gap it "
    "reaches at or below need - band bounds every member's certified gap below need; the "
    "clearing-time bound 2d / (v + sqrt(v^2 + 2 a_max d)), max'ed with d / v_max, is "
    "nondecreasing in the distance d and nonincreasing in the speed v (the upper envelope's "
    "position and speed after the step bound it for every member); the fewest whole steps "
    "ceil(x_lo - 1e-6) of the leave's front check is no more than any member's ceil(up(x)) when "
    "x_lo <= x + 1e-7; a margin that fails on an envelope by the band fails at every member "
    "(and so is not accepted, strictly or not) when float errors stay below half the band (E11)",
    assumptions="E11: every recomputed margin is within eps < band / 2 of its exact value "
    "(band = SEARCH_BAND (1 + scale) = 1e-6 (1 + scale), or 1e-9 (1 + scale) for the stop's "
    "distances at jerks <= 0; measured in tests/test_proofs_bounds.py); exact margins ordered "
    "by the envelopes; a_max, v_max > 0; d >= 0, v >= 0",
    variants={
        "band_eps": "a band of eps instead of more than 2 eps",
        "lower_reaches_first": "the reach time read from the lower envelope",
        "upper_stops_first": "the stopping point read from the upper envelope",
        "front_from_upper": "the front gap read from the upper envelope",
        "front_without_band": "a reached node at or below need (no band) taken as a failure",
        "bound_increasing_in_v": "the clearing-time bound claimed nondecreasing in the speed",
        "steps_without_slack": "the fewest steps ceil(x_lo) with x_lo up to 1e-7 above x",
    },
)
def certificates(variant: str | None) -> Outcome:
    eps, band, need = z3.Reals("eps band need")
    errs = [eps > 0, band == eps] if variant == "band_eps" else [eps > 0, band > 2 * eps]

    def band_part() -> Outcome:
        c_env, e_env, c_j, e_j = z3.Reals("computed_env exact_env computed_j exact_j")
        hyps = [*errs, e_j <= e_env, c_env - e_env <= eps, e_env - c_env <= eps]
        hyps += [c_j - e_j <= eps, c_env <= need - band]
        return prove(hyps, c_j < need)

    def reach() -> Outcome:
        # t_env: first time the envelope reaches the goal; at t_j the member has reached it
        goal, t_env, t_j, x_env_tj, x_j_tj, x_lo_tj = z3.Reals("goal t_env t_j x_env x_j x_lo")
        first = [z3.Implies(t_j < t_env, x_env_tj < goal), x_j_tj >= goal]
        if variant == "lower_reaches_first":
            return prove([*first, x_lo_tj <= x_j_tj, z3.Implies(t_j < t_env, x_lo_tj < goal)], t_env <= t_j)
        return prove([*first, x_env_tj >= x_j_tj], t_env <= t_j)

    def stop() -> Outcome:
        enter, end_lo, end_j, end_hi = z3.Reals("enter end_lo end_j end_hi")
        end = end_hi if variant == "upper_stops_first" else end_lo
        hyps = [end_lo <= end_j, end_j <= end_hi, enter - end <= need]
        return prove(hyps, enter - end_j <= need)

    def front() -> Outcome:
        f, x_lo, x_j, x_hi, slack = z3.Reals("front x_lo x_j x_hi slack")
        node, bound_j, min_j = z3.Reals("node_lower bound_member min_member")
        x_env = x_hi if variant == "front_from_upper" else x_lo
        below = need if variant == "front_without_band" else need - band
        hyps = [*errs, slack > 0, x_lo <= x_j, x_j <= x_hi]
        hyps += [node >= f - x_env - slack - eps, node <= below]  # a node of the envelope
        hyps += [min_j <= f - x_j, bound_j <= min_j - slack + eps]  # the member's certified bound
        return prove(hyps, bound_j < need)

    def clearing() -> Outcome:
        d1, d2, v1, v2, am, vm, r1, r2, r3 = z3.Reals("d1 d2 v1 v2 a_max v_max r1 r2 r3")
        dom = [am > 0, vm > 0, d1 >= 0, d1 <= d2, v1 >= 0, v1 <= v2, r1 >= 0, r2 >= 0, r3 >= 0]
        dom += [r1 * r1 == v1 * v1 + 2 * am * d1, r2 * r2 == v2 * v2 + 2 * am * d1]
        dom += [r3 * r3 == v1 * v1 + 2 * am * d2]

        def bound(d: Any, v: Any, r: Any) -> Any:
            acc = 2 * d / (v + r)
            return z3.If(d <= 0, z3.RealVal(0), z3.If(d / vm > acc, d / vm, acc))

        in_v = bound(d1, v1, r1) <= bound(d1, v2, r2)
        if variant != "bound_increasing_in_v":
            in_v = bound(d1, v2, r2) <= bound(d1, v1, r1)
        return prove(dom + [z3.Or(v1 > 0, d1 > 0)], z3.And(bound(d1, v1, r1) <= bound(d2, v1, r3), in_v))

    def steps() -> Outcome:
        x_lo, x, up_x = z3.Reals("x_lo x up_x")
        n_lo, n_j = z3.Ints("n_lo n_j")
        slack = Fraction(0) if variant == "steps_without_slack" else Fraction(1, 10**6)
        hyps = [x_lo <= x + z3.RealVal(Fraction(1, 10**7)), up_x >= x]
        hyps += [n_lo - 1 < x_lo - z3.RealVal(slack), x_lo - z3.RealVal(slack) <= n_lo]  # ceil
        hyps += [n_j - 1 < up_x, up_x <= n_j]  # the verifier's ceil(up(up(T - t1) / dt))
        return prove(hyps, n_lo <= n_j, logic=None)

    return prove_all(
        {
            "a margin beyond the band fails at every member": band_part,
            "reach times from the upper envelope": reach,
            "stopping points from the lower envelope": stop,
            "front gaps from the lower envelope": front,
            "the clearing-time bound is monotone": clearing,
            "the fewest whole steps": steps,
        }
    )


@obligation(
    "monotone.standing_side",
    solver="z3",
    statement="the grid search decides every jerk <= 0 with one verdict (at 0) when "
    "dynamics.stands_under_braking(v, a), i.e. v < TINY and a < TINY: run's reading of "
    "subnormals (v < TINY reads as 0, with a < 0 as 0; then |a| < TINY reads as 0) leaves "
    "v = a = 0, so its fast path (v > 0) is not taken and its loop's first phase is the "
    "standing branch (v <= 0, a <= 0, jerk <= 0), whose segment and state do not contain the "
    "jerk: every such jerk gets the same step, and the search's predicates read the jerk only "
    "through the step",
    assumptions="run as written (its entry reading, fast-path guard and first loop phase "
    "modelled over the reals, TINY = the smallest normal float > 0); a duration > 0 (at 0 "
    "run returns the read state with no segment, the same for every jerk too); the "
    "predicates' reading of the jerk through run only is checked by the tests "
    "(tests/test_dynamics.py, test_emergency_search.py)",
    variants={
        "v_at_tiny": "the predicate with v <= TINY (a speed of exactly TINY is not read as 0: "
        "the car moves and the braking jerks stop it at different points)",
        "a_at_tiny": "the predicate with a <= TINY",
        "positive_jerks": "the side claimed for jerks >= 0 too",
    },
)
def standing_side(variant: str | None) -> Outcome:
    v, a, j, tiny = z3.Reals("v a j tiny")
    v_ok = v <= tiny if variant == "v_at_tiny" else v < tiny
    a_ok = a <= tiny if variant == "a_at_tiny" else a < tiny
    # run's entry reading, as written
    v1 = z3.If(v < tiny, z3.RealVal(0), v)
    a1 = z3.If(z3.And(v < tiny, a < 0), z3.RealVal(0), a)
    a2 = z3.If(z3.And(-tiny < a1, a1 < tiny), z3.RealVal(0), a1)
    side = j <= 0 if variant != "positive_jerks" else j >= 0
    hyps = [tiny > 0, v >= 0, v_ok, a_ok, side]
    fast_path = v1 > 0
    standing_branch = z3.And(v1 <= 0, a2 <= 0, j <= 0)
    return prove(hyps, z3.And(z3.Not(fast_path), standing_branch, v1 == 0, a2 == 0))
