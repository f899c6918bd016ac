"""IDM against its formula, the exact per-step motion, spawning and cooperative yielding."""

from __future__ import annotations

import math
import random

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from examples.sim import OccludedIntersectionEnv
from examples.sim.traffic import (
    DONE,
    YIELDING,
    IdmParams,
    Vehicle,
    clip_acceleration,
    draw_desired_speed,
    finish_step,
    idm_acceleration,
    lane_accelerations,
    plan_step,
    spawn_speed,
    update_yield,
)

P = IdmParams()  # the paper's: a 1, b 1.6, b_max 10, s0 2 m, T 1.6 s, delta 4


def test_idm_hand_values() -> None:
    # free road: a (1 - (v/v0)^4)
    assert idm_acceleration(6.0, 12.0, math.inf, 0.0, P) == pytest.approx(1.0 - 0.5**4)
    assert idm_acceleration(0.0, 9.0, math.inf, 0.0, P) == pytest.approx(1.0)
    # v = 10, v0 = 15, gap 30 m, leader at 8 m/s:
    # s* = 2 + 10*1.6 + 10*2 / (2 sqrt(1.6)) = 25.9057; a = 1 - (2/3)^4 - (s*/30)^2
    s_star = 2.0 + 16.0 + 20.0 / (2.0 * math.sqrt(1.6))
    expected = 1.0 - (10.0 / 15.0) ** 4 - (s_star / 30.0) ** 2
    assert idm_acceleration(10.0, 15.0, 30.0, 8.0, P) == pytest.approx(expected, rel=1e-12)
    # a much faster leader: v T + v dv / (2 sqrt(ab)) = 8 - 17.8 < 0 is clipped, s* = s0
    assert idm_acceleration(5.0, 10.0, 20.0, 14.0, P) == pytest.approx(1.0 - 0.5**4 - (2.0 / 20.0) ** 2)
    # standing at the jam distance behind a standing leader is an equilibrium: 1 - 0 - (s0/s)^2 = 0
    assert idm_acceleration(0.0, 10.0, 2.0, 0.0, P) == pytest.approx(0.0)
    assert idm_acceleration(0.0, 10.0, 1.0, 0.0, P) == pytest.approx(-3.0)  # closer: it backs off


@settings(max_examples=300, deadline=None)
@given(
    v=st.floats(0.0, 14.0), v0=st.floats(1.0, 14.0), gap=st.floats(0.01, 200.0),
    v_lead=st.floats(0.0, 14.0),
)
def test_lane_accelerations_equal_formula_then_clip(v: float, v0: float, gap: float, v_lead: float) -> None:
    lead = Vehicle(0, 100.0, v_lead, 4.5, 10.0, False)
    veh = Vehicle(1, 100.0 - 4.5 - gap, v, 4.0, v0, False)
    accs = lane_accelerations([lead, veh], P, 14.0, 0.3, -math.inf)
    raw = idm_acceleration(v, v0, gap, v_lead, P)
    assert accs[1] == pytest.approx(clip_acceleration(raw, v, 14.0, 0.3, P), rel=1e-12, abs=1e-12)
    assert accs[0] == pytest.approx(clip_acceleration(idm_acceleration(v_lead, 10.0, math.inf, 0.0, P),
                                                      v_lead, 14.0, 0.3, P))
    # the shield's assumptions: a <= a_max, braking <= b_max, speed stays in [0, v_max]
    for a, vv in zip(accs, (v_lead, v), strict=True):
        assert -P.b_max <= a <= P.a
        assert vv + a * 0.3 <= 14.0 + 1e-9


def test_yielding_obstacle_and_ego_leader() -> None:
    veh = Vehicle(0, 0.0, 8.0, 4.5, 10.0, True)
    veh.yield_state = YIELDING
    acc = lane_accelerations([veh], P, 14.0, 0.3, u_yield=40.0)[0]
    raw = idm_acceleration(8.0, 10.0, 40.0, 0.0, P)
    assert acc == pytest.approx(clip_acceleration(raw, 8.0, 14.0, 0.3, P))
    # a follower behind the merged ego follows the ego, not the car ahead of the ego
    lead = Vehicle(1, 80.0, 10.0, 4.5, 12.0, False)
    fol = Vehicle(2, 30.0, 10.0, 4.5, 12.0, False)
    accs = lane_accelerations([lead, fol], P, 14.0, 0.3, -math.inf, ego_leader=(40.0, 3.0))
    raw = idm_acceleration(10.0, 12.0, 10.0, 3.0, P)
    assert accs[1] == pytest.approx(clip_acceleration(raw, 10.0, 14.0, 0.3, P))
    assert accs[0] == pytest.approx(lane_accelerations([lead], P, 14.0, 0.3, -math.inf)[0])


def test_ballistic_step_is_exact_and_stops() -> None:
    veh = Vehicle(0, 5.0, 3.0, 4.5, 10.0, False)
    plan_step(veh, -10.0, 0.3)  # reaches v = 0 exactly at the end of the step
    finish_step(veh, 0.3)
    assert veh.v == 0.0 and veh.u == pytest.approx(5.0 + 0.45)
    veh2 = Vehicle(1, 5.0, 2.0, 4.5, 10.0, False)
    plan_step(veh2, -10.0, 0.3)
    assert veh2.t_stop == pytest.approx(0.2)
    assert veh2.position(0.3) == pytest.approx(5.0 + 2.0**2 / 20.0)
    assert veh2.speed(0.25) == 0.0
    finish_step(veh2, 0.3)
    assert veh2.u == pytest.approx(5.2) and veh2.v == 0.0
    veh3 = Vehicle(2, 0.0, 4.0, 4.5, 10.0, False)
    plan_step(veh3, 0.5, 0.3)
    finish_step(veh3, 0.3)
    assert veh3.u == pytest.approx(4.0 * 0.3 + 0.25 * 0.09) and veh3.v == pytest.approx(4.15)


