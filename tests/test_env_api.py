"""The simulator as a gymnasium env: registration, spaces, seeding, actions, info, observation."""

from __future__ import annotations

import dataclasses
import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import shield
from examples.sim import ENV_ID, MAX_LANES, MAX_VEHICLES, OccludedIntersectionEnv, WorldParams
from examples.sim.config import shield_config

INFO_KEYS = {"scene", "safe_actions", "policy_safe_actions", "collision", "follower_contact", "goal",
             "timeout", "verified", "jerk", "scenario", "time"}


def _policy(info: dict) -> int | float:
    """Largest PSA jerk index, else the shield's emergency jerk (deterministic)."""
    ok = [i for i, m in enumerate(info["safe_actions"]) if m]
    return max(ok) if ok else float(shield.emergency_action(info["scene"]).jerk)


def _rollout(env: gym.Env, seed: int, n: int) -> list[tuple]:
    obs, info = env.reset(seed=seed)
    out = [(obs, info["scene"])]
    for _ in range(n):
        obs, r, term, trunc, info = env.step(_policy(info))
        out.append((obs, info["scene"], r, term, trunc, info["collision"]))
        if term or trunc:
            break
    return out


def test_registered_and_makes() -> None:
    env = gym.make(ENV_ID, sigma_d=1.0, sigma_v=2.0)
    assert isinstance(env.unwrapped, OccludedIntersectionEnv)
    assert env.unwrapped.params.sigma_d == 1.0
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    assert set(info) >= INFO_KEYS


def test_check_env_passes() -> None:
    env = OccludedIntersectionEnv()
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # any checker warning is a failure too
        check_env(env, skip_render_check=True)
    check_env(OccludedIntersectionEnv(action_mode="continuous"), skip_render_check=True)


def test_observation_format() -> None:
    env = OccludedIntersectionEnv(sigma_d=1.0, sigma_v=2.0)
    n = env.params.n_stack
    obs, _ = env.reset(seed=3)
    shapes = {"ego": (n, 4), "vehicles": (n, MAX_VEHICLES, 3), "vehicles_mask": (n, MAX_VEHICLES),
              "ghosts": (n, MAX_LANES, 3), "ghosts_mask": (n, MAX_LANES), "front": (n, 3),
              "policy_mask": (n, 3)}
    for _ in range(30):
        assert set(obs) == set(shapes)
        for key, shape in shapes.items():
            assert obs[key].shape == shape and obs[key].dtype == np.float32, key
            assert np.all(np.isfinite(obs[key])), key
        assert set(np.unique(obs["vehicles_mask"])) <= {0.0, 1.0}
        assert np.all(obs["vehicles"][obs["vehicles_mask"] == 0] == 0)
        obs, _, term, trunc, info = env.step(1)
        if term or trunc:
            break
    # newest frame agrees with this step's measurement
    sc = info["measured_scene"]
    assert obs["ego"][0, 1] == np.float32(sc.ego.v) and obs["ego"][0, 3] == np.float32(sc.ego.a)
    assert int(obs["vehicles_mask"][0].sum()) == min(MAX_VEHICLES, sum(len(ln.tracks) for ln in sc.lanes))
    assert int(obs["ghosts_mask"][0].sum()) == len(sc.lanes)
    assert obs["front"][0, 2] == (0.0 if sc.front is None else 1.0)
    assert np.array_equal(obs["policy_mask"][0], info["policy_safe_actions"].astype(np.float32))


def test_policy_mask_is_psa_under_the_policys_own_jerk_range() -> None:
    """Both masks, every step: ``safe_actions`` with j_emg = 5, ``policy_safe_actions`` (and the
    observation's ``policy_mask``) with j_emg = max |A| = 1.5; the two differ somewhere."""
    env = OccludedIntersectionEnv(sigma_d=1.0, sigma_v=2.0, use_shield=False)
    assert env.policy_config == dataclasses.replace(env.shield_config, j_emg=1.5)
    strict = dataclasses.replace(env.shield_config, j_emg=1.5)
    differ = steps = 0
    for seed in (2, 3, 4):
        obs, info = env.reset(seed=seed)
        assert info["safe_actions"].all()  # use_shield=False: no shield mask ...
        assert info["policy_safe_actions"].any()  # ... but the policy mask; never empty at a start
        for _ in range(60):
            pm = info["policy_safe_actions"]
            assert pm.dtype == bool and pm.shape == (3,)
            expected = shield.safe_actions(info["scene"], strict)
            assert tuple(a for a, m in zip(env.actions, pm, strict=True) if m) == expected
            assert np.array_equal(obs["policy_mask"][0], pm.astype(np.float32))
            wide = shield.safe_actions(info["scene"], env.shield_config)
            differ += expected != wide
            steps += 1
            ok = [i for i, m in enumerate(pm) if m]
            obs, _, term, trunc, info = env.step(max(ok) if ok else 0)
            if term or trunc:
                break
    assert steps > 60 and differ > 0


