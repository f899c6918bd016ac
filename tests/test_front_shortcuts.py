"""Shortcuts of the front check that keep its verdict.

1. The leave's front check without its brake's segments (``verifier._brake_clear_of_front``,
   proofs: ``front.brake_end``). Where the quick bound with the brake's end bounded by ``s +
   stopping_distance(v, a) + 4 POSITION_SLACK`` holds, ``_front_gap``'s own quick bound on the
   brake's segments (built with ``run``, as the check would) must hold too, so the fast verdict
   is the one the full check gives. The front vehicle is put where the bound decides: ``gap_lo``
   within a few slacks of ``sg_d`` plus the brake's end, from states across the config's limits
   and positions up to the validated limit of a gap (1e6 m). A bound without the slacks is caught.
2. ``_front_gap(..., verdict_only=True)`` checks the node at the ego's standstill first: its
   verdict ``gap > required`` must be the full branch and bound's, on stop and leave maneuvers
   with the front vehicle put so that the smallest gap is near ``sg_d``, at the standstill or
   before it (a front vehicle braking harder than the ego). A variant that also passes on that
   node alone is caught.
"""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from shield import Config, Ego, FrontVehicle, Scene, verifier
from shield.dynamics import run
from shield.kinematics import stopping_distance

CFG = Config()
SLACK = verifier.POSITION_SLACK


def _prep(gap_lo: float, cfg: Config = CFG) -> verifier._Prepared:
    scene = Scene(Ego(0.0, 0.0), (), (), FrontVehicle.from_bounds(gap_lo, gap_lo + 1.0, 0.0, 0.0))
    return verifier._prepare(scene, cfg)


def _quick_on_segments(prep: verifier._Prepared, s: float, v: float, a: float) -> bool:
    """``_front_gap``'s quick bound on the brake's own segments, as the full check builds them."""
    segs: list = []
    run(v, a, -prep.config.j_emg, math.inf, prep.config, segs, 1.0, s)
    moving = [g for g in segs if g.t1 > g.t0 and not (g.v0 == 0.0 and g.a0 == 0.0 and g.j == 0.0)]
    if not moving:
        return verifier.dn(prep.front[0] - verifier.up(s + SLACK)) > prep.config.sg_d
    last = moving[-1]
    return verifier.dn(prep.front[0] - verifier.up(last.position(last.t1) + SLACK)) > prep.config.sg_d


states = st.tuples(
    st.one_of(st.floats(0.0, 1e3), st.floats(1e3, 9.9e5), st.sampled_from([0.0, 524287.9, 524288.0, 9.9e5])),
    st.floats(0.0, CFG.v_max),
    st.floats(CFG.a_min, CFG.a_max),
    st.integers(-3, 8),
    st.floats(-1.0, 1.0),
)


@settings(max_examples=400, deadline=None)
@given(states)
def test_where_the_bound_holds_the_quick_bound_on_the_brakes_segments_holds(state) -> None:
    s, v, a, k, frac = state
    end = s + stopping_distance(v, a, CFG)
    gap_lo = CFG.sg_d + end + (k + frac) * SLACK  # within a few slacks of the bound's threshold
    prep = _prep(gap_lo)
    if verifier._brake_clear_of_front(prep, s, v, a):
        assert _quick_on_segments(prep, s, v, a), (s, v, a, gap_lo)


def _plan(v: float, a: float, jerk: float, leave_steps: int, cfg: Config) -> tuple[list, tuple[float, ...]]:
    """The segments of the step of ``jerk``, then the stop (``leave_steps = 0``) or that many
    whole steps of +j_emg and the brake, as the checks build them, and the state ``(s, v, a)``
    where the brake begins."""
    segs: list = []
    s, v, a = run(v, a, jerk, cfg.dt, cfg, segs)
    t = cfg.dt
    if leave_steps:
        s, v, a = run(v, a, cfg.j_emg, leave_steps * cfg.dt, cfg, segs, t, s)
        t += leave_steps * cfg.dt
    run(v, a, -cfg.j_emg, math.inf, cfg, segs, t, s)
    return segs, (s, v, a)


plans = st.tuples(
    st.one_of(st.floats(0.0, CFG.v_max), st.just(0.0)),
    st.one_of(st.floats(CFG.a_min, CFG.a_max), st.just(0.0)),
    st.sampled_from(CFG.actions),
    st.integers(0, 3),
    st.integers(-3, 8),
    st.floats(-1.0, 1.0),
)


