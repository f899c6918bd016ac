"""World calibration runs (docs/calibration.md): the rule-based policy on validation seeds.

    python -m examples.sim.calibrate --sigma-d 0 --p-coop 0.3 --seeds 21,22,23,24 --episodes 60 \\
        [--env '{"spawn_headway": 10.0}'] [--json out.json]

Runs ``examples.evaluate``'s own episodes (``Runner.episode``: episode ``i`` of seed ``S`` is
crossing for even ``i``, merging for odd ``i``, simulator seed ``episode_seed(S, i)``) for every
seed, pools the records of all seeds and prints one line: success share, mean crossing time of
the successful episodes with its standard error and the crossing / merging split, J_int,
unverified steps, collisions, follower contacts, timeouts. The same figures as ``python -m
examples.evaluate --policy rule --seed S`` per seed (it is the same code); pooling gives more
episodes per figure. Seed 0 is the benchmark's and is refused: calibrate on validation seeds only.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np


def run(sigma_d: float, p_coop: float, seeds: list[int], episodes: int, env: dict[str, Any],
        j_emg: float = 5.0) -> dict[str, Any]:
    """The pooled summary (``examples.evaluate.summarize``) plus ``time_se`` / ``time_crossing``
    / ``time_merging`` [s]."""
    from examples.evaluate import EvalSpec, Runner, summarize

    if 0 in seeds:
        raise ValueError("seed 0 is the benchmark's: calibrate on validation seeds only")
    runner = Runner()
    records: list[dict[str, Any]] = []
    spec = None
    for seed in seeds:
        spec = EvalSpec("rule", episodes, seed=seed, sigma_d=sigma_d, p_coop=p_coop, env=tuple(env.items()),
                        j_emg=j_emg)
        records += [runner.episode(spec, i) for i in range(episodes)]
    assert spec is not None
    out = summarize(spec, records)
    ok = [r for r in records if r["goal"]]
    times = [r["time"] for r in ok]
    out["seeds"] = seeds
    out["time_se"] = float(np.std(times, ddof=1) / np.sqrt(len(times))) if len(times) > 1 else None
    for scenario in ("crossing", "merging"):
        t = [r["time"] for r in ok if r["scenario"] == scenario]
        out[f"time_{scenario}"] = float(np.mean(t)) if t else None
    return out


def line(s: dict[str, Any]) -> str:
    def f(x: float | None, fmt: str = ".2f") -> str:
        return "n/a" if x is None else format(x, fmt)

    return (f"n={s['episodes']} success {100 * s['success_rate']:.1f} % time {f(s['crossing_time'])} "
            f"+- {f(s['time_se'])} s (crossing {f(s['time_crossing'])}, merging {f(s['time_merging'])}) "
            f"J_int {s['j_interference']:.1f} unverified {s['unverified_steps']} "
            f"collisions {s['collisions']} follower contacts {s['follower_contacts']} "
            f"timeouts {s['timeouts']}")


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--sigma-d", type=float, default=0.0)
    p.add_argument("--p-coop", type=float, default=0.3)
    p.add_argument("--seeds", default="21,22,23,24", help="comma-separated validation seeds (not 0)")
    p.add_argument("--episodes", type=int, default=60, help="episodes per seed")
    p.add_argument("--env", type=json.loads, default={}, help="JSON WorldParams overrides")
    p.add_argument("--jerk-limit", type=float, default=5.0)
    p.add_argument("--json", type=Path, default=None)
    a = p.parse_args(argv)
    seeds = [int(x) for x in a.seeds.split(",") if x.strip()]
    t0 = time.perf_counter()
    try:
        s = run(a.sigma_d, a.p_coop, seeds, a.episodes, a.env, a.jerk_limit)
    except ValueError as exc:
        sys.exit(f"error: {exc}")
    print(f"sigma_d={a.sigma_d} p_coop={a.p_coop} seeds={a.seeds} env={json.dumps(a.env)}: {line(s)} "
          f"[{time.perf_counter() - t0:.0f} s]")
    if a.json is not None:
        a.json.write_text(json.dumps({k: v for k, v in s.items() if k != "records"}, indent=1))


if __name__ == "__main__":
    main()