def test_policy_mask_off() -> None:
    env = OccludedIntersectionEnv(policy_mask=False)
    assert "policy_mask" not in env.observation_space.spaces
    obs, info = env.reset(seed=0)
    assert "policy_mask" not in obs and info["policy_safe_actions"] is None
    assert env.observation_space.contains(obs)


def test_stack_shifts_and_is_not_mutated() -> None:
    env = OccludedIntersectionEnv()
    obs0, _ = env.reset(seed=1)
    assert np.all(obs0["ego"] == obs0["ego"][0])  # the initial frame is repeated
    keep = {k: v.copy() for k, v in obs0.items()}
    obs1, *_ = env.step(2)
    obs2, *_ = env.step(2)
    for k in keep:
        assert np.array_equal(obs0[k], keep[k]), "a returned observation changed later"
        assert np.array_equal(obs2[k][1:], obs1[k][:-1]), k


def test_vehicle_keeps_its_slot() -> None:
    env = OccludedIntersectionEnv(sigma_d=0.0, sigma_v=0.0, scenario="crossing", p_new=0.4)
    env.reset(seed=5)
    prev: dict[int, int] = {}
    checked = 0
    for _ in range(60):
        obs, _, term, trunc, info = env.step(0)
        now = dict(env._encoder.slot_of)
        for vid, slot in now.items():
            if vid in prev:  # observed in consecutive frames: same slot
                assert prev[vid] == slot
                checked += 1
        # the slot's content is that vehicle's measurement
        for lane, vehicles in zip(info["measured_scene"].lanes, env.scene_truth()[0], strict=True):
            for track, veh in zip(lane.tracks, vehicles, strict=True):
                assert obs["vehicles"][0, now[veh.vid], 0] == np.float32(track.d)
        prev = now
        if term or trunc:
            break
    assert checked > 20


def test_same_seed_same_trajectory_different_seed_differs() -> None:
    a = _rollout(OccludedIntersectionEnv(), seed=42, n=60)
    b = _rollout(OccludedIntersectionEnv(), seed=42, n=60)
    c = _rollout(OccludedIntersectionEnv(), seed=43, n=60)
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        for k in x[0]:
            assert np.array_equal(x[0][k], y[0][k])
        assert x[1] == y[1]  # the scenes (frozen dataclasses) are equal
        assert x[2:] == y[2:]
    assert any(not np.array_equal(x[0]["ego"], y[0]["ego"]) for x, y in zip(a, c, strict=False))


def test_reset_reuse_is_deterministic() -> None:
    env = OccludedIntersectionEnv()
    first = _rollout(env, seed=7, n=20)
    _rollout(env, seed=8, n=20)
    again = _rollout(env, seed=7, n=20)
    assert all(x[1] == y[1] for x, y in zip(first, again, strict=True))


def test_noise_level_does_not_change_the_traffic() -> None:
    """Independent random streams: the same seed gives the same initial world at any noise."""
    e0 = OccludedIntersectionEnv(sigma_d=0.0, sigma_v=0.0)
    e2 = OccludedIntersectionEnv(sigma_d=2.0, sigma_v=4.0)
    e0.reset(seed=11)
    e2.reset(seed=11)
    t0 = [[(v.u, v.v) for v in lane] for lane in e0.vehicles()]
    t2 = [[(v.u, v.v) for v in lane] for lane in e2.vehicles()]
    assert t0 == t2 and e0.geo == e2.geo


def test_actions_index_float_and_invalid() -> None:
    env = OccludedIntersectionEnv()
    env.reset(seed=0)
    for action, jerk in ((0, -1.5), (np.int64(2), 1.5), (-0.7, -0.7), (np.float32(1.25), 1.25),
                         (np.array([3.5], np.float32), 3.5), (np.array(1), 0.0)):
        _, _, term, trunc, info = env.step(action)
        assert math.isclose(info["jerk"], jerk, rel_tol=1e-6), action
        if term or trunc:
            env.reset(seed=0)
    for bad in (3, -1, 5.5, float("nan"), True, "1", np.array([1.0, 2.0])):
        with pytest.raises(ValueError):
            env.step(bad)


