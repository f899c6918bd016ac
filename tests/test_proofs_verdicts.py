"""Verdicts at their boundaries, against the proved closed forms (proofs.model at 50 digits):
a scene built a hair (delta) inside or outside each condition of PSS / PSA must get the verdict
the exact numbers give. This is where the verifier's comparisons, margins and phase handling
are pinned down (and what kills its mutants in ``make mutation``)."""

from __future__ import annotations

import dataclasses
import math

import mpmath
import pytest

from proofs import model as M
from shield import verifier
from shield.dynamics import run
from shield.types import Config, Ego, FrontVehicle, Lane, Scene, Track, Zone

INF = math.inf
DELTA = 1e-6
CONFIGS = [Config(), Config(j_emg=2.0, a_min=-4.0, a_max=1.0, v_max=11.0, front_b_max=3.0, dt=0.5)]
STATES = [(0.0, 0.0), (3.0, -1.0), (8.0, 0.0), (10.0, 1.0), (6.0, -3.0)]


def psa(scene: Scene, jerk: float, cfg: Config) -> bool:
    """PSA as safe_actions decides it (the fast path)."""
    return verifier.safe_action_mask(scene, dataclasses.replace(cfg, actions=(jerk,)))[0]


def _blocked_lane(lane: str = "L") -> Lane:
    return Lane(lane, 10.0, INF, (Track(-1.0, 3.0, 0.0, 0.0),))  # a vehicle in the zone: leave infeasible


@pytest.mark.parametrize("cfg", CONFIGS, ids=range(len(CONFIGS)))
@pytest.mark.parametrize(("v", "a"), STATES)
@pytest.mark.parametrize("side", [1, -1])
def test_stop_boundary(cfg, v, a, side):
    """PSS by the stop iff enter - stopping distance > sg_d (stop.*)."""
    a = max(min(a, cfg.a_max), cfg.a_min)
    D = float(M.stopping_distance(v, a, cfg.j_emg, cfg.a_min, cfg.v_max))
    enter = D + cfg.sg_d + side * DELTA
    scene = Scene(Ego(v, a), (Zone(enter, enter + 5.0, "L"),), (_blocked_lane(),))
    verdict = verifier.explain_state(scene, cfg)
    assert verdict.safe == (side > 0)
    assert verdict.stop.feasible == (side > 0) and not verdict.leave.feasible
    assert verdict.stop.zone_margin == pytest.approx(cfg.sg_d + side * DELTA, abs=1e-9)
    if side < 0:  # the witness names the zone, the margin and the requirement
        (w,) = [w for w in verdict.stop.witnesses if w.cause == "zone_ahead"]
        assert (w.maneuver, w.zone, w.lane, w.required) == ("stop", 0, "L", cfg.sg_d)
        assert w.value == verdict.stop.zone_margin and w.margin == pytest.approx(-DELTA, abs=1e-9)
        assert verdict.reasons and all(isinstance(r, str) and r for r in verdict.reasons)
    else:
        assert not verdict.stop.witnesses
    assert verifier.is_safe_state(scene, cfg) == (side > 0)
    if side > 0:  # recursive feasibility: the first step of the stop is PSA
        assert verifier.check(scene, -cfg.j_emg, cfg).safe and psa(scene, -cfg.j_emg, cfg)


@pytest.mark.parametrize("cfg", CONFIGS, ids=range(len(CONFIGS)))
@pytest.mark.parametrize(("v", "a"), STATES)
@pytest.mark.parametrize("side", [1, -1])
def test_leave_boundary(cfg, v, a, side):
    """PSS by the leave iff T_arr - T_clear > sg_t, T_clear the exact leave time (leave.*)."""
    a = max(min(a, cfg.a_max), cfg.a_min)
    exit_ = 6.0
    t_clear = float(M.leave_time(v, a, exit_, cfg.j_emg, cfg.a_max, cfg.v_max))
    vl = 10.0
    vis = (t_clear + cfg.sg_t + side * 1e-5) * vl
    scene = Scene(Ego(v, a), (Zone(0.01, exit_, "L"),), (Lane("L", vl, vis, ()),))
    verdict = verifier.explain_state(scene, cfg)
    assert not verdict.stop.feasible
    assert verdict.leave.feasible == (side > 0) == verdict.safe
    ((zi, headway),) = verdict.leave.headways
    assert zi == 0 and headway == pytest.approx(cfg.sg_t + side * 1e-5, abs=1e-8)
    assert verdict.leave.zone_margin == headway
    if side < 0:
        (w,) = verdict.leave.witnesses
        assert (w.maneuver, w.cause, w.zone, w.lane, w.vehicle) == ("leave", "headway", 0, "L", "ghost")
        assert w.value == headway and w.required == cfg.sg_t
        assert w.time == pytest.approx(t_clear, abs=1e-8)
    else:
        assert not verdict.leave.witnesses
    assert verifier.is_safe_state(scene, cfg) == (side > 0)
    if side > 0:
        assert verifier.check(scene, cfg.j_emg, cfg).safe and psa(scene, cfg.j_emg, cfg)


