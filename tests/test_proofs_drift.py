"""No drift between proof and code: each test evaluates the very terms the obligations prove
(proofs.terms, lambdified by proofs.model at 50 digits, or the z3 terms themselves) and the
function in shield/ on many random inputs, and asserts they agree to rounding, with shield's
outward-rounded result on the safe side.

The formulas with a batch twin (shield/batch/, the same formula in plain floating point) are
checked over both twins (``twin``): the scalar one on the safe side and tight, the batch one
inside its stated band (``TWIN_BAND``: a hundredth of the band ``REL`` within which the batch
never decides, so that its decisions are the proved formula's)."""

from __future__ import annotations

import math
import os
import sys
from fractions import Fraction

import mpmath
import numpy as np
import oracles as O
import pytest
from hypothesis import HealthCheck, assume, example, given, settings
from hypothesis import strategies as st

from proofs import model as M
from proofs.ego import PHASE_GRAPH
from proofs.leave import example_numbers
from proofs.step import design_fallback_commits
from shield import dynamics, kinematics, verifier
from shield.batch import dynamics as batch_dynamics
from shield.batch import kinematics as batch_kinematics
from shield.batch import verifier as batch_verifier
from shield.dynamics import run
from shield.types import Config, Ego, FrontVehicle, Lane, Scene, Track, Zone