def test_info_keys_and_verified_semantics() -> None:
    env = OccludedIntersectionEnv(sigma_d=1.0, sigma_v=2.0)
    obs, info = env.reset(seed=2)
    seen_unsafe = False
    for _ in range(80):
        mask = info["safe_actions"]
        assert isinstance(mask, np.ndarray) and mask.dtype == bool and mask.shape == (3,)
        expected = shield.safe_actions(info["scene"], env.shield_config)
        assert tuple(a for a, m in zip(env.actions, mask, strict=True) if m) == expected
        i = 2 if mask[2] or seen_unsafe else int(np.argmin(mask))  # try an unsafe action once
        seen_unsafe |= not mask[i]
        obs, r, term, trunc, info = env.step(i)
        assert set(info) >= INFO_KEYS
        assert info["verified"] == bool(mask[i])
        assert info["scenario"] == env.episode.scenario
        assert r == (1.0 if info["goal"] else 0.0)
        if term or trunc:
            break
    # a float jerk not in the action set is verified by shield.check
    obs, info = env.reset(seed=2)
    jerk = -0.37
    expected = shield.check(info["scene"], jerk, env.shield_config).safe
    _, _, _, _, info = env.step(jerk)
    assert info["verified"] == expected


def test_step_after_end_raises_and_time_limit() -> None:
    env = OccludedIntersectionEnv(time_limit=3.0)
    env.reset(seed=0)
    n = 0
    for _ in range(20):
        _, _, term, trunc, info = env.step(0)
        n += 1
        if term or trunc:
            break
    assert trunc or term
    if trunc:
        assert info["timeout"] and n == 10  # 3.0 s / 0.3 s
    with pytest.raises(RuntimeError):
        env.step(0)


def test_shield_config_from_world_params() -> None:
    p = WorldParams(idm_a_max=1.2, idm_b_max=9.0, noise_k=2.5, ego_v_max=12.0, j_emg=4.0)
    cfg = shield_config(p)
    assert (cfg.other_a_max, cfg.front_b_max, cfg.k, cfg.v_max, cfg.j_emg) == (1.2, 9.0, 2.5, 12.0, 4.0)
    assert cfg.actions == p.actions and cfg.dt == p.dt
    assert OccludedIntersectionEnv(p).shield_config == cfg


def test_fixed_and_drawn_episode_params() -> None:
    env = OccludedIntersectionEnv(scenario="merging", p_new=0.1, mu=9.0, sigma=2.0, p_coop=0.25,
                                  sigma_d=0.5)
    _, info = env.reset(seed=0)
    ep = info["params"]
    assert (ep.scenario, ep.p_new, ep.mu, ep.sigma, ep.p_coop, ep.sigma_d, ep.sigma_v) == (
        "merging", 0.1, 9.0, 2.0, 0.25, 0.5, 1.0)
    drawn = OccludedIntersectionEnv()
    seen = {drawn.reset(seed=s)[1]["params"].scenario for s in range(12)}
    assert seen == {"crossing", "merging"}
    with pytest.raises(ValueError):
        WorldParams(p_coop=1.5)
    with pytest.raises(ValueError):
        WorldParams(scenario="roundabout")


def test_fast_scene_equals_validated_scene() -> None:
    fast = _rollout(OccludedIntersectionEnv(sigma_d=1.0, sigma_v=2.0, scenario="merging"), seed=9, n=80)
    slow = _rollout(OccludedIntersectionEnv(sigma_d=1.0, sigma_v=2.0, scenario="merging", fast_scene=False),
                    seed=9, n=80)
    assert len(fast) == len(slow) > 10
    for x, y in zip(fast, slow, strict=True):
        assert x[1] == y[1]
        assert shield.Scene.from_dict(x[1].to_dict()) == x[1]  # a fast scene round-trips validated


def test_fast_constructors_guard_bad_values() -> None:
    from examples.sim import fastscene

    assert fastscene.FAST_OK
    with pytest.raises(ValueError):
        fastscene.make_track(float("nan"), 1.0, 0.0, 0.0, 4.0, 1)
    with pytest.raises(ValueError):
        fastscene.make_track(1.0, 1.0, -0.1, 0.0, 4.0, 1)
    with pytest.raises(ValueError):
        fastscene.make_zone(3.0, 2.0, "near", 1.8)
    with pytest.raises(ValueError):
        fastscene.make_ego(-1.0, 0.0)


def test_use_shield_false() -> None:
    env = OccludedIntersectionEnv(use_shield=False)
    _, info = env.reset(seed=0)
    assert info["safe_actions"].all()
    _, _, _, _, info = env.step(1)
    assert info["verified"] is None