@pytest.mark.parametrize("cfg", CONFIGS, ids=range(len(CONFIGS)))
@pytest.mark.parametrize(("v", "a"), STATES)
@pytest.mark.parametrize("side", [1, -1])
def test_front_standing_boundary(cfg, v, a, side):
    """Standing front vehicle: front-safe iff gap - stopping distance > sg_d (front.*)."""
    a = max(min(a, cfg.a_max), cfg.a_min)
    D = float(M.stopping_distance(v, a, cfg.j_emg, cfg.a_min, cfg.v_max))
    gap = D + cfg.sg_d + side * DELTA
    scene = Scene(Ego(v, a), (), (), FrontVehicle(gap, 0.0, 0.0, 0.0))
    assert verifier.is_safe_state(scene, cfg) == (side > 0)
    # explain_state's gap is a certified bound within FRONT_TOLERANCE below the true minimum
    verdict = verifier.explain_state(scene, cfg)
    assert cfg.sg_d + side * DELTA - 2 * verifier.FRONT_TOLERANCE <= verdict.stop.front_gap
    assert verdict.stop.front_gap <= cfg.sg_d + side * DELTA
    if not verdict.stop.feasible:
        (w,) = [w for w in verdict.stop.witnesses if w.cause == "front"]
        assert (w.maneuver, w.vehicle, w.required, w.value) == (
            "stop",
            "front vehicle",
            cfg.sg_d,
            verdict.stop.front_gap,
        )


def _exact_min_gap(v: float, a: float, gap: float, vf: float, cfg: Config) -> float:
    """Minimum over t of the exact worst front position minus the exact stop profile."""
    segs = verifier._maneuver(v, a, ((-cfg.j_emg, INF),), cfg, 0.0, 0.0)
    best = mpmath.mpf("inf")
    for seg in segs:
        if seg.t1 == INF:
            best = min(best, M.front_position(gap, vf, cfg.front_b_max, seg.t0) - seg.s0)
            continue

        def g(t, seg=seg):
            return M.front_position(gap, vf, cfg.front_b_max, float(t)) - (
                seg.s0 + M.ev("phase_s", seg.v0, seg.a0, seg.j, float(t) - seg.t0)
            )

        n = 400
        ts = [seg.t0 + (seg.t1 - seg.t0) * i / n for i in range(n + 1)]
        vals = [g(t) for t in ts]
        i = min(range(n + 1), key=lambda k: vals[k])
        lo, hi = ts[max(i - 1, 0)], ts[min(i + 1, n)]
        for _ in range(60):  # golden-section refinement around the best sample
            m1, m2 = lo + (hi - lo) * 0.382, lo + (hi - lo) * 0.618
            if g(m1) < g(m2):
                hi = m2
            else:
                lo = m1
        best = min(best, vals[i], g(lo))
    return float(best)


@pytest.mark.parametrize("cfg", CONFIGS, ids=range(len(CONFIGS)))
@pytest.mark.parametrize(("v", "vf"), [(12.0, 8.0), (10.0, 2.0), (6.0, 5.5)])
@pytest.mark.parametrize("side", [1, -1])
def test_front_moving_boundary(cfg, v, vf, side):
    """Moving front vehicle braking more gently than the ego can (front_b_max < |a_min|): the
    smallest gap comes before standstill (front.min_before_standstill); the verdict follows
    the exact minimum over time."""
    v = min(v, cfg.v_max)
    probe = _exact_min_gap(v, 0.0, 0.0, vf, cfg)  # the min gap for gap 0 (linear in gap)
    gap = cfg.sg_d - probe + side * 1e-4
    assert verifier.is_safe_state(Scene(Ego(v, 0.0), (), (), FrontVehicle(gap, vf, 0.0, 0.0)), cfg) == (
        side > 0
    )


