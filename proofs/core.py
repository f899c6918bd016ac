"""The obligation machinery: a registry, a z3 prover with a vacuity check, sympy identities.

An obligation is a named claim with stated assumptions. ``check(variant)`` returns an
:class:`Outcome`. ``variant=None`` is the claim itself (it must be *proved*); every other
variant is a deliberately wrong version (a sign flipped, a margin dropped, a phase forgotten)
that the same machinery must *refute* with a counterexample (tests/test_proofs_wrong.py).

z3 claims: ``prove(hyps, goal)`` first checks that ``hyps`` alone are satisfiable (a vacuous
proof is a defect and reported as ``vacuous``), then that ``hyps and not goal`` is
unsatisfiable. ``unknown`` and timeouts are failures. Square roots are encoded as a fresh
variable ``r >= 0`` with ``r^2 = x`` (:func:`to_z3`).
"""

from __future__ import annotations

import random
import signal
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Any

import sympy as sp
import z3

DEFAULT_TIMEOUT_S = 20.0


@dataclass
class Outcome:
    status: str  # proved | refuted | unknown | vacuous | timeout | error
    detail: str = ""
    counterexample: dict[str, Any] | None = None

    @property
    def proved(self) -> bool:
        return self.status == "proved"


class ObligationTimeout(Exception):
    pass


@dataclass
class Obligation:
    name: str
    solver: str  # "z3", "sympy", "z3+sympy"
    kind: str  # "formal" or "semi-formal"
    statement: str
    assumptions: str
    fn: Callable[[str | None], Outcome]
    variants: dict[str, str] = field(default_factory=dict)  # wrong variant -> what is wrong
    timeout: float = DEFAULT_TIMEOUT_S

    def check(self, variant: str | None = None) -> Outcome:
        if variant is not None and variant not in self.variants:
            raise KeyError(f"{self.name}: no variant {variant!r}")
        return _with_alarm(lambda: self.fn(variant), self.timeout)


REGISTRY: dict[str, Obligation] = {}


def obligation(
    name: str,
    *,
    solver: str,
    statement: str,
    assumptions: str,
    kind: str = "formal",
    variants: dict[str, str] | None = None,
    timeout: float = DEFAULT_TIMEOUT_S,
) -> Callable[[Callable[[str | None], Outcome]], Callable[[str | None], Outcome]]:
    """Register ``fn(variant) -> Outcome`` as an obligation."""
    if kind not in ("formal", "semi-formal"):
        raise ValueError(kind)

    def deco(fn: Callable[[str | None], Outcome]) -> Callable[[str | None], Outcome]:
        if name in REGISTRY:
            raise ValueError(f"duplicate obligation {name}")
        REGISTRY[name] = Obligation(
            name, solver, kind, statement, assumptions, fn, dict(variants or {}), timeout
        )
        return fn

    return deco


def _with_alarm(thunk: Callable[[], Outcome], seconds: float) -> Outcome:
    def on_alarm(signum: int, frame: Any) -> None:
        raise ObligationTimeout()

    try:
        old = signal.signal(signal.SIGALRM, on_alarm)
    except ValueError:  # not the main thread: rely on z3's own timeouts
        return thunk()
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        return thunk()
    except ObligationTimeout:
        return Outcome("timeout", f"> {seconds:.0f} s")
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


# ---------------------------------------------------------------------------------------
# sympy -> z3


class Z3Env:
    """Maps sympy symbols to z3 reals; collects the side conditions of square roots."""

    def __init__(self) -> None:
        self.vars: dict[sp.Symbol, z3.ArithRef] = {}
        self.side: list[z3.BoolRef] = []
        self._sqrt: dict[sp.Expr, z3.ArithRef] = {}

    def var(self, s: sp.Symbol) -> z3.ArithRef:
        if s not in self.vars:
            self.vars[s] = z3.Real(str(s))
        return self.vars[s]

    def __call__(self, e: Any) -> Any:
        return to_z3(sp.sympify(e), self)


def to_z3(e: sp.Expr, env: Z3Env) -> Any:
    if isinstance(e, sp.Symbol):
        return env.var(e)
    if e.is_Integer:
        return z3.RealVal(int(e))
    if e.is_Rational:
        return z3.RealVal(Fraction(int(e.p), int(e.q)))
    if isinstance(e, sp.Add):
        out = to_z3(e.args[0], env)
        for x in e.args[1:]:
            out = out + to_z3(x, env)
        return out
    if isinstance(e, sp.Mul):
        out = to_z3(e.args[0], env)
        for x in e.args[1:]:
            out = out * to_z3(x, env)
        return out
    if isinstance(e, sp.Pow):
        base, ex = e.args
        if ex == sp.Rational(1, 2):
            if base not in env._sqrt:
                r = z3.Real(f"sqrt{len(env._sqrt)}")
                b = to_z3(base, env)
                env._sqrt[base] = r
                env.side += [r >= 0, r * r == b]
            return env._sqrt[base]
        if ex == sp.Rational(-1, 2):
            return 1 / to_z3(sp.sqrt(base), env)
        if ex.is_Integer:
            n = int(ex)
            b = to_z3(base, env)
            if n == 0:
                return z3.RealVal(1)
            out = b
            for _ in range(abs(n) - 1):
                out = out * b
            return out if n > 0 else 1 / out
        if ex.is_Rational and ex.q == 2:  # x^(k/2) = sqrt(x)^k
            return to_z3(sp.sqrt(base) ** int(ex.p), env)
    if isinstance(e, sp.Abs):
        x = to_z3(e.args[0], env)
        return z3.If(x >= 0, x, -x)
    if isinstance(e, sp.Max):
        xs = [to_z3(x, env) for x in e.args]
        out = xs[0]
        for x in xs[1:]:
            out = z3.If(out >= x, out, x)
        return out
    if isinstance(e, sp.Min):
        xs = [to_z3(x, env) for x in e.args]
        out = xs[0]
        for x in xs[1:]:
            out = z3.If(out <= x, out, x)
        return out
    raise TypeError(f"to_z3: unsupported term {e!r} ({type(e).__name__})")


