"""Model selection: pick the shipped checkpoint among a training run's snapshots on validation
scenarios that neither training nor the benchmark uses.

    python -m examples.select --agent iqn --run runs/iqn-ship --out checkpoints/iqn
    python -m examples.select --agent dqn --run runs/dqn-a --run runs/dqn-b --out checkpoints/dqn

Why: a Q-learning run on this simulator does not improve monotonically (late in a run the
greedy policy can drift into waiting until the time limit; see README, "Training"). So every
``--snapshot-every`` model of each ``--run`` (several runs: seeds or a hyperparameter choice made
on the same validation scenarios; and ``final/`` when it is not a snapshot) is evaluated behind
the shield in evaluation mode on ``--episodes`` scenarios of the random-configuration set of VI-B
(``sigma_d`` in {0, 1, 2}, ``p_coop`` in {0.1, 0.4, 0.7}), seeded with ``--seed`` (default 100,
the validation seed that training's periodic evaluation uses too; the benchmark uses seed 0,
training episodes their own seeds), for IQN at each of ``--alphas``; the episodes and metrics
are those of ``examples.evaluate`` (one evaluator). The score is the mean success rate over those
alphas; ties go to the shorter mean crossing time. The chosen snapshot is copied to ``--out``
with ``selection.json`` beside it (every candidate's figures, the seed, the command and the git
revision), so the shipped checkpoint says how it was chosen.
"""

from __future__ import annotations

import argparse
import csv
import json
import shutil
import sys
from pathlib import Path
from typing import Any

from examples.agents.checkpoint import git_revision
from examples.evaluate import BENCHMARK_SEED, VALIDATION_ALPHAS, VALIDATION_SEED, EvalSpec, run_many
from shield.types import json_safe


def candidates(run: Path) -> list[Path]:
    """The run's snapshots in step order, then ``final/``."""
    snaps = sorted((run / "snapshots").glob("step-*"), key=lambda p: int(p.name.split("-")[1]))
    final = run / "final"
    if not (final / "meta.json").exists():
        return snaps
    step = json.loads((final / "meta.json").read_text())["step"]
    return snaps if any(p.name == f"step-{step}" for p in snaps) else [*snaps, final]


SCORED = ("success_rate", "crossing_time", "j_interference", "mean_abs_jerk", "timeouts", "unverified_steps")


def training_eval(
    run: Path,
    cand: Path,
    agent: str,
    alphas: tuple[float, ...],
    *,
    episodes: int,
    seed: int,
    env: dict[str, Any],
) -> list[dict[str, Any]] | None:
    """The rows of ``run/eval.csv`` that are this candidate's validation figures, or ``None``.

    Training evaluates the online network at step N with ``examples.evaluate`` and then writes
    the step-N snapshot, with no update in between (``train.py``), so when the run's evaluation
    spec equals the one asked for here (seed, episodes, WorldParams overrides, j_emg = 5, the
    alphas) its rows are the figures a fresh evaluation of the snapshot gives (deterministic
    greedy episodes; CSV values to 6 significant digits). ``tests/test_rl_train.py`` measures the
    equality."""
    meta = json.loads((cand / "meta.json").read_text())
    spec = meta.get("run") or {}
    if (
        spec.get("eval_seed") != seed
        or spec.get("eval_episodes") != episodes
        or (spec.get("eval_env_kwargs") or {}) != env
        or float(spec.get("eval_j_emg", float("nan"))) != 5.0
        or not (run / "eval.csv").is_file()
    ):
        return None
    with (run / "eval.csv").open(newline="") as f:
        rows = [r for r in csv.DictReader(f) if r["step"] == str(meta["step"]) and r["policy"] == agent]
    out = []
    for a in alphas:
        hit = [r for r in rows if r["alpha"] and abs(float(r["alpha"]) - a) < 1e-9]
        if len(hit) != 1:
            return None
        r = hit[0]
        out.append(
            {
                "success_rate": float(r["success_rate"]),
                "crossing_time": float(r["crossing_time"]) if r["crossing_time"] else None,
                "j_interference": float(r["j_interference"]),
                "mean_abs_jerk": float(r["mean_abs_jerk"]),
                "timeouts": int(float(r["timeouts"])),
                "unverified_steps": int(float(r["unverified_steps"])),
            }
        )
    return out


def score(results: list[dict[str, Any]]) -> tuple[float, float | None]:
    """(mean success rate, mean crossing time [s]; ``None`` if no episode reached the goal)."""
    success = sum(r["success_rate"] for r in results) / len(results)
    times = [r["crossing_time"] for r in results if r["crossing_time"] is not None]
    return success, sum(times) / len(times) if times else None


