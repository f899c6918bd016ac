"""Cost of ``shield.emergency_action`` on the simulator's emergency scenes, in ``safe_actions`` calls.

    python benchmarks/bench_emergency.py [--steps 20000] [--seed 0] [--repeats 3] [--root DIR] [--top 10]

The scenes are those on which ``benchmarks/bench_env.py`` (same ``--steps`` and ``--seed``) calls
``emergency_action``: episodes of the occluded-intersection simulator with a random safe action,
and the emergency action whenever no action is safe. Per scene: the best of ``--repeats`` timings
of ``emergency_action`` divided by the best of ``--repeats`` timings of ``safe_actions`` on the
same scene (a ratio within one run: robust on a loaded machine), and how many times the verifier
decided a jerk (``verifier._evaluate``: one per PSA check; ``safe_actions`` makes three). Printed:
the median, p90 and worst ratio, the mean CPU time per call, and how the calls ended (a PSA jerk,
the float-drift continuation, the unverified fallback), then how many scenes cost 0-5, 5-10, ...
calls and the ``--top`` costliest (index of the emergency call in the run, cost, PSA checks, the
jerk). ``--root`` imports ``shield`` from another checkout (to measure a baseline with the same
scenes and the same script).

``--boundary N`` measures instead ``N`` scenes of ``tests/emergency_oracle.boundary_scenes(1000 +
seed, N)``, each with its own config: the scenes ``tests/test_emergency_search.py`` compares with
the scan of the grid, built with a margin within 0 to 1e-3 of its threshold, where the
certificates' bands leave the most to single checks (the search's worst case off the simulator).
"""

from __future__ import annotations

import argparse
import random
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _args() -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=20_000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--root", type=Path, default=ROOT, help="checkout to import shield from")
    ap.add_argument("--top", type=int, default=10, help="how many of the costliest scenes to list")
    ap.add_argument("--boundary", type=int, default=0, help="measure N boundary scenes of the tests instead")
    return ap.parse_args()


def emergency_scenes(n_steps: int, seed: int) -> list[object]:
    """The scenes on which bench_env.py's shield pass asks for an emergency action."""
    import shield
    from examples.sim import OccludedIntersectionEnv

    env = OccludedIntersectionEnv(use_shield=True)
    rng = random.Random(seed)
    steps = ep = 0
    out = []
    while steps < n_steps:
        _, info = env.reset(seed=seed * 100_000 + ep)
        while True:
            ok = [i for i, m in enumerate(info["safe_actions"]) if m]
            if ok:
                a: int | float = rng.choice(ok)
            else:
                out.append(info["scene"])
                a = float(shield.emergency_action(info["scene"], env.shield_config).jerk)
            _, _, term, trunc, info = env.step(a)
            steps += 1
            if term or trunc:
                break
        ep += 1
    return out


def best(fn: object, repeats: int) -> float:
    clock = time.process_time_ns
    times = []
    for _ in range(repeats):
        t0 = clock()
        fn()  # type: ignore[operator]
        times.append(clock() - t0)
    return min(times) / 1e9


def main() -> None:
    args = _args()
    sys.path.insert(0, str(args.root.resolve()))
    sys.path.insert(1, str(ROOT))  # examples/ (the simulator) when --root lacks it
    import shield
    from examples.sim import OccludedIntersectionEnv
    from shield import verifier

    if args.boundary:
        sys.path.insert(2, str(ROOT / "tests"))
        from emergency_oracle import boundary_scenes

        pairs = boundary_scenes(1000 + args.seed, args.boundary)
        source = f"{args.boundary} boundary scenes of tests/emergency_oracle.py (seed {1000 + args.seed})"
    else:
        cfg = OccludedIntersectionEnv(use_shield=True).shield_config
        pairs = [(sc, cfg) for sc in emergency_scenes(args.steps, args.seed)]
        source = f"{len(pairs)} emergency scenes of bench_env.py (--steps {args.steps} --seed {args.seed})"
    ratios, evals, cpu, jerks = [], [], [], []
    ends = {"PSA": 0, "drift": 0, "fallback": 0}
    original = verifier._evaluate
    counter = [0]

    def counting(*a: object, **k: object) -> object:
        counter[0] += 1
        return original(*a, **k)  # type: ignore[arg-type]

    for sc, cfg in pairs:
        t_sa = best(lambda: shield.safe_actions(sc, cfg), args.repeats)  # noqa: B023
        t_ea = best(lambda: shield.emergency_action(sc, cfg), args.repeats)  # noqa: B023
        ratios.append(t_ea / t_sa)
        cpu.append(t_ea)
        verifier._evaluate = counting  # type: ignore[assignment]
        counter[0] = 0
        ea = shield.emergency_action(sc, cfg)
        verifier._evaluate = original  # type: ignore[assignment]
        evals.append(counter[0])
        jerks.append(ea.jerk)
        ends["PSA" if ea.reason == "PSA" else ("drift" if ea.verified else "fallback")] += 1
    q = statistics.quantiles(ratios, n=10)
    print(
        f"emergency_action on {source}; shield from {args.root}: cost in safe_actions calls on the same "
        f"scene: median "
        f"{statistics.median(ratios):.1f}, p90 {q[-1]:.1f}, worst {max(ratios):.1f}; "
        f"{1e3 * statistics.mean(cpu):.3f} ms CPU per call "
        f"(mean; median {1e3 * statistics.median(cpu):.3f}); "
        f"PSA checks per call median {statistics.median(evals):.0f}, worst {max(evals)}; "
        f"ended: {ends}"
    )
    bins: dict[int, int] = {}
    for r in ratios:
        bins[5 * int(r // 5)] = bins.get(5 * int(r // 5), 0) + 1
    print("scenes by cost: " + ", ".join(f"{b}-{b + 5}: {n}" for b, n in sorted(bins.items())))
    for i in sorted(range(len(ratios)), key=lambda i: -ratios[i])[: args.top]:
        print(f"  scene {i}: cost {ratios[i]:.1f}, {evals[i]} PSA checks, jerk {jerks[i]:g}")


if __name__ == "__main__":
    main()
