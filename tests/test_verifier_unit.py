"""Verifier unit tests (DESIGN.md "Maneuvers, PSS, PSA"): the traps as concrete regression
scenes, the emergency action against a brute-force grid, the fallback rules, and the
explanations (witnesses, margins, times) against the independent oracles.

The naive checkers that the traps defeat are written here, on the independent oracle
(``oracles.mp_run``), not on shield's code.
"""

from __future__ import annotations

import math
import random

import mpmath
import oracles as O  # noqa: E402
import pytest
from hypothesis import HealthCheck, assume, example, given, settings
from hypothesis import strategies as st
from psa_oracle import oracle_arrival, oracle_min_gap, oracle_psa, predicted_scene

import shield  # noqa: E402
from shield import Config, Ego, FrontVehicle, Lane, Scene, Track, Zone, verifier  # noqa: E402
from shield.kinematics import ghost_arrival, perception_box, stopping_distance  # noqa: E402
from shield.verifier import _maneuver, _time_to_reach, zone_arrival  # noqa: E402

CFG = Config()
LIM = O.Limits.of(CFG)
J = CFG.j_emg
INF = math.inf

# (The front-tolerance disagreement between check() and safe_actions() these tests found is
# fixed: check() takes its verdict from the same fast search.)


def _grid(j_emg: float) -> list[float]:
    """Brute force: every multiple of 0.01 in [-j_emg, j_emg], plus +-j_emg themselves."""
    n = int(math.floor(round(j_emg * 100, 6)))
    out = {k / 100 for k in range(-n, n + 1)} | {-j_emg, j_emg}
    return sorted(x for x in out if abs(x) <= j_emg)


def trap1_scene():
    """The ego stands (v = 0) inside a zone, a ghost arrives, a car stands ahead.

    Leaving with +j_emg clears the zone at t_c = 0.45 s, 3 ms of headway to spare. Braking
    at t_c would stop the ego 0.51 m short of the car ahead; braking only at the end of the
    step that contains t_c (0.6 s, all the shield can command) stops it 0.10 m short."""
    t_c = 0.45
    leave = O.mp_run(0.0, 0.0, [(J, INF)], LIM)
    with mpmath.workdps(50):
        X = float(leave.piece_at(mpmath.mpf(t_c)).at(mpmath.mpf(t_c))[0])
    s_naive = float(O.mp_run(0.0, 0.0, [(J, t_c), (-J, INF)], LIM).s)
    gap = s_naive + CFG.sg_d + 0.01
    vis = 10.0 * (t_c + CFG.sg_t + 0.003)  # ghost at lane v_max 10
    scene = Scene(
        Ego(0.0, 0.0), (Zone(-1.0, X, "A"),), (Lane("A", 10.0, vis, ()),), FrontVehicle(gap, 0.0, 0.0, 0.0)
    )
    return scene, X, gap, vis


def naive_pss(ego: Ego, exit_: float, t_arr: float, gap: float) -> bool:
    """A checker that brakes at the very instant the last zone is cleared (the trap).
    The ego is inside the zone (no stop); the car ahead stands at ``gap``."""
    tr = O.mp_run(ego.v, ego.a, [(J, INF)], LIM)
    t_c = float(tr.time_to_reach(exit_))
    if not t_arr - t_c > CFG.sg_t:
        return False
    end = float(O.mp_run(ego.v, ego.a, [(J, t_c), (-J, INF)], LIM).s)
    return gap - end > CFG.sg_d


def test_trap1_leave_must_brake_at_a_step_boundary():
    scene, X, gap, vis = trap1_scene()
    t_arr = vis / 10.0
    # the naive checker accepts the state, and the +j_emg step (its leave's first step)
    assert naive_pss(scene.ego, X, t_arr, gap)
    e1 = shield.step_ego(scene.ego, J, CFG.dt, CFG)
    s1 = float(O.mp_run(0.0, 0.0, [(J, CFG.dt)], LIM).s)
    assert naive_pss(e1, X - s1, t_arr - CFG.dt, gap - s1)
    # shield does not: its leave brakes at 0.6 s, 0.10 m short of the car
    v = shield.explain_state(scene, CFG)
    assert not v.safe
    assert not v.stop.feasible and v.stop.witnesses[0].cause == "inside_zone"
    assert v.leave.headways and v.leave.headways[0][1] > CFG.sg_t  # the zone itself is fine
    (w,) = [w for w in v.leave.witnesses if w.cause == "front"]
    s_whole = float(O.mp_run(0.0, 0.0, [(J, 0.6), (-J, INF)], LIM).s)
    true_gap = gap - s_whole  # the car ahead stands: the gap is smallest at the end
    assert true_gap - 0.011 <= w.value <= true_gap + 1e-9 and true_gap < CFG.sg_d
    assert not shield.check(scene, J, CFG).safe
    # ... and rightly so: after the naive +j_emg step no constant jerk is safe any more. For
    # every jerk of the grid, step it, then brake: either the zone is cleared too late for
    # the ghost, or the ego ends within sg_d of the car ahead (checked on the oracle).
    safe_next = []
    for j in _grid(J):
        tr = O.mp_run(e1.v, e1.a, [(j, CFG.dt), (-J, INF)], LIM)
        ok_front = (gap - s1) - float(tr.s) > CFG.sg_d
        if not ok_front:
            continue
        t_out = float(tr.time_to_reach(X - s1, tol=1e-14))
        ok_zone = t_out <= CFG.dt and (t_arr - CFG.dt) - t_out > CFG.sg_t
        if ok_zone:
            safe_next.append(j)
    assert safe_next == [], safe_next
    # shield agrees at the next state: no PSA jerk, the fallback brakes or commits
    nxt = Scene(
        e1,
        (Zone(-1.0 - s1, X - s1, "A"),),
        (Lane("A", 10.0, vis - 10.0 * CFG.dt, ()),),
        FrontVehicle(gap - s1, 0.0, 0.0, 0.0),
    )
    assert not shield.emergency_action(nxt, CFG).verified


# ------------------------------------------------------------------------------------------
# Trap 2: a zone the ego leaves during the step while a vehicle arrives in it


def trap2_scene():
    """Ego at 3 m/s with its rear 0.8 m from leaving a zone. +j_emg leaves at 0.2617 s,
    -j_emg at 0.2713 s; the ghost arrives 0.5 s after 0.2665 s."""
    t_plus = float(O.mp_run(3.0, 0.0, [(J, 1.0)], LIM).time_to_reach(0.8))
    t_minus = float(O.mp_run(3.0, 0.0, [(-J, 1.0)], LIM).time_to_reach(0.8))
    t_arr = 0.5 * (t_plus + t_minus) + CFG.sg_t
    scene = Scene(Ego(3.0, 0.0), (Zone(-2.0, 0.8, "A"),), (Lane("A", 10.0, 10.0 * t_arr, ()),))
    return scene, t_plus, t_minus, t_arr


def test_trap2_zone_left_during_the_step():
    scene, t_plus, t_minus, t_arr = trap2_scene()
    assert t_plus < t_minus < CFG.dt
    v = shield.check(scene, -J, CFG)
    assert not v.safe
    (w,) = v.step_witnesses
    assert (w.maneuver, w.cause, w.zone, w.lane, w.vehicle) == ("step", "headway", 0, "A", "ghost")
    assert abs(w.time - t_minus) < 1e-9
    assert abs(w.value - (ghost_arrival(10.0 * t_arr, 10.0) - t_minus)) < 1e-9
    assert w.value < CFG.sg_t and w.required == CFG.sg_t
    assert "step" in w.reason() and "zone 0" in w.reason()
    # PSS of the predicted state alone would accept it: the zone is behind the ego then
    s1, e1 = shield.advance_ego(scene.ego, -J, CFG.dt, CFG)
    assert s1 > 0.8
    assert shield.is_safe_state(Scene(e1), CFG)
    assert v.stop.feasible  # the stop from dt holds: only the step check rejects it
    # the faster exit is fine
    assert shield.check(scene, J, CFG).safe
    assert J in shield.safe_actions(scene, Config(actions=(-J, 0.0, J)))
    assert -J not in shield.safe_actions(scene, Config(actions=(-J, 0.0, J)))


# ------------------------------------------------------------------------------------------
# Front vehicle: the smallest gap comes before standstill


FRONT_CFG = Config(front_b_max=4.0, a_min=-8.0)


def front_scene(gap=2.0):
    """Ego and car ahead at 14 m/s. The ego's stop ramps its braking up over 1.6 s while the
    car ahead brakes at 4 m/s^2 at once: the gap shrinks by 1.71 m until 1.6 s, then grows
    (the ego stops in 22.60 m, the car in 24.50 m): 0.29 m at 1.6 s, 3.90 m at standstill."""
    return Scene(Ego(14.0, 0.0), front=FrontVehicle(gap, 14.0, 0.0, 0.0))


