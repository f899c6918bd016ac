"""Envelopes for the comparison lemma (proofs/README.md, "Lemma C").

Every optimality and worst-case obligation compares an arbitrary admissible history with an
*envelope*: a maneuver profile (the emergency stop, the leave) or a worst case of H. The
envelope is explicit here: :func:`integrate_phases` integrates its phases piece by piece with
sympy (``a' = j`` for the acceleration state, ``v' = a`` in free motion and ``0`` pinned at
``v_max``, ``s' = v``), so each piece is a polynomial in the time ``t``, valid on ``[lo, hi)``.
The obligations then ask z3 about each piece with ``t`` a free (universally quantified)
variable on that piece: that the piece obeys DESIGN.md's rules (:func:`obeys_rule`), that the
comparison's pointwise hypothesis holds there, and the inequality the claim needs.

The rules in z3 (DESIGN.md, "Ego dynamics"): :func:`speed_rule` is ``f(v, a)``, the speed's
derivative (0 while the limiter pins ``v = v_max`` with ``a > 0``, else ``a``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import sympy as sp
import z3

from .core import Outcome, Z3Env, prove

t = sp.Symbol("t", real=True)  # time along an envelope [s], from its start
_x = sp.Dummy("x", real=True)


@dataclass(frozen=True)
class Piece:
    """One piece of an envelope: valid for ``lo <= t < hi`` (``hi`` may be ``oo``)."""

    name: str
    lo: sp.Expr
    hi: sp.Expr
    mode: str  # "free" (a' = j, v' = a) | "pinned" (v = v_max, a' = j) | "stand" (v = a = 0)
    jerk: sp.Expr
    a: sp.Expr  # acceleration state, a function of t
    v: sp.Expr
    s: sp.Expr

    def at(self, which: str, when: sp.Expr) -> sp.Expr:
        return sp.expand(getattr(self, which).subs(t, when))


def integrate_phases(
    v0: sp.Expr, a0: sp.Expr, phases: Sequence[tuple[str, sp.Expr, str, sp.Expr]], s0: sp.Expr | int = 0
) -> list[Piece]:
    """The envelope of ``phases`` = ``(name, end time, mode, jerk)`` from ``(s0, v0, a0)`` at
    ``t = 0``: each piece integrated from the state the previous one ended in."""
    pieces: list[Piece] = []
    s_k, v_k, a_k, lo = sp.sympify(s0), sp.sympify(v0), sp.sympify(a0), sp.Integer(0)
    for name, hi, mode, jerk in phases:
        if mode == "stand":
            a = sp.Integer(0)
            v = sp.Integer(0)
        else:
            a = sp.expand(a_k + sp.integrate(sp.sympify(jerk), (_x, lo, t)))
            v = v_k if mode == "pinned" else sp.expand(v_k + sp.integrate(a.subs(t, _x), (_x, lo, t)))
        s = sp.expand(s_k + sp.integrate(sp.sympify(v).subs(t, _x), (_x, lo, t)))
        pieces.append(Piece(name, lo, sp.sympify(hi), mode, sp.sympify(jerk), a, sp.sympify(v), s))
        if hi is not sp.oo:
            s_k, v_k, a_k, lo = s.subs(t, hi), sp.sympify(v).subs(t, hi), a.subs(t, hi), sp.sympify(hi)
    return pieces


def speed_rule(v: Any, a: Any, vmax: Any) -> Any:
    """DESIGN.md's speed derivative f(v, a): 0 while pinned at v_max with a > 0, else a."""
    return z3.If(z3.And(v >= vmax, a > 0), z3.RealVal(0), a)


def in_piece(env: Z3Env, p: Piece) -> list[Any]:
    """``lo <= t < hi`` for the z3 time ``env(t)``."""
    tt = env(t)
    out = [tt >= env(p.lo)]
    if p.hi is not sp.oo:
        out.append(tt < env(p.hi))
    return out


def piece_checks(
    pieces: Sequence[Piece],
    check: Callable[[Piece, Z3Env], tuple[list[Any], Any]],
    base: Callable[[Z3Env], list[Any]],
    label: str,
) -> dict[str, Callable[[], Outcome]]:
    """One z3 part per piece: ``check(piece, env) -> (hyps, goal)`` about the z3 time
    ``env(t)``, a free (so universally quantified) variable on ``[lo, hi)``, under the
    branch's assumptions ``base(env)``."""
    parts: dict[str, Callable[[], Outcome]] = {}
    for p in pieces:

        def run(p: Piece = p) -> Outcome:
            env = Z3Env()
            hyps, goal = check(p, env)
            return prove(base(env) + in_piece(env, p) + hyps, goal, env)

        parts[f"{label} [{p.name}]"] = run
    return parts
