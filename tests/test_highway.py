"""rl_adapters.highway: intersection-v0 behind the shield (issue 14, item 3). The world's ego is
moved only through highway-env's actuator and ends every decision step where the shield
predicted; the scenes are valid; the conflicts of the straight route are the expected ones."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

pytest.importorskip("highway_env")

import shield  # noqa: E402
from rl_adapters.highway import HighwayIntersectionShield, run_episode  # noqa: E402
from shield.types import validate_scene  # noqa: E402

warnings.filterwarnings("ignore", message=".*intersection-v0 is out of date.*")


@pytest.fixture(scope="module")
def env():
    e = HighwayIntersectionShield(config={"duration": 6})
    yield e
    e.close()


def test_conflicts_of_the_straight_route(env):
    env.reset(seed=0)
    assert sorted(env.conflicts) == ["1:left", "1:straight", "2:left", "3:left", "3:right", "3:straight"]
    merges = sorted(k for k, c in env.conflicts.items() if c.merge)
    assert merges == ["1:left", "3:right"], "the two routes that join the ego's exit lane are merges"


def test_the_world_ends_every_decision_where_the_shield_predicted(env):
    _, info = env.reset(seed=1)
    ego = env.env.unwrapped.vehicle
    for _ in range(12):
        scene = info["scene"]
        validate_scene(scene, env.config)
        s0, v0 = env.ego_front(), float(ego.speed)
        _, _, term, trunc, info = env.step(2)
        if term or trunc:
            break
        dist, nxt = shield.advance_ego(scene.ego, info["jerk"], env.config.dt, env.config)
        assert env.ego_front() - s0 == pytest.approx(dist, abs=1e-9)
        assert float(ego.speed) == pytest.approx(nxt.v, abs=1e-9)
        assert info["scene"].ego.a == nxt.a  # the controller's acceleration state is the shield's
        assert np.isclose(ego.position[0], 2.0) and v0 >= 0.0  # straight on its lane, never steered


def test_a_shielded_episode_has_no_crash_with_modelled_vehicles(env):
    for seed in (0, 1):
        rec = run_episode(env, lambda obs: 2, seed)
        assert not rec["crash"], rec
        assert rec["unverified"] == 0