def standstill_gap_checker(scene: Scene, jerk: float, cfg: Config) -> bool:
    """BROKEN: checks the front gap only once both have stopped."""
    f = scene.front
    s1, e1 = shield.advance_ego(scene.ego, jerk, cfg.dt, cfg)
    ego_end = s1 + float(O.mp_stop(e1.v, e1.a, cfg.j_emg, O.Limits.of(cfg))[0])
    front_end = f.gap + f.v * f.v / (2 * cfg.front_b_max)
    return front_end - ego_end > cfg.sg_d


def test_front_gap_smallest_before_standstill_is_caught():
    scene = front_scene()
    lim = O.Limits.of(FRONT_CFG)
    for j in (-J, -1.5):
        assert standstill_gap_checker(scene, j, FRONT_CFG)  # the broken checker accepts
        v = shield.check(scene, j, FRONT_CFG)
        assert not v.safe
        w = next(w for w in v.stop.witnesses if w.cause == "front")
        true_min, t_min, t_stand = oracle_min_gap(
            14.0, 0.0, [(j, FRONT_CFG.dt), (-J, INF)], 2.0, 14.0, 4.0, lim
        )
        assert true_min < FRONT_CFG.sg_d
        assert w.time < t_stand - 0.5, (w.time, t_stand)  # before the ego's standstill
        assert w.value <= true_min + 1e-9  # a sound bound on the smallest gap...
        assert w.value >= true_min - 0.011  # ...and within the shield's 1 cm tolerance
        assert abs(w.time - t_min) < 0.05
    # from now, -j_emg: exactly 2 - 1.7067 = 0.2933 m at 1.6 s
    w = next(w for w in shield.check(scene, -J, FRONT_CFG).stop.witnesses if w.cause == "front")
    assert (
        abs(w.value - (2.0 - (0.5 * 4 * 1.6**2 - 5 * 1.6**3 / 6 + 4 * 1.6**2 / 2 - 4 * 1.6**2 / 2)) + 0)
        < 0.02
    )
    assert abs(w.time - 1.6) < 0.02
    # with room enough the same maneuver is accepted, and the reported gap is tight
    ok = front_scene(gap=2.5)
    v = shield.check(ok, -J, FRONT_CFG)
    assert v.safe and v.maneuver == "stop"
    true_min, _, _ = oracle_min_gap(14.0, 0.0, [(-J, INF)], 2.5, 14.0, 4.0, lim)
    assert true_min - 0.011 <= v.stop.front_gap <= true_min + 1e-9


@pytest.mark.parametrize(
    "b,gap,v_front,ego",
    [
        (5.0, 3.6, 14.0, (14.0, 0.0)),
        (5.0, 3.0, 14.0, (14.0, 0.0)),
        (6.0, 1.0, 12.0, (12.0, 1.0)),
        (3.0, 4.0, 8.0, (10.0, -2.0)),
    ],
)
def test_front_witness_value_and_time_match_the_oracle(b, gap, v_front, ego):
    """Interior minima (not at a segment boundary) must be reported as such: the witness gap
    is a certified lower bound within 1 cm of the true minimum, at the right time."""
    cfg = Config(front_b_max=b)
    sc = Scene(Ego(*ego), front=FrontVehicle(gap, v_front, 0.0, 0.0))
    v = shield.explain_state(sc, cfg)
    true_min, t_min, _ = oracle_min_gap(ego[0], ego[1], [(-J, INF)], gap, v_front, b, O.Limits.of(cfg))
    fg = v.stop.front_gap
    assert fg <= true_min + 1e-9, (fg, true_min)
    assert fg >= true_min - 0.011, (fg, true_min)
    if not v.stop.feasible:
        w = next(w for w in v.stop.witnesses if w.cause == "front")
        assert w.value == fg
        assert abs(w.time - t_min) < 0.05, (w.time, t_min)


# ------------------------------------------------------------------------------------------
# Trap 3: the speed-bound traps, as verifier scenes


def test_trap3_stopped_hard_leaves_at_once():
    """A car that stopped at -8 m/s^2 inside a zone leaves at once under +j_emg: the headway
    is the reset-at-standstill one (a world that kept a = -8 would need 1.6 s more)."""
    E = 2.0
    t_clear = float(O.mp_run(0.0, 0.0, [(J, INF)], LIM).time_to_reach(E))
    t_arr = t_clear + CFG.sg_t + 0.2
    sc = Scene(Ego(0.0, -8.0), (Zone(-1.0, E, "A"),), (Lane("A", 10.0, 10.0 * t_arr, ()),))
    v = shield.explain_state(sc, CFG)
    assert v.safe and v.maneuver == "leave"
    ((z, h),) = v.leave.headways
    assert abs(h - 0.7) < 1e-6, h
    broken_clear = t_clear + 8.0 / J  # a climbs from -8 to 0 first
    assert t_arr - broken_clear < 0  # the broken world would be hit
    assert shield.check(sc, J, CFG).safe


def test_trap3_pinned_at_vmax_stops_long():
    """Pinned at v_max with a = 2 the stop needs 28.20 m (0.4 s at 14 m/s before braking
    starts); a world that reset a at v_max would need 22.60 m and accept a zone at 26 m."""
    sc = Scene(Ego(14.0, 2.0), (Zone(26.0, 30.0, "A"),), (Lane("A", 10.0, 0.0, ()),))
    v = shield.explain_state(sc, CFG)
    assert not v.stop.feasible
    (w,) = v.stop.witnesses
    exact, _ = O.mp_stop(14.0, 2.0, J, LIM)
    assert w.cause == "zone_ahead" and w.zone == 0 and w.lane == "A"
    assert abs(w.value - (26.0 - float(exact))) < 1e-9 and w.value < -2.19
    assert 26.0 - float(O.mp_stop(14.0, 0.0, J, LIM)[0]) > CFG.sg_d  # what the broken world says
    assert not v.safe  # the ghost sits in the zone: no leave either


# ------------------------------------------------------------------------------------------
# Emergency action against a brute-force grid


def _psa_set(scene: Scene, cfg: Config) -> list[float]:
    grid = _grid(cfg.j_emg)
    cfg_grid = Config(**{**cfg.to_dict(), "actions": tuple(grid)})
    return list(shield.safe_actions(scene, cfg_grid))


def _expected_emergency(psa: list[float]):
    return min(psa, key=lambda j: (abs(j), j)) if psa else None  # ties: the negative


def _pieces(psa: list[float], grid: list[float]) -> int:
    idx = sorted(grid.index(j) for j in psa)
    return 1 + sum(1 for a, b in zip(idx, idx[1:], strict=False) if b != a + 1) if idx else 0


NON_INTERVAL = dict(
    v=9.534495845106353,
    a=1.4643230494930215,
    enter=19.921954695372747,
    exit=26.603619264626296,
    vm=7.366862861691138,
)


def _non_interval_scene(vis: float) -> Scene:
    p = NON_INTERVAL
    return Scene(Ego(p["v"], p["a"]), (Zone(p["enter"], p["exit"], 0),), (Lane(0, p["vm"], vis, ()),))


@pytest.mark.parametrize(
    "vis,expected,pieces",
    [(20.478515989373683, -0.28, 2), (20.5, 0.18, 2), (20.49213425699162, -0.28, 2), (20.3, -0.28, 1)],
    ids=["negative_nearer", "positive_nearer", "tie_goes_negative", "interval"],
)
def test_emergency_action_on_non_interval_psa_sets(vis, expected, pieces):
    """Stop-feasible jerks and leave-feasible jerks are two pieces: [-5, -0.28] and [x, 5]."""
    sc = _non_interval_scene(vis)
    psa = _psa_set(sc, CFG)
    assert _pieces(psa, _grid(J)) == pieces
    ea = shield.emergency_action(sc, CFG)
    assert ea.verified and ea.jerk == _expected_emergency(psa) == expected
    if vis == 20.49213425699162:
        assert 0.28 in psa and -0.28 in psa and not any(abs(j) < 0.28 for j in psa)


@st.composite
def emergency_scenes(draw):
    cfg = draw(st.sampled_from([CFG, Config(j_emg=2.345), Config(j_emg=0.755), Config(j_emg=1.0, dt=0.2)]))
    ego = Ego(draw(st.floats(0.0, 14.0)), draw(st.floats(-8.0, 2.0)))
    zones, lanes = [], []
    pos = draw(st.floats(-3.0, 25.0))
    for i in range(draw(st.integers(1, 2))):
        length = draw(st.floats(1.0, 8.0))
        zones.append(Zone(pos, pos + length, i))
        tr = ()
        if draw(st.booleans()):
            tr = (Track(draw(st.floats(-2.0, 60.0)), draw(st.floats(0.0, 14.0)), 0.3, 0.3),)
        lanes.append(Lane(i, draw(st.floats(5.0, 15.0)), draw(st.floats(5.0, 80.0)), tr))
        pos += length + draw(st.floats(0.0, 10.0))
    front = draw(
        st.none()
        | st.builds(FrontVehicle, st.floats(5.0, 60.0), st.floats(0.0, 14.0), st.just(0.0), st.just(0.0))
    )
    return Scene(ego, tuple(zones), tuple(lanes), front), cfg


