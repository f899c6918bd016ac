"""highway-env ``intersection-v0`` with and without the shield, on the same seeds.

    python -m examples.highway --episodes 20 --seed 0 [--policy faster|idle|random] [--duration 13]

Runs ``--policy`` (a policy of ``intersection-v0``'s own action space: always FASTER, always IDLE,
or uniformly random meta actions) through :class:`rl_adapters.highway.HighwayIntersectionShield`
twice per seed, shielded and unshielded, and prints goals (the ego arrived), crashes with
vehicles the shield models, crashes from behind (followers: outside the shield's model),
interferences (decisions whose proposal was not PSA: replaced when shielded, executed when not)
and unverified emergencies. The world's ego is moved only through highway-env's actuator (held
accelerations from :func:`shield.held_acceleration.substep_commands`). ``--json`` writes the
episode records. Needs the ``highway`` extra.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np


def make_policy(name: str, seed: int) -> Any:
    if name == "faster":
        return lambda obs: 2
    if name == "idle":
        return lambda obs: 1
    rng = np.random.default_rng(seed)
    return lambda obs: int(rng.integers(3))


def run(episodes: int, seed: int, policy: str, duration: float, progress: bool = True) -> dict[str, Any]:
    from rl_adapters.highway import HighwayIntersectionShield, run_episode

    out: dict[str, Any] = {}
    for shielded in (True, False):
        env = HighwayIntersectionShield(shielded=shielded, config={"duration": duration})
        records = []
        t0 = time.monotonic()
        for i in range(episodes):
            records.append(run_episode(env, make_policy(policy, seed + i), seed + i))
            if progress:
                print(
                    f"\r{'shielded' if shielded else 'unshielded'}: {i + 1}/{episodes}",
                    end="",
                    file=sys.stderr,
                )
        if progress:
            print(file=sys.stderr)
        env.close()
        out["shielded" if shielded else "unshielded"] = {
            "episodes": episodes,
            "goals": sum(r["goal"] for r in records),
            "crashes": sum(r["crash"] for r in records),
            "follower_crashes": sum(r["follower_crash"] for r in records),
            "interferences": sum(r["interferences"] for r in records),
            "unverified": sum(r["unverified"] for r in records),
            "decisions": sum(r["steps"] for r in records),
            "wall_s": time.monotonic() - t0,
            "records": records,
        }
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m examples.highway", description="intersection-v0 behind the shield"
    )
    p.add_argument("--episodes", type=int, default=10)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--policy", choices=("faster", "idle", "random"), default="faster")
    p.add_argument("--duration", type=float, default=13.0, help="episode length [s] (intersection-v0: 13)")
    p.add_argument("--json", type=Path, default=None)
    p.add_argument("--no-progress", action="store_true")
    args = p.parse_args(argv)
    if args.episodes < 1:
        p.error("--episodes must be >= 1")
    warnings.filterwarnings("ignore", message=".*intersection-v0 is out of date.*")
    res = run(args.episodes, args.seed, args.policy, args.duration, not args.no_progress)
    print(
        f"intersection-v0, policy {args.policy!r}, {args.episodes} episodes from seed {args.seed}, "
        f"duration {args.duration:g} s"
    )
    head = ("goals", "crashes", "followers", "interferences", "unverified", "decisions", "decisions/s")
    print(f"{'':<11} " + " ".join(f"{h:>13}" for h in head))
    for name, r in res.items():
        keys = ("goals", "crashes", "follower_crashes", "interferences", "unverified", "decisions")
        row = [str(r[k]) for k in keys] + [f"{r['decisions'] / r['wall_s']:.1f}"]  # wall: env + shield
        print(f"{name:<11} " + " ".join(f"{x:>13}" for x in row))
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(res, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