@pytest.mark.parametrize("cfg", CONFIGS, ids=range(len(CONFIGS)))
@pytest.mark.parametrize("v", [2.0, 7.0, 10.0])
@pytest.mark.parametrize("side", [1, -1])
def test_in_step_zone_boundary(cfg, v, side):
    """A zone left during a step of jerk 0 from a = 0 at t_out = exit / v: PSA iff
    T_arr - t_out > sg_t (step.in_step_zone)."""
    exit_ = 0.5 * v * cfg.dt
    t_out = exit_ / v
    vl = 10.0
    vis = (t_out + cfg.sg_t + side * 1e-6) * vl
    scene = Scene(Ego(v, 0.0), (Zone(-3.0, exit_, "L"),), (Lane("L", vl, vis, ()),))
    verdict = verifier.check(scene, 0.0, cfg)
    assert verdict.safe == (side > 0) == psa(scene, 0.0, cfg)
    assert bool(verdict.step_witnesses) == (side < 0)
    if side < 0:
        (w,) = verdict.step_witnesses
        assert (w.maneuver, w.cause, w.zone, w.lane, w.vehicle) == ("step", "headway", 0, "L", "ghost")
        assert w.time == pytest.approx(t_out, abs=1e-9) and w.required == cfg.sg_t
        assert w.value == pytest.approx(cfg.sg_t - 1e-6, abs=1e-8)
        assert verdict.maneuver is None


@pytest.mark.parametrize("side", [1, -1])
def test_left_zone_rule_in_arrivals(side):
    """others.left_zone inside zone_arrival: a track just past -(length_on_lane + length) is
    ignored (the ghost decides), one just before it blocks the zone (arrival 0)."""
    cfg = Config()
    L, ln = 6.0, 4.5
    d = -(L + ln) - side * 1e-6
    lane = Lane("L", 10.0, 50.0, (Track(d, 5.0, 0.0, 0.0, ln),))
    scene = Scene(Ego(5.0, 0.0), (Zone(10.0, 20.0, "L", L),), (lane,))
    t_arr, who = verifier.zone_arrival(scene, 0, cfg)
    if side > 0:
        assert who == "ghost" and t_arr == pytest.approx(5.0)
    else:
        assert who == "track 0" and t_arr == 0.0


def test_zone_arrival_is_the_minimum_of_the_proved_bounds():
    """zone_arrival = min over the ghost and every track's k-sigma box corner (H1, H2)."""
    cfg = Config()
    tracks = (Track(40.0, 8.0, 0.5, 0.2), Track(25.0, 3.0, 1.0, 0.5), Track(60.0, 16.0, 0.2, 0.1))
    for vis in (15.0, 80.0, INF):
        lane = Lane("L", 12.0, vis, tracks)
        scene = Scene(Ego(5.0, 0.0), (Zone(10.0, 20.0, "L"),), (lane,))
        got, _ = verifier.zone_arrival(scene, 0, cfg)
        exact = [M.ev("t_ghost", vis, 12.0)] if vis < INF else []
        for t in tracks:
            d_lo = t.d - cfg.k * t.sigma_d
            v_hi = t.v + cfg.k * t.sigma_v
            exact.append(M.earliest_arrival(d_lo, v_hi, max(12.0, v_hi), cfg.other_a_max))
        want = min(exact)
        assert mpmath.mpf(got) <= want and got >= float(want) * (1 - 1e-12)


@pytest.mark.parametrize("cfg", CONFIGS, ids=range(len(CONFIGS)))
def test_emergency_action_is_the_smallest_psa_jerk(cfg):
    """emergency_action returns the PSA jerk of smallest magnitude on the 0.01 grid (ties: the
    negative), checked against a brute-force scan of check()."""
    scenes = [
        Scene(Ego(8.0, 0.0), (Zone(12.0, 18.0, "L"),), (_blocked_lane(),)),
        Scene(
            Ego(8.0, 1.0),
            (Zone(float(M.stopping_distance(8.0, 1.0, cfg.j_emg, cfg.a_min, cfg.v_max)) + 0.6, 30.0, "L"),),
            (_blocked_lane(),),
        ),
        Scene(Ego(5.0, 0.0), (), (), FrontVehicle(9.0, 0.0, 0.0, 0.0)),
    ]
    for scene in scenes:
        ea = verifier.emergency_action(scene, cfg)
        cands = verifier.emergency_candidates(cfg)
        safe = [j for j in cands if psa(scene, j, cfg)]
        if safe:
            assert ea.verified and ea.jerk == safe[0]
            assert abs(ea.jerk) == min(abs(j) for j in safe)
        else:
            assert not ea.verified


