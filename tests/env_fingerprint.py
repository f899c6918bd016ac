"""A fingerprint of the simulator's behaviour, for refactors that must change nothing.

    PYTHONPATH=. python tests/env_fingerprint.py [--episodes 300] [--first-seed 0]

Runs ``--episodes`` episodes of the env with its defaults (every episode parameter drawn from the
seed, the tracker and both masks on), seeds ``first_seed, first_seed + 1, ...``, driven by a seeded
random choice among the safe actions (now and then a random continuous jerk; a fixed fallback
when none is safe, so the fingerprint does not depend on the emergency search), and hashes at
every step the full ``repr`` of ``info["scene"]`` (the tracker's output, ids included) and of
``info["measured_scene"]``, the observation's bytes, the reward and end flags, every other info
entry, the tracker's ``hidden`` and ``last_inconsistencies``, the ego state and the exact state
of every true vehicle; at the end of each episode the ground-truth log. Prints one sha256 per
run; ``tests/test_env_pinned.py`` pins a short one.
"""

from __future__ import annotations

import argparse
import hashlib
import random
from typing import Any

import numpy as np

from examples.sim import OccludedIntersectionEnv

_INFO_KEYS = ("collision", "follower_contact", "goal", "timeout", "verified", "jerk", "scenario",
              "time", "params", "tracker_inconsistencies")


def _vehicle_state(v: Any) -> tuple:
    return (v.vid, v.u, v.v, v.length, v.v_des, v.coop, v.yield_state, v.yield_t0,
            v.u0, v.v0, v.acc, v.t_stop)


def _action(rng: random.Random, info: dict) -> int | float:
    ok = [i for i, m in enumerate(info["safe_actions"]) if m]
    if ok:
        if rng.random() < 0.05:
            return rng.uniform(-5.0, 5.0)
        return rng.choice(ok)
    inside = any(z.enter <= 0.0 < z.exit for z in info["scene"].zones)
    return 5.0 if inside else -5.0


def _put(h: Any, env: OccludedIntersectionEnv, obs: dict[str, np.ndarray], info: dict,
         *extra: Any) -> None:
    for k in sorted(obs):
        h.update(k.encode())
        h.update(np.ascontiguousarray(obs[k]).tobytes())
    h.update(np.asarray(info["safe_actions"], bool).tobytes())
    pm = info["policy_safe_actions"]
    h.update(b"-" if pm is None else np.asarray(pm, bool).tobytes())
    tr = env.tracker
    truth, front_truth = env.scene_truth()
    h.update(repr((
        extra, info["scene"], info["measured_scene"], tuple(info[k] for k in _INFO_KEYS),
        None if tr is None else (tr.hidden, tr.last_inconsistencies, tr.inconsistencies),
        env.ego_state(), tuple(tuple(_vehicle_state(v) for v in lane) for lane in env.vehicles()),
        tuple(tuple(v.vid for v in lane) for lane in truth),
        None if front_truth is None else front_truth.vid,
    )).encode())


def episode_digest(h: Any, env: OccludedIntersectionEnv, seed: int, max_steps: int = 400) -> int:
    """Feed one episode into ``h``; returns its number of steps."""
    rng = random.Random(seed)
    obs, info = env.reset(seed=seed)
    _put(h, env, obs, info)
    n = 0
    while n < max_steps:
        obs, r, term, trunc, info = env.step(_action(rng, info))
        n += 1
        _put(h, env, obs, info, r, term, trunc)
        if term or trunc:
            break
    log = env.log
    h.update(repr((log.ego_enter, log.ego_exit, log.arrivals, log.collisions,
                   log.follower_contacts, log.min_front_gap)).encode())
    return n


def fingerprint(seeds: range, **env_kwargs: Any) -> tuple[str, int]:
    """sha256 over the episodes of ``seeds`` (one env, as a user runs it) and the step count."""
    env = OccludedIntersectionEnv(**env_kwargs)
    h = hashlib.sha256()
    steps = sum(episode_digest(h, env, s) for s in seeds)
    return h.hexdigest(), steps


def tracker_fingerprint(n_histories: int) -> tuple[str, int]:
    """sha256 of ``shield.Tracker``'s outputs (the returned scene's ``repr``, ``hidden``,
    ``last_inconsistencies``) on the random world histories of ``tests/tracker_world.py``
    (hidden tracks, id switches, front vehicles; configs and knobs drawn from the seed)."""
    import tracker_world as W

    import shield

    h = hashlib.sha256()
    n = 0
    for seed in range(n_histories):
        rng = random.Random(seed)
        config = shield.Config(dt=rng.choice([0.1, 0.25, 0.5, 1.0]), other_a_max=rng.choice([0.5, 1.0, 2.5]),
                               front_b_max=rng.choice([3.0, 10.0]))
        kn = W.Knobs(n_lanes=rng.randint(1, 3), steps=rng.randint(5, 30), spawn=rng.choice([0.1, 0.3, 0.6]),
                     occlude=rng.choice([0.0, 0.15, 0.4]), switch=rng.choice([0.0, 0.3, 1.0]),
                     wide=rng.choice([0.0, 0.2, 0.6]), front=rng.random() < 0.5,
                     dropout=rng.choice([0.0, 0.15, 0.5]))
        tracker = shield.Tracker(config)
        for obs in W.history(seed, config, kn):
            out = tracker.update(obs.scene, obs.jerk)
            h.update(repr((out, tracker.hidden, tracker.last_inconsistencies)).encode())
            n += 1
    return h.hexdigest(), n


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--episodes", type=int, default=300)
    ap.add_argument("--first-seed", type=int, default=0)
    args = ap.parse_args()
    seeds = range(args.first_seed, args.first_seed + args.episodes)
    for name, kw in (("defaults", {}), ("raw (tracker=False)", {"tracker": False}),
                     ("validated constructors (fast_scene=False)", {"fast_scene": False})):
        if name != "defaults":
            seeds = range(args.first_seed, args.first_seed + max(1, args.episodes // 5))
        digest, steps = fingerprint(seeds, **kw)
        print(f"{name}: {len(seeds)} episodes, {steps} steps: {digest}")
    digest, n = tracker_fingerprint(args.episodes)
    print(f"tracker on tracker_world histories: {args.episodes} histories, {n} updates: {digest}")


if __name__ == "__main__":
    main()
