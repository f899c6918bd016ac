"""This tree's simulator and tracker against another checkout's, interleaved in one process (the
ratios a shared, noisy machine cannot blur: both sides run in the same rounds on the same
episodes).

    python benchmarks/bench_ab_sim.py --base DIR [--rounds 9] [--steps 10000] [--seed 0]

``DIR`` is a checkout (e.g. ``git worktree add /tmp/base <rev>``); its ``examples/sim`` and
``shield`` packages are copied to a scratch directory as ``sim_base`` and ``shield_base`` (the
copy of the simulator imports the copy of the shield) and imported beside this tree's.

The episodes are ``bench_env.py``'s (its driver, this tree: random safe action, the emergency
action when none), replayed on both sides. First both sides must give the same episodes: the
observations' bytes, rewards, end flags, ego states and every vehicle's state, and with the
tracker on the same tracked scenes (``repr``). Timed, CPU per step, each round running base
then this tree:

* ``sim own``: ``bench_env.py``'s pass B (``use_shield=False, policy_mask=False, tracker=False``);
* ``+ tracker``: the same with the tracker on (pass C); the tracker's share is C - B per side.

Prints the minimum and median per side and the median of the per-round ratios (this / base).
"""

from __future__ import annotations

import argparse
import hashlib
import importlib
import re
import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_ab import print_ratios  # noqa: E402
from bench_env import Episodes, all_included  # noqa: E402

import examples.sim  # noqa: E402

_SHIELD_IMPORT = re.compile(r"^(import shield$|from shield(\.\w+)* import)", re.MULTILINE)


def load_base(root: Path) -> Any:
    """``root``'s simulator as ``sim_base``, importing ``root``'s shield as ``shield_base``."""
    scratch = Path(tempfile.mkdtemp(prefix="sim-ab-"))
    shutil.copytree(root / "shield", scratch / "shield_base")
    shutil.copytree(root / "examples" / "sim", scratch / "sim_base")
    for f in (scratch / "sim_base").glob("*.py"):
        text = f.read_text()
        text = _SHIELD_IMPORT.sub(
            lambda m: "import shield_base as shield" if m.group(0) == "import shield"
            else m.group(0).replace("from shield", "from shield_base", 1), text)
        f.write_text(text)
    sys.path.insert(0, str(scratch))
    return importlib.import_module("sim_base")


def digest(sim: Any, episodes: Episodes, tracker: bool) -> str:
    """sha256 of the replayed episodes (see module docstring)."""
    env = sim.OccludedIntersectionEnv(use_shield=False, policy_mask=False, tracker=tracker)
    h = hashlib.sha256()
    for seed, actions in episodes:
        obs, info = env.reset(seed=seed)
        for a in actions:
            for k in sorted(obs):
                h.update(obs[k].tobytes())
            world = [[(v.vid, v.u, v.v, v.acc) for v in lane] for lane in env.vehicles()]
            h.update(repr((env.ego_state(), world, info["scene"] if tracker else None)).encode())
            obs, r, term, trunc, info = env.step(a)
            h.update(repr((r, term, trunc)).encode())
    return h.hexdigest()


def cpu_per_step(sim: Any, episodes: Episodes, tracker: bool) -> float:
    """CPU time [us] per step of replaying ``episodes`` (resets included)."""
    env = sim.OccludedIntersectionEnv(use_shield=False, policy_mask=False, tracker=tracker)
    steps = 0
    t = time.process_time()
    for seed, actions in episodes:
        env.reset(seed=seed)
        for a in actions:
            env.step(a)
            steps += 1
    return (time.process_time() - t) / steps * 1e6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--base", type=Path, required=True)
    ap.add_argument("--rounds", type=int, default=9)
    ap.add_argument("--steps", type=int, default=10_000)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    base = load_base(args.base.resolve())
    episodes, _ = all_included(args.steps, args.seed)
    n = sum(len(a) for _, a in episodes)
    for tracker in (False, True):
        same = digest(base, episodes, tracker) == digest(examples.sim, episodes, tracker)
        print(f"episodes (tracker={tracker}): {'identical' if same else 'DIFFER'} on both sides ({n} steps)")
    rows: dict[str, list[float]] = {k: [] for k in ("b_b", "b", "c_b", "c")}
    for _ in range(args.rounds):
        rows["b_b"].append(cpu_per_step(base, episodes, False))
        rows["b"].append(cpu_per_step(examples.sim, episodes, False))
        rows["c_b"].append(cpu_per_step(base, episodes, True))
        rows["c"].append(cpu_per_step(examples.sim, episodes, True))
    rows["t_b"] = [c - b for b, c in zip(rows["b_b"], rows["c_b"], strict=True)]
    rows["t"] = [c - b for b, c in zip(rows["b"], rows["c"], strict=True)]
    print_ratios(rows, (("b", "sim own"), ("c", "sim own + tracker"), ("t", "tracker (C - B)")), "us/step")


if __name__ == "__main__":
    main()
