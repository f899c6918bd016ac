"""This tree's verifier against another checkout's, interleaved in one process (ratios that a
shared, noisy machine cannot blur: both sides run in the same rounds on the same scenes).

    python benchmarks/bench_ab.py --base DIR [--rounds 9] [--steps 5000] [--scenes 3000]

``DIR`` is a checkout (e.g. ``git worktree add /tmp/base <rev>``); its ``shield`` package is
copied to a scratch directory as ``shield_base`` and imported beside this tree's ``shield``.
Timed, CPU per scene, each round running base then this tree:

* ``safe_actions`` on ``bench_shield.random_scene``'s standard scenes;
* both masks of the simulator on the tracked scenes of ``--steps`` steps of ``bench_env.py``'s
  episodes (random safe action, the emergency action when none): this tree's ``safe_actions_under(scene,
  (shield_config, policy_config))``, or two ``safe_actions`` calls where ``DIR`` has no
  ``safe_actions_under``; the base side always makes what ``DIR``'s API offers.

Prints the minimum and median per side and the median of the per-round ratios (this / base).
The verdicts of both sides are compared on every scene first (they must be equal).
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import random
import shutil
import statistics
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_env import all_included  # noqa: E402
from bench_shield import random_scene  # noqa: E402

import shield  # noqa: E402
from examples.sim import OccludedIntersectionEnv  # noqa: E402


def load_base(root: Path) -> Any:
    """``root``'s shield package, imported as ``shield_base`` (its imports are relative)."""
    scratch = Path(tempfile.mkdtemp(prefix="shield-ab-"))
    shutil.copytree(root / "shield", scratch / "shield_base")
    sys.path.insert(0, str(scratch))
    return importlib.import_module("shield_base")


def sim_scenes(n_steps: int, seed: int) -> tuple[list[shield.Scene], shield.Config, shield.Config]:
    """The tracked scenes of bench_env.py's episodes (its driver, replayed: the world does not
    depend on what is perceived, so the scenes are the ones it checked)."""
    episodes, _ = all_included(n_steps, seed)
    env = OccludedIntersectionEnv()
    scenes: list[shield.Scene] = []
    for episode_seed, actions in episodes:
        _, info = env.reset(seed=episode_seed)
        for a in actions:
            scenes.append(info["scene"])
            _, _, _, _, info = env.step(a)
    return scenes, env.shield_config, env.policy_config


def cpu_per_item(f: Callable[[Any], object], items: list[Any]) -> float:
    """CPU time [us] per item of ``f`` over ``items``."""
    t = time.process_time()
    for x in items:
        f(x)
    return (time.process_time() - t) / len(items) * 1e6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--base", type=Path, required=True)
    ap.add_argument("--rounds", type=int, default=9)
    ap.add_argument("--steps", type=int, default=5000)
    ap.add_argument("--scenes", type=int, default=3000)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    base = load_base(args.base.resolve())

    def to_base(sc: shield.Scene) -> Any:
        return base.Scene.from_dict(sc.to_dict())

    def config_to_base(c: shield.Config) -> Any:
        return base.Config(**{f.name: getattr(c, f.name) for f in dataclasses.fields(c)})

    rng = random.Random(args.seed)
    std = [random_scene(rng) for _ in range(args.scenes)]
    std_b = [to_base(s) for s in std]
    cfg, cfg_b = shield.Config(), base.Config()
    sim, sc, pc = sim_scenes(args.steps, args.seed)
    sim_b = [to_base(s) for s in sim]
    sc_b, pc_b = config_to_base(sc), config_to_base(pc)
    base_under = getattr(base, "safe_actions_under", None)

    def masks(s: shield.Scene) -> object:
        return shield.safe_actions_under(s, (sc, pc))

    def masks_b(s: Any) -> object:
        if base_under is not None:
            return base_under(s, (sc_b, pc_b))
        return base.safe_actions(s, sc_b), base.safe_actions(s, pc_b)

    differ = 0
    for a, b in zip(std, std_b, strict=True):
        differ += shield.safe_actions(a, cfg) != base.safe_actions(b, cfg_b)
    differ += sum(masks(a) != masks_b(b) for a, b in zip(sim, sim_b, strict=True))
    print(f"verdicts: {differ} of {len(std) + len(sim)} scenes differ between the two trees")
    rows: dict[str, list[float]] = {k: [] for k in ("std_b", "std", "sim_b", "sim")}
    for _ in range(args.rounds):
        rows["std_b"].append(cpu_per_item(lambda s: base.safe_actions(s, cfg_b), std_b))
        rows["std"].append(cpu_per_item(lambda s: shield.safe_actions(s, cfg), std))
        rows["sim_b"].append(cpu_per_item(masks_b, sim_b))
        rows["sim"].append(cpu_per_item(masks, sim))
    names = (("std", "safe_actions, standard scenes"), ("sim", "both masks, simulator scenes"))
    print_ratios(rows, names, "us")


def print_ratios(rows: dict[str, list[float]], names: Sequence[tuple[str, str]], unit: str) -> None:
    """One line per ``(key, name)``: the base's rounds ``rows[key + "_b"]`` and this tree's
    ``rows[key]`` (min, median) and the median of the per-round ratios (this / base)."""
    for key, name in names:
        b, m = rows[key + "_b"], rows[key]
        ratio = statistics.median(y / x for x, y in zip(b, m, strict=True))
        print(f"{name}: base min {min(b):.1f} median {statistics.median(b):.1f} {unit} | "
              f"this tree min {min(m):.1f} median {statistics.median(m):.1f} {unit} | "
              f"median of per-round ratios {ratio:.3f}")


if __name__ == "__main__":
    main()
