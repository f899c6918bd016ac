"""Continuous-time contact checks: exact intervals, and contacts that step ends miss."""

from __future__ import annotations

import random

import numpy as np
import pytest

import shield
from examples.sim import OccludedIntersectionEnv
from examples.sim.collision import (
    difference_range,
    ego_position,
    ego_zone_interval,
    vehicle_zone_interval,
    zone_collision,
)
from examples.sim.traffic import Vehicle, plan_step
from shield.dynamics import run

CFG = shield.Config()
DT = 0.3


def _segs(v: float, a: float, jerk: float, s0: float) -> list:
    out: list = []
    run(v, a, jerk, DT, CFG, out, 0.0, s0)
    return out


def _veh(u: float, v: float, acc: float, length: float = 4.5) -> Vehicle:
    veh = Vehicle(0, u, v, length, 14.0, False)
    plan_step(veh, acc, DT)
    return veh


def _in_zone_ego(segs: list, t: float, lo: float, hi: float) -> bool:
    s = ego_position(segs, t)
    return lo < s < hi


def _in_zone_veh(veh: Vehicle, t: float, lo: float, hi: float) -> bool:
    u = veh.position(t)
    return lo < u < hi + veh.length


def test_contact_between_step_ends_is_caught() -> None:
    """The ego's rear leaves the zone at t = 0.15 s, the car enters at t = 0.1 s: they overlap for
    0.05 s, yet at both step ends only one of them is in the zone."""
    s_lo, s_hi = 0.0, 6.3  # ego zone (front positions)
    u_lo, u_hi = 0.0, 1.8  # the zone along the car's lane
    segs = _segs(10.0, 0.0, 0.0, s_hi - 1.5)
    car = _veh(-1.0, 10.0, 0.0)
    for t in (0.0, DT):  # a step-end check sees no co-occupancy
        assert not (_in_zone_ego(segs, t, s_lo, s_hi) and _in_zone_veh(car, t, u_lo, u_hi))
    ego_iv = ego_zone_interval(segs, s_lo, s_hi)
    car_iv = vehicle_zone_interval(car, u_lo, u_hi, DT)
    assert ego_iv == (0.0, pytest.approx(0.15))
    assert car_iv == (pytest.approx(0.1), DT)
    assert zone_collision(ego_iv, car_iv) == pytest.approx(0.1)
    # one step later the car would have been 1 ms too late: no contact
    late = _veh(-1.51, 10.0, 0.0)
    assert zone_collision(ego_iv, vehicle_zone_interval(late, u_lo, u_hi, DT)) is None


def test_env_detects_the_mid_step_contact() -> None:
    """The same situation inside the simulator (state planted by hand)."""
    # the test places the ego by hand: no tracker (it would refuse the jump) and no masks
    env = OccludedIntersectionEnv(scenario="crossing", sigma_d=0.0, sigma_v=0.0, use_shield=False,
                                  policy_mask=False, tracker=False)
    env.reset(seed=0)
    near = env.geo.lanes[0]
    for lane in env.vehicles():
        lane.clear()
    env._s, env._v, env._a = near.s_exit - 1.5, 10.0, 0.0
    car = Vehicle(999, near.u_in - 1.0, 10.0, 4.5, 10.0, False)
    env.vehicles()[0].append(car)
    ego_before = near.s_enter < env._s < near.s_exit
    car_before = near.u_in < car.u < near.u_in + near.zone_len + car.length
    *_, term, _, info = env.step(0.0)
    ego_after = near.s_enter < env._s < near.s_exit
    car_after = near.u_in < car.u < near.u_in + near.zone_len + car.length
    assert not (ego_before and car_before) and not (ego_after and car_after)
    assert info["collision"] and term
    assert env.log.collisions[0][1] == 999 and env.log.collisions[0][0] == pytest.approx(0.1, abs=1e-6)


@pytest.mark.parametrize("seed", range(4))
def test_intervals_agree_with_dense_sampling(seed: int) -> None:
    rng = random.Random(seed)
    t = np.linspace(0.0, DT, 2001)
    for _ in range(80):
        v, a = rng.uniform(0.0, 14.0), rng.uniform(CFG.a_min, CFG.a_max)
        jerk = rng.choice((-5.0, -1.5, 0.0, 1.5, 5.0))
        segs = _segs(v, a, jerk, rng.uniform(-6.0, 2.0))
        lo, hi = 0.0, rng.uniform(1.0, 7.0)
        iv = ego_zone_interval(segs, lo, hi)
        inside = np.array([_in_zone_ego(segs, x, lo, hi) for x in t])
        _check_interval(iv, inside, t)
        car = _veh(rng.uniform(-8.0, 2.0), rng.uniform(0.0, 14.0), rng.uniform(-10.0, 1.0))
        iv = vehicle_zone_interval(car, 0.0, 1.8, DT)
        inside = np.array([_in_zone_veh(car, x, 0.0, 1.8) for x in t])
        _check_interval(iv, inside, t)


