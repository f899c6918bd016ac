"""The engineering bounds the proofs assume about floating point (proofs/README.md, "Engineering
bounds" E1-E10), each a test that can fail, and the findings the proofs led to that shield/ does
not meet yet (strict xfail: they pass once shield/ is fixed, and then the mark must go)."""

from __future__ import annotations

import math
from fractions import Fraction

import mpmath
import oracles as O
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from shield import check, dynamics, kinematics, verifier
from shield.dynamics import Segment, run
from shield.types import Config, Ego, FrontVehicle, Lane, Scene, Zone

INF = math.inf
SET = settings(max_examples=O.n_examples(120), deadline=None, suppress_health_check=[HealthCheck.too_slow])


def fl(lo: float, hi: float) -> st.SearchStrategy[float]:
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


configs = st.builds(
    Config,
    dt=fl(0.05, 1.0),
    j_emg=fl(0.5, 20.0),
    a_min=fl(-12.0, -0.5),
    a_max=fl(0.2, 5.0),
    v_max=fl(1.0, 40.0),
)


@st.composite
def states(draw: st.DrawFn) -> tuple[Config, float, float]:
    cfg = draw(configs)
    return cfg, draw(fl(0.0, cfg.v_max)), draw(fl(cfg.a_min, cfg.a_max))


def exact_position(seg: Segment, t: float) -> Fraction:
    tau = Fraction(t) - Fraction(seg.t0)
    v0, a0, j = Fraction(seg.v0), Fraction(seg.a0), Fraction(seg.j)
    return Fraction(seg.s0) + tau * (v0 + tau * (a0 / 2 + tau * j / 6))


@SET
@given(states(), fl(-25.0, 25.0))
def test_e1_step_end_position_is_its_segment(cs, jerk):
    """E1 (eps_s): run's float end position s1 is within 1e-12 (1 + |s1|) of its last segment's
    polynomial evaluated exactly at dt (the world's continuous trajectory is those segments)."""
    cfg, v, a = cs
    segs: list[Segment] = []
    s1, _, _ = run(v, a, jerk, cfg.dt, cfg, segs)
    last = segs[-1]
    assert abs(Fraction(s1) - exact_position(last, cfg.dt)) <= Fraction(1e-12) * (1 + abs(Fraction(s1)))


@SET
@given(fl(0.0, 1e6), fl(0.0, 1e3), fl(-12.0, 12.0), fl(-25.0, 25.0), fl(0.0, 10.0), fl(0.0, 1e4))
@example(1e6, 1e3, 12.0, 25.0, 10.0, 0.0)  # the largest magnitudes
def test_e2_position_slack_bounds_the_evaluation_error(s0, v0, a0, j, tau, t0):
    """E2: Segment.position's float error is below POSITION_SLACK for the magnitudes the contract
    admits where positions decide safety (scene distances within 1e6 m, speeds within 1e3 m/s;
    up to 10 s into a segment that starts as late as 1e4 s). Beyond ~1e7 m the error of a float
    position exceeds 1e-9 m: there the certificate would not hold (README, E2)."""
    seg = Segment(t0, t0 + tau, s0, v0, a0, j, a0, j)
    exact = exact_position(seg, t0 + tau)
    assert abs(Fraction(seg.position(t0 + tau)) - exact) <= Fraction(verifier.POSITION_SLACK)