# ---------------------------------------------------------------------------------------
# Provers


def _model_dict(m: z3.ModelRef) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for d in m.decls():
        if d.arity() > 0 or d.name().startswith("/"):
            continue  # interpretations of division by zero etc.
        val = m[d]
        try:
            if z3.is_rational_value(val):
                out[d.name()] = float(Fraction(val.numerator_as_long(), val.denominator_as_long()))
            elif z3.is_algebraic_value(val):
                out[d.name()] = float(val.approx(20).as_fraction())
            else:
                out[d.name()] = str(val)
        except Exception:  # pragma: no cover - exotic values
            out[d.name()] = str(val)
    return out


def _solver(timeout_s: float, logic: str | None) -> z3.Solver:
    s = z3.SolverFor(logic) if logic else z3.Solver()
    s.set("timeout", int(timeout_s * 1000))
    return s


def prove(
    hyps: Sequence[Any],
    goal: Any,
    env: Z3Env | None = None,
    timeout_s: float = DEFAULT_TIMEOUT_S,
    logic: str | None = "QF_NRA",
) -> Outcome:
    """Prove ``hyps => goal`` over the reals (``env.side``: square-root definitions)."""
    side = list(env.side) if env is not None else []
    t0 = time.perf_counter()
    s = _solver(timeout_s, logic)
    s.add(*side, *hyps)
    r = s.check()
    if r == z3.unsat:
        return Outcome("vacuous", "the assumptions are unsatisfiable")
    if r != z3.sat:
        return Outcome("unknown", f"assumptions: {s.reason_unknown()}")
    left = max(0.5, timeout_s - (time.perf_counter() - t0))
    s = _solver(left, logic)
    s.add(*side, *hyps, z3.Not(goal))
    r = s.check()
    if r == z3.unsat:
        return Outcome("proved")
    if r == z3.sat:
        return Outcome("refuted", "counterexample found", _model_dict(s.model()))
    return Outcome("unknown", s.reason_unknown())


def prove_all(parts: Sequence[Callable[[], Outcome]]) -> Outcome:
    """All parts must be proved; the first that is not decides the outcome."""
    for i, p in enumerate(parts):
        o = p()
        if not o.proved:
            o.detail = f"part {i}: {o.detail}"
            return o
    return Outcome("proved", f"{len(parts)} parts")


def satisfiable(constraints: Sequence[Any], env: Z3Env | None = None, timeout_s: float = 10.0) -> Outcome:
    """A witness obligation: the constraints have a model (``proved`` = a witness was found)."""
    side = list(env.side) if env is not None else []
    s = _solver(timeout_s, "QF_NRA")
    s.add(*side, *constraints)
    r = s.check()
    if r == z3.sat:
        return Outcome("proved", "witness found", _model_dict(s.model()))
    if r == z3.unsat:
        return Outcome("refuted", "no witness exists")
    return Outcome("unknown", s.reason_unknown())


def sym_identity(
    lhs: sp.Expr,
    rhs: sp.Expr,
    sample: Callable[[random.Random], dict[sp.Symbol, sp.Rational]] | None = None,
) -> Outcome:
    """``lhs == rhs`` as an identity of expressions (sympy). When it is not one, a refutation
    needs a concrete point (drawn by ``sample`` inside the assumptions) where they differ."""
    diff = sp.simplify(sp.expand(lhs - rhs))
    if diff == 0:
        return Outcome("proved")
    diff2 = sp.simplify(sp.radsimp(sp.together(diff)))
    if diff2 == 0:
        return Outcome("proved")
    if sample is None:
        return Outcome("unknown", f"difference not simplified to 0: {diff2}")
    rng = random.Random(1)
    for _ in range(50):
        point = sample(rng)
        val = sp.N(diff.subs(point), 30)
        if val.is_real and abs(val) > 1e-12:
            return Outcome(
                "refuted",
                f"differs by {float(val):.6g}",
                {str(k): float(x) for k, x in point.items()},
            )
    return Outcome("unknown", f"difference not simplified to 0 and no point found: {diff2}")


def rat(x: float | int | str) -> sp.Rational:
    return sp.Rational(x)
