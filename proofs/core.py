"""The obligation machinery: a registry, a z3 prover with vacuity and domain checks, sympy
identities, and the accounting that makes every run deterministic.

An obligation is a named claim with stated assumptions. ``check(variant)`` returns an
:class:`Outcome`. ``variant=None`` is the claim itself (it must be *proved*); every other
variant is a deliberately wrong version of the claim (a sign flipped, a margin dropped, a
phase forgotten, an envelope too low) that the same machinery must *refute* with a
counterexample (tests/test_proofs_wrong.py).

z3 claims: ``prove(hyps, goal)`` first checks that ``hyps`` alone are satisfiable (a vacuous
proof is a defect, reported as ``vacuous``), then that every square root the claim uses has a
nonnegative argument at *every* point the hypotheses admit (a point where it is negative would
silently drop out of the claim: reported as ``excluded``, with the point), then that
``hyps and not goal`` is unsatisfiable.

Determinism: every z3 query runs in a fresh ``z3.Context`` (its resource counter starts at 0,
and no term created by an earlier obligation can change its search) under a fixed resource
limit ``rlimit`` (z3's deterministic step counter), never a wall-clock timeout. A query that
exhausts its limit is ``unknown``, a failure, and it is the same failure on every machine and
under any load. ``python -m proofs --rlimits`` prints the count every query needed.

Parts: :func:`prove_all` names the parts of an obligation. Every query is recorded with the
path of the part it belongs to (:data:`METER`), so a test can check that each machine-checked
part of each obligation is refuted by at least one wrong variant (no part is a tautology).
"""

from __future__ import annotations

import random
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Any

import sympy as sp
import z3

# Per-query resource limit (z3's ``rlimit``). The largest count any query of the proved claims
# needs is printed by ``python -m proofs --rlimits`` (about 2.6e5 with z3 5.5); the default
# leaves a factor of more than 30. An obligation may set its own (``rlimit=`` of
# ``obligation``); none needs to today.
DEFAULT_RLIMIT = 8_000_000


@dataclass
class Outcome:
    status: str  # proved | refuted | unknown | vacuous | excluded | error
    detail: str = ""
    counterexample: dict[str, Any] | None = None

    @property
    def proved(self) -> bool:
        return self.status == "proved"


@dataclass(frozen=True)
class Query:
    """One machine check: its part path, what it checked and the resources it used."""

    part: str
    kind: str  # assumptions | domain | claim | witness | identity
    result: str  # proved | refuted | unknown (claim and witness); sat / unsat otherwise
    rlimit_used: int
    rlimit: int


class _Meter:
    """Collects the queries of the obligation being checked (see :meth:`Obligation.check`)."""

    def __init__(self) -> None:
        self.queries: list[Query] = []
        self.parts: list[str] = []
        self.rlimit = DEFAULT_RLIMIT

    @property
    def path(self) -> str:
        return "/".join(self.parts)

    def record(self, kind: str, result: str, used: int = 0) -> None:
        self.queries.append(Query(self.path, kind, result, used, self.rlimit))


METER = _Meter()


@contextmanager
def _part(name: str) -> Iterator[None]:
    METER.parts.append(name)
    try:
        yield
    finally:
        METER.parts.pop()


@dataclass
class Obligation:
    name: str
    solver: str  # "z3", "sympy", "z3+sympy"
    kind: str  # "formal"; "semi-formal" is registered but fails ``python -m proofs`` (README)
    statement: str
    assumptions: str
    fn: Callable[[str | None], Outcome]
    variants: dict[str, str] = field(default_factory=dict)  # wrong variant -> what is wrong
    rlimit: int = DEFAULT_RLIMIT  # per z3 query

    def check(self, variant: str | None = None) -> Outcome:
        return self.check_metered(variant)[0]

    def check_metered(self, variant: str | None = None) -> tuple[Outcome, list[Query]]:
        """The outcome and every query it took (part path, kind, result, rlimit count)."""
        if variant is not None and variant not in self.variants:
            raise KeyError(f"{self.name}: no variant {variant!r}")
        saved = (METER.queries, METER.parts, METER.rlimit)
        METER.queries, METER.parts, METER.rlimit = [], [], self.rlimit
        try:
            out = self.fn(variant)
            return out, METER.queries
        finally:
            METER.queries, METER.parts, METER.rlimit = saved


REGISTRY: dict[str, Obligation] = {}