def _rank(row: dict[str, Any]) -> tuple[float, float]:
    """Larger is better: success first, then the shorter time (never crossing = slowest)."""
    t = row["score_time"]
    return row["score_success"], -(float("inf") if t is None else t)


def select(
    agent: str,
    runs: list[Path],
    *,
    episodes: int,
    seed: int,
    alphas: tuple[float, ...],
    workers: int | None,
    progress: bool,
    env: dict[str, Any] | None = None,
    reuse_training_eval: bool = False,
) -> dict[str, Any]:
    pairs = [(run, c) for run in runs for c in candidates(run)]
    cands = [c for _, c in pairs]
    if not cands:
        raise SystemExit(f"{runs}: no snapshots/step-* or final/ checkpoint to select from")
    alphas = alphas if agent == "iqn" else (1.0,)
    reused = {
        c: training_eval(run, c, agent, alphas, episodes=episodes, seed=seed, env=env or {})
        if reuse_training_eval
        else None
        for run, c in pairs
    }
    todo = [c for c in cands if reused[c] is None]
    specs = [
        EvalSpec(agent, episodes, seed=seed, checkpoint=str(c), alpha=a, env=env or {})
        for c in todo
        for a in alphas
    ]
    fresh = run_many(specs, workers=workers, progress=progress, desc=f"select {agent}") if specs else []
    per_cand = {c: fresh[i * len(alphas) : (i + 1) * len(alphas)] for i, c in enumerate(todo)}
    table = []
    for c in cands:
        rs = reused[c] or per_cand[c]
        success, mean_time = score(rs)
        table.append(
            {
                "candidate": str(c),
                "source": "evaluated" if reused[c] is None else "training eval.csv",
                "step": json.loads((c / "meta.json").read_text())["step"],
                "score_success": success,
                "score_time": mean_time,
                "per_alpha": [
                    {
                        "alpha": a,
                        "success_rate": r["success_rate"],
                        "crossing_time": r["crossing_time"],
                        "j_interference": r["j_interference"],
                        "mean_abs_jerk": r["mean_abs_jerk"],
                        "timeouts": r["timeouts"],
                        "unverified_steps": r["unverified_steps"],
                    }
                    for a, r in zip(alphas, rs, strict=True)
                ],
            }
        )
    best = max(range(len(table)), key=lambda i: _rank(table[i]))
    return {
        "agent": agent,
        "seed": seed,
        "episodes": episodes,
        "alphas": list(alphas),
        "chosen": best,
        "candidates": table,
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m examples.select", description=__doc__.split("\n\n")[0])
    p.add_argument("--agent", choices=("iqn", "dqn"), required=True)
    p.add_argument(
        "--run",
        type=Path,
        action="append",
        required=True,
        help="an examples.train output directory (repeatable)",
    )
    p.add_argument("--out", type=Path, required=True, help="where the chosen checkpoint is copied")
    p.add_argument("--episodes", type=int, default=30)
    p.add_argument("--seed", type=int, default=VALIDATION_SEED)
    p.add_argument(
        "--alphas", type=lambda s: tuple(float(x) for x in s.split(",")), default=VALIDATION_ALPHAS
    )
    p.add_argument("--workers", type=int, default=None)
    p.add_argument("--env", type=json.loads, default=None, help="JSON WorldParams overrides (tests)")
    p.add_argument(
        "--reuse-training-eval",
        action="store_true",
        help="take a snapshot's figures from its run's eval.csv when training evaluated it on the same spec",
    )
    p.add_argument("--no-progress", action="store_true")
    args = p.parse_args(argv)
    if args.seed == BENCHMARK_SEED:
        raise SystemExit("--seed 0 is the benchmark's seed: select on other scenarios")
    sel = select(
        args.agent,
        args.run,
        episodes=args.episodes,
        seed=args.seed,
        alphas=args.alphas,
        workers=args.workers,
        progress=not args.no_progress,
        env=args.env,
        reuse_training_eval=args.reuse_training_eval,
    )
    sel["command"] = [sys.executable, "-m", "examples.select", *(argv if argv is not None else sys.argv[1:])]
    sel["revision"] = git_revision()
    chosen = Path(sel["candidates"][sel["chosen"]]["candidate"])
    for c in sel["candidates"]:
        mark = "*" if c["candidate"] == str(chosen) else " "
        t = "-" if c["score_time"] is None else f"{c['score_time']:.1f}"
        print(f"{mark} {c['candidate']:<40} success {c['score_success']:.2f}  time {t} s")
    if args.out.exists():
        shutil.rmtree(args.out)
    shutil.copytree(chosen, args.out)
    (args.out / "selection.json").write_text(
        json.dumps(json_safe(sel), indent=2, default=str, allow_nan=False) + "\n"
    )
    print(f"copied {chosen} to {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