def test_explained_verdict_equals_fast_verdict_near_the_front_margin():
    """The same scene must get the same verdict from every entry point."""
    cfg = Config()
    D = float(M.stopping_distance(8.0, 0.0, cfg.j_emg, cfg.a_min, cfg.v_max))
    scene = Scene(Ego(8.0, 0.0), (), (), FrontVehicle(D + cfg.sg_d + 1e-6, 0.0, 0.0, 0.0))
    assert verifier.explain_state(scene, cfg).safe == verifier.is_safe_state(scene, cfg)
    assert verifier.check(scene, -cfg.j_emg, cfg).safe == psa(scene, -cfg.j_emg, cfg)
    # emergency_action (fast path) picks -1.06 here, verified; check(-1.06) calls it unsafe
    # (its front bound 0.4988 m < sg_d)
    cfg1 = CONFIGS[1]
    scene1 = Scene(Ego(5.0, 0.0), (), (), FrontVehicle(9.0, 0.0, 0.0, 0.0))
    ea = verifier.emergency_action(scene1, cfg1)
    assert verifier.check(scene1, ea.jerk, cfg1).safe == ea.verified


# ---------------------------------------------------------------- emergency search and fallback
@pytest.mark.parametrize("j_emg", [5.0, 2.345, 0.005, 0.01, 1.0])
def test_emergency_candidates_are_the_grid_by_magnitude(j_emg):
    cands = verifier.emergency_candidates(Config(j_emg=j_emg))
    grid = [0.0]
    i = 1
    while round(i * 0.01, 10) <= j_emg:
        x = round(i * 0.01, 10)
        grid += [-x, x]
        i += 1
    if grid[-1] != j_emg:
        grid += [-j_emg, j_emg]
    assert list(cands) == grid
    mags = [abs(x) for x in cands]
    assert mags == sorted(mags) and len(set(cands)) == len(cands)


def test_jerk_input_is_validated():
    from shield.errors import ShieldInputError

    scene = Scene(Ego(5.0, 0.0))
    for bad in (True, math.nan, math.inf, -math.inf, "1.0", None, 10**400):
        with pytest.raises(ShieldInputError) as info:
            verifier.check(scene, bad)  # type: ignore[arg-type]
        assert info.value.field == "jerk"
    assert verifier.check(scene, 1).jerk == 1.0 and isinstance(verifier.check(scene, 1).jerk, float)


def test_entry_points_use_the_given_config():
    """A scene safe under the defaults but not with a larger sg_d: every entry point must use
    the configuration it is given (and PSA differs from PSS: +1.5 fails where -1.5 holds)."""
    cfg = Config()
    D = float(M.stopping_distance(8.0, 0.0, cfg.j_emg, cfg.a_min, cfg.v_max))
    strict = dataclasses.replace(cfg, sg_d=cfg.sg_d + 0.1)
    enter = D + cfg.sg_d + 0.05
    scene = Scene(Ego(8.0, 0.0), (Zone(enter, enter + 5.0, "L"),), (_blocked_lane(),))
    assert verifier.is_safe_state(scene, cfg) and not verifier.is_safe_state(scene, strict)
    assert verifier.explain_state(scene, cfg).safe and not verifier.explain_state(scene, strict).safe
    ea = verifier.emergency_action(scene, cfg)
    assert ea.verified and ea.jerk == -4.88 and verifier.emergency_action(scene, strict).jerk == -cfg.j_emg
    enter = D + cfg.sg_d + 2.45  # jerk 0 holds for one step under the defaults only
    scene = Scene(Ego(8.0, 0.0), (Zone(enter, enter + 5.0, "L"),), (_blocked_lane(),))
    assert verifier.safe_actions(scene, cfg) == (-1.5, 0.0) and verifier.safe_actions(scene, strict) == (
        -1.5,
    )
    assert verifier.safe_action_mask(scene, cfg) == (True, True, False)
    assert verifier.safe_action_mask(scene, strict) == (True, False, False)
    assert verifier.check(scene, 0.0, cfg).safe and not verifier.check(scene, 0.0, strict).safe
    ea, ea_strict = verifier.emergency_action(scene, cfg), verifier.emergency_action(scene, strict)
    assert ea.verified and ea_strict.verified and ea.jerk == 0.0 and ea_strict.jerk == -0.09