@SET
@given(states(), fl(0.01, 80.0))
@example(
    (
        Config(dt=0.9554460234935906, j_emg=13.6125, a_min=-9.8597, a_max=1.31537, v_max=1.1121069179848422),
        0.8410171878246999,
        -2.947279619877728,
    ),
    57.694594984974785,
)  # T_clear 52 s: 5e-11 s apart before the ulp nudge of main bbdc35b
@example(
    (
        Config(
            dt=0.4072000006248287,
            j_emg=5.2573967798519,
            a_min=-6.997766482582967,
            a_max=0.2951198782967138,
            v_max=31.045231872566532,
        ),
        3.6878952025381255,
        -2.8586906653556943,
    ),
    57.272570956474915,
)  # T_clear 12.46 s: 1.0019e-12 s apart (more than an absolute 1e-12)
def test_e5_certified_times_of_one_trajectory_agree(cs, x):
    """E5 (gamma): the in-step time t_out = min(t_c, dt) and the clearing time T_clear certified
    on the leave from now, and the clearing time certified on the leave from dt, differ by at
    most 1e-12 (1 + T) s (measured: 1e-13 (1 + T), the certified root's ulp-level nudge and the
    drift of the stepped state): recursive feasibility in floats needs that much headway
    reserve, which is why the continuation allows a loss of DRIFT_STEP (1 + T) per step (an
    absolute 1e-12 s was exceeded once T > ~10 s: finding 7, fixed)."""
    cfg, v, a = cs
    leave = verifier._maneuver(v, a, ((cfg.j_emg, INF),), cfg, 0.0, 0.0)
    t_clear = verifier._time_to_reach(leave, x)
    gamma = 1e-12 * (1.0 + t_clear)
    prefix: list[Segment] = []
    s1, v1, a1 = run(v, a, cfg.j_emg, cfg.dt, cfg, prefix)
    if x <= s1:
        t_out = min(verifier._time_to_reach(prefix, x), cfg.dt)
        assert t_out <= t_clear + gamma
    else:
        from_dt = verifier._maneuver(v1, a1, ((cfg.j_emg, INF),), cfg, cfg.dt, s1)
        assert abs(verifier._time_to_reach(from_dt, x) - t_clear) <= gamma


@SET
@given(fl(0.0, 100.0), fl(0.0, 50.0), configs)
@example(0.9, 0.0, Config(dt=0.3))  # 3 steps: 0.9 / 0.3 is 3.0000000000000004 in floats
@example(0.3, 0.0, Config(dt=0.1))
def test_e6_the_braking_switch_never_comes_early(t_last, t_start, cfg):
    """E6: _leave_then_brake's +j_emg phase, a float n * dt, lasts at least t_last - t_start
    exactly (the brake never starts before the last zone is cleared), and n exceeds the exact
    ceiling by at most one step."""
    plan = verifier._leave_then_brake(t_start + t_last, t_start, cfg)
    if t_start + t_last <= t_start:
        assert plan == ((-cfg.j_emg, INF),)
        return
    need = Fraction(t_start + t_last) - Fraction(t_start)
    assert Fraction(plan[0][1]) >= need
    exact_n = math.ceil(need / Fraction(cfg.dt))
    assert round(plan[0][1] / cfg.dt) <= exact_n + 1


@SET
@given(states(), fl(0.0, 40.0), fl(0.0, 20.0), st.integers(1, 6))
def test_e7_an_exhausted_branch_and_bound_stays_a_lower_bound(cs, gap, vf, budget):
    """E7: with a branch-and-bound budget of a few nodes, _front_gap still returns a lower bound of
    the true smallest gap (exhausting the budget fails closed: incompleteness, never unsoundness)."""
    cfg, v, a = cs
    segs = verifier._maneuver(v, a, ((-cfg.j_emg, INF),), cfg, 0.0, 0.0)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(verifier, "_MAX_FRONT_NODES", budget)
        lo, _ = verifier._front_gap(segs, (gap, vf), cfg, -INF, True)
    true_min = INF
    for seg in segs:
        t1 = seg.t1 if seg.t1 < INF else seg.t0 + 1.0
        for i in range(101):
            t = seg.t0 + (t1 - seg.t0) * i / 100
            true_min = min(true_min, kinematics.front_position(gap, vf, cfg.front_b_max, t) - seg.position(t))
    assert lo <= true_min + 1e-9


@SET
@given(states(), fl(5.0, 200.0))
def test_e10_the_stop_margin_drifts_by_less_than_1e_12_per_step(cs, enter):
    """E10: along the stop maneuver, stepped in floats, the stop margin enter - s - D recomputed
    at each step stays within 1e-12 (1 + enter) per step of the first one (exactly, it is
    unchanged: step.recursive_feasibility (S1)), so DESIGN.md's float-drift continuation covers it.
    (The headway margin's drift is bounded by E5 instead: up to 1e-11 (1 + T) s.)"""
    cfg, v, a = cs
    m0 = enter - kinematics.stopping_distance(v, a, cfg)
    s, ego = 0.0, Ego(v, a)
    for k in range(1, 80):
        d, ego = dynamics.advance_ego(ego, -cfg.j_emg, cfg.dt, cfg)
        s += d
        mk = enter - s - kinematics.stopping_distance(ego.v, ego.a, cfg)
        assert abs(mk - m0) <= 1e-12 * k * (1.0 + enter)
        if ego.v == 0.0:
            break