def obligation(
    name: str,
    *,
    solver: str,
    statement: str,
    assumptions: str,
    kind: str = "formal",
    variants: dict[str, str] | None = None,
    rlimit: int = DEFAULT_RLIMIT,
) -> Callable[[Callable[[str | None], Outcome]], Callable[[str | None], Outcome]]:
    """Register ``fn(variant) -> Outcome`` as an obligation."""
    if kind not in ("formal", "semi-formal"):
        raise ValueError(kind)

    def deco(fn: Callable[[str | None], Outcome]) -> Callable[[str | None], Outcome]:
        if name in REGISTRY:
            raise ValueError(f"duplicate obligation {name}")
        REGISTRY[name] = Obligation(
            name, solver, kind, statement, assumptions, fn, dict(variants or {}), rlimit
        )
        return fn

    return deco


# ---------------------------------------------------------------------------------------
# sympy -> z3


class Z3Env:
    """Maps sympy symbols to z3 reals; collects side definitions and square roots.

    A square root ``sqrt(x)`` becomes a fresh variable ``r`` defined by ``r >= 0, r^2 = x``;
    :func:`prove` requires ``x >= 0`` to follow from the hypotheses (else ``excluded``)."""

    def __init__(self) -> None:
        self.vars: dict[sp.Symbol, z3.ArithRef] = {}
        self.side: list[z3.BoolRef] = []  # definitions of auxiliary variables (equalities)
        self.sqrts: list[tuple[z3.ArithRef, z3.ArithRef]] = []  # (r, x) in creation order
        self._sqrt: dict[sp.Expr, z3.ArithRef] = {}

    def var(self, s: sp.Symbol) -> z3.ArithRef:
        if s not in self.vars:
            self.vars[s] = z3.Real(str(s))
        return self.vars[s]

    def sqrt(self, x: Any) -> z3.ArithRef:
        """A z3 square root of the z3 term ``x`` (inner roots are created first)."""
        r = z3.Real(f"sqrt{len(self.sqrts)}")
        self.sqrts.append((r, x))
        return r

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
                env._sqrt[base] = env.sqrt(to_z3(base, env))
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
# Queries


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
            elif z3.is_true(val) or z3.is_false(val):
                out[d.name()] = z3.is_true(val)
            else:
                out[d.name()] = str(val)
        except Exception:  # pragma: no cover - exotic values
            out[d.name()] = str(val)
    return out


def _check(constraints: Sequence[Any], logic: str | None) -> tuple[Any, dict[str, Any] | None, str, int]:
    """Satisfiability of ``constraints`` in a fresh context under the current rlimit:
    (z3 result, model or None, reason unknown, rlimit count used)."""
    ctx = z3.Context()
    s = z3.SolverFor(logic, ctx=ctx) if logic else z3.Solver(ctx=ctx)
    s.set("rlimit", METER.rlimit)
    for c in constraints:
        s.add(c.translate(ctx))
    r = s.check()
    st = s.statistics()
    keys = st.keys()
    used = int(st.get_key_value("rlimit count")) if "rlimit count" in keys else 0
    model = _model_dict(s.model()) if r == z3.sat else None
    reason = s.reason_unknown() if r == z3.unknown else ""
    return r, model, reason, used


def _consts(exprs: Sequence[Any]) -> set[str]:
    """Names of the uninterpreted constants in ``exprs``."""
    seen: set[int] = set()
    out: set[str] = set()
    stack = [e for e in exprs if z3.is_expr(e)]
    while stack:
        e = stack.pop()
        if e.get_id() in seen:
            continue
        seen.add(e.get_id())
        if z3.is_const(e) and e.decl().kind() == z3.Z3_OP_UNINTERPRETED:
            out.add(e.decl().name())
        stack.extend(e.children())
    return out


def _relevant_sqrts(env: Z3Env | None, exprs: Sequence[Any]) -> list[tuple[Any, Any]]:
    """The square roots the constraints use, directly or through other roots and side
    definitions, in creation order (inner roots first)."""
    if env is None or not env.sqrts:
        return []
    names = _consts(list(exprs))
    changed = True
    while changed:
        changed = False
        for r, x in env.sqrts:
            if r.decl().name() in names:
                new = _consts([x]) - names
                if new:
                    names |= new
                    changed = True
        for c in env.side:
            cs = _consts([c])
            if cs & names and cs - names:
                names |= cs
                changed = True
    return [(r, x) for r, x in env.sqrts if r.decl().name() in names]


