"""Throughput of the occluded-intersection simulator (env steps per second, one process).

    python benchmarks/bench_env.py [--steps 20000] [--seed 0] [--repeat 3]

Pass A, **all included**: the env with its defaults (a ``shield.Tracker`` feeding tracked scenes,
both action masks: ``safe_actions`` with j_emg = 5 and the policy's own mask with j_emg = max |A|)
driven by a random choice among ``info["safe_actions"]``; when no action is safe the driver asks
``shield.emergency_action`` (timed apart as well). Resets are included. The other passes replay
exactly the same actions (the world does not depend on what is perceived, so the trajectories
are the same) to split the cost:

* pass B, **sim own**: ``use_shield=False, policy_mask=False, tracker=False`` (the world,
  perception, observation, contact checks; the start-state check of ``reset`` still calls the
  shield, twice per episode);
* pass C, **+ tracker**: B with the tracker on.

Split per step (CPU time): sim own = B; tracker = C - B; both masks = A - emergency - C;
emergency searches = their own time. Every pass runs ``--repeat`` times; the medians are printed.
Times are CPU time of this process (steadier on a shared machine) and wall clock.
"""

from __future__ import annotations

import argparse
import random
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import shield  # noqa: E402
from examples.sim import OccludedIntersectionEnv  # noqa: E402

Episodes = list[tuple[int, list[int | float]]]


def all_included(n_steps: int, seed: int) -> tuple[Episodes, dict[str, float]]:
    env = OccludedIntersectionEnv()
    rng = random.Random(seed)
    episodes: Episodes = []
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


def replay(episodes: Episodes, **env_kwargs: bool) -> dict[str, float]:
    env = OccludedIntersectionEnv(**env_kwargs)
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
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    runs_a, runs_b, runs_c = [], [], []
    episodes: Episodes = []
    for _ in range(args.repeat):
        episodes, a = all_included(args.steps, args.seed)
        runs_a.append(a)
        runs_b.append(replay(episodes, use_shield=False, policy_mask=False, tracker=False))
        runs_c.append(replay(episodes, use_shield=False, policy_mask=False, tracker=True))

    def med(runs: list[dict[str, float]], key: str) -> float:
        return statistics.median(r[key] for r in runs)

    n = runs_a[0]["steps"]
    assert all(r["steps"] == n for r in runs_a + runs_b + runs_c)
    a_cpu, a_wall = med(runs_a, "cpu"), med(runs_a, "wall")
    e_cpu, e_wall = med(runs_a, "c_emg"), med(runs_a, "t_emg")
    b_cpu, b_wall, c_cpu = med(runs_b, "cpu"), med(runs_b, "wall"), med(runs_c, "cpu")
    n_emg = runs_a[0]["emergencies"]
    print(f"{n} steps in {runs_a[0]['episodes']} episodes (random safe action; emergency action when none), "
          f"medians of {args.repeat} runs")
    print(f"  all included (tracker, both masks, emergency searches): {n / a_wall:8.0f} steps/s wall "
          f"{n / a_cpu:8.0f} steps/s cpu")
    print(f"  all included but the emergency searches              : "
          f"{n / (a_wall - e_wall):8.0f} steps/s wall {n / (a_cpu - e_cpu):8.0f} steps/s cpu")
    print(f"  sim own (same actions replayed, no tracker, no masks): {n / b_wall:8.0f} steps/s wall "
          f"{n / b_cpu:8.0f} steps/s cpu")
    us = 1e6 / n
    print(f"  cpu per step: sim own {b_cpu * us:.1f} us | tracker {(c_cpu - b_cpu) * us:.1f} us | "
          f"both masks {(a_cpu - e_cpu - c_cpu) * us:.1f} us | emergency searches {e_cpu * us:.1f} us")
    if n_emg:
        print(f"  emergency_action: {n_emg} calls ({100 * n_emg / n:.1f} % of steps), "
              f"{1e3 * e_cpu / n_emg:.2f} ms cpu each")


if __name__ == "__main__":
    main()