@st.composite
def search_states(draw: st.DrawFn) -> tuple[Config, float, float, float]:
    """A state and a grid jerk where the emergency search's envelopes are hardest: braking hard
    at low speed (a stop inside the step, the leave's dip to a standstill, tangent touches
    v = a^2 / (2 j_emg) within 1e-15 relative), at rest, at the limiter, or anywhere."""
    cfg = draw(configs)
    kind = draw(st.sampled_from(("dip", "tangent", "rest", "limiter", "any")))
    if kind == "tangent":
        a = draw(fl(cfg.a_min, cfg.a_min / 10.0))
        v = min(cfg.v_max, a * a / (2.0 * cfg.j_emg) * (1.0 + draw(fl(-1e-15, 1e-15))))
    elif kind == "dip":
        v, a = draw(fl(0.0, min(3.0, cfg.v_max))), draw(fl(cfg.a_min, cfg.a_min / 3.0))
    elif kind == "rest":
        v, a = 0.0, 0.0
    elif kind == "limiter":
        v, a = cfg.v_max, draw(fl(0.0, cfg.a_max))
    else:
        v, a = draw(fl(0.0, cfg.v_max)), draw(fl(cfg.a_min, cfg.a_max))
    return cfg, v, a, round(draw(fl(-cfg.j_emg, cfg.j_emg)), 2)


@SET
@given(search_states(), fl(0.5, 80.0))
def test_e11_the_search_margins_err_by_less_than_half_its_band(cs, x):
    """E11 (monotone.certificates): the margins the emergency search certifies, recomputed in
    floats, are within half its band of the exact DESIGN.md trajectories (tests/oracles.mp_run,
    50 digits): the position after the step and the stopping point (SEARCH_BAND_TIGHT for jerks
    <= 0, which never move again after a standstill; SEARCH_BAND otherwise), the time the leave
    reaches x and the positions along it (SEARCH_BAND; a tangent standstill errs by ~1e-8 s)."""
    cfg, v, a, j = cs
    lim = O.Limits.of(cfg)
    J, dt = cfg.j_emg, cfg.dt
    step: list[Segment] = []
    s1, v1, a1 = run(v, a, j, dt, cfg, step)
    rel = verifier.SEARCH_BAND_TIGHT if j <= 0.0 else verifier.SEARCH_BAND
    half, band = rel / 2, verifier.SEARCH_BAND / 2
    stop = O.mp_run(v, a, [(j, dt), (-J, INF)], lim)
    exact_s1 = O.mp_run(v, a, [(j, dt)], lim).s
    leave = step + verifier._maneuver(v1, a1, ((J, INF),), cfg, dt, s1)
    exact = O.mp_run(v, a, [(j, dt), (J, INF)], lim)
    t = verifier._time_to_reach(leave, x)
    t_exact = exact.time_to_reach(x + verifier.POSITION_SLACK)
    mpf = mpmath.mpf
    with mpmath.workdps(50):
        end = mpf(s1) + mpf(kinematics.stopping_distance(v1, a1, cfg))
        assert abs(end - stop.s) <= half * (1 + abs(end))
        assert abs(mpf(s1) - exact_s1) <= half * (1 + abs(s1))
        assert abs(mpf(t) - t_exact) <= band * (1 + t)
        for k in range(1, 6):
            tk = t * k / 5
            seg = next(sg for sg in leave if sg.t0 <= tk <= sg.t1)
            exact_x = exact.piece_at(mpf(tk)).at(mpf(tk))[0]
            assert abs(mpf(seg.position(tk)) - exact_x) <= band * (1 + x)


# ---------------------------------------------------------------- findings (fixed in shield/)
# finding 5 (proofs/README.md): _front_gap dropped standing segments from its branch and bound,
# so when the ego stands during the step (jerk <= 0 from standstill) and the leave moves it
# later, the gap at t = 0 was never compared with sg_d. Fixed: the first segment's start is a
# node (step.one_step_soundness (F2), variant standing_first).
def test_psa_checks_the_front_gap_at_the_start_of_a_standing_step():
    cfg = Config()
    scene = Scene(
        Ego(0.0, 0.0),
        (Zone(0.1, 0.2, "L"),),
        (Lane("L", 10.0, INF, ()),),
        FrontVehicle.from_bounds(0.3, 0.3, 10.0, 10.0),
    )
    for jerk in (-1.5, 0.0):
        verdict = check(scene, jerk, cfg)
        assert not verdict.safe, f"jerk {jerk}: PSA with the front gap 0.3 m < sg_d at t = 0"