def test_default_config_entry_points():
    cfg = Config()
    scene = Scene(
        Ego(8.0, 0.0), (Zone(30.0, 40.0, "L"),), (_blocked_lane(),), FrontVehicle(40.0, 3.0, 0.0, 0.0)
    )
    assert verifier.safe_actions(scene) == verifier.safe_actions(scene, cfg)
    assert verifier.safe_action_mask(scene) == verifier.safe_action_mask(scene, cfg)
    assert verifier.is_safe_state(scene) == verifier.is_safe_state(scene, cfg)
    assert verifier.explain_state(scene) == verifier.explain_state(scene, cfg)
    assert verifier.check(scene, 0.0) == verifier.check(scene, 0.0, cfg)
    assert verifier.emergency_action(scene) == verifier.emergency_action(scene, cfg)
    mask = verifier.safe_action_mask(scene, cfg)
    assert tuple(j for j, ok in zip(cfg.actions, mask, strict=True) if ok) == verifier.safe_actions(
        scene, cfg
    )


def _leave_plan_min_gap(v: float, a: float, exit_: float, gap: float, vf: float, cfg: Config) -> float:
    """Exact smallest gap under the fallback's leave plan (+j_emg whole steps until the zone is
    cleared, then -j_emg), from the proved terms (dense scan, golden-section refinement)."""
    t_clear = float(M.leave_time(v, a, exit_, cfg.j_emg, cfg.a_max, cfg.v_max))
    n = math.ceil(t_clear / cfg.dt)
    segs = verifier._maneuver(v, a, ((cfg.j_emg, n * cfg.dt), (-cfg.j_emg, INF)), cfg, 0.0, 0.0)
    best = INF
    for seg in segs:
        if seg.t1 == INF or seg.t1 <= seg.t0:
            continue

        def g(t, seg=seg):
            return float(
                M.front_position(gap, vf, cfg.front_b_max, t)
                - (seg.s0 + M.ev("phase_s", seg.v0, seg.a0, seg.j, t - seg.t0))
            )

        ts = [seg.t0 + (seg.t1 - seg.t0) * i / 300 for i in range(301)]
        vals = [g(t) for t in ts]
        i = min(range(301), key=lambda k: vals[k])
        lo, hi = ts[max(i - 1, 0)], ts[min(i + 1, 300)]
        for _ in range(50):
            m1, m2 = lo + (hi - lo) * 0.382, lo + (hi - lo) * 0.618
            lo, hi = (lo, m2) if g(m1) < g(m2) else (m1, hi)
        best = min(best, vals[i], g(lo))
    return best


@pytest.mark.parametrize(("v", "a", "vf"), [(9.59, -2.26, 8.07), (6.0, 0.0, 3.0), (10.0, 1.0, 9.0)])
@pytest.mark.parametrize("t_clear", [None, 0.32, 0.61])
@pytest.mark.parametrize("side", [1, -1])
def test_fallback_front_boundary(v, a, vf, t_clear, side):
    """step.fallback_rule with a front vehicle: inside a zone a vehicle reaches before the ego
    can clear it (no PSA jerk), the fallback commits to +j_emg iff the exact smallest gap under
    the leave plan (+j_emg for ceil(T_clear / dt) whole steps, then -j_emg) is positive; zones
    cleared just after a step boundary pin the number of steps."""
    cfg = Config(front_b_max=1.0)
    exit_ = 1.73 if t_clear is None else run(v, a, cfg.j_emg, t_clear, cfg)[0]
    lane = Lane("L", 10.0, INF, (Track(exit_ + 0.3, 8.0, 0.0, 0.0),))
    probe = _leave_plan_min_gap(v, a, exit_, 0.0, vf, cfg)  # linear in the gap
    gap = -probe + side * 1e-3
    scene = Scene(Ego(v, a), (Zone(-1.0, exit_, "L"),), (lane,), FrontVehicle(gap, vf, 0.0, 0.0))
    ea = verifier.emergency_action(scene, cfg)
    assert not ea.verified
    assert ea.jerk == (cfg.j_emg if side > 0 else -cfg.j_emg)