def test_speed_limit_clip() -> None:
    # IDM slightly overshooting a desired speed close to v_max is clipped onto v_max
    assert clip_acceleration(1.0, 13.9, 14.0, 0.3, P) == pytest.approx(0.1 / 0.3)
    assert clip_acceleration(-30.0, 5.0, 14.0, 0.3, P) == -P.b_max


def test_spawn_needs_room_and_enters_no_faster_than_the_last_car() -> None:
    assert spawn_speed([], -80.0, 9.0, P) == 9.0
    last = Vehicle(0, -60.0, 5.0, 4.5, 5.0, False)  # rear at -64.5: gap 15.5 m
    assert spawn_speed([last], -80.0, 9.0, P) == 5.0  # s0 + 5 T = 10 <= 15.5
    last.u = -68.0  # gap 7.5 m < 10
    assert spawn_speed([last], -80.0, 9.0, P) is None


def test_desired_speed_clipped() -> None:
    rng = random.Random(0)
    xs = [draw_desired_speed(rng, 6.0, 6.0, 1.0, 14.0) for _ in range(5000)]
    assert min(xs) == 1.0 and max(xs) == 14.0
    assert 5.0 < sum(xs) / len(xs) < 8.0


def test_yield_decision_timeout_and_release() -> None:
    # obstacle (rear) at u = 0; a car at 8 m/s needs s0 + 64 / 3.2 = 22 m to stop comfortably
    far_car = Vehicle(0, -60.0, 8.0, 4.5, 10.0, True)
    update_yield(far_car, True, 0.0, 0.0, P, 10.0, 10.0)
    assert far_car.yield_state == 0  # too far to decide yet (60 > 22 + 10)
    far_car.u = -30.0
    update_yield(far_car, True, 1.0, 0.0, P, 10.0, 10.0)
    assert far_car.yield_state == YIELDING and far_car.yield_t0 == 1.0
    update_yield(far_car, True, 10.9, 0.0, P, 10.0, 10.0)
    assert far_car.yield_state == YIELDING
    update_yield(far_car, True, 11.0, 0.0, P, 10.0, 10.0)
    assert far_car.yield_state == DONE  # drove on after 10 s
    close_car = Vehicle(1, -15.0, 8.0, 4.5, 10.0, True)
    update_yield(close_car, True, 0.0, 0.0, P, 10.0, 10.0)
    assert close_car.yield_state == DONE  # cannot stop comfortably: goes first
    car = Vehicle(2, -25.0, 8.0, 4.5, 10.0, True)
    update_yield(car, True, 0.0, 0.0, P, 10.0, 10.0)
    update_yield(car, False, 0.3, 0.0, P, 10.0, 10.0)  # the ego cleared the zone
    assert car.yield_state == DONE
    selfish = Vehicle(3, -25.0, 8.0, 4.5, 10.0, False)
    update_yield(selfish, True, 0.0, 0.0, P, 10.0, 10.0)
    assert selfish.yield_state == 0


def test_yielding_cars_stand_at_least_yield_distance_before_their_zone() -> None:
    """Closed loop: the ego waits before the stop line; cooperative cars stop >= 10 m short."""
    env = OccludedIntersectionEnv(p_coop=1.0, p_new=0.4, sigma_d=0.0, sigma_v=0.0, scenario="crossing",
                                  start_distance=(10.0, 12.0), start_speed=(0.0, 0.0),
                                  use_shield=False, policy_mask=False)
    stood = 0
    for seed in range(6):  # 6 seeds: traffic is sparser since the calibration
        env.reset(seed=seed)
        for _ in range(60):
            *_, term, trunc, info = env.step(0)  # the ego stays (v = 0, jerk 0)
            for lane, vehicles in zip(env.geo.lanes, env.vehicles(), strict=True):
                for v in vehicles:
                    d = lane.u_in - v.u
                    if v.yield_state == YIELDING:
                        assert d >= env.params.yield_distance
                        stood += v.v < 0.05
            if term or trunc:
                break
    assert stood > 10


def test_desired_speed_redrawn_has_no_point_masses() -> None:
    rng = random.Random(0)
    xs = [draw_desired_speed(rng, 6.0, 6.0, 1.0, 14.0, redraw=True) for _ in range(5000)]
    assert min(xs) >= 1.0 and max(xs) <= 14.0
    assert xs.count(1.0) == 0 and xs.count(14.0) == 0  # clipping would put ~20 % at 1.0


def test_spawns_respect_the_minimum_spawn_headway() -> None:
    from examples.sim import OccludedIntersectionEnv

    env = OccludedIntersectionEnv(p_new=0.7, scenario="crossing", sigma_d=0.0, sigma_v=0.0, use_shield=False)
    env.reset(seed=3)
    h = env.params.spawn_headway
    last: dict[int, float] = {}
    known = {vh.vid for lane in env.vehicles() for vh in lane}
    spawned = 0
    for _ in range(120):
        _, _, term, trunc, _ = env.step(1)
        for i, lane in enumerate(env.vehicles()):
            for vh in lane:
                if vh.vid not in known:
                    known.add(vh.vid)
                    spawned += 1
                    if i in last:
                        assert env.time - last[i] >= h - 1e-6
                    last[i] = env.time
        if term or trunc:
            break
    assert spawned >= 2