INF = math.inf
# PROOFS_EXAMPLES scales the example counts down for mutation testing (make mutation)
_N = int(os.environ.get("PROOFS_EXAMPLES", "0")) or O.n_examples(150)
SET = settings(max_examples=_N, deadline=None, suppress_health_check=[HealthCheck.too_slow])
SET_SLOW = settings(
    max_examples=max(5, _N // 4),
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)


def fl(lo: float, hi: float) -> st.SearchStrategy[float]:
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


configs = st.builds(
    Config,
    dt=fl(0.05, 1.0),
    j_emg=fl(0.5, 20.0),
    a_min=fl(-12.0, -0.5),
    a_max=fl(0.2, 5.0),
    v_max=fl(1.0, 40.0),
    front_b_max=fl(0.5, 12.0),
)


@st.composite
def cfg_state(draw: st.DrawFn) -> tuple[Config, float, float]:
    cfg = draw(configs)
    v = draw(st.one_of(fl(0.0, cfg.v_max), st.sampled_from([0.0, cfg.v_max])))
    a = draw(st.one_of(fl(cfg.a_min, cfg.a_max), st.sampled_from([0.0, cfg.a_min, cfg.a_max])))
    return cfg, v, a


def close(x: float, y: float, rel: float = 1e-9, abs_: float = 1e-9) -> bool:
    return abs(x - y) <= abs_ + rel * max(abs(x), abs(y))


TWINS = ("scalar", "batch")
TWIN_BAND = batch_kinematics.REL / 100  # relative: where the batch twin must lie


def a1(*xs: float) -> list[np.ndarray]:
    """Scalars as one-element arrays (the batch twins' arguments)."""
    return [np.array([x], dtype=float) for x in xs]


def in_band(got: float, exact: object) -> bool:
    """The batch twin's value within TWIN_BAND (1 + |exact|) of the proved value."""
    return abs(mpmath.mpf(got) - exact) <= TWIN_BAND * (1 + abs(exact))  # type: ignore[operator]


# ---------------------------------------------------------------- ego.* -----------------
@SET
@given(cfg_state(), fl(-25.0, 25.0), fl(0.0, 5.0))
def test_segments_are_the_proved_phase(cs, jerk, dur):
    """ego.phase_ode: every segment of run evaluates the proved phase polynomial."""
    cfg, v, a = cs
    segs: list[dynamics.Segment] = []
    run(v, a, jerk, dur, cfg, segs)
    if dur == 0.0:
        assert segs == []
        return
    assert segs[0].t0 == 0.0 and segs[0].s0 == 0.0
    assert abs(segs[-1].t1 - dur) <= 1e-12 * (1 + dur)
    for s1, s2 in zip(segs, segs[1:], strict=False):
        assert s1.t1 == s2.t0 and abs(s1.position(s1.t1) - s2.s0) <= 1e-9 * (1 + abs(s2.s0))
    for seg in segs:
        if seg.t1 == INF or seg.t1 <= seg.t0:
            continue
        mid = 0.5 * (seg.t0 + seg.t1)
        # ego.events_first_root: admissible until the first event
        assert -1e-9 <= seg.speed(mid) <= cfg.v_max + 1e-9
        acc = seg.acceleration(mid)
        assert acc == seg.acc0 + seg.acc_rate * (mid - seg.t0)
        assert cfg.a_min - 1e-9 <= acc <= cfg.a_max + 1e-9
        if seg.v0 == 0.0 and seg.a0 == 0.0 and seg.j == 0.0 and jerk <= 0:
            assert seg.acc0 == 0.0 and seg.acc_rate == 0.0  # standing: a = 0
        if seg.acc_rate == seg.j and seg.acc0 == seg.a0:  # free motion: the proved a(t)
            assert close(acc, seg.a0 + seg.j * (mid - seg.t0), 1e-12, 1e-12)
        for frac in (0.0, 0.37, 1.0):
            tau = frac * (seg.t1 - seg.t0)
            exact_s = seg.s0 + M.ev("phase_s", seg.v0, seg.a0, seg.j, tau)
            exact_v = M.ev("phase_v", seg.v0, seg.a0, seg.j, tau)
            assert close(seg.position(seg.t0 + tau), float(exact_s), 1e-12, 1e-9)
            assert close(seg.speed(seg.t0 + tau), float(exact_v), 1e-12, 1e-9)


@SET
@given(cfg_state(), st.lists(fl(-10.0, 10.0), min_size=1, max_size=6))
def test_trajectory_matches_steps(cs, jerks):
    """ego_trajectory is step_ego chained (positions, speeds, accelerations at step ends)."""
    cfg, v, a = cs
    traj = dynamics.ego_trajectory(Ego(v, a), jerks, cfg.dt, cfg)
    assert traj.position(0.0) == 0.0 and traj.speed(0.0) == (v if v >= sys.float_info.min else 0.0)
    assert traj.duration == pytest.approx(len(jerks) * cfg.dt)
    ego, s = Ego(v, a), 0.0
    for i, j in enumerate(jerks):
        d, nxt = dynamics.advance_ego(ego, j, cfg.dt, cfg)
        s += d
        end = (i + 1) * cfg.dt
        assert abs(traj.position(end) - s) <= 1e-9 * (1 + s)
        assert abs(traj.speed(end) - nxt.v) <= 1e-9 * (1 + cfg.v_max)
        if nxt.v > 0.0:  # (a reset at standstill is a jump of the state, not of the segment)
            assert abs(traj.acceleration(end) - nxt.a) <= 1e-9 * (1 + cfg.a_max - cfg.a_min)
        assert dynamics.step_ego(ego, j, cfg.dt, cfg) == nxt
        ego = nxt
    late = traj.duration + 1.0
    assert traj.position(late) == traj.segments[-1].position(late)


@SET
@given(cfg_state(), fl(-25.0, 25.0), fl(1e-6, 0.5))
def test_speed_above_vmax_reads_as_vmax(cs, jerk, excess):
    cfg, _, a = cs
    assert run(cfg.v_max * (1 + excess), a, jerk, cfg.dt, cfg) == run(cfg.v_max, a, jerk, cfg.dt, cfg)


@SET
@given(cfg_state(), fl(-25.0, 25.0), fl(0.0, 3.0), fl(0.0, 3.0))
def test_flow_property(cs, jerk, t1, t2):
    """ego.phase_flow + step.*: advancing t1 then t2 equals advancing t1 + t2."""
    cfg, v, a = cs
    s_a, v_a, a_a = run(v, a, jerk, t1 + t2, cfg)
    s1, v1, a1 = run(v, a, jerk, t1, cfg)
    s2, v2, a2 = run(v1, a1, jerk, t2, cfg, s_start=s1)
    scale = 1.0 + abs(s_a)
    assert abs(s_a - s2) <= 1e-7 * scale
    assert abs(v_a - v2) <= 1e-6 * (1 + cfg.v_max)
    assert abs(a_a - a2) <= 1e-6 * (1 + cfg.a_max - cfg.a_min)


def _mode(seg: dynamics.Segment, cfg: Config, jerk: float) -> str:
    if seg.v0 == 0.0 and seg.a0 == 0.0 and seg.j == 0.0 and seg.acc_rate == 0.0 and jerk <= 0:
        return "STAND"
    if seg.a0 == 0.0 and seg.j == 0.0 and seg.v0 == cfg.v_max and (seg.acc0 > 0 or seg.acc_rate > 0):
        return "PINMAX" if jerk > 0 and seg.acc0 >= cfg.a_max and seg.acc_rate == 0.0 else "PIN"
    if jerk > 0 and seg.j == 0.0 and seg.acc0 >= cfg.a_max:
        return "HMAX"
    if jerk < 0 and seg.j == 0.0 and seg.acc0 <= cfg.a_min:
        return "HMIN"
    if jerk > 0 and seg.v0 == 0.0 and seg.a0 == 0.0:
        return "FREE0"
    if jerk < 0 and seg.v0 == cfg.v_max and seg.a0 == 0.0:
        return "FREEB"
    return "FREE"


@SET
@given(cfg_state(), st.one_of(fl(-25.0, 25.0), st.just(0.0)), st.one_of(fl(0.0, 20.0), st.just(INF)))
def test_phase_orders_are_paths_of_the_graph(cs, jerk, dur):
    """ego.phase_orders: the segment sequence of run is a path of PHASE_GRAPH."""
    cfg, v, a = cs
    assume(jerk == 0.0 or abs(jerk) >= 1e-3)  # tinier jerks: phases absorbed by float time
    segs: list[dynamics.Segment] = []
    run(v, a, jerk, dur, cfg, segs)
    sign = "+" if jerk > 0 else "-" if jerk < 0 else "0"
    # slivers: t += step can land an ulp short of the duration, leaving a 1-ulp extra piece
    modes = [_mode(s, cfg, jerk) for s in segs if s.t1 - s.t0 > 1e-12 * (1 + abs(s.t1))]
    assert len(modes) <= 5
    for m1, m2 in zip(modes, modes[1:], strict=False):
        key = (m1, sign)
        if key not in PHASE_GRAPH:  # initial modes named by how they start
            key = ("FREE", sign)
        assert m2 in PHASE_GRAPH[key] or (m2 == "FREE" and "FREE0" in PHASE_GRAPH[key]), (modes, sign)


@pytest.mark.parametrize("twin", TWINS)
@SET
@given(fl(-100, 100), fl(-100, 100), fl(-100, 100))
def test_first_positive_root(twin, p0, p1, p2):
    """ego.first_positive_root: the float function returns the smallest positive root of the
    proved pair q/p2, p0/q (evaluated at 50 digits); the batch twin is the same operations,
    bit for bit."""
    assume(abs(p2) > 1e-6 and abs(p0) > 1e-6)
    got = dynamics.first_positive_root(p0, p1, p2)
    if twin == "batch":
        assert float(batch_dynamics.first_positive_root(*a1(p0, p1, p2))[0]) == got
        return
    P0, P1, P2 = (mpmath.mpf(x) for x in (p0, p1, p2))
    disc = P1 * P1 - 4 * P2 * P0
    if disc < 0:
        assert got == INF or abs(float(disc)) < 1e-9 * (p1 * p1 + abs(4 * p2 * p0))
        return
    q = -(P1 + (1 if p1 >= 0 else -1) * mpmath.sqrt(disc)) / 2
    roots = [r for r in (q / P2, P0 / q) if r > 0]
    if not roots:
        assert got == INF or got < 1e-9
        return
    best = float(min(roots))
    assert close(got, best, 1e-7, 1e-12)


# ---------------------------------------------------------------- stop.* ----------------
@pytest.mark.parametrize("twin", TWINS)
@SET
@given(cfg_state())
def test_stopping_distance_is_the_proved_form(twin, cs):
    """stop.*: kinematics.stopping_distance >= the proved closed form (outward rounding), tight,
    and the closed form is the standstill position of run under -j_emg (the stop profile); the
    batch twin within its band."""
    cfg, v, a = cs
    exact = M.stopping_distance(v, a, cfg.j_emg, cfg.a_min, cfg.v_max)
    if twin == "batch":
        assert in_band(float(batch_kinematics.stopping_distance(*a1(v, a), cfg)[0]), exact)
        return
    got = kinematics.stopping_distance(v, a, cfg)
    assert mpmath.mpf(got) >= exact
    assert got <= float(exact) * (1 + 1e-10) + 1e-12
    s_run, v_run, a_run = run(v, a, -cfg.j_emg, INF, cfg)
    assert v_run == 0.0 and a_run == 0.0
    assert close(s_run, float(exact), 1e-9, 1e-9)


@pytest.mark.parametrize("twin", TWINS)
@SET
@given(cfg_state())
def test_ramp_stop_distance_is_the_proved_form(twin, cs):
    cfg, v, a = cs
    a = min(a, 0.0)
    exact = M.ramp_stop_distance(v, a, cfg.j_emg, cfg.a_min)
    if twin == "batch":
        assert in_band(float(batch_kinematics._ramp_stop_distance(*a1(v, a), cfg)[0]), exact)
        return
    got = kinematics._ramp_stop_distance(v, a, cfg)
    assert mpmath.mpf(got) >= exact
    assert got <= float(exact) * (1 + 1e-10) + 1e-12


@SET
@given(cfg_state())
def test_stop_flow_invariant(cs):
    """step.stop_flow_invariant: the stopping distance shrinks by exactly the step's distance."""
    cfg, v, a = cs
    s1, v1, a1 = run(v, a, -cfg.j_emg, cfg.dt, cfg)
    before = kinematics.stopping_distance(v, a, cfg)
    after = s1 + kinematics.stopping_distance(v1, a1, cfg)
    assert close(before, after, 1e-9, 1e-9)


# ---------------------------------------------------------------- others.* --------------
@st.composite
def arrivals(draw: st.DrawFn) -> tuple[float, float, float, float]:
    d = draw(st.one_of(fl(-10.0, 500.0), st.just(0.0)))
    u = draw(fl(0.0, 30.0))
    lane = draw(fl(1.0, 30.0))
    Ao = draw(fl(0.1, 5.0))
    return d, u, max(lane, u), Ao


@pytest.mark.parametrize("twin", TWINS)
@SET
@given(arrivals())
@example((5e-324, 0.0, 1.0, 0.25))  # the batch twin's 2 A d underflowed: inf ("never") once
def test_earliest_arrival_is_the_proved_form(twin, x):
    d, u, vc, Ao = x
    exact = M.earliest_arrival(d, u, vc, Ao)
    if twin == "batch":
        assert in_band(float(batch_kinematics.earliest_arrival(*a1(d, u, vc), Ao)[0]), exact)
        return
    got = kinematics.earliest_arrival(d, u, vc, Ao)
    assert mpmath.mpf(got) <= exact
    assert got >= float(exact) * (1 - 1e-10) - 1e-12


@SET_SLOW
@given(arrivals(), st.lists(fl(-3.0, 1.0), min_size=1, max_size=40), fl(0.0, 1.0), fl(0.0, 5.0))
def test_no_admissible_trajectory_arrives_sooner(x, accs, vfrac, extra_d):
    """others.arrival_lower_bound: a random admissible trajectory from inside the box
    (front >= d_lo, speed <= v_hi, acceleration <= A, speed <= cap) arrives no sooner."""
    d_lo, v_hi, vc, Ao = x
    assume(d_lo > 0)
    bound = kinematics.earliest_arrival(d_lo, v_hi, vc, Ao)
    pos, v, t, h = -(d_lo + extra_d), vfrac * v_hi, 0.0, 0.25
    for f in accs * 10:
        acc = f * Ao if f > 0 else f
        v_new = v + acc * h
        if v_new > vc:  # reaches the cap within the step
            tc = (vc - v) / acc
            dist = v * tc + acc * tc * tc / 2 + vc * (h - tc)
            v_new = vc
        elif v_new < 0:
            tc = v / -acc
            dist = v * tc + acc * tc * tc / 2
            v_new = 0.0
        else:
            dist = v * h + acc * h * h / 2
        if pos + dist >= 0:
            assert t + h >= bound  # arrival happens within (t, t + h]
            return
        pos, v, t = pos + dist, v_new, t + h


@pytest.mark.parametrize("twin", TWINS)
@SET
@given(st.one_of(fl(-5.0, 500.0), st.just(INF)), fl(0.5, 40.0))
def test_ghost_arrival_is_the_proved_form(twin, vis, vl):
    if twin == "batch":
        got = float(batch_kinematics.ghost_arrival(*a1(vis, vl))[0])
        if vis <= 0 or vis == INF:
            assert got == 0.0 if vis <= 0 else got > 1e300
        else:
            assert in_band(got, M.ev("t_ghost", vis, vl))
        return
    got = kinematics.ghost_arrival(vis, vl)
    if vis <= 0:
        assert got == 0.0
        return
    if vis == INF:
        assert got > 1e300
        return
    exact = M.ev("t_ghost", vis, vl)
    assert mpmath.mpf(got) <= exact and got >= float(exact) * (1 - 1e-12) - 1e-300


@SET
@given(fl(-50.0, 200.0), fl(0.0, 40.0), fl(0.5, 12.0), fl(0.0, 20.0))
def test_front_position_is_the_proved_form(gap, vf, b, t):
    got = kinematics.front_position(gap, vf, b, t)
    exact = M.front_position(gap, vf, b, t)
    assert mpmath.mpf(got) <= exact
    assert got >= float(exact) - 1e-9 * (1 + abs(float(exact)))
    # the parabola is a lower bound at every t (others.front_worst)
    assert M.ev("f_para", gap, vf, b, t) <= M.ev("f_stand", gap, vf, b) + mpmath.mpf(10) ** -40


@pytest.mark.parametrize("twin", TWINS)
@SET
@given(fl(-100.0, 10.0), st.one_of(st.none(), fl(0.5, 30.0)), st.one_of(st.none(), fl(0.5, 20.0)))
def test_has_left_zone_is_the_proved_threshold(twin, d_hi, L, ln):
    if twin == "batch":  # decided outside its band, and then as the proved threshold
        nan = math.nan
        lengths = (nan if L is None else L, nan if ln is None else ln)
        left, close_call = (bool(x[0]) for x in batch_kinematics.has_left_zone(*a1(d_hi, *lengths)))
        if L is None or ln is None:
            assert not left
        elif not close_call:
            assert left == (Fraction(d_hi) < -(Fraction(L) + Fraction(ln)))
        return
    got = kinematics.has_left_zone(d_hi, L, ln)
    if L is None or ln is None:
        assert got is False
        return
    exact = Fraction(d_hi) < -(Fraction(L) + Fraction(ln))
    assert (not got) or exact  # shield may keep a track that has just left, never the reverse
    if Fraction(d_hi) < -(Fraction(L) + Fraction(ln)) - Fraction(1, 10**9):
        assert got


@pytest.mark.parametrize("twin", TWINS)
@SET
@given(fl(-1.0, 50.0), fl(0.0, 40.0), fl(0.0, 5.0), fl(0.0, 5.0), fl(0.0, 3.0))
def test_perception_box_is_outward(twin, d, v, sd, sv, k):
    D, V, SD, SV, K = (Fraction(x) for x in (d, v, sd, sv, k))
    if twin == "batch":
        got = [float(x[0]) for x in batch_kinematics.perception_box(*a1(d, v, sd, sv), k)]
        for x, want in zip(got, (D - K * SD, D + K * SD, V + K * SV), strict=True):
            assert abs(Fraction(x) - want) <= Fraction(TWIN_BAND) * (1 + abs(want))
        return
    d_lo, d_hi, v_lo, v_hi = kinematics.perception_box(d, v, sd, sv, k)
    assert Fraction(d_lo) <= D - K * SD and Fraction(d_hi) >= D + K * SD
    assert Fraction(v_hi) >= V + K * SV and Fraction(v_lo) <= max(Fraction(0), V - K * SV)
    assert v_lo >= 0.0


# ---------------------------------------------------------------- front.* ---------------
@SET_SLOW
@given(cfg_state(), fl(0.0, 60.0), fl(0.0, 30.0), st.sampled_from(["stop", "leave"]), st.integers(0, 6))
def test_front_gap_is_a_sound_lower_bound(cs, gap, vf, which, n):
    """front.interpolation + front.curvature: _front_gap is below the true minimum gap (dense
    samples of the exact worst front and the exact segments), and the lemma's bound
    min(g(a), g(b)) - (-a_min) w^2/8 holds on every segment."""
    cfg, v, a = cs
    plan = ((-cfg.j_emg, INF),) if which == "stop" else ((cfg.j_emg, n * cfg.dt), (-cfg.j_emg, INF))
    segs = verifier._maneuver(v, a, plan, cfg, 0.0, 0.0)
    lo, _ = verifier._front_gap(segs, (gap, vf), cfg, cfg.sg_d, True)
    true_min = INF
    for seg in segs:
        t1 = seg.t1 if seg.t1 < INF else seg.t0 + 1.0
        if t1 <= seg.t0:
            continue
        ts = [seg.t0 + (t1 - seg.t0) * i / 200 for i in range(201)]
        g = [float(M.front_position(gap, vf, cfg.front_b_max, t)) - seg.position(t) for t in ts]
        true_min = min(true_min, min(g))
        bound = min(g[0], g[-1]) - (-cfg.a_min) * (t1 - seg.t0) ** 2 / 8
        assert min(g) >= bound - 1e-7 * (1 + abs(bound))
    if lo > cfg.sg_d:  # decided "front-safe": the bound must hold
        assert true_min > cfg.sg_d - 1e-9
    required = -INF  # nothing decided early: the result must be a lower bound
    lo_all, _ = verifier._front_gap(segs, (gap, vf), cfg, required, True)
    assert lo_all <= true_min + 1e-9


# ---------------------------------------------------------------- leave.* ---------------
def test_leave_example_matches_shield():
    """leave.example_6_4: shield's leave profile and stop-then-leave history over 40 m from
    (6.4, -8) take the exactly computed times."""
    cfg = Config()
    n = example_numbers()
    leave = verifier._maneuver(6.4, -8.0, ((cfg.j_emg, INF),), cfg, 0.0, 0.0)
    t_leave = verifier._time_to_reach(leave, 40.0)
    assert abs(t_leave - float(n["t_leave"])) < 1e-6
    stopfirst = verifier._maneuver(6.4, -8.0, ((-cfg.j_emg, 0.8), (cfg.j_emg, INF)), cfg, 0.0, 0.0)
    t_sf = verifier._time_to_reach(stopfirst, 40.0)
    assert abs(t_sf - float(n["t_stopfirst"])) < 1e-6
    assert 0.7 <= t_leave - t_sf <= float(n["bound"])


@pytest.mark.parametrize("twin", TWINS)
@SET
@given(cfg_state(), st.one_of(fl(0.0, 300.0), st.sampled_from([0.0, 1e-9, 1e3])))
@example((Config(v_max=40.0, a_max=1.0), 0.0, 0.0), 1.0)  # the accelerating bound decides
@example((Config(v_max=10.0, a_max=5.0), 9.0, 0.0), 200.0)  # the v_max bound decides
def test_clearing_time_lower_is_the_proved_bound(twin, cs, d):
    """leave.clearing_time_lower: shield's early-reject bound is at most the proved
    max(d/v_max, 2d/(v + sqrt(v^2 + 2 a_max d))) (50 digits), to rounding, and at most the
    certified clearing time of the leave profile itself (so the early reject never rejects
    a zone the full check would accept); the batch twin within its band."""
    cfg, v, a = cs
    if twin == "batch":
        got = float(batch_verifier._clearing_time_lower(*a1(d, v), cfg)[0])
        if d == 0.0:
            assert got == 0.0
            return
        exact = max(M.ev("t_clear_cruise", d, cfg.v_max), M.ev("t_clear_acc", d, v, cfg.a_max))
        assert in_band(got, exact)
        return
    lower = verifier._clearing_time_lower(d, v, cfg)
    if d == 0.0:
        assert lower == 0.0
        return
    cruise, accelerating = M.ev("t_clear_cruise", d, cfg.v_max), M.ev("t_clear_acc", d, v, cfg.a_max)
    exact = max(cruise, accelerating)
    assert lower <= exact
    assert close(lower, float(exact), 1e-12, 1e-12)
    leave = verifier._maneuver(v, a, ((cfg.j_emg, INF),), cfg, 0.0, 0.0)
    assert lower <= verifier._time_to_reach(leave, d)


@SET
@given(cfg_state(), st.lists(fl(-1.0, 1.0), min_size=1, max_size=40), fl(0.05, 0.5))
def test_no_admissible_history_beats_the_clearing_lower_bound(cs, fracs, h):
    """leave.clearing_time_lower over histories: wherever a random admissible history (any
    jerk in [-j_emg, j_emg] per step, step_ego's limits) is at time t, the bound for the
    distance it covered is at most t."""
    cfg, v, a = cs
    s, vv, aa, t = 0.0, v, a, 0.0
    for f in fracs:
        s, vv, aa = run(vv, aa, f * cfg.j_emg, h, cfg, s_start=s)
        t += h
        assert verifier._clearing_time_lower(s, v, cfg) <= t * (1.0 + 1e-12)


# ---------------------------------------------------------------- step.* ----------------
@SET
@given(arrivals(), fl(0.05, 1.0))
def test_arrival_shift(x, dt):
    """step.arrival_shift: the worst case advanced dt arrives dt sooner (to rounding)."""
    d, u, vc, Ao = x
    T0 = kinematics.earliest_arrival(d, u, vc, Ao)
    assume(dt + 1e-6 < T0)
    if u + Ao * dt <= vc:
        d2, u2 = d - (u * dt + Ao * dt * dt / 2), u + Ao * dt
    else:
        tc = (vc - u) / Ao
        d2, u2 = d - (u * tc + Ao * tc * tc / 2) - vc * (dt - tc), vc
    T1 = kinematics.earliest_arrival(d2, min(u2, vc), vc, Ao)
    assert close(T1, T0 - dt, 1e-8, 1e-8)


@st.composite
def fallback_cases(draw: st.DrawFn) -> tuple[Config, Ego, tuple[verifier._ZoneBound, ...]]:
    cfg = Config()
    ego = Ego(draw(fl(0.0, cfg.v_max)), draw(fl(cfg.a_min, cfg.a_max)))
    d = kinematics.stopping_distance(ego.v, ego.a, cfg)
    zones = []
    for i in range(draw(st.integers(0, 4))):
        # entries near the stopping distance (the rule's boundary), inside the zone, or far
        enter = draw(st.one_of(fl(-5.0, 60.0), st.sampled_from([d, math.nextafter(d, INF), -0.5])))
        t_arr = draw(st.one_of(st.just(0.0), fl(0.0, 10.0)))
        zones.append(verifier._ZoneBound(i, enter, enter + draw(fl(0.5, 20.0)), t_arr, f"L{i}", "ghost"))
    return cfg, ego, tuple(zones)


@SET
@given(fallback_cases())
def test_fallback_rule_matches_the_proved_rule(case):
    """step.fallback_rule: _fallback (the nearest zone's test, then every zone free) follows
    DESIGN.md's rule read soundly (some zone cannot be stopped short of, all zones free), on
    random lists of up to 4 zones not yet cleared, without a front vehicle."""
    cfg, ego, zones = case
    got = verifier._fallback(verifier._Prepared(cfg, ego, zones, None))
    D = kinematics.stopping_distance(ego.v, ego.a, cfg)
    leave_ok = verifier._leave_front_positive(verifier._Prepared(cfg, ego, zones, None))
    want = design_fallback_commits([(z.enter, z.t_arr) for z in zones], D, leave_ok)
    assert (got.jerk == cfg.j_emg) == want
    assert not got.verified


# ------------------------------------------- behavioural: one step and recursive feasibility
@st.composite
def scenes(draw: st.DrawFn) -> tuple[Scene, Config]:
    cfg = draw(st.builds(Config, dt=fl(0.1, 0.5), j_emg=fl(2.0, 8.0)))
    v = draw(fl(0.0, cfg.v_max))
    a = draw(fl(cfg.a_min, cfg.a_max))
    nz = draw(st.integers(1, 2))
    zones, lanes = [], []
    start = draw(fl(-3.0, 40.0))
    for i in range(nz):
        length = draw(fl(2.0, 15.0))
        zones.append(Zone(start, start + length, f"L{i}", 6.0))
        tracks = []
        if draw(st.booleans()):
            tracks.append(
                Track(draw(fl(-5.0, 120.0)), draw(fl(0.0, 15.0)), draw(fl(0.0, 1.0)), draw(fl(0.0, 0.5)), 4.5)
            )
        vis = draw(st.one_of(st.just(INF), fl(0.0, 150.0)))
        lanes.append(Lane(f"L{i}", draw(fl(5.0, 15.0)), vis, tuple(tracks)))
        start = start + length + draw(fl(1.0, 30.0))
    front = None
    if draw(st.booleans()):
        front = FrontVehicle(draw(fl(2.0, 80.0)), draw(fl(0.0, 15.0)), draw(fl(0.0, 0.5)), draw(fl(0.0, 0.3)))
    return Scene(Ego(v, a), tuple(zones), tuple(lanes), front), cfg


@SET_SLOW
@given(scenes())
def test_recursive_feasibility(sc):
    """step.recursive_feasibility: PSS(s) => the first step of the maneuver that held is PSA."""
    scene, cfg = sc
    state = verifier.explain_state(scene, cfg)
    assume(state.safe)
    jerk = -cfg.j_emg if state.maneuver == "stop" else cfg.j_emg
    v = verifier.check(scene, jerk, cfg)
    assert v.safe, (state.maneuver, v.reasons)


@SET_SLOW
@given(scenes(), st.sampled_from([-1.5, 0.0, 1.5]))
def test_one_step_soundness(sc, jerk):
    """step.one_step_soundness + step.in_step_zone: during a PSA step the ego is in a zone only
    more than sg_t before any worst-case arrival, and the gap to the worst front stays > sg_d."""
    scene, cfg = sc
    assume(verifier.check(scene, jerk, cfg).safe)
    prep = verifier._prepare(scene, cfg)
    segs: list[dynamics.Segment] = []
    run(scene.ego.v, scene.ego.a, jerk, cfg.dt, cfg, segs)
    traj = dynamics.Trajectory(segs)
    for i in range(101):
        t = cfg.dt * i / 100
        x = traj.position(t)
        for z in prep.zones:
            if z.enter <= x < z.exit:
                assert t + cfg.sg_t < z.t_arr
        if prep.front is not None:
            gap_lo, v_lo = prep.front
            assert float(M.front_position(gap_lo, v_lo, cfg.front_b_max, t)) - x > cfg.sg_d - 1e-9


@SET
@given(cfg_state(), fl(0.0, 200.0), fl(0.01, 5.0))
def test_time_to_reach_is_certified(cs, target, dur):
    """step.in_step_zone: _time_to_reach's t satisfies exact position(t) >= target."""
    cfg, v, a = cs
    segs = verifier._maneuver(v, a, ((cfg.j_emg, INF),), cfg, 0.0, 0.0)
    t = verifier._time_to_reach(segs, target)
    assert t < INF
    seg = dynamics.Trajectory(segs).segment_at(t)
    exact = seg.s0 + M.ev("phase_s", seg.v0, seg.a0, seg.j, t - seg.t0)
    assert exact >= target


if __name__ == "__main__":  # pragma: no cover
    pytest.main([__file__, "-q"])


@SET
@given(cfg_state(), fl(-25.0, 25.0), st.integers(1, 12))
def test_maneuver_attainable_by_steps(cs, jerk, k):
    """ego.phase_flow: k whole steps of step_ego with one jerk reach the state of one run
    over k dt (the maneuvers the shield relies on are what it commands step by step)."""
    cfg, v, a = cs
    ego = Ego(v, a)
    for _ in range(k):
        ego = dynamics.step_ego(ego, jerk, cfg.dt, cfg)
    _, v1, a1 = run(v, a, jerk, k * cfg.dt, cfg)
    assert abs(ego.v - v1) <= 1e-6 * (1 + cfg.v_max)
    assert abs(ego.a - a1) <= 1e-6 * (1 + cfg.a_max - cfg.a_min)
    traj = dynamics.ego_trajectory(Ego(v, a), [jerk] * k, cfg.dt, cfg)
    assert traj.speed(k * cfg.dt) == pytest.approx(ego.v, abs=1e-9)


@SET
@given(fl(-20.0, 80.0), fl(0.0, 30.0), fl(0.5, 12.0), fl(0.0, 2.0), fl(0.0, 5.0))
def test_front_shift(gap, vf, b, dt, tau):
    """step.front_shift: the worst front from its predicted state is the same worst case."""
    g1 = float(M.front_position(gap, vf, b, dt))
    v1 = max(vf - b * dt, 0.0)
    assert close(
        float(M.front_position(g1, v1, b, tau)), float(M.front_position(gap, vf, b, dt + tau)), 1e-9, 1e-9
    )
    assert kinematics.front_position(g1, v1, b, tau) <= float(M.front_position(gap, vf, b, dt + tau)) + 1e-9


# ------------------------------------------- optimality oracles (semi-formal obligations)
def _stop_time(v: float, a: float, cfg: Config) -> float:
    segs: list[dynamics.Segment] = []
    run(v, a, -cfg.j_emg, INF, cfg, segs)
    return segs[-1].t0 if segs[-1].v0 == 0.0 and segs[-1].j == 0.0 else 0.0


@SET_SLOW
@given(cfg_state(), st.lists(fl(-1.0, 1.0), min_size=5, max_size=200), fl(0.02, 0.2))
def test_no_admissible_history_stops_sooner_or_shorter(cs, fracs, h):
    """stop.optimal: random admissible jerk histories (|j| <= j_emg, through run, which keeps
    a in its bounds, the limiter and the standstill rule) first stand no sooner and no shorter
    than the stop profile."""
    cfg, v, a = cs
    assume(v > 0.0)
    d_stop = kinematics.stopping_distance(v, a, cfg)
    t_stop = _stop_time(v, a, cfg)
    s, vv, aa, t = 0.0, v, a, 0.0
    for f in fracs * 20:
        segs: list[dynamics.Segment] = []
        s, vv, aa = run(vv, aa, f * cfg.j_emg, h, cfg, segs, s_start=s)
        stood = [sg for sg in segs if sg.v0 == 0.0 and sg.j == 0.0 and sg.a0 == 0.0] or [
            sg for sg in segs if sg.t1 < h and sg.speed(sg.t1) <= 1e-12 and sg.v0 > 0
        ]
        if vv == 0.0 or stood:
            t_first = t + (stood[0].t0 if stood and stood[0].v0 == 0.0 else (stood[0].t1 if stood else h))
            assert s >= d_stop * (1 - 1e-9) - 1e-9
            assert t_first >= t_stop - 1e-9
            return
        t += h


# Hypothesis found it (issue 10): the tangent case v = a^2/(2J) with the target reached before
# the standstill made the oracle raise ("target reached before the standstill"). Replayed forever.
_TANGENT = (Config(dt=1.0, j_emg=1.0, a_min=-2.0, a_max=1.0, v_max=2.0, front_b_max=1.0), 2.0, -2.0)


@SET_SLOW
@given(cfg_state(), st.lists(fl(-1.0, 1.0), min_size=5, max_size=100), fl(0.05, 0.3), fl(0.5, 60.0))
@example(cs=_TANGENT, fracs=[1.0, -1.0, 0.5, 0.0, 1.0], h=0.05, x=1.0)
def test_no_admissible_history_leaves_sooner(cs, fracs, h, x):
    """leave.optimal_nonstanding and leave.stop_first_bound: a random admissible history covers
    x no sooner than the exact leave time, less max(0, T_m - T_s) if it stood on the way."""
    cfg, v, a = cs
    t_leave = float(M.leave_time(v, a, x, cfg.j_emg, cfg.a_max, cfg.v_max))
    t_m = max(0.0, -a / cfg.j_emg)
    slack = max(0.0, t_m - _stop_time(v, a, cfg)) if v > 0 else t_m
    s, vv, aa, t, stood = 0.0, v, a, 0.0, v == 0.0
    for f in (fracs * 50)[:2000]:
        segs: list[dynamics.Segment] = []
        s_new, vv, aa = run(vv, aa, f * cfg.j_emg, h, cfg, segs, s_start=s)
        if any(sg.v0 == 0.0 for sg in segs) or vv == 0.0:
            stood = True
        if s_new >= x:
            # the first segment that reaches x (run's s and the segment's evaluated end may
            # differ by an ulp: then the last segment holds it)
            seg = next((sg for sg in segs if sg.t1 == INF or sg.position(sg.t1) >= x), segs[-1])
            lo, hi = seg.t0, seg.t1
            for _ in range(80):
                mid = 0.5 * (lo + hi)
                lo, hi = (lo, mid) if seg.position(mid) >= x else (mid, hi)
            t_x = t + hi
            assert t_x >= t_leave - (slack if stood else 0.0) - 1e-6, (stood, t_x, t_leave, slack)
            return
        s, t = s_new, t + h


@SET
@given(cfg_state(), st.one_of(fl(0.0, 80.0), st.sampled_from([0.0, 1e-9, 1.0, 4.0 / 3.0])))
@example(cs=_TANGENT, x=1.0)  # target before the tangent standstill
@example(cs=_TANGENT, x=4.0 / 3.0)  # at the tangent point
@example(cs=_TANGENT, x=3.0)  # after it
@example(cs=(Config(j_emg=2.0, a_min=-4.0, a_max=1.0, v_max=5.0), 0.0, -4.0), x=2.0)  # (0, a < 0) is (0, 0)
@example(cs=(Config(j_emg=2.0, a_min=-4.0, a_max=1.0, v_max=5.0), 5.0, -1.0), x=30.0)  # dips below v_max
@example(cs=(Config(j_emg=2.0, a_min=-4.0, a_max=1.0, v_max=5.0), 1.0, -3.0), x=10.0)  # stands, restarts
def test_leave_oracle_decides_every_admissible_input(cs, x):
    """The oracle (proofs.model.leave_time / leave_position) decides every admissible input (a
    raising oracle is a test bug) and agrees with shield's leave maneuver: shield's certified
    clearing time is no earlier than the exact first time (to 1e-6 s: run detects a tangent
    standstill with the sqrt(eps) error of a double root) and tight in position."""
    cfg, v, a = cs
    t_exact = M.leave_time(v, a, x, cfg.j_emg, cfg.a_max, cfg.v_max)
    assert t_exact >= 0 and (x > 0 or t_exact == 0)
    assert M.leave_position(v, a, t_exact, cfg.j_emg, cfg.a_max, cfg.v_max) >= x
    segs = verifier._maneuver(v, a, ((cfg.j_emg, INF),), cfg, 0.0, 0.0)
    t_shield = verifier._time_to_reach(segs, x)
    assert float(t_exact) <= t_shield + 1e-6
    pos = M.leave_position(v, a, t_shield, cfg.j_emg, cfg.a_max, cfg.v_max)
    assert mpmath.mpf(x) - 1e-6 * (1 + x) <= pos <= mpmath.mpf(x) + 1e-6 * (1 + x)


@SET
@given(fl(-10.0, 50.0), fl(0.0, 30.0), fl(0.5, 12.0), st.lists(fl(-1.0, 0.5), min_size=1, max_size=60))
def test_no_admissible_front_vehicle_is_further_back(gap, vf, b, fracs):
    """others.front_worst: a front vehicle braking no harder than b (and not reversing) is never
    behind front_position's worst case."""
    x, v, t, h = gap, vf, 0.0, 0.1
    for f in fracs:
        acc = f * b
        if v + acc * h < 0:
            tau = v / -acc
            x, v = x + v * tau + acc * tau * tau / 2, 0.0
        else:
            x, v = x + v * h + acc * h * h / 2, v + acc * h
        t += h
        assert x >= kinematics.front_position(gap, vf, b, t) - 1e-9


@SET
@given(cfg_state(), fl(0.0, 1.0), fl(0.0, 1.0))
def test_stopping_distance_monotone(cs, f1, f2):
    """stop.distance_monotone / stop.uncapped_bounds_capped on shield's function."""
    cfg, _, a = cs
    w1, w2 = sorted((f1 * cfg.v_max, f2 * cfg.v_max))
    assert kinematics.stopping_distance(w1, a, cfg) <= kinematics.stopping_distance(w2, a, cfg) + 1e-9