@pytest.mark.parametrize(
    ("enter", "track_d", "want_leave"),
    [
        (-1.0, 2.0, True),  # inside the zone, the vehicle not yet in it: commit to leaving
        (-1.0, -0.5, False),  # a vehicle in the zone: brake
        (0.3, 2.0, True),  # the stop cannot end short of the zone (v = 8): leave
    ],
)
def test_fallback_zone_conditions(enter, track_d, want_leave):
    cfg = Config()
    lane = Lane("L", 10.0, INF, (Track(track_d, 8.0, 0.0, 0.0),))
    scene = Scene(Ego(8.0, 0.0), (Zone(enter, enter + 3.0, "L"),), (lane,))
    if track_d > 0 and enter > 0:  # standing 0.5 m before the zone: the stop still ends short
        standing = Scene(Ego(0.0, 0.0), (Zone(0.4, 3.4, "L"),), (lane,))
        ea0 = verifier.emergency_action(standing, cfg)
        assert not ea0.verified and ea0.jerk == -cfg.j_emg
    ea = verifier.emergency_action(scene, cfg)
    assert not ea.verified
    assert (ea.jerk == cfg.j_emg) == want_leave and abs(ea.jerk) == cfg.j_emg
    assert ("leav" in ea.reason) == want_leave


def test_leave_lists_every_zone_when_explaining():
    """Two zones, both too close in time: explain lists both headways and both witnesses; the
    fast path stops at the first."""
    cfg = Config()
    lanes = (Lane("A", 10.0, 5.0, ()), Lane("B", 10.0, 8.0, ()))
    scene = Scene(Ego(6.0, 0.0), (Zone(0.01, 8.0, "A"), Zone(12.0, 20.0, "B")), lanes)
    verdict = verifier.explain_state(scene, cfg)
    assert not verdict.safe and not verdict.leave.feasible
    assert [z for z, _ in verdict.leave.headways] == [0, 1]
    assert [w.zone for w in verdict.leave.witnesses] == [0, 1]
    assert verdict.leave.zone_margin == min(h for _, h in verdict.leave.headways)
    assert not verifier.is_safe_state(scene, cfg)


@pytest.mark.parametrize(("v", "vf"), [(12.0, 4.0), (9.0, 6.0), (13.0, 1.0)])
@pytest.mark.parametrize("offset", [3e-3, -3e-3])
def test_front_gentle_braker_boundary(v, vf, offset):
    """front.interpolation with the bound tight: a front vehicle braking gently (b = 0.5 <
    |a_min| / 9) makes g'' = |a_min| - b close to the M = -a_min of the lemma, so a smaller
    interpolation error (M w^2/9 instead of /8) would call such gaps safe."""
    cfg = Config(front_b_max=0.5)
    probe = _exact_min_gap(v, 0.0, 0.0, vf, cfg)
    gap = cfg.sg_d - probe + offset
    scene = Scene(Ego(v, 0.0), (), (), FrontVehicle(gap, vf, 0.0, 0.0))
    assert verifier.is_safe_state(scene, cfg) == (offset > 0)
    assert psa(scene, -cfg.j_emg, cfg) == (offset > 0)


def test_stop_first_when_both_hold_and_leave_is_still_explained():
    """DESIGN.md: the maneuver that held is "stop" first when both hold; the explanation still
    reports the leave."""
    cfg = Config()
    scene = Scene(Ego(5.0, 0.0), (Zone(30.0, 36.0, "L"),), (Lane("L", 10.0, 500.0, ()),))
    for verdict in (verifier.explain_state(scene, cfg), verifier.check(scene, -cfg.j_emg, cfg)):
        assert verdict.safe and verdict.maneuver == "stop"
        assert verdict.stop.feasible and verdict.leave.feasible
        assert [z for z, _ in verdict.leave.headways] == [0] and verdict.leave.zone_margin > cfg.sg_t
        assert verdict.front_gap is None and verdict.stop_margin == verdict.stop.zone_margin


def test_inside_zone_witness_and_no_zone_margin():
    cfg = Config()
    inside = Scene(Ego(5.0, 0.0), (Zone(-1.0, 4.0, "L"),), (_blocked_lane(),))
    verdict = verifier.explain_state(inside, cfg)
    (w,) = [w for w in verdict.stop.witnesses if w.cause == "inside_zone"]
    assert (w.maneuver, w.zone, w.lane, w.value, w.required, w.time) == ("stop", 0, "L", -INF, cfg.sg_d, 0.0)
    assert not verdict.stop.feasible and verdict.stop.zone_margin == -INF
    free = verifier.explain_state(Scene(Ego(5.0, 0.0)), cfg)
    assert free.safe and free.stop.zone_margin == INF and free.leave.zone_margin == INF


