"""Obligations for worlds that are not the shield's own dynamics: ``shield.held_acceleration``
(an explicit-Euler world that holds the acceleration per simulation step, e.g. highway-env)."""

from __future__ import annotations

from fractions import Fraction

import z3

from shield.held_acceleration import allowance_factor

from .core import Outcome, obligation, prove, prove_all


def _abs_le(x: z3.ArithRef, bound: z3.ArithRef) -> z3.BoolRef:
    return z3.And(x <= bound, -bound <= x)


CHORD = Fraction(1, 8)


def node_factor(n: int) -> Fraction:
    """The node bound ``max_k |D_k| / (A h^2)`` that ``shield.held_acceleration`` claims: its
    ``allowance_factor`` less the chord term (exact: the factors are dyadic rationals)."""
    return Fraction(allowance_factor(n)) - CHORD


@obligation(
    "worlds.held_acceleration",
    solver="z3",
    statement="shield.held_acceleration: with the commands of substep_commands the Euler world "
    "(x += v h, v += c h) keeps |x_world - s_exact| <= delta = allowance_factor(n) A h^2 = "
    "A h^2 (max_k (n-k)(2k-1)/(2(n-1)) + 1/8) over a decision step (the code's factor is the "
    "claim), and the inflated scene's verdict holds for it. (1), (2) the "
    "left-Riemann error of one substep, e = integral of (v(t) - v(t_k)), is at most A h^2 / 2 "
    "in size for a substep of one jerk piece and of two (the acceleration may jump between them: "
    "the reset at standstill); (3) node deviation D_k = -(e_0 + .. + e_(k-1)) + (k-1)/(n-1) "
    "(e_0 + .. + e_(n-1)) (the speeds follow the exact ones, the first and last commands carry "
    "q = E / ((n-1) h^2)) is within node_factor(n) A h^2 for n = 2, 3, 5, 8; (4) a jerk piece "
    "departs from its chord by at most A h^2 / 8; (5) the world between nodes (straight pieces) "
    "is within max |D| + A h^2 / 8; (6) inflation: |x_w - s_e| <= delta, the exact ego outside "
    "the zone widened by delta (or past its widened exit, or short of the front vehicle by more "
    "than sg_d + delta) puts the world's ego outside the zone (past its exit, more than sg_d "
    "short of the front vehicle)",
    assumptions="|a(t)| <= A = max(a_max, -a_min) along the exact profile (step_ego keeps a in "
    "[a_min, a_max]; at standstill and in the limiter the speed's slope is 0); a substep of more "
    "than two pieces repeats step (2) per piece (the error of each piece is bounded by its own "
    "length, and the speed offset it starts from by A times its start); the world's position "
    "between nodes is the straight line (highway-env exists only at its nodes)",
    variants={
        "substep_quarter": "(1), (2) the substep error bound A h^2 / 4",
        "nodes_k_half": "(3) the node bound at its largest k taken as (n - k)(2k - 1) / (4 (n - 1))",
        "chord_16": "(4), (5) the chord term A h^2 / 16",
        "one_sided": "(6) the zone's exit not moved by delta",
    },
)
def held_acceleration(variant: str | None) -> Outcome:
    A, h, a0, j, b, j2, tau, t = z3.Reals("A h a0 j b j2 tau t")
    sub = Fraction(1, 4) if variant == "substep_quarter" else Fraction(1, 2)
    chord = Fraction(1, 16) if variant == "chord_16" else CHORD
    B = A * h * h
    base = [A > 0, h > 0]

    def one_piece() -> Outcome:
        e = a0 * h * h / 2 + j * h * h * h / 6
        return prove([*base, _abs_le(a0, A), _abs_le(a0 + j * h, A)], _abs_le(e, sub * B))

    def two_pieces() -> Outcome:
        r = h - tau
        off = a0 * tau + j * tau * tau / 2  # v(tau) - v(0)
        e = a0 * tau * tau / 2 + j * tau**3 / 6 + off * r + b * r * r / 2 + j2 * r**3 / 6
        hyps = [
            *base,
            tau >= 0,
            tau <= h,
            _abs_le(a0, A),
            _abs_le(a0 + j * tau, A),
            _abs_le(b, A),
            _abs_le(b + j2 * r, A),
        ]
        return prove(hyps, _abs_le(e, sub * B))

    def nodes(n: int) -> Outcome:
        es = z3.Reals(" ".join(f"e{i}" for i in range(n)))
        bound = node_factor(n) / 2 if variant == "nodes_k_half" else node_factor(n)
        hyps = [*base, *(_abs_le(e, B / 2) for e in es)]
        total = z3.Sum(es)
        goals = [_abs_le(-z3.Sum(es[:k]) + Fraction(k - 1, n - 1) * total, bound * B) for k in range(1, n)]
        return prove(hyps, z3.And(goals))

    def chord_piece() -> Outcome:
        # s(t) - (t/h) s(h) for s = v0 t + a0 t^2/2 + j t^3/6 (v0 cancels)
        dev = a0 * t * t / 2 + j * t**3 / 6 - t / h * (a0 * h * h / 2 + j * h**3 / 6)
        hyps = [*base, t >= 0, t <= h, _abs_le(a0, A), _abs_le(a0 + j * h, A)]
        return prove(hyps, _abs_le(dev, chord * B))

    def between_nodes() -> Outcome:
        # world = chord of the world's nodes; exact = its own chord + dev; deviations d0, d1 at the nodes
        d0, d1, f, dev, dmax = z3.Reals("d0 d1 f dev dmax")
        world_minus_exact = (1 - f) * d0 + f * d1 - dev
        hyps = [*base, f >= 0, f <= 1, _abs_le(d0, dmax), _abs_le(d1, dmax), _abs_le(dev, CHORD * B)]
        return prove(hyps, _abs_le(world_minus_exact, dmax + chord * B))

    def inflation() -> Outcome:
        sw, se, delta, enter, exit_, front, sg = z3.Reals("sw se delta enter exit front sg")
        hyps = [delta >= 0, sg >= 0, _abs_le(sw - se, delta)]
        widen = 0 if variant == "one_sided" else delta
        return prove(
            hyps,
            z3.And(
                z3.Implies(se < enter - delta, sw < enter),
                z3.Implies(se >= exit_ + widen, sw >= exit_),
                z3.Implies(front - se > sg + delta, front - sw > sg),
            ),
        )

    parts = {
        "(1) substep, one piece": one_piece,
        "(2) substep, two pieces": two_pieces,
        **{f"(3) nodes n={n}": (lambda n=n: nodes(n)) for n in (2, 3, 5, 8)},
        "(4) chord": chord_piece,
        "(5) between nodes": between_nodes,
        "(6) inflation": inflation,
    }
    return prove_all(parts)