@settings(max_examples=300, deadline=None)
@given(plans)
def test_where_the_bound_holds_the_leave_plans_fast_front_verdict_holds(case) -> None:
    """The whole plan as the leave check builds it (the step, whole steps of +j_emg, the brake;
    a standing ego included, whose check is decided by its first node): where the bound holds
    at the brake's start, the fast front verdict on the built segments holds."""
    v, a, jerk, steps, k, frac = case
    segs, (s, vb, ab) = _plan(v, a, jerk, steps, CFG)
    end = s + stopping_distance(vb, ab, CFG)
    prep = _prep(CFG.sg_d + end + (k + frac) * SLACK)
    if verifier._brake_clear_of_front(prep, s, vb, ab):
        assert verifier._front_gap(segs, prep.front, CFG, CFG.sg_d, False)[0] > CFG.sg_d, case


def test_the_bound_decides_most_states_it_is_asked_about() -> None:
    """Not vacuous: with the front 5 slacks beyond the brake's end the bound holds (below the
    range), and 2 slacks short of it it does not."""
    held = 0
    for i in range(200):
        s, v, a = i * 3.7, (i % 15) * 0.93, CFG.a_min + (i % 11) * (CFG.a_max - CFG.a_min) / 10
        end = s + stopping_distance(v, a, CFG)
        held += verifier._brake_clear_of_front(_prep(CFG.sg_d + end + 5 * SLACK), s, v, a)
        assert not verifier._brake_clear_of_front(_prep(CFG.sg_d + end + 2 * SLACK), s, v, a)
    assert held == 200


def test_a_bound_without_its_slacks_is_caught(monkeypatch: pytest.MonkeyPatch) -> None:
    """Broken: the brake's end taken as ``s + stopping_distance`` (no slack): the quick bound on
    the segments fails where this one holds."""

    def no_slack(prep: verifier._Prepared, s: float, v: float, a: float) -> bool:
        end = s + stopping_distance(v, a, prep.config)
        return verifier.dn(prep.front[0] - end) > prep.config.sg_d

    caught = 0
    for i in range(200):
        s, v, a = i * 3.7, (i % 15) * 0.93, CFG.a_min + (i % 11) * (CFG.a_max - CFG.a_min) / 10
        end = s + stopping_distance(v, a, CFG)
        prep = _prep(CFG.sg_d + end + 0.5 * SLACK)
        caught += no_slack(prep, s, v, a) and not _quick_on_segments(prep, s, v, a)
    assert caught > 0


# ---------------------------------------------------------------- 2. the standstill node first
fronts = st.tuples(
    st.floats(0.0, CFG.v_max),
    st.floats(CFG.a_min, CFG.a_max),
    st.sampled_from(CFG.actions),
    st.integers(0, 3),
    st.floats(0.0, 15.0),  # the front vehicle's lower speed
    st.floats(-0.5, 0.5),  # where its gap puts the smallest gap, about sg_d
)


def _front_for(segs: list, v_front: float, offset: float, cfg: Config) -> tuple[float, float]:
    """A front box whose smallest gap along ``segs`` lies ``offset`` m (within 1 cm) from ``sg_d``."""
    tight = verifier._front_gap(segs, (0.0, v_front), cfg, cfg.sg_d, True)[0]  # within 1 cm
    return (cfg.sg_d + offset - tight, v_front)


@settings(max_examples=300, deadline=None)
@given(fronts)
def test_the_standstill_node_first_keeps_the_verdict(case) -> None:
    v, a, jerk, steps, v_front, offset = case
    cfg = Config(front_b_max=2.0) if steps % 2 else CFG  # a front braking less hard than the ego too
    segs = _plan(v, a, jerk, steps, cfg)[0]
    front = _front_for(segs, v_front, offset, cfg)
    full = verifier._front_gap(segs, front, cfg, cfg.sg_d, False)[0] > cfg.sg_d
    first = verifier._front_gap(segs, front, cfg, cfg.sg_d, False, verdict_only=True)[0] > cfg.sg_d
    assert first == full, (v, a, jerk, steps, front)


def test_a_pass_on_the_standstill_node_alone_is_caught() -> None:
    """Broken: the gap taken to hold where it holds at the standstill (behind a front vehicle
    that brakes less hard than the ego, the ego comes closest before it): the full verdict
    tells it apart."""
    cfg = Config(front_b_max=2.0)
    wrong = 0
    for i in range(300):
        v, a, jerk = 2.0 + (i % 12), -1.0 + (i % 5) * 0.5, CFG.actions[i % 3]
        segs = _plan(v, a, jerk, 0, cfg)[0]
        front = _front_for(segs, v, -0.05, cfg)  # smallest gap 5 cm inside sg_d, before the stop
        moving = [g for g in segs if g.t1 > g.t0 and g.t1 < math.inf]
        last = moving[-1]
        at_end = verifier.dn(
            verifier.front_position(front[0], front[1], cfg.front_b_max, last.t1)
            - verifier.up(last.position(last.t1) + SLACK)
        )
        broken = at_end > cfg.sg_d
        wrong += broken != (verifier._front_gap(segs, front, cfg, cfg.sg_d, False)[0] > cfg.sg_d)
    assert wrong > 0
