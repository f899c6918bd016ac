"""Closed loop: a random choice among the shield's safe actions (else its emergency action).

Every scene is sound for its own step (the truth lies in its boxes or beyond its
``visible_until``), so a verified step never ends in a collision with a modelled vehicle, at any
noise level. With noise-free perception the episodes whose steps were all verified must also keep
DESIGN.md's margins: every vehicle reaching a zone after the ego entered it arrives more than
``sg_t`` after the ego's rear has left it, and the true gap to the front vehicle stays above
``sg_d`` at every instant. (Without a tracker, visibility that shrinks, e.g. a box beside the
ego's front that hides the lane behind once the front is past the road, can leave a step with no
PSA jerk: the fallback then counts as unverified.)
"""

from __future__ import annotations

import dataclasses
import random

import pytest

import shield
from examples.sim import OccludedIntersectionEnv


def _run(seeds: range, **params: object) -> dict[str, float]:
    env = OccludedIntersectionEnv(**params)
    cfg = env.shield_config
    rng = random.Random(seeds.start)
    stats = {"steps": 0, "episodes": 0, "goals": 0, "emergencies": 0, "unverified": 0,
             "collisions_after_verified": 0, "collisions": 0, "min_headway": float("inf"),
             "min_front_gap": float("inf"), "zone_passages": 0, "merging": 0}
    for seed in seeds:
        obs, info = env.reset(seed=seed)
        assert shield.is_safe_state(info["scene"], cfg)  # the start is a PSS
        # ... even for the policy's own jerk range, and some action of A is PSA there
        assert shield.is_safe_state(info["scene"], dataclasses.replace(cfg, j_emg=1.5))
        assert shield.safe_actions(info["scene"], cfg) and info["safe_actions"].any()
        assert info["policy_safe_actions"].any()  # the policy's own mask is not empty either
        all_verified = True
        while True:
            ok = [i for i, m in enumerate(info["safe_actions"]) if m]
            if ok:
                action: int | float = rng.choice(ok)
            else:
                em = shield.emergency_action(info["scene"], cfg)
                action = float(em.jerk)
                stats["emergencies"] += 1
                stats["unverified"] += not em.verified
            obs, _, term, trunc, info = env.step(action)
            stats["steps"] += 1
            all_verified &= bool(info["verified"])
            if info["collision"]:
                stats["collisions"] += 1
                stats["collisions_after_verified"] += bool(info["verified"])
            if term or trunc:
                break
        stats["episodes"] += 1
        stats["goals"] += info["goal"]
        stats["merging"] += info["scenario"] == "merging"
        if all_verified:
            log = env.log
            for z in range(len(env.geo.lanes)):
                hw = log.headways(z)
                stats["zone_passages"] += log.ego_exit[z] < float("inf")
                if hw:
                    stats["min_headway"] = min(stats["min_headway"], min(hw))
            stats["min_front_gap"] = min(stats["min_front_gap"], log.min_front_gap)
    return stats


@pytest.mark.parametrize("chunk", range(2))
def test_no_collision_after_verified_steps_without_noise(chunk: int) -> None:
    # 14 seeds a chunk: traffic is sparser since the calibration (docs/calibration.md)
    st = _run(range(100 + 14 * chunk, 114 + 14 * chunk), sigma_d=0.0, sigma_v=0.0)
    assert st["collisions_after_verified"] == 0
    assert st["collisions"] == 0
    # the margins of DESIGN.md item 3 (not only the absence of contact)
    assert st["min_headway"] > 0.5
    assert st["min_front_gap"] > 0.5
    # the test saw something: crossings of zones, merges, goals
    assert st["steps"] > 600 and st["zone_passages"] >= 5 and st["goals"] >= 2 and st["merging"] >= 2


def test_with_noise_the_tracker_keeps_a_psa_jerk_and_the_margins() -> None:
    """Fresh noise at every step, through the env's shield.Tracker (the default): stable ids, a
    world inside H, so a run from a PSA start never meets a step without a PSA jerk (DESIGN.md,
    "Tracking across steps"), and the margins of item 3 hold."""
    st = _run(range(300, 320), sigma_d=1.0, sigma_v=2.0, p_coop=0.7)
    assert st["unverified"] == 0
    assert st["collisions"] == 0
    assert st["min_headway"] > 0.5
    assert st["min_front_gap"] > 0.5
    assert st["steps"] > 600 and st["emergencies"] > 10 and st["zone_passages"] >= 5


def test_without_the_tracker_noise_leaves_steps_with_no_psa_jerk() -> None:
    """The broken variant the test above must tell apart: raw measurements (tracker=False) at
    the same noise. Fresh boxes reach outside what the last ones could reach, some steps have
    no PSA jerk (unverified fallback), and still a verified step never ends in a collision."""
    st = _run(range(300, 320), sigma_d=1.0, sigma_v=2.0, p_coop=0.7, tracker=False)
    assert st["unverified"] > 0
    assert st["collisions_after_verified"] == 0
