"""Instructions per call, counted by valgrind's callgrind: a figure no other load on the machine
moves (the same code, inputs and interpreter give the same count within a few thousand
instructions a run, with numpy's BLAS and OpenMP pools held to one thread), for
comparing two revisions where a timing ratio is lost in the noise of a shared machine.

    python benchmarks/bench_instructions.py [--what env|masks|safe_actions] [--n N] [--base DIR]

* ``env``: ``bench_env.py``'s all-included pass (the env with its defaults, a random safe
  action, the emergency action when none, resets included), per step;
* ``masks``: both of the simulator's masks (``safe_actions_under(scene, (shield_config,
  policy_config))``) on the tracked scenes of ``bench_env.py``'s episodes, per scene;
* ``safe_actions``: ``bench_shield.random_scene``'s standard scenes, per call.

Each figure is the count of a run doing ``N`` items less that of the same run doing none
(interpreter start-up, imports and the inputs' construction cancel), with ``PYTHONHASHSEED=0``.
``--base DIR``: the same for another checkout (its own benchmarks and package), and the ratio.
Instructions are not time (a cache miss costs more than an add), but for this pure-Python
code the two move together: use this for before/after, and the timing benchmarks for speed.
Needs ``valgrind`` (on every machine here); a run of ``--n 2000`` for ``env`` takes about a
minute per side.
"""

from __future__ import annotations

import argparse
import os
import random
import re
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def work(what: str, n: int, inputs: int, seed: int) -> None:
    """The measured run (under callgrind): ``n`` items of ``what``, of ``inputs`` made (the
    same inputs for every ``n``, so that making them cancels)."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    sys.path.insert(0, str(ROOT))
    import shield

    if what == "env":
        import bench_env

        bench_env.all_included(n, seed)  # (n = 0: the env made, no step)
    elif what == "masks":
        import bench_ab

        scenes, shield_cfg, policy_cfg = bench_ab.sim_scenes(inputs, seed)
        for scene in scenes[:n]:
            shield.safe_actions_under(scene, (shield_cfg, policy_cfg))
    elif what == "safe_actions":
        from bench_shield import random_scene

        rng = random.Random(seed)
        scenes = [random_scene(rng) for _ in range(inputs)]
        cfg = shield.Config()
        for scene in scenes[:n]:
            shield.safe_actions(scene, cfg)
    else:
        raise SystemExit(f"unknown --what {what!r}")


def count(root: Path, what: str, n: int, inputs: int, seed: int) -> int:
    """Instructions callgrind counts for ``root``'s copy of this script doing ``n`` items."""
    script = root / "benchmarks" / "bench_instructions.py"
    if not script.exists():  # a checkout from before this script: run this one on its tree
        script = Path(__file__).resolve()
    # One BLAS / OpenMP thread: idle pool threads spin, and callgrind counts their spinning,
    # which depends on timing (measured: +-30 M instructions a run with the default pools,
    # +-5 k with one thread, out of 1.6 G)
    threads = {k: "1" for k in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")}
    env = dict(os.environ, PYTHONHASHSEED="0", PYTHONPATH=str(root), BENCH_INSTRUCTIONS_ROOT=str(root))
    env.update(threads)
    cmd = ["valgrind", "--tool=callgrind", "--callgrind-out-file=/dev/null", sys.executable, str(script),
           "--inner", what, str(n), str(inputs), str(seed)]
    out = subprocess.run(cmd, env=env, cwd=root, capture_output=True, text=True, check=True)
    m = re.search(r"Collected : (\d+)", out.stderr)
    if m is None:
        raise SystemExit(f"callgrind printed no count:\n{out.stderr[-2000:]}")
    return int(m.group(1))


def per_item(root: Path, what: str, n: int, seed: int) -> float:
    return (count(root, what, n, n, seed) - count(root, what, 0, n, seed)) / n


def main() -> None:
    if len(sys.argv) > 1 and sys.argv[1] == "--inner":
        global ROOT
        ROOT = Path(os.environ.get("BENCH_INSTRUCTIONS_ROOT", ROOT))
        work(sys.argv[2], int(sys.argv[3]), int(sys.argv[4]), int(sys.argv[5]))
        return
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--what", choices=("env", "masks", "safe_actions"), default="env")
    ap.add_argument("--n", type=int, default=None, help="items (default: 2000 env steps, 300 scenes)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--base", type=Path, default=None, help="another checkout to compare with")
    args = ap.parse_args()
    if shutil.which("valgrind") is None:
        raise SystemExit("valgrind is not installed")
    n = args.n if args.n is not None else (2000 if args.what == "env" else 300)
    unit = "step" if args.what == "env" else "scene"
    here = per_item(ROOT, args.what, n, args.seed)
    print(f"{args.what}: {here:,.0f} instructions per {unit} ({n} {unit}s, seed {args.seed}) in {ROOT}")
    if args.base is not None:
        base = per_item(args.base.resolve(), args.what, n, args.seed)
        print(f"{args.what}: {base:,.0f} instructions per {unit} in {args.base}; "
              f"this / base = {here / base:.4f}")


if __name__ == "__main__":
    main()
