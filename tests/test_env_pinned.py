"""Pinned trajectories: the simulator's episodes, bit for bit, for a few seeds and configurations.

A refactor of the simulator must leave these digests unchanged (same seed -> same episodes). A
deliberate change of the world's behaviour changes them: regenerate with

    PYTHONPATH=. python tests/test_env_pinned.py

and say in the commit message why the episodes changed.

Each digest covers, at every step of one episode driven by a seeded random choice among the safe
actions (a cheap fixed fallback when none is safe, so the pin does not depend on the emergency
search): the whole stacked observation, the reward and end flags, both action masks, the
executed jerk and the verified flag, the ego state, the numbers of the scene handed to the shield
(ids excluded: adding names changes no number) and the true state of every vehicle; at the end the
ground-truth log.
"""

from __future__ import annotations

import hashlib
import random
from typing import Any

import numpy as np
import pytest

from examples.sim import OccludedIntersectionEnv

CASES: dict[str, tuple[dict[str, Any], int]] = {
    "clean-crossing": ({"sigma_d": 0.0, "sigma_v": 0.0, "scenario": "crossing", "p_new": 0.4}, 501),
    "clean-merging": ({"sigma_d": 0.0, "sigma_v": 0.0, "scenario": "merging", "p_new": 0.7}, 502),
    "noisy-merging": ({"sigma_d": 1.0, "sigma_v": 2.0, "scenario": "merging", "p_coop": 0.7}, 503),
    "noisy-crossing": ({"sigma_d": 2.0, "sigma_v": 4.0, "scenario": "crossing", "p_new": 0.7}, 505),
    "drawn": ({}, 504),
    "raw-noisy-merging": ({"sigma_d": 1.0, "sigma_v": 2.0, "scenario": "merging", "p_coop": 0.7,
                           "tracker": False}, 503),
}

PINNED = {
    "clean-crossing": "56a503c908bbe33750d8b1b8253c8568bfc2f44ca0d0dad1bd94055e5e549160",
    "clean-merging": "448f866306d31503bf6cb3bae737c961e92f1ce1cac862a577213fc2575b2bad",
    "drawn": "5f6527f84962148d2f0e85f5241854761af487cb8f78f8d3e5d13efae359d1da",
    "noisy-crossing": "ce9bef7be3261e70dc1d68169c1155ed4e459cedf47a6758225cb08146b7a608",
    "noisy-merging": "5597c312cf0a61e669cc1c2e09e8ea7e83473737e342c49d650f02a9977d7d57",
    "raw-noisy-merging": "625475f929ca4e3e75c845de37457643e75363312346970651f72329a1b3835c",
}


def _scene_numbers(scene: Any) -> tuple:
    ego = (scene.ego.v, scene.ego.a)
    zones = tuple((z.enter, z.exit, z.lane, z.length_on_lane) for z in scene.zones)
    lanes = tuple(
        (ln.id, ln.v_max, ln.visible_until,
         tuple((t.d, t.v, t.sigma_d, t.sigma_v, t.length, t.bounds) for t in ln.tracks))
        for ln in scene.lanes
    )
    f = scene.front
    front = None if f is None else (f.gap, f.v, f.sigma_d, f.sigma_v, getattr(f, "bounds", None))
    return ego, zones, lanes, front


def _policy(rng: random.Random, info: dict) -> int | float:
    ok = [i for i, m in enumerate(info["safe_actions"]) if m]
    if ok:
        return rng.choice(ok)
    inside = any(z.enter <= 0.0 < z.exit for z in info["scene"].zones)
    return 5.0 if inside else -5.0


def trajectory_digest(overrides: dict[str, Any], seed: int, max_steps: int = 150) -> str:
    env = OccludedIntersectionEnv(**overrides)
    rng = random.Random(seed)
    h = hashlib.sha256()

    def put(obs: dict[str, np.ndarray], info: dict, *extra: Any) -> None:
        for k in sorted(obs):
            h.update(k.encode())
            h.update(np.ascontiguousarray(obs[k]).tobytes())
        h.update(np.asarray(info["safe_actions"], bool).tobytes())
        h.update(np.asarray(info["policy_safe_actions"], bool).tobytes())
        world = tuple(tuple((v.vid, v.u, v.v) for v in lane) for lane in env.vehicles())
        h.update(repr((extra, info["jerk"], info["verified"], env.ego_state(),
                       _scene_numbers(info["scene"]), world)).encode())

    obs, info = env.reset(seed=seed)
    put(obs, info)
    for _ in range(max_steps):
        obs, r, term, trunc, info = env.step(_policy(rng, info))
        put(obs, info, r, term, trunc, info["collision"], info["follower_contact"], info["goal"])
        if term or trunc:
            break
    log = env.log
    h.update(repr((log.ego_enter, log.ego_exit, log.arrivals, log.collisions,
                   log.follower_contacts, log.min_front_gap)).encode())
    return h.hexdigest()


@pytest.mark.parametrize("name", sorted(CASES))
def test_pinned_trajectory(name: str) -> None:
    overrides, seed = CASES[name]
    assert trajectory_digest(overrides, seed) == PINNED[name]


# tests/env_fingerprint.py's full fingerprint (every scene's and measured scene's repr, ids
# included; the tracker's state; observations, infos, the true vehicles) of the env with its
# defaults over a few seeds, and the Tracker's outputs on tracker_world histories: a speed-up
# of the simulator or the tracker must leave both unchanged (a new field in a scene type
# changes the reprs: regenerate then, and say why).
FULL_SEEDS = range(8)
FULL_DEFAULTS = "cdde98dcf06cf7432272c8aa3e902d8d2582e3f0b296d9f34d9636fe2230c0e1"
TRACKER_HISTORIES = 25
FULL_TRACKER = "35a7f2c45a0688cdca6d73615d127bde596a9308c4d92189fa18f083aec68991"


def test_the_full_fingerprint_of_the_default_env_is_pinned() -> None:
    import env_fingerprint

    assert env_fingerprint.fingerprint(FULL_SEEDS)[0] == FULL_DEFAULTS


def test_the_trackers_outputs_on_random_histories_are_pinned() -> None:
    import env_fingerprint

    assert env_fingerprint.tracker_fingerprint(TRACKER_HISTORIES)[0] == FULL_TRACKER


if __name__ == "__main__":
    import env_fingerprint

    for name in sorted(CASES):
        print(f'    "{name}": "{trajectory_digest(*CASES[name])}",')
    print(f'FULL_DEFAULTS = "{env_fingerprint.fingerprint(FULL_SEEDS)[0]}"')
    print(f'FULL_TRACKER = "{env_fingerprint.tracker_fingerprint(TRACKER_HISTORIES)[0]}"')