@settings(max_examples=O.n_examples(40), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(emergency_scenes())
def test_emergency_action_equals_the_brute_force_grid(sc_cfg):
    scene, cfg = sc_cfg
    psa = _psa_set(scene, cfg)
    ea = shield.emergency_action(scene, cfg)
    exp = _expected_emergency(psa)
    if exp is None:
        assert not ea.verified and ea.jerk in (-cfg.j_emg, cfg.j_emg)
    else:
        assert ea.verified and ea.jerk == exp, (ea, exp)
        # that check() explains this jerk as safe too: test_check_explains_the_emergency_jerk_*


def test_check_explains_the_emergency_jerk_as_safe():
    """Regression, found by test_emergency_action_equals_the_brute_force_grid (slow profile)
    at a63df9f, fixed in 8461148. The emergency jerk sits on the edge of the PSA set, so its
    front margin is tiny: emergency_action gave -2.81 verified while check(scene, -2.81) said
    unsafe (its front verdict came from a bound refined only to 1 cm: 0.4986 < 0.5)."""
    scene = Scene(
        Ego(10.0, -2.0),
        (Zone(0.0, 1.0, 0), Zone(1.0, 3.0, 1)),
        (Lane(0, 5.0, 5.0, ()), Lane(1, 5.0, 5.0, ())),
        FrontVehicle(5.0, 14.0, 0.0, 0.0),
    )
    ea = shield.emergency_action(scene, CFG)
    assert ea.verified and ea.jerk == _expected_emergency(_psa_set(scene, CFG)) == -2.81
    assert shield.check(scene, ea.jerk, CFG).safe


def test_emergency_grid_includes_pm_j_emg_when_not_a_multiple():
    """With j_emg = 2.345 only +-2.345 themselves may be PSA: the search must try them."""
    cfg = Config(j_emg=2.345)
    cands = set(shield.emergency_candidates(cfg))
    assert {-2.345, 2.345, -2.34, 2.34, 0.0} <= cands and 2.35 not in cands
    assert cands == set(_grid(2.345))
    tiny = Config(j_emg=0.005)
    assert set(shield.emergency_candidates(tiny)) == {0.0, -0.005, 0.005}
    order = list(shield.emergency_candidates(cfg))
    assert order[:5] == [0.0, -0.01, 0.01, -0.02, 0.02]
    assert sorted(order, key=lambda j: (abs(j), j)) == order


def test_emergency_action_picks_pm_j_emg_off_grid():
    """A scene where only the strongest braking works: with j_emg = 2.345 that is -2.345,
    which is not a multiple of 0.01 (the zone entry is placed between the stopping points of
    -2.345 and -2.34 by bisection; the ghost sits in the zone, so only the stop can hold)."""
    cfg = Config(j_emg=2.345)

    def scene(enter):
        return Scene(Ego(12.0, 0.0), (Zone(enter, enter + 5.0, "A"),), (Lane("A", 10.0, 0.0, ()),))

    def boundary(j):
        lo, hi = 10.0, 60.0  # infeasible at lo, feasible at hi
        for _ in range(80):
            mid = 0.5 * (lo + hi)
            lo, hi = (lo, mid) if shield.check(scene(mid), j, cfg).safe else (mid, hi)
        return hi

    b_max, b_grid = boundary(-2.345), boundary(-2.34)
    assert b_max < b_grid
    sc = scene(0.5 * (b_max + b_grid))
    assert _psa_set(sc, cfg) == [-2.345]
    ea = shield.emergency_action(sc, cfg)
    assert ea.verified and ea.jerk == -2.345


# ------------------------------------------------------------------------------------------
# Fallback rules (no jerk is PSA)


def _no_psa(sc: Scene, cfg: Config = CFG) -> bool:
    return _psa_set(sc, cfg) == []


@pytest.mark.parametrize(
    "name,scene,jerk",
    [
        # cannot stop before the zone (22.6 m > 5 m), the ghost is not in it yet: commit to leave
        ("commit_leave", Scene(Ego(14.0, 0.0), (Zone(5.0, 15.0, "A"),), (Lane("A", 10.0, 12.0, ()),)), J),
        # ... unless a worst-case vehicle is in the zone now: brake
        (
            "zone_occupied",
            Scene(
                Ego(14.0, 0.0),
                (Zone(5.0, 15.0, "A"),),
                (Lane("A", 10.0, 12.0, (Track(-1.0, 0.0, 0.0, 0.0),)),),
            ),
            -J,
        ),
        # ... or the leave would run into the car ahead
        (
            "front_blocks",
            Scene(
                Ego(14.0, 0.0),
                (Zone(5.0, 15.0, "A"),),
                (Lane("A", 10.0, 12.0, ()),),
                FrontVehicle(10.0, 0.0, 0.0, 0.0),
            ),
            -J,
        ),
        (
            "front_far",
            Scene(
                Ego(14.0, 0.0),
                (Zone(5.0, 15.0, "A"),),
                (Lane("A", 10.0, 12.0, ()),),
                FrontVehicle(60.0, 0.0, 0.0, 0.0),
            ),
            J,
        ),
        # inside the zone, the ghost not yet in it
        ("inside_zone", Scene(Ego(5.0, 0.0), (Zone(-1.0, 4.0, "A"),), (Lane("A", 10.0, 5.0, ()),)), J),
        # inside the zone, a ghost at the zone (visible_until <= 0)
        (
            "inside_zone_ghost_there",
            Scene(Ego(5.0, 0.0), (Zone(-1.0, 4.0, "A"),), (Lane("A", 10.0, -1.0, ()),)),
            -J,
        ),
        # the stop still ends 0.3 m short of the zone (< sg_d but > 0): brake
        (
            "can_still_stop",
            Scene(
                Ego(10.0, 0.0),
                (Zone(stopping_distance(10.0, 0.0, CFG) + 0.3, 30.0, "A"),),
                (Lane("A", 10.0, 12.0, ()),),
            ),
            -J,
        ),
        # a car stopped right ahead, no zone: brake
        ("front_only", Scene(Ego(10.0, 0.0), front=FrontVehicle(3.0, 0.0, 0.0, 0.0)), -J),
    ],
)
def test_fallback_rules(name, scene, jerk):
    assert _no_psa(scene), f"{name}: the scene must have no PSA jerk"
    ea = shield.emergency_action(scene, CFG)
    assert not ea.verified
    assert ea.jerk == jerk, (name, ea)
    assert ("leav" in ea.reason) == (jerk > 0) and "no PSA" in ea.reason


def test_fallback_does_not_commit_into_an_occupied_zone_further_on():
    """Regression (found at 0263da9's parent, fixed in ddbee35): the fallback checked only the
    zone it could not stop short of for occupancy and committed to +j_emg into a further
    zone with a stopped car in it. Inside zone A (its ghost 0.5 s away), zone B 2 m beyond
    A's exit is occupied; braking stops the ego in 4.71 m, before B (enter 6)."""
    sc = Scene(
        Ego(5.0, 0.0),
        (Zone(-1.0, 4.0, "A"), Zone(6.0, 10.0, "B")),
        (Lane("A", 10.0, 5.0, ()), Lane("B", 10.0, 500.0, (Track(-1.0, 0.0, 0.0, 0.0),))),
    )
    assert _no_psa(sc)
    assert stopping_distance(5.0, 0.0, CFG) < 6.0
    assert zone_arrival(sc, 1, CFG)[0] == 0.0  # B is occupied now
    ea = shield.emergency_action(sc, CFG)
    assert not ea.verified
    assert ea.jerk == -J, ea  # was +5.0: "committed to leaving the zone"


# ------------------------------------------------------------------------------------------
# Explanations


def _explained_scene():
    """Three zones: 0 already behind the ego, 1 on lane "A" (ghost at 60 m, track 0 far,
    track 1 near), 2 on lane 7 (only a ghost)."""
    lane_a = Lane("A", 12.0, 60.0, (Track(80.0, 5.0, 0.5, 0.2), Track(25.0, 8.0, 0.5, 0.3)))
    lane_7 = Lane(7, 10.0, 55.0, ())
    lane_b = Lane("B", 10.0, 0.0, ())  # feeds the zone behind: ignored
    zones = (Zone(-12.0, -0.5, "B"), Zone(8.0, 14.0, "A"), Zone(20.0, 26.0, 7))
    return Scene(Ego(9.0, 0.5), zones, (lane_a, lane_7, lane_b))


def test_explanations_name_zone_lane_vehicle_with_correct_times_and_margins():
    sc = _explained_scene()
    jerk = 1.5
    v = shield.check(sc, jerk, CFG)
    s1, e1 = shield.advance_ego(sc.ego, jerk, CFG.dt, CFG)
    # oracle: arrivals (independent bisection) and clearing times (50-digit trajectory)
    with mpmath.workdps(50):
        a_track1 = O.mp_arrival(25.0 - 1.5, 8.0 + 0.9, 12.0, 1.0)
        a_ghost7 = mpmath.mpf(55.0) / 10
    assert zone_arrival(sc, 1, CFG)[1] == "track 1"
    traj = O.mp_run(sc.ego.v, sc.ego.a, [(jerk, CFG.dt), (J, INF)], LIM)
    t1 = traj.time_to_reach(14.0)
    t2 = traj.time_to_reach(26.0)
    hw = {z: h for z, h in v.leave.headways}
    assert set(hw) == {1, 2}  # zone 0 is behind the ego
    assert abs(hw[1] - float(a_track1 - t1)) < 1e-8 and hw[1] <= float(a_track1 - t1)
    assert abs(hw[2] - float(a_ghost7 - t2)) < 1e-8 and hw[2] <= float(a_ghost7 - t2)
    # stop: from the state after the step, the nearest zone not yet cleared is zone 1
    d_stop, _ = O.mp_stop(e1.v, e1.a, J, LIM)
    exp_margin = 8.0 - s1 - float(d_stop)
    assert abs(v.stop_margin - exp_margin) < 1e-9 and v.stop_margin <= exp_margin
    if not v.stop.feasible:
        (w,) = v.stop.witnesses
        assert (w.cause, w.zone, w.lane, w.time) == ("zone_ahead", 1, "A", CFG.dt)
        assert w.margin == w.value - CFG.sg_d
    for w in v.leave.witnesses:
        assert w.cause == "headway" and w.zone in (1, 2)
        assert w.lane == ("A" if w.zone == 1 else 7)
        assert w.vehicle == ("track 1" if w.zone == 1 else "ghost")
        assert abs(w.time - float(t1 if w.zone == 1 else t2)) < 1e-8
        assert w.value == hw[w.zone] and w.required == CFG.sg_t
        assert f"zone {w.zone}" in w.reason() and w.vehicle in w.reason()
    assert v.safe == (v.stop.feasible or v.leave.feasible)


def test_headway_witness_for_a_track_inside_the_zone():
    sc = Scene(
        Ego(6.0, 0.0),
        (Zone(3.0, 9.0, "X", 6.0),),
        (Lane("X", 10.0, INF, (Track(-2.0, 1.0, 0.1, 0.1, 4.0),)),),
    )
    v = shield.explain_state(sc, CFG)
    assert not v.safe
    (w,) = v.leave.witnesses
    t_clear = float(O.mp_run(6.0, 0.0, [(J, INF)], LIM).time_to_reach(9.0))
    assert (w.zone, w.lane, w.vehicle) == (0, "X", "track 0")
    assert abs(w.value - (0.0 - t_clear)) < 1e-8  # arrives at 0: it is in the zone
    assert "before" in w.reason()


def test_inside_zone_witness():
    sc = Scene(Ego(6.0, 0.0), (Zone(-1.0, 9.0, "X"),), (Lane("X", 10.0, 0.0, ()),))
    v = shield.check(sc, 0.0, CFG)
    (w,) = v.stop.witnesses
    assert (w.maneuver, w.cause, w.zone, w.lane, w.time) == ("stop", "inside_zone", 0, "X", CFG.dt)
    assert "inside zone 0" in w.reason()


def test_stop_is_reported_first_when_both_maneuvers_hold():
    sc = Scene(Ego(8.0, 0.0), (Zone(30.0, 36.0, "A"),), (Lane("A", 10.0, 200.0, ()),))
    for j in (-J, 0.0, 1.5):
        v = shield.check(sc, j, CFG)
        assert v.stop.feasible and v.leave.feasible
        assert v.safe and v.maneuver == "stop" and v.reasons == ()
    st_ = shield.explain_state(sc, CFG)
    assert st_.maneuver == "stop" and st_.stop.feasible and st_.leave.feasible
    # only the leave holds once the stop would end inside the zone
    sc2 = Scene(Ego(8.0, 0.0), (Zone(5.0, 11.0, "A"),), (Lane("A", 10.0, 200.0, ()),))
    v2 = shield.check(sc2, 0.0, CFG)
    assert v2.safe and v2.maneuver == "leave" and not v2.stop.feasible


def test_front_witness_of_the_leave_names_the_front_vehicle():
    scene, X, gap, vis = trap1_scene()
    v = shield.check(scene, J, CFG)
    ws = [w for w in v.witnesses if w.cause == "front"]
    assert ws and all(w.vehicle == "front vehicle" and w.lane is None for w in ws)
    assert all("front vehicle" in w.reason() for w in ws)


# ------------------------------------------------------------------------------------------
# Consistency, recursive feasibility and one-step soundness on random scenes


@st.composite
def random_scenes(draw):
    ego = Ego(draw(st.floats(0.0, 14.0)), draw(st.sampled_from([-8.0, 0.0, 2.0]) | st.floats(-8.0, 2.0)))
    zones, lanes = [], []
    pos = draw(st.floats(-8.0, 30.0))
    for i in range(draw(st.integers(0, 3))):
        length = draw(st.floats(1.0, 10.0))
        zones.append(Zone(pos, pos + length, i, draw(st.none() | st.just(5.0))))
        tracks = []
        for _ in range(draw(st.integers(0, 2))):
            tracks.append(
                Track(
                    draw(st.floats(-12.0, 80.0)),
                    draw(st.floats(0.0, 15.0)),
                    draw(st.floats(0.0, 1.0)),
                    draw(st.floats(0.0, 1.0)),
                    draw(st.none() | st.just(4.5)),
                )
            )
        lanes.append(
            Lane(i, draw(st.floats(5.0, 15.0)), draw(st.just(INF) | st.floats(-5.0, 120.0)), tuple(tracks))
        )
        pos += length + draw(st.floats(0.0, 15.0))
    front = draw(
        st.none()
        | st.builds(
            FrontVehicle, st.floats(0.0, 60.0), st.floats(0.0, 15.0), st.floats(0.0, 0.5), st.floats(0.0, 0.5)
        )
    )
    # zones and lanes in any order: nothing may assume they are sorted along the path
    return Scene(ego, tuple(draw(st.permutations(zones))), tuple(draw(st.permutations(lanes))), front)


@settings(max_examples=O.n_examples(150), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(random_scenes())
def test_check_safe_actions_mask_and_state_agree(scene):
    cfg = Config(actions=(-J, -1.5, 0.0, 1.5, J, 7.0))
    acts = shield.safe_actions(scene, cfg)
    mask = shield.safe_action_mask(scene, cfg)
    assert tuple(j for j, m in zip(cfg.actions, mask, strict=True) if m) == acts
    for j in cfg.actions:
        v = shield.check(scene, j, cfg)
        assert v.safe == (j in acts), (j, v)
        assert v.safe == (v.maneuver is not None) and (v.reasons == ()) == v.safe
    st_ = shield.explain_state(scene, cfg)
    assert st_.safe == shield.is_safe_state(scene, cfg)
    assert tuple(j for j in cfg.actions if shield.is_safe_action(scene, j, cfg)) == acts
    # several configs at once: each answer is its own config's (shared worst cases: the
    # first two agree on k and other_a_max; the third does not; the fourth shares the worst
    # cases but not the step (another a_max and dt)
    gentle = Config(actions=cfg.actions[:4], j_emg=1.5)
    wary = Config(actions=cfg.actions, k=4.0, other_a_max=3.0)
    brisk = Config(actions=cfg.actions, a_max=4.0, dt=0.2)
    assert shield.safe_actions_under(scene, (cfg, gentle, wary, brisk)) == tuple(
        shield.safe_actions(scene, c) for c in (cfg, gentle, wary, brisk)
    )


def test_safe_actions_under_shares_worst_cases_only_where_the_configs_agree():
    """A track 30 m out at 8 m/s with sigma_d 2 m, the ego at 10 m/s 15 m before the zone: the
    track's worst case arrives sooner under k = 4 than under k = 3 (every jerk PSA under k = 3,
    none under k = 4), so a config that shared k = 3's arrivals would pass jerks k = 4 refuses;
    safe_actions_under gives each config its own answer (and a broken sharing is caught)."""
    scene = Scene(
        Ego(10.0, 0.0),
        (Zone(15.0, 22.0, "A", 3.5),),
        (Lane("A", 12.0, INF, (Track(30.0, 8.0, 2.0, 0.0, 4.5, "c1"),)),),
    )
    loose, wary = Config(k=3.0), Config(k=4.0)
    got = shield.safe_actions_under(scene, (loose, wary))
    assert got == (shield.safe_actions(scene, loose), shield.safe_actions(scene, wary))
    assert got == ((-1.5, 0.0, 1.5), ())  # the scene tells the two apart: the check below can fail
    prep = verifier._prepare(scene, loose)
    shared = verifier._prepare(scene, loose).under(wary)  # what a broken sharing does
    assert tuple(j for j in wary.actions if verifier._evaluate(shared, j, False).safe) != got[1]
    assert prep.zones[0].t_arr > verifier._prepare(scene, wary).zones[0].t_arr


def _validated_under(scene, configs):
    """Which configs ``safe_actions_under`` refuses the scene under (their indices)."""
    refused = []
    for i, c in enumerate(configs):
        try:
            shield.safe_actions_under(scene, (Config(), c))
        except shield.ShieldInputError:
            refused.append(i)
    return refused


def test_safe_actions_under_validates_the_scene_under_each_config():
    """The scene passes under the first config; a second config that differs in one of the
    fields validate_scene reads (v_max, a_min, a_max: the ego's limits; k: the speed boxes)
    must refuse it on its own, while one that differs elsewhere shares the first's result.
    A broken skip (validation skipped whenever a config has been validated) is caught."""
    ego_fast = Scene(Ego(13.0, 0.0), (), ())  # v = 13 under v_max 14 (the default), not under 12
    ego_braking = Scene(Ego(5.0, -4.0), (), ())  # a = -4 above a_min -5, not above -3.5
    ego_pushing = Scene(Ego(5.0, 1.9), (), ())  # a = 1.9 below a_max 2, not below 1.5
    # a measured speed of -3 m/s with sigma_v 1.1: its box v + k sigma_v reaches 0 under k = 3
    # (0.3), not under k = 2 (-0.8)
    box = Track(30.0, -3.0, 0.5, 1.1, 4.5, "c")
    slow_box = Scene(Ego(5.0, 0.0), (Zone(15.0, 22.0, "A", 3.5),), (Lane("A", 12.0, INF, (box,)),))
    cases = [
        (ego_fast, Config(v_max=12.0)),
        (ego_braking, Config(a_min=-3.5)),
        (ego_pushing, Config(a_max=1.5)),
        (slow_box, Config(k=2.0)),
    ]
    for scene, cfg in cases:
        shield.safe_actions(scene, Config())  # the scene passes under the first config
        with pytest.raises(shield.ShieldInputError):
            shield.safe_actions(scene, cfg)
        assert _validated_under(scene, [cfg, Config(j_emg=3.0), Config(sg_d=2.0)]) == [0]
    # the broken skip lets the ego cases through (a config with another k never shares the
    # first's preparation, so _prepare validates it: refused either way)
    orig = verifier._validate

    def skip_when_validated(scene, config, passed=None):
        if passed is None:
            orig(scene, config)

    verifier._validate = skip_when_validated
    try:
        assert [_validated_under(sc, [c]) for sc, c in cases] == [[], [], [], [0]]
    finally:
        verifier._validate = orig


def test_safe_actions_under_reads_a_sequence_of_configs():
    scene = Scene(Ego(0.0, 0.0), (), ())
    assert shield.safe_actions_under(scene, ()) == ()
    for bad, field in ((Config(), "configs"), ([Config(), "x"], "configs[1]"), (None, "configs")):
        with pytest.raises(shield.ShieldInputError) as ei:
            shield.safe_actions_under(scene, bad)  # type: ignore[arg-type]
        assert ei.value.field == field


@settings(max_examples=O.n_examples(150), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(random_scenes())
def test_recursive_feasibility_first_step_of_the_held_maneuver(scene):
    """DESIGN.md soundness 2: if PSS(s), the first step of the maneuver that held is PSA."""
    st_ = shield.explain_state(scene, CFG)
    if not st_.safe:
        return
    jerks = ([-J] if st_.stop.feasible else []) + ([J] if st_.leave.feasible else [])
    assert any(shield.check(scene, j, CFG).safe for j in jerks), (st_, jerks)
    assert shield.emergency_action(scene, CFG).verified


@settings(max_examples=O.n_examples(100), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(random_scenes(), st.sampled_from([-J, -1.5, 0.0, 1.5, J]))
def test_psa_means_a_safe_step_and_a_pss_successor(scene, jerk):
    """DESIGN.md soundness 1: PSA(s, j) implies that the step is safe against every worst
    case and PSS of the state the worst cases reach after dt (ego by step_ego, each box
    advanced to the set it can reach, ghosts at v_max)."""
    if not shield.check(scene, jerk, CFG).safe:
        return
    pred = predicted_scene(scene, jerk, CFG)
    assert shield.is_safe_state(pred, CFG), shield.explain_state(pred, CFG)
    # and the step itself, on the independent oracles: the gap to the worst-case front
    # vehicle stays above sg_d, every zone left during the step is left sg_t before anyone
    # can arrive (exact arrivals by bisection, exact ego positions)
    tr = O.mp_run(scene.ego.v, scene.ego.a, [(jerk, CFG.dt)], LIM)
    if scene.front is not None:
        f = scene.front
        g_lo, _, v_lo, _ = O.mp_box(f.gap, f.v, f.sigma_d, f.sigma_v, CFG.k)
        for i in range(61):
            t = CFG.dt * i / 60
            gap = float(O.mp_front_position(g_lo, v_lo, CFG.front_b_max, t)) - tr.state(t)[0]
            assert gap > CFG.sg_d - 1e-9, (t, gap)
    for zi, z in enumerate(scene.zones):
        if not (0 < z.exit <= float(tr.s)):
            continue
        arrival = oracle_arrival(scene, zi, CFG)
        t_out = tr.time_to_reach(z.exit)
        assert float(arrival - t_out) > CFG.sg_t - 1e-9, (zi, arrival, t_out)


def test_recursive_feasibility_at_tight_leave_margins():
    """Near the headway boundary (margin 1e-12 s .. 1e-9 s), PSS via the leave must still
    make the +j_emg step PSA. Seeded random states; failures printed with the scene."""
    rng = random.Random(3)
    fails = []
    for _ in range(400):
        v, a = rng.uniform(0, 14), rng.uniform(-8, 2)
        exit_ = rng.uniform(0.5, 40)
        tc = _time_to_reach(_maneuver(v, a, ((J, INF),), CFG, 0.0, 0.0), exit_)
        for delta in (1e-9, 1e-10, 1e-11):
            sc = Scene(
                Ego(v, a), (Zone(-1.0, exit_, 0),), (Lane(0, 10.0, (tc + CFG.sg_t + delta) * 10.0, ()),)
            )
            if shield.is_safe_state(sc, CFG) and J not in shield.safe_actions(sc, Config(actions=(J,))):
                fails.append((v, a, exit_, delta))
    assert not fails, fails[:5]


@pytest.mark.parametrize("margin", [0.5005, 0.501, 0.503, 0.505, 0.51, 0.6])
def test_check_and_safe_actions_agree_just_above_the_front_margin(margin):
    """The car ahead stands; the emergency stop ends ``margin`` m behind it (the true
    smallest gap, > sg_d = 0.5). Regression (fixed in 8461148): at 0.501 safe_actions gave
    (-5.0,) and is_safe_state True, but check(.., -5.0).safe was False (front_gap 0.4978 m)."""
    d = float(O.mp_stop(10.0, 0.0, J, LIM)[0])
    sc = Scene(Ego(10.0, 0.0), front=FrontVehicle(d + margin, 0.0, 0.0, 0.0))
    fast = -J in shield.safe_actions(sc, Config(actions=(-J,)))
    assert fast, "the stop ends more than sg_d behind a standing car: PSA"
    assert shield.check(sc, -J, CFG).safe == fast
    assert shield.explain_state(sc, CFG).safe == shield.is_safe_state(sc, CFG)


# ------------------------------------------------------------------------------------------
# An independent PSA: the DESIGN.md definition evaluated on the oracles (50-digit ego
# trajectories, arrivals by bisection, front gaps by dense sampling and refinement)


@settings(max_examples=O.n_examples(60), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    random_scenes(),
    st.sampled_from([-J, -1.5, 0.0, 1.5, J, 2.37]),
    st.sampled_from([CFG, FRONT_CFG, Config(dt=0.2, j_emg=3.0, sg_t=0.8)]),
)
@example(trap1_scene()[0], J, CFG)
@example(trap2_scene()[0], -J, CFG)
@example(trap2_scene()[0], J, CFG)
@example(front_scene(), -J, FRONT_CFG)
@example(front_scene(2.5), -J, FRONT_CFG)
@example(_non_interval_scene(20.478515989373683), -0.28, CFG)
@example(_non_interval_scene(20.478515989373683), 0.0, CFG)
@example(_non_interval_scene(20.478515989373683), J, CFG)
def test_check_agrees_with_an_independent_psa(scene, jerk, cfg):
    """shield.check against the definition evaluated on the oracles. Verdicts within 1e-6
    (m or s) of a threshold are skipped: there the float bounds may legitimately differ."""
    if not (cfg.a_min <= scene.ego.a <= cfg.a_max):
        return
    safe, slacks = oracle_psa(scene, jerk, cfg)
    got = shield.check(scene, jerk, cfg).safe
    if any(abs(x) < 1e-6 for x in slacks):
        return
    assert got == safe, (scene, jerk, got, safe, slacks)


@st.composite
def near_threshold(draw):
    """A scene built so that one decision (stop margin, leave headway, in-step headway or
    front gap) lies 1e-5 .. 1e-2 (m or s) on either side of its threshold."""
    cfg = draw(st.sampled_from([CFG, FRONT_CFG, Config(dt=0.2, j_emg=3.0, sg_t=0.8)]))
    Jm, lim = cfg.j_emg, O.Limits.of(cfg)
    v = draw(st.sampled_from([0.0, cfg.v_max]) | st.floats(0.0, cfg.v_max))
    a = draw(st.sampled_from([cfg.a_min, 0.0, cfg.a_max]) | st.floats(cfg.a_min, cfg.a_max))
    jerk = draw(st.sampled_from([-Jm, -1.5, 0.0, 1.5, Jm]))
    off = draw(st.sampled_from([-1.0, 1.0])) * 10 ** draw(st.floats(-5.0, -2.0))
    kind = draw(st.sampled_from(["stop", "leave", "step", "front"]))
    s1, e1 = shield.advance_ego(Ego(v, a), jerk, cfg.dt, cfg)
    zones, lanes, front = (), (), None
    if kind == "stop":
        enter = s1 + float(O.mp_stop(e1.v, e1.a, Jm, lim)[0]) + cfg.sg_d + off
        zones, lanes = (Zone(enter, enter + 5.0, 0),), (Lane(0, 10.0, 0.0, ()),)
    elif kind == "leave":
        exit_ = draw(st.floats(0.5, 30.0))
        tc = float(O.mp_run(v, a, [(jerk, cfg.dt), (Jm, INF)], lim).time_to_reach(exit_))
        zones, lanes = (
            (Zone(draw(st.floats(-3.0, 0.0)), exit_, 0),),
            (Lane(0, 10.0, (tc + cfg.sg_t + off) * 10, ()),),
        )
    elif kind == "step":
        stp = O.mp_run(v, a, [(jerk, cfg.dt)], lim)
        exit_ = float(stp.s) * draw(st.floats(0.05, 0.95))
        if exit_ <= 1e-3:
            return None
        to = float(stp.time_to_reach(exit_))
        zones, lanes = (Zone(-2.0, exit_, 0),), (Lane(0, 10.0, (to + cfg.sg_t + off) * 10, ()),)
    else:
        vf = draw(st.sampled_from([0.0]) | st.floats(0.0, 14.0))
        m, _, _ = oracle_min_gap(v, a, [(jerk, cfg.dt), (-Jm, INF)], 0.0, vf, cfg.front_b_max, lim, n=400)
        front = FrontVehicle(cfg.sg_d - m + off, vf, 0.0, 0.0)
    return Scene(Ego(v, a), zones, lanes, front), jerk, cfg


@settings(max_examples=O.n_examples(60), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(near_threshold())
def test_check_agrees_with_an_independent_psa_near_thresholds(case):
    """Same comparison on scenes 1e-5 .. 1e-2 from a decision threshold (4982 such cases
    agreed in a 4-minute campaign); check and safe_actions must agree there too."""
    if case is None:
        return
    scene, jerk, cfg = case
    safe, slacks = oracle_psa(scene, jerk, cfg)
    if any(abs(x) < 1e-6 for x in slacks):
        return
    assert shield.check(scene, jerk, cfg).safe == safe, (scene, jerk, cfg, safe, slacks)
    assert (jerk in shield.safe_actions(scene, Config(**{**cfg.to_dict(), "actions": (jerk,)}))) == safe


# ---- the clearing-time root finder: certified and tight ----------------------------------------
@st.composite
def maneuver_and_target(draw):
    """A maneuver of one to three constant-jerk pieces from an admissible state, and a target
    position it reaches while moving (speed >= 0.01 m/s there: the root is well conditioned)."""
    v = draw(st.floats(0.0, CFG.v_max))
    a = draw(st.floats(CFG.a_min, CFG.a_max))
    jerks = draw(st.lists(st.floats(-J, J), min_size=1, max_size=3))
    durations = draw(st.lists(st.floats(0.05, 3.0), min_size=len(jerks) - 1, max_size=len(jerks) - 1))
    plan = tuple(zip(jerks, [*durations, INF], strict=True))
    segs = _maneuver(v, a, plan, CFG, 0.0, 0.0)
    t_probe = draw(st.floats(0.0, 8.0))
    seg = next((sg for sg in segs if sg.t0 <= t_probe <= sg.t1), None)
    assume_ok = seg is not None and seg.speed(t_probe) >= 0.01
    target = seg.position(t_probe) if assume_ok else 0.0
    return segs, target, assume_ok


def _position_at(segs, t):
    seg = next(sg for sg in segs if sg.t0 <= t <= sg.t1)
    return seg.position(t)


@settings(max_examples=O.n_examples(300), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(maneuver_and_target())
def test_time_to_reach_is_certified_and_tight(x):
    """_time_to_reach returns a time at which the (float) position is past the target plus
    POSITION_SLACK, and no later than 1e-9 s (relative) after the first such time: a root
    finder that stops early is caught by the first check, one that settles for a later time
    by the second."""
    segs, target, ok = x
    assume(ok)
    _assert_certified_and_tight(segs, target, _time_to_reach(segs, target))


def _assert_certified_and_tight(segs, target, t):
    goal = target + shield.verifier.POSITION_SLACK
    assert t < INF
    assert _position_at(segs, t) >= goal, "the time is not certified"
    delta = 1e-9 * (1.0 + t)
    if t - delta >= 0.0:
        assert _position_at(segs, t - delta) < goal, "a clearly earlier time already reaches the target"


def test_time_to_reach_check_catches_broken_root_finders():
    """Deliberately broken variants: a root finder 1e-6 s late and one 1e-6 s early fail the
    check above (so it can fail)."""
    segs = _maneuver(8.0, 0.0, ((J, INF),), CFG, 0.0, 0.0)
    target = 10.0
    t = _time_to_reach(segs, target)
    _assert_certified_and_tight(segs, target, t)
    with pytest.raises(AssertionError, match="earlier time"):
        _assert_certified_and_tight(segs, target, t + 1e-6)
    with pytest.raises(AssertionError, match="not certified"):
        _assert_certified_and_tight(segs, target, t - 1e-6)


def test_front_gap_must_exceed_sg_d_strictly(monkeypatch):
    """The contract promises a front gap of *more than* sg_d: a certified bound of exactly
    sg_d fails (the branch and bound is replaced by a stub returning that bound)."""
    segs = _maneuver(5.0, 0.0, ((-J, INF),), CFG, 0.0, 0.0)
    for bound, ok in ((CFG.sg_d, False), (math.nextafter(CFG.sg_d, INF), True)):
        monkeypatch.setattr(verifier, "_front_gap", lambda *a, b=bound, **k: (b, 1.0))
        for explain in (False, True):
            got, gap, _ = verifier._front_verdict(segs, (10.0, 5.0), CFG, explain)
            assert (got, gap) == (ok, bound)


def test_front_gap_fails_closed_on_a_maneuver_that_never_stops():
    """A trajectory still moving at t = inf cannot be checked against a braking front
    vehicle: the bound is -inf (fail closed)."""
    cruise = _maneuver(5.0, 0.0, ((0.0, INF),), CFG, 0.0, 0.0)
    assert cruise[-1].t1 == INF and cruise[-1].v0 > 0.0
    for thorough in (False, True):
        assert verifier._front_gap(cruise, (50.0, 5.0), CFG, CFG.sg_d, thorough) == (-INF, INF)


@pytest.mark.parametrize(
    ("plan", "gap_lo", "v_lo"),
    [
        (((1.5, 0.3), (-J, INF)), 0.3, 5.0),  # standing, too close now: the front drives off
        (((J, 0.9), (-J, INF)), 1.0, 3.0),  # leaving from standstill behind a slow car
        (((J, 2.1), (-J, INF)), 40.0, 12.0),  # far behind a fast car: the quick bound holds
        (((0.0, 0.3), (-J, INF)), 6.0, 0.0),  # standing behind a standing car
    ],
)
def test_front_gap_from_standstill_against_the_dense_oracle(plan, gap_lo, v_lo):
    """Maneuvers that start standing (their first segment has v0 = a0 = 0 but moves): the
    fast bound is sound, the thorough one within FRONT_TOLERANCE of the dense 50-digit
    minimum; the smallest gap can be the one at t = 0."""
    b = CFG.front_b_max
    segs = _maneuver(0.0, 0.0, plan, CFG, 0.0, 0.0)
    true_min, _, _ = oracle_min_gap(0.0, 0.0, plan, gap_lo, v_lo, b)
    fast, _ = verifier._front_gap(segs, (gap_lo, v_lo), CFG, CFG.sg_d, False)
    tight, _ = verifier._front_gap(segs, (gap_lo, v_lo), CFG, CFG.sg_d, True)
    slack = 2 * verifier.POSITION_SLACK + 1e-9
    assert fast <= true_min + slack and tight <= true_min + slack
    assert tight >= true_min - verifier.FRONT_TOLERANCE - slack
    assert (fast > CFG.sg_d) == (true_min > CFG.sg_d)  # far from the threshold: the verdict is exact


def test_front_gap_oracle_catches_a_bound_that_skips_the_standing_start():
    """Deliberately broken variant: the branch and bound run without the maneuver's first
    (standing-start) segment misses the gap of 0.3 m at t = 0 that the oracle sees."""
    plan, gap_lo, v_lo = ((1.5, 0.3), (-J, INF)), 0.3, 5.0
    segs = _maneuver(0.0, 0.0, plan, CFG, 0.0, 0.0)
    true_min, _, _ = oracle_min_gap(0.0, 0.0, plan, gap_lo, v_lo, CFG.front_b_max)
    broken, _ = verifier._front_gap(segs[1:], (gap_lo, v_lo), CFG, CFG.sg_d, True)
    assert broken > true_min + 2 * verifier.POSITION_SLACK + 1e-9  # the soundness check would fail
    assert true_min < CFG.sg_d < broken  # and the verdict with it


# ---------------------------------------------------------------- zone bounds: shortcuts
fin = lambda lo, hi: st.floats(lo, hi, allow_nan=False, allow_infinity=False)  # noqa: E731


@settings(max_examples=O.n_examples(2000), deadline=None)
@given(
    fin(-100.0, 100.0), fin(-5.0, 30.0), fin(0.0, 3.0), fin(0.0, 3.0), fin(0.0, 10.0), fin(1e-3, 30.0),
    st.one_of(fin(0.0, 20.0), st.just(0.0), st.just(1.7976931348623157e308)), fin(-1e-11, 1e-11),
)
def test_surely_later_implies_the_pruning_of_the_box(d, v, sd, sv, k, lane_v_max, best, nudge):
    """_zone_bound skips a track's box when _surely_later says its pruning holds: for every
    measurement it accepts, the box's d_lo > 0 and dn(d_lo / v_cap) >= best (the skip the full
    path would take); the draws sit on the pruning's edge (best = the track's own estimate
    nudged by up to 1e-11 relative)."""
    assume(v + k * sv >= 0.0)
    if best and best < 1e300 and d - k * sd > 0.0:
        best = (d - k * sd) / max(lane_v_max, v + k * sv) * (1.0 + nudge)
    if verifier._surely_later(d, v, sd, sv, k, lane_v_max, best):
        d_lo, _, _, v_hi = shield.kinematics.perception_box(d, v, sd, sv, k)
        v_cap = lane_v_max if lane_v_max > v_hi else v_hi
        assert d_lo > 0.0 and math.nextafter(d_lo / v_cap, -math.inf) >= best


def test_surely_later_refuses_nan_and_accepts_a_clear_case():
    nan = math.nan
    for args in ((nan, 5.0, 0.1, 0.1), (50.0, nan, 0.1, 0.1), (50.0, 5.0, nan, 0.1), (50.0, 5.0, 0.1, nan)):
        assert not verifier._surely_later(*args, 3.0, 10.0, 1.0)
    assert not verifier._surely_later(50.0, 5.0, 0.1, 0.1, nan, 10.0, 1.0)
    assert verifier._surely_later(50.0, 5.0, 0.1, 0.1, 3.0, 10.0, 1.0)  # 49.7 m at 10 m/s: 4.97 s > 1 s
    assert not verifier._surely_later(50.0, 5.0, 0.1, 0.1, 3.0, 10.0, 5.0)


def _random_lane_scene(rng: random.Random) -> Scene:
    zones, lanes = [], []
    for i in range(rng.choice((1, 2, 3))):
        enter = rng.uniform(-5.0, 40.0)
        zones.append(Zone(enter, enter + rng.uniform(1.0, 10.0), i, rng.choice((None, 4.0))))
        tracks = []
        for _ in range(rng.choice((0, 1, 2, 4))):
            d, v = rng.uniform(-15.0, 90.0), rng.uniform(0.0, 14.0)
            length = rng.choice((None, 4.5))
            if rng.random() < 0.3:
                tracks.append(Track.from_bounds(d, d + rng.uniform(0, 3), v, v + rng.uniform(0, 2), length))
            else:
                tracks.append(Track(d, v, rng.uniform(0, 1), rng.uniform(0, 2), length))
        vis = rng.choice((INF, rng.uniform(-3.0, 90.0)))
        lanes.append(Lane(i, rng.uniform(4.0, 15.0), vis, tuple(tracks)))
    return Scene(Ego(rng.uniform(0, 14), rng.uniform(-8, 2)), tuple(zones), tuple(lanes))


def test_deferred_arrivals_are_the_eager_ones():
    """_prepare(defer=True) defers the arrival bounds of lanes whose numbers are all in range;
    resolved later, they are _zone_bound's, field for field (zone_arrival computes them at
    once). Unresolved, a deferred bound has no arrival to read (AttributeError: a reader that
    forgot to resolve fails closed instead of reading something else); without defer, nothing
    is deferred."""
    rng = random.Random(5)
    deferred = 0
    fields = ("t_arr", "vehicle", "vehicle_id", "note", "box", "enter", "exit", "lane")
    for _ in range(400):
        scene = _random_lane_scene(rng)
        prep = verifier._prepare(scene, CFG, defer=True)
        eager_prep = verifier._prepare(scene, CFG)
        for z, e in zip(prep.zones, eager_prep.zones, strict=True):
            assert e._pending is None
            eager = verifier._zone_bound(scene, z.zone, CFG)
            if z._pending is not None:
                deferred += 1
                with pytest.raises(AttributeError):
                    _ = z.t_arr
            assert z.resolved() is z and z._pending is None
            assert [getattr(z, f) for f in fields] == [getattr(eager, f) for f in fields]
            assert [getattr(e, f) for f in fields] == [getattr(eager, f) for f in fields]
    assert deferred > 300


def test_out_of_range_numbers_written_into_a_lane_are_decided_at_once():
    """A number outside its validated range (validation bypassed) makes _prepare compute the
    lane's arrival at once, so its error is raised there whatever the verdict would read: an
    infinite d with an infinite sigma_d (inf - inf is NaN) raises although the ego can stop."""
    track = Track(30.0, 5.0, 0.5, 0.5)
    scene = Scene(Ego(2.0, 0.0), (Zone(40.0, 45.0, 0),), (Lane(0, 10.0, 50.0, (track,)),))
    assert shield.safe_actions(scene) == CFG.actions  # the stop holds: no arrival is read
    object.__setattr__(track, "d", INF)
    object.__setattr__(track, "sigma_d", INF)
    with pytest.raises(shield.ShieldInputError, match=r"lanes\[0\]\.tracks\[0\]"):
        shield.safe_actions(scene)
    assert not verifier._in_range(scene.lanes[0], CFG)


@settings(max_examples=O.n_examples(400), deadline=None)
@given(
    st.floats(0.0, 30.0),
    st.floats(1e-6, 8.0),
    st.floats(1e-9, 500.0),
    st.sampled_from([0.0, 0.3, 7.25]),
    st.floats(-50.0, 50.0),
)
@example(0.0, 2.0, 1e-9, 0.0, 0.0)  # from standstill, a hair's breadth
@example(30.0, 1e-6, 500.0, 0.3, -50.0)  # almost no acceleration: the tangent is nearly exact
def test_time_to_reach_on_a_constant_acceleration_segment_is_certified_and_tight(v0, a0, dist, t0, s0):
    """On a segment of constant acceleration (the leave's ``a_max`` hold) the root search starts
    from the quadratic's closed-form root: the bound it returns is still certified (the exact
    position, in mpmath, reaches the target plus POSITION_SLACK's worth less float error) and
    within 1e-12 (1 + t) s of the exact first time the segment's front reaches the goal it aims
    at (the target plus POSITION_SLACK, the allowance for the float error of positions)."""
    _time_to_reach_is_certified_and_tight(v0, a0, dist, t0, s0)


def test_a_vehicle_at_the_zone_entry_arrives_at_zero_not_before():
    # d_lo <= 0: the vehicle is at (or in) the zone, its arrival bound is 0 exactly; the
    # formulas at d = 0 would give 2 * 0 / (...) = 0 rounded down, -5e-324, a negative time
    # (mutation survivor: `d_lo <= 0` -> `< 0`). Both twins.
    import numpy as np

    from shield import kinematics
    from shield.batch import kinematics as batch_kinematics

    for d in (0.0, -0.0, -1.0):
        for v_hi, v_cap in ((0.0, 10.0), (5.0, 10.0), (10.0, 10.0)):
            t = kinematics.earliest_arrival(d, v_hi, v_cap, 1.0)
            assert t == 0.0 and math.copysign(1.0, t) == 1.0, (d, v_hi, v_cap, t)
            tb = batch_kinematics.earliest_arrival(*(np.array([x]) for x in (d, v_hi, v_cap)), 1.0)
            assert tb[0] == 0.0, (d, v_hi, v_cap, tb)


def test_safe_actions_under_refuses_a_bypassed_nan_in_a_later_config():
    # a second config sharing k and other_a_max with the first (so its prepared scene is
    # reused) with NaN written into sg_d: refused as safe_actions refuses that config alone
    from dataclasses import replace

    scene = Scene(Ego(5.0, 0.0), (Zone(10.0, 15.0, "a"),), (Lane("a", 10.0, math.inf, ()),))
    good = Config()
    bad = replace(good, sg_t=1.0)
    object.__setattr__(bad, "sg_d", math.nan)  # validation bypassed
    with pytest.raises(shield.ShieldInputError) as alone:
        shield.safe_actions(scene, bad)
    with pytest.raises(shield.ShieldInputError) as e:
        verifier.safe_actions_under(scene, [good, bad])
    assert (e.value.field, e.value.message) == (alone.value.field, alone.value.message)
    assert e.value.field == "config" and "NaN" in e.value.message


def test_ego_trajectory_refuses_a_non_sequence_of_jerks():
    for jerks in ("1.0", 1.0, None):
        with pytest.raises(shield.ShieldInputError) as e:
            shield.ego_trajectory(Ego(5.0, 0.0), jerks, 0.3, Config())  # type: ignore[arg-type]
        assert (e.value.field, e.value.message) == ("jerks", "must be a sequence of jerks")


def _time_to_reach_is_certified_and_tight(v0: float, a0: float, dist: float, t0: float, s0: float) -> None:
    """_time_to_reach on one segment of constant acceleration ``a0`` from ``v0`` at ``(t0, s0)``
    against the closed-form root in mpmath: certified and within 1e-12 (1 + t) s."""
    seg = shield.Segment(t0, t0 + 1e4, s0, v0, a0, 0.0, a0, 0.0)  # ends long after the target
    target = s0 + dist
    t = _time_to_reach([seg], target)
    with mpmath.workdps(60):
        V0, A0, T0, S0 = (mpmath.mpf(x) for x in (v0, a0, t0, s0))
        goal = mpmath.mpf(target)
        aim = mpmath.mpf(target + verifier.POSITION_SLACK)  # the float goal the search aims at
        exact = T0 + 2 * (aim - S0) / (V0 + mpmath.sqrt(V0 * V0 + 2 * A0 * (aim - S0)))
        reached = S0 + (mpmath.mpf(t) - T0) * (V0 + (mpmath.mpf(t) - T0) * A0 / 2)
    assert reached >= goal, (t, exact)  # certified: the exact position there is past the target
    assert t - float(exact) <= 1e-12 * (1.0 + t), (t, exact)  # tight


def test_the_tightness_check_catches_a_root_search_that_stops_at_its_start(monkeypatch):
    """A root search that returned the tangent's root (Newton skipped) gives a certified bound,
    but one far past the exact time on an accelerating segment: the check above fails it."""

    def tangent_only(seg, goal):
        return seg.t0 + (goal - seg.s0) / seg.v0

    monkeypatch.setattr(verifier, "_solve_monotone", tangent_only)
    with pytest.raises(AssertionError):
        _time_to_reach_is_certified_and_tight(5.0, 2.0, 50.0, 0.3, 1.0)


# The witnesses' explanation fields, from the scene's own data: the box a headway witness's worst
# case was taken from, the "no length known" note and the front vehicle's id (user-visible in
# Verdict.witnesses, reason() and to_dict(); make mutation's survivors _ZoneBound.__init__'s box,
# _zone_bound's note condition and _prepare's front id were caught by none of its test files).
_NO_LENGTH = "counted as inside the zone until removed: no length known to tell it has left"
_AHEAD, _AT = Zone(12.0, 22.0, "main", 4.0), Zone(-1.0, 6.0, "main", 7.0)
_WITNESS_TRACKS = {
    # name: (the track, the zone, whether its worst case is inside the zone with a length unknown)
    "approaching, length known": (Track(10.0, 9.0, 1.0, 2.0, 4.5, "car7"), _AHEAD, False),
    "approaching, no length": (Track(10.0, 9.0, 1.0, 2.0, None, "car7"), _AHEAD, False),
    "inside, no length": (Track(-30.0, 5.0, 0.0, 0.0, None, 8), Zone(-1.0, 6.0, "main"), True),
    "inside, both lengths": (Track(-2.0, 5.0, 0.3, 0.3, 4.5, "car9"), _AT, False),
    "inside, no track length": (Track(-2.0, 5.0, 0.3, 0.3, None, "car9"), _AT, True),
    "tracked box, no length": (Track.from_bounds(-4.0, -1.5, 3.0, 6.0, None, "t1"), _AT, True),
    "tracked box ahead": (Track.from_bounds(8.0, 9.0, 8.0, 9.5, None, "t2"), _AHEAD, False),
}


@pytest.mark.parametrize("name", list(_WITNESS_TRACKS))
def test_a_headway_witness_names_its_tracks_box_id_and_the_missing_length(name: str) -> None:
    """The one track on the lane (the ghost never arrives: the lane is visible to infinity) is the
    worst case of every headway witness: the witness carries that track's box (its k-sigma box by
    ``perception_box``, or the given exact box of a tracked one), its id, and the "no length
    known" note exactly when the box reaches the zone's entry (``d_lo <= 0``: counted inside)
    while a length is missing, in check(), explain_state() and to_dict()."""
    track, zone, noted = _WITNESS_TRACKS[name]
    scene = Scene(Ego(9.0, 0.0), (zone,), (Lane("main", 14.0, INF, (track,)),))
    box = track.bounds or perception_box(track.d, track.v, track.sigma_d, track.sigma_v, CFG.k)
    assert noted == (box[0] <= 0.0 and (track.length is None or zone.length_on_lane is None))
    verdicts = [shield.check(scene, j, CFG) for j in (1.5, -5.0)] + [shield.explain_state(scene, CFG)]
    for verdict in verdicts:
        headway = [w for w in verdict.witnesses if w.cause == "headway"]
        assert headway, verdict
        for w in headway:
            assert (w.vehicle, w.vehicle_id, w.box) == ("track 0", track.id, box), w
            assert w.note == (_NO_LENGTH if noted else ""), w
            assert (_NO_LENGTH in w.reason()) is noted
        records = [r for r in verdict.to_dict()["witnesses"] if r["cause"] == "headway"]
        assert [(r["box"], r.get("note", "")) for r in records] == [
            (list(box), _NO_LENGTH if noted else "")
        ] * len(headway)


@pytest.mark.parametrize("vid", [42, "lead-3", None])
def test_a_front_witness_names_the_front_vehicles_id(vid: object) -> None:
    """A front vehicle 2 m ahead, standing: every maneuver fails on the front gap, and every front
    witness names the scene's front vehicle by its id (none when it has none)."""
    for front in (FrontVehicle(2.0, 0.0, 0.0, 0.0, vid), FrontVehicle.from_bounds(1.5, 2.5, 0.0, 0.5, vid)):  # type: ignore[arg-type]
        scene = Scene(Ego(8.0, 0.0), (), (), front)
        for verdict in (shield.check(scene, 1.5, CFG), shield.explain_state(scene, CFG)):
            fronts = [w for w in verdict.witnesses if w.cause == "front"]
            assert {w.maneuver for w in fronts} >= {"stop", "leave"}, verdict
            assert all((w.vehicle, w.vehicle_id) == ("front vehicle", vid) for w in fronts), fronts
            assert all((f"id {vid!r}" in w.reason()) is (vid is not None) for w in fronts)
            records = [r for r in verdict.to_dict()["witnesses"] if r["cause"] == "front"]
            assert [r.get("vehicle_id") for r in records] == [vid] * len(fronts)


@pytest.mark.parametrize(
    "ego,gap,v_front,exit_",
    [
        ((10.0, 0.0), 12.0, 6.0, None),  # no zone: the leave brakes at once
        ((8.0, 1.0), 20.0, 4.0, None),
        ((6.0, 0.0), 25.0, 5.0, 4.0),  # inside a zone: +j_emg until it is cleared, then brake
        ((3.0, -1.0), 18.0, 2.0, 2.0),
    ],
)
def test_the_leaves_front_gap_is_tight_against_the_oracle(ego, gap, v_front, exit_):
    """explain_state reports the leave's front gap as the thorough bound: a certified lower
    bound within 1 cm of the true smallest gap along the leave's plan (the 50-digit oracle on
    +j_emg for the whole steps until the zone is cleared, by the oracle's own clearing time,
    then -j_emg), also where the gap holds by far (where the fast search stops early)."""
    zones, lanes = (), ()
    plan: list[tuple[float, float]] = [(-J, INF)]
    if exit_ is not None:
        zones, lanes = (Zone(-1.0, exit_, "z"),), (Lane("z", 10.0, 500.0, ()),)
        t_clear = float(O.mp_run(ego[0], ego[1], [(J, INF)], LIM).time_to_reach(exit_))
        plan = [(J, math.ceil(t_clear / CFG.dt) * CFG.dt), (-J, INF)]
    v = shield.explain_state(Scene(Ego(*ego), zones, lanes, FrontVehicle(gap, v_front, 0.0, 0.0)), CFG)
    true_min, _, _ = oracle_min_gap(ego[0], ego[1], plan, gap, v_front, CFG.front_b_max, LIM)
    assert v.leave.front_gap is not None
    assert true_min - 0.011 <= v.leave.front_gap <= true_min + 1e-9, (v.leave.front_gap, true_min)
