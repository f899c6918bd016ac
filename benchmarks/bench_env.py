"""Throughput of the occluded-intersection simulator (env steps per second, one process).

    python benchmarks/bench_env.py [--steps 20000] [--seed 0]

Pass 1 ("shield on") runs episodes with a random choice among ``info["safe_actions"]`` (the env
calls ``shield.safe_actions`` every step and builds the observation); when no action is safe the
policy asks ``shield.emergency_action``, whose cost is timed and reported apart (it searches a
0.01 m/s^3 grid and is an interference, not a regular step). Pass 2 ("shield off") replays exactly
the same actions with ``use_shield=False``: the same trajectories (the env is deterministic), so
the difference between the passes is the cost of the per-step shield call. Resets are included in
both. Times are wall clock and CPU time of this process (CPU time is steadier on a shared machine).
"""

from __future__ import annotations

import argparse
import random
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import shield  # noqa: E402
from examples.sim import OccludedIntersectionEnv  # noqa: E402


def shield_pass(n_steps: int, seed: int) -> tuple[list[tuple[int, list[int | float]]], dict[str, float]]:
    env = OccludedIntersectionEnv(use_shield=True)
    rng = random.Random(seed)
    episodes: list[tuple[int, list[int | float]]] = []
    steps = n_emg = 0
    t_emg = c_emg = 0.0
    t0, c0 = time.perf_counter(), time.process_time()
    ep = 0
    while steps < n_steps:
        _, info = env.reset(seed=seed * 100_000 + ep)
        actions: list[int | float] = []
        while True:
            ok = [i for i, m in enumerate(info["safe_actions"]) if m]
            if ok:
                a: int | float = rng.choice(ok)
            else:
                te, ce = time.perf_counter(), time.process_time()
                a = float(shield.emergency_action(info["scene"], env.shield_config).jerk)
                t_emg += time.perf_counter() - te
                c_emg += time.process_time() - ce
                n_emg += 1
            actions.append(a)
            _, _, term, trunc, info = env.step(a)
            steps += 1
            if term or trunc:
                break
        episodes.append((seed * 100_000 + ep, actions))
        ep += 1
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return episodes, {"steps": steps, "episodes": ep, "wall": wall, "cpu": cpu, "emergencies": n_emg,
                      "t_emg": t_emg, "c_emg": c_emg}


def replay_pass(episodes: list[tuple[int, list[int | float]]]) -> dict[str, float]:
    env = OccludedIntersectionEnv(use_shield=False)
    steps = 0
    t0, c0 = time.perf_counter(), time.process_time()
    for seed, actions in episodes:
        env.reset(seed=seed)
        for a in actions:
            env.step(a)
            steps += 1
    return {"steps": steps, "wall": time.perf_counter() - t0, "cpu": time.process_time() - c0}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=20_000)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    episodes, a = shield_pass(args.steps, args.seed)
    b = replay_pass(episodes)
    n = a["steps"]
    print(f"{n} steps in {a['episodes']} episodes (random safe action; emergency action when none)")
    print(f"  shield on,  all included          : {n / a['wall']:8.0f} steps/s wall  "
          f"{n / a['cpu']:8.0f} steps/s cpu")
    print(f"  shield on,  excl. emergency search: {n / (a['wall'] - a['t_emg']):8.0f} steps/s wall  "
          f"{n / (a['cpu'] - a['c_emg']):8.0f} steps/s cpu")
    print(f"  shield off (same actions replayed): {b['steps'] / b['wall']:8.0f} steps/s wall  "
          f"{b['steps'] / b['cpu']:8.0f} steps/s cpu")
    per_step_shield = ((a["cpu"] - a["c_emg"]) - b["cpu"]) / n * 1e6
    print(f"  shield.safe_actions per step      : {per_step_shield:8.1f} us cpu")
    if a["emergencies"]:
        print(f"  emergency_action: {a['emergencies']} calls ({100 * a['emergencies'] / n:.1f} % of steps), "
              f"{1e3 * a['c_emg'] / a['emergencies']:.1f} ms cpu each")


if __name__ == "__main__":
    main()
