"""Proofs that can fail: every obligation is proved (formal, with satisfiable assumptions), and
every deliberately wrong variant of it is refuted with a counterexample; together its variants
refute every machine-checked part of it (no part is a tautology). The machinery itself: vacuous
assumptions, square roots of negative arguments and exhausted resource limits are failures, and
a query's resource count does not depend on what ran before it."""

from __future__ import annotations

import pytest
import z3

from proofs import load_all
from proofs.core import DEFAULT_RLIMIT, REGISTRY, Obligation, Outcome, Z3Env, prove, prove_all

load_all()

NAMES = sorted(REGISTRY)  # a fixed order: xdist workers must collect the same tests
CHECKS = ("claim", "witness", "identity")


# Every obligation that exists (an edit that drops one must fail here, not pass quietly).
EXPECTED = (
    "ego.events_first_root",
    "ego.first_positive_root",
    "ego.never_settles",
    "ego.phase_flow",
    "ego.phase_ode",
    "ego.phase_orders",
    "ego.pinned_phase",
    "front.after_standstill",
    "front.curvature",
    "front.interpolation",
    "front.min_before_standstill",
    "front.node_values",
    "front.within_sg_d_now",
    "front.brake_end",
    "leave.clearing_time_lower",
    "leave.example_6_4",
    "leave.optimal_nonstanding",
    "leave.stop_first_bound",
    "monotone.certificates",
    "monotone.standing_side",
    "monotone.comparison",
    "monotone.envelopes",
    "others.accel_form_lower_bound",
    "others.arrival_accel",
    "others.arrival_cap",
    "others.arrival_lower_bound",
    "others.arrival_monotone",
    "others.front_worst",
    "others.ghost",
    "others.left_zone",
    "others.perception_box",
    "others.zone_arrival",
    "step.arrival_shift",
    "step.fallback_rule",
    "step.front_shift",
    "step.in_step_zone",
    "step.one_step_soundness",
    "step.recursive_feasibility",
    "step.stop_flow_invariant",
    "step.switch_invariance",
    "step.zone_classes",
    "stop.distance_monotone",
    "stop.optimal",
    "stop.ramp_hold",
    "stop.ramp_stop",
    "stop.rise",
    "stop.rise_capped",
    "stop.rounding_monotone",
    "stop.uncapped_bounds_capped",
    "tracker.composition",
    "tracker.front_min_travel",
    "tracker.new_id_bound",
    "tracker.occlusion_bound",
    "tracker.reach_distance",
    "worlds.held_acceleration",
)


def test_no_obligation_is_lost():
    assert sorted(REGISTRY) == sorted(EXPECTED)


def test_every_obligation_is_formal_and_has_a_wrong_variant():
    assert [n for n, ob in REGISTRY.items() if ob.kind != "formal"] == []
    assert [n for n, ob in REGISTRY.items() if not ob.variants] == []


@pytest.mark.parametrize("name", NAMES)
def test_obligation(name):
    """Proved; each variant refuted with a counterexample; every part refuted by some variant;
    each part one machine check (so that 'refuted' names what it refutes); headroom in rlimit."""
    ob = REGISTRY[name]
    out, queries = ob.check_metered(None)
    assert out.status == "proved", out.detail
    checks = [q.part for q in queries if q.kind in CHECKS]
    assert len(checks) == len(set(checks)), f"unnamed parts share a path: {checks}"
    # the largest count any query needs stays far below the fixed limit (z3 upgrades: re-measure)
    worst = max((q.rlimit_used for q in queries), default=0)
    assert worst * 10 <= ob.rlimit, f"rlimit headroom below 10x: {worst} of {ob.rlimit}"
    refuted: set[str] = set()
    for variant, what in ob.variants.items():
        o, vq = ob.check_metered(variant)
        assert o.status == "refuted", f"{variant} ({what}): {o.status} {o.detail}"
        assert o.counterexample, f"{variant}: a refutation must come with a counterexample"
        refuted |= {q.part for q in vq if q.kind in CHECKS and q.result == "refuted"}
    assert set(checks) <= refuted, f"parts no variant refutes: {sorted(set(checks) - refuted)}"


def test_vacuous_assumptions_are_a_failure():
    x = z3.Real("x")
    assert prove([x > 1, x < 0], x == 5).status == "vacuous"
    assert prove([x > 1], x > 0).status == "proved"
    assert prove([x > -1], x > 0).status == "refuted"


def test_a_square_root_of_a_negative_argument_is_a_failure():
    """sqrt(x) is r >= 0, r^2 = x; points where x < 0 would silently drop out of the claim:
    the domain check reports them (a vacuity check over the whole domain cannot see them)."""
    import sympy as sp

    env = Z3Env()
    d = sp.Symbol("d", real=True)
    r = env(sp.sqrt(d))
    # "sqrt(d) >= 0 implies d >= 0" would prove with every point d < 0 excluded
    out = prove([env(d) > -5, r >= 0], env(d) >= 0, env)
    assert out.status == "excluded" and out.counterexample["d"] < 0
    assert prove([env(d) >= 0], r * r == env(d), env).status == "proved"


def test_an_exhausted_rlimit_is_unknown_and_deterministic():
    a, b, c = z3.Reals("a b c")

    def hard(variant: str | None) -> Outcome:
        return prove([a * a + b * b + c * c < 1, a * b * c > 0], a * a * b * b * c * c < z3.RealVal(1) / 27)

    tiny = Obligation("probe", "z3", "formal", "a probe", "none", hard, {}, rlimit=50)
    first, second = tiny.check(None), tiny.check(None)
    assert first.status == second.status == "unknown"
    assert "resource" in first.detail or "canceled" in first.detail
    assert Obligation("probe", "z3", "formal", "a probe", "none", hard, {}, DEFAULT_RLIMIT).check(None).proved


def test_rlimit_counts_do_not_depend_on_what_ran_before():
    """Each query runs in a fresh context: the same counts alone and after other obligations."""
    ob = REGISTRY["stop.ramp_stop"]
    alone = [q.rlimit_used for q in ob.check_metered(None)[1]]
    for other in ("others.arrival_monotone", "front.interpolation"):
        REGISTRY[other].check(None)
    assert [q.rlimit_used for q in ob.check_metered(None)[1]] == alone


def test_prove_all_runs_every_part_and_names_the_refuted_ones():
    x = z3.Real("x")
    out = prove_all({"good": lambda: prove([x > 1], x > 0), "bad": lambda: prove([x > -1], x > 0)})
    assert out.status == "refuted" and "bad" in out.detail and "good" not in out.detail


def test_python_m_proofs_exits_zero():
    import subprocess
    import sys

    r = subprocess.run(
        [sys.executable, "-m", "proofs", "-j", "1"], capture_output=True, text=True, timeout=600
    )
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    assert "0 failed" in r.stdout


def test_obligations_md_is_current():
    import contextlib
    import io
    from pathlib import Path

    from proofs.__main__ import main

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        main(["--markdown"])
    text = Path(__file__).resolve().parents[1].joinpath("proofs", "OBLIGATIONS.md").read_text()
    assert text == buf.getvalue(), "regenerate: python -m proofs --markdown > proofs/OBLIGATIONS.md"