def prove(
    hyps: Sequence[Any],
    goal: Any,
    env: Z3Env | None = None,
    logic: str | None = "QF_NRA",
) -> Outcome:
    """Prove ``hyps => goal`` over the reals (``env``: side definitions and square roots)."""
    side = list(env.side) if env is not None else []
    roots = _relevant_sqrts(env, [*hyps, goal])
    defs = [c for r, x in roots for c in (r >= 0, r * r == x)]
    r, _, reason, used = _check([*side, *defs, *hyps], logic)
    METER.record("assumptions", str(r), used)
    if r == z3.unsat:
        return Outcome("vacuous", "the assumptions are unsatisfiable")
    if r != z3.sat:
        return Outcome("unknown", f"assumptions: {reason}")
    # No point the hypotheses admit may drop out of the claim because a square root is undefined
    # there: its argument must be >= 0 wherever the hypotheses hold (inner roots defined first).
    for k, (root, x) in enumerate(roots):
        inner = [c for rr, xx in roots[:k] for c in (rr >= 0, rr * rr == xx)]
        r, model, reason, used = _check([*side, *inner, *hyps, x < 0], logic)
        METER.record("domain", str(r), used)
        if r == z3.sat:
            return Outcome(
                "excluded",
                f"the assumptions admit points where the argument of {root} is negative "
                "(they would silently drop out of the claim)",
                model,
            )
        if r != z3.unsat:
            return Outcome("unknown", f"domain of {root}: {reason}")
    r, model, reason, used = _check([*side, *defs, *hyps, z3.Not(goal)], logic)
    if r == z3.unsat:
        METER.record("claim", "proved", used)
        return Outcome("proved")
    if r == z3.sat:
        METER.record("claim", "refuted", used)
        return Outcome("refuted", "counterexample found", model)
    METER.record("claim", "unknown", used)
    return Outcome("unknown", reason)


def satisfiable(constraints: Sequence[Any], env: Z3Env | None = None) -> Outcome:
    """A witness obligation: the constraints have a model (``proved`` = a witness was found;
    ``refuted`` = none exists). Square roots are defined as in :func:`prove`."""
    side = list(env.side) if env is not None else []
    roots = _relevant_sqrts(env, list(constraints))
    defs = [c for r, x in roots for c in (r >= 0, r * r == x)]
    r, model, reason, used = _check([*side, *defs, *constraints], "QF_NRA")
    if r == z3.sat:
        METER.record("witness", "proved", used)
        return Outcome("proved", "witness found", model)
    if r == z3.unsat:
        METER.record("witness", "refuted", used)
        return Outcome("refuted", "no witness exists", {"witness": "none"})
    METER.record("witness", "unknown", used)
    return Outcome("unknown", reason)


def prove_all(parts: Mapping[str, Callable[[], Outcome]] | Sequence[Callable[[], Outcome]]) -> Outcome:
    """Every part must be proved. Each part runs (also after a failure, so that a wrong
    variant is seen to refute every part it breaks) under its name (a mapping's key, else its
    index); the outcome is ``refuted`` if any part is refuted, else the first failure."""
    items = list(parts.items()) if isinstance(parts, Mapping) else [(str(i), p) for i, p in enumerate(parts)]
    failures: list[tuple[str, Outcome]] = []
    for name, p in items:
        with _part(name):
            o = p()
        if not o.proved:
            failures.append((name, o))
    if not failures:
        return Outcome("proved", f"{len(items)} parts")
    refuted = [(n, o) for n, o in failures if o.status == "refuted"]
    name, first = refuted[0] if refuted else failures[0]
    names = ", ".join(n for n, _ in (refuted or failures))
    return Outcome(first.status, f"part {names}: {first.detail}", first.counterexample)


def sym_identity(
    lhs: sp.Expr,
    rhs: sp.Expr,
    sample: Callable[[random.Random], dict[sp.Symbol, sp.Rational]] | None = None,
) -> Outcome:
    """``lhs == rhs`` as an identity of expressions (sympy). When it is not one, a refutation
    needs a concrete point (drawn by ``sample`` inside the assumptions) where they differ."""
    out = _sym_identity(lhs, rhs, sample)
    METER.record("identity", out.status)
    return out


def _sym_identity(
    lhs: sp.Expr,
    rhs: sp.Expr,
    sample: Callable[[random.Random], dict[sp.Symbol, sp.Rational]] | None,
) -> Outcome:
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


def exact_fact(holds: bool, detail: str = "", witness: dict[str, Any] | None = None) -> Outcome:
    """A check computed exactly outside the solvers (sympy rationals and algebraic numbers, or a
    finite graph), recorded as a part like an identity: ``proved`` when it holds, else
    ``refuted`` with ``witness`` (the numbers that show it)."""
    out = Outcome("proved", detail) if holds else Outcome("refuted", detail, witness or {"fact": detail})
    METER.record("identity", out.status)
    return out


def rat(x: float | int | str) -> sp.Rational:
    return sp.Rational(x)