def test_zone_left_during_the_step_does_not_hide_the_next_one():
    """The ego leaves zone A during the step (its vehicle far away); zone B lies too close
    ahead to stop before and is blocked: the step must not be PSA (and the stop check must look
    past A)."""
    cfg = Config()
    v = 8.0
    zones = (Zone(-3.0, 0.5 * v * cfg.dt, "A"), Zone(v * cfg.dt + 2.0, v * cfg.dt + 6.0, "B"))
    lanes = (Lane("A", 10.0, 500.0, ()), _blocked_lane("B"))
    scene = Scene(Ego(v, 0.0), zones, lanes)
    assert not psa(scene, 0.0, cfg) and not verifier.check(scene, 0.0, cfg).safe
    verdict = verifier.check(scene, 0.0, cfg)
    assert not verdict.step_witnesses and not verdict.stop.feasible
    assert any(w.zone == 1 for w in verdict.stop.witnesses)


@pytest.mark.parametrize(
    ("v", "vf", "b", "eps"),
    [
        (11.30497980945282, 3.7863043336501603, 0.05, 3e-3),
        (12.802689180835282, 5.037174229573634, 0.1, 3e-3),
        (13.208034002519163, 3.0623752918661626, 0.6, 1e-3),
    ],
)
def test_front_interpolation_bound_is_not_weakened(v, vf, b, eps):
    """Scenes where the branch and bound decides an interval by the lemma's bound right next to
    the true minimum: with M (b - a)^2/9 instead of /8 these minima (eps below sg_d) pass as safe
    (found by mutation testing)."""
    cfg = Config(front_b_max=b)
    probe = _exact_min_gap(v, 0.0, 0.0, vf, cfg)
    for side in (1, -1):
        scene = Scene(Ego(v, 0.0), (), (), FrontVehicle(cfg.sg_d - probe + side * eps, vf, 0.0, 0.0))
        assert verifier.is_safe_state(scene, cfg) == (side > 0)


def test_zone_arrival_looks_past_skipped_and_left_tracks():
    """A track that cannot beat the current best (skipped) or that has surely left must not
    stop the scan: the decisive track comes after them."""
    cfg = Config()
    near = Track(10.0, 5.0, 0.0, 0.0)
    for first in (Track(90.0, 5.0, 0.0, 0.0), Track(-20.0, 5.0, 0.0, 0.0, 4.5)):
        lane = Lane("L", 12.0, 80.0, (first, near))
        scene = Scene(Ego(5.0, 0.0), (Zone(10.0, 20.0, "L", 6.0),), (lane,))
        got, who = verifier.zone_arrival(scene, 0, cfg)
        assert who == "track 1"
        assert mpmath.mpf(got) <= M.earliest_arrival(10.0, 5.0, 12.0, cfg.other_a_max)
        assert got >= float(M.earliest_arrival(10.0, 5.0, 12.0, cfg.other_a_max)) * (1 - 1e-12)


@pytest.mark.parametrize("cfg", CONFIGS, ids=range(len(CONFIGS)))
@pytest.mark.parametrize(("v", "a"), [(8.0, 0.0), (13.0, 1.0), (3.0, -1.0)])
@pytest.mark.parametrize("side", [1, -1])
def test_leave_boundary_in_the_pinned_phase(cfg, v, a, side):
    """A zone far ahead is cleared while the leave cruises pinned at v_max: the clearing time
    is the exact one there too."""
    a = max(min(a, cfg.a_max), cfg.a_min)
    v = min(v, cfg.v_max)
    exit_ = 150.0
    t_clear = float(M.leave_time(v, a, exit_, cfg.j_emg, cfg.a_max, cfg.v_max))
    vl = 10.0
    vis = (t_clear + cfg.sg_t + side * 1e-5) * vl
    scene = Scene(Ego(v, a), (Zone(0.01, exit_, "L"),), (Lane("L", vl, vis, ()),))
    verdict = verifier.explain_state(scene, cfg)
    ((_, headway),) = verdict.leave.headways
    assert headway == pytest.approx(cfg.sg_t + side * 1e-5, abs=1e-8)
    assert verifier.is_safe_state(scene, cfg) == (side > 0)