def _check_interval(iv: tuple[float, float] | None, inside: np.ndarray, t: np.ndarray) -> None:
    if iv is None:
        # at most a sliver narrower than the sampling step
        assert inside.sum() <= 1
        return
    pred = (t > iv[0] + 1e-9) & (t < iv[1] - 1e-9)
    assert not np.any(pred & ~inside)
    near_edge = (np.abs(t - iv[0]) < 3e-4) | (np.abs(t - iv[1]) < 3e-4)
    assert not np.any(inside & ~pred & ~near_edge)


@pytest.mark.parametrize("seed", range(4))
def test_difference_range_is_exact(seed: int) -> None:
    """min / max over the step of (car front + offset - ego front), against dense sampling."""
    rng = random.Random(100 + seed)
    t = np.linspace(0.0, DT, 3001)
    for _ in range(80):
        segs = _segs(rng.uniform(0.0, 14.0), rng.uniform(CFG.a_min, CFG.a_max),
                     rng.choice((-5.0, -1.5, 0.0, 1.5, 5.0)), 0.0)
        car = _veh(rng.uniform(0.0, 10.0), rng.uniform(0.0, 14.0), rng.uniform(-10.0, 1.0))
        lo, hi = difference_range(segs, car, -4.5)
        d = np.array([car.position(x) - 4.5 - ego_position(segs, x) for x in t])
        assert lo <= d.min() + 1e-12 and lo >= d.min() - 1e-6
        assert hi >= d.max() - 1e-12 and hi <= d.max() + 1e-6


def test_rear_end_contact_inside_a_step() -> None:
    """Ego at 8 m/s braking at 8 m/s^2 behind a car at 6 m/s, 0.245 m gap: gap(t) = 0.245 - 2 t
    + 4 t^2 is positive at both step ends (0.245, 0.005 m) and negative at t = 0.25 s."""
    car = _veh(0.245 + 4.5, 6.0, 0.0, length=4.5)
    segs = _segs(8.0, -8.0, 0.0, 0.0)
    lo, _ = difference_range(segs, car, -4.5)
    gaps = [car.position(x) - 4.5 - ego_position(segs, x) for x in (0.0, DT)]
    assert min(gaps) > 0.0
    assert lo == pytest.approx(0.245 - 0.25)


def _merged_env() -> tuple[OccludedIntersectionEnv, object]:
    # the test places the ego by hand: no tracker (it would refuse the jump) and no masks
    env = OccludedIntersectionEnv(scenario="merging", sigma_d=0.0, sigma_v=0.0, use_shield=False,
                                  policy_mask=False, tracker=False)
    env.reset(seed=3)
    for lane in env.vehicles():
        lane.clear()
    far = env.geo.lanes[1]
    assert far.merge
    env._s, env._v, env._a = far.s_exit + 2.0, 2.0, 0.0  # merged: rear 2 m past the merge point
    env._cleared = [True, True]
    return env, far


def test_followers_follow_the_merged_ego_and_contacts_count_apart() -> None:
    env, far = _merged_env()
    ego_rear = env.geo.ego_u(env._s) - env.params.ego_length
    follower = Vehicle(500, ego_rear - 40.0, 10.0, 4.5, 12.0, False)
    env.vehicles()[1].append(follower)
    env.step(0.0)
    assert follower.acc < 0.0  # brakes for the slow ego ahead (free road: it would accelerate)
    # a follower too close to stop: contact, counted apart from modelled collisions
    env, far = _merged_env()
    ego_rear = env.geo.ego_u(env._s) - env.params.ego_length
    env.vehicles()[1].append(Vehicle(501, ego_rear - 0.5, 14.0, 4.5, 14.0, False))
    *_, term, _, info = env.step(0.0)
    assert info["follower_contact"] and not info["collision"] and term
    assert env.log.follower_contacts[0][1] == 501


def test_rear_end_with_the_front_vehicle_is_a_collision() -> None:
    env, far = _merged_env()
    env._v = 10.0
    ego_front = env.geo.ego_u(env._s)
    ahead = Vehicle(600, ego_front + 4.5 + 1.0, 0.0, 4.5, 1.0, False)  # standing, rear 1 m ahead
    env.vehicles()[1].append(ahead)
    *_, term, _, info = env.step(0.0)
    assert info["collision"] and term and env.log.collisions[0][1:] == (600, "front")
