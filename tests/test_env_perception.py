"""Perception: visible_until follows the contract's entry rule, and every vehicle keeps its name.

DESIGN.md (Scene): a lane that vehicles can enter never reports more than the distance of its
entry (a lane seen whole puts the ghost at its entry); ``math.inf`` only when no vehicle can
enter unseen. Every lane of the simulator is fed at its spawn point, so ``visible_until`` is
finite and at most ``u_in - u_spawn``. The world's own spawn points lie beyond the sensor's
reach (tested in ``test_env_assumptions.py``), so the cap is exercised here on a geometry whose
spawn point the sensor sees.
"""

from __future__ import annotations

import dataclasses
import random

import pytest

from examples.sim import OccludedIntersectionEnv


def _seen_whole(env: OccludedIntersectionEnv, entry: float) -> None:
    """Move every lane's spawn point ``entry`` m before its zone (inside the sensor's reach) and
    remove the occluders, then perceive again."""
    geo = env.geo
    assert geo is not None
    lanes = tuple(dataclasses.replace(lg, u_spawn=lg.u_in - entry) for lg in geo.lanes)
    env.geo = dataclasses.replace(geo, lanes=lanes, occluders=())
    env._perceive(None)


@pytest.mark.parametrize("scenario", ["crossing", "merging"])
def test_a_lane_seen_whole_puts_the_ghost_at_its_entry(scenario: str) -> None:
    env = OccludedIntersectionEnv(scenario=scenario, sigma_d=0.0, sigma_v=0.0)
    _, info = env.reset(seed=7)
    assert env.geo is not None
    for lane, lg in zip(info["scene"].lanes, env.geo.lanes, strict=True):
        assert lane.visible_until < lg.u_in - lg.u_spawn  # the world's spawn points are unseen
    _seen_whole(env, entry=30.0)
    scene = env._measured
    assert len(scene.lanes) == 2
    for lane, lg in zip(scene.lanes, env.geo.lanes, strict=True):
        # the ray cast sees the lane farther than its entry; the ghost stays at the entry
        assert lane.visible_until == lg.u_in - lg.u_spawn == pytest.approx(30.0)


def test_visible_until_is_finite_and_within_the_entry_over_episodes() -> None:
    env = OccludedIntersectionEnv()
    rng = random.Random(0)
    steps = 0
    for seed in range(610, 616):
        _, info = env.reset(seed=seed)
        for _ in range(120):
            assert env.geo is not None
            by_id = {lg.id: lg for lg in env.geo.lanes}
            for lane in info["scene"].lanes:
                lg = by_id[lane.id]
                assert lane.visible_until <= lg.u_in - lg.u_spawn
            ok = [i for i, m in enumerate(info["safe_actions"]) if m]
            *_, term, trunc, info = env.step(rng.choice(ok) if ok else -5.0)
            steps += 1
            if term or trunc:
                break
    assert steps > 200


@pytest.mark.parametrize("fast", [True, False])
def test_tracks_and_front_vehicle_are_named_by_the_vehicle_id(fast: bool) -> None:
    env = OccludedIntersectionEnv(scenario="merging", sigma_d=1.0, sigma_v=2.0, p_new=0.7,
                                  fast_scene=fast)
    rng = random.Random(1)
    named = fronts = 0
    for seed in range(620, 624):
        _, info = env.reset(seed=seed)
        for _ in range(120):
            truth, front_truth = env.scene_truth()
            for lane, vehicles in zip(info["measured_scene"].lanes, truth, strict=True):
                for track, veh in zip(lane.tracks, vehicles, strict=True):
                    assert track.id == veh.vid
                    named += 1
            if front_truth is not None:
                assert info["measured_scene"].front.id == front_truth.vid
                fronts += 1
            ok = [i for i, m in enumerate(info["safe_actions"]) if m]
            *_, term, trunc, info = env.step(rng.choice(ok) if ok else -5.0)
            if term or trunc:
                break
    assert named > 100 and fronts > 10
