"""Benchmark a policy behind the shield (paper, section VI-B), in parallel over episodes.

    python -m examples.evaluate --policy rule --episodes 30 --seed 0 --json out.json
    python -m examples.evaluate --policy iqn --checkpoint checkpoints/iqn --alpha 0.3 \\
        --sigma-d 2 --p-coop 0.7 --episodes 30 --seed 0 --json iqn.json --workers 2

The benchmark. Episode ``i`` of seed ``S`` is a crossing scenario for even ``i`` and a merging
one for odd ``i`` (half and half); the simulator is reset with the seed
:func:`episode_seed` ``(S, i)``, from which it draws the traffic (``p_new``, the desired-speed
``mu`` and ``sigma``), the geometry and occluders, the start state and the noise. Without
``--sigma-d`` / ``--p-coop`` each episode also draws them from the random-configuration set of
VI-B (``sigma_d`` in {0, 1, 2} m, ``p_coop`` in {0.1, 0.4, 0.7}); ``sigma_v = 2 sigma_d``
always. The simulator draws its parameters in a fixed order whatever is fixed, so two runs with
the same seed see the same traffic (paired comparisons across policies, noise levels and jerk
limits).

The policy acts behind :class:`rl_adapters.ShieldWrapper` in ``"eval"`` mode: an action outside
A_PSA is replaced by ``shield.emergency_action`` within ``--jerk-limit`` (``j_emg``, default
5 m/s^3; the RL actions +-1.5 may exceed a small limit). ``rule`` is the rule-based policy (the
fastest PSA action); ``dqn`` acts greedily on Q; ``iqn`` greedily on CVaR_alpha (midpoint taus:
deterministic).

Output (``--json``): ``crossing_time`` [s] (mean over episodes that reached the goal; ``null``
if none did), ``j_interference`` (sum of ``a_emg^2`` over the run / episodes), ``mean_abs_jerk``
[m/s^3] (over all steps), ``success_rate``, ``timeouts``, ``collisions`` (with vehicles the shield
models), ``follower_contacts`` (a vehicle behind ran into the merged ego: outside the shield's
model, reported apart), ``unverified_steps`` (emergency actions without a PSA jerk), confidence
intervals, the jerk histogram (executed jerks, 0.5 m/s^3 bins centred on multiples of 0.5), the
spec and one record per episode. Same seed, same numbers, whatever ``--workers``: every episode
is a deterministic function of its seed and the policy, and the results are assembled in episode
order.

One evaluator. Training's periodic evaluation (``examples.train``, :func:`evaluate_inline` with
the in-memory agent), model selection (``examples.select``) and the report all run
:func:`run_episode` on the episodes of :func:`episode_seed` and aggregate with :func:`summarize`:
the same scenarios, the same metric names.

Parallelism: :func:`run_many` evaluates any number of specs in one ``spawn`` pool (one torch
thread per worker); each worker builds its policies (and loads each checkpoint) once and caches
its environments.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import multiprocessing as mp
import os
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

ENV_ID = "shield/OccludedIntersection-v0"
POLICIES = ("rule", "dqn", "iqn")
BENCHMARK_SEED = 0  # the report's episodes; training and model selection never use them
VALIDATION_SEED = 100  # training's periodic evaluation and model selection
VALIDATION_ALPHAS = (0.1, 0.5, 1.0)  # IQN levels scored on the validation episodes
SCENARIO_OF = ("crossing", "merging")  # episode i: SCENARIO_OF[i % 2]
HIST_STEP = 0.5  # [m/s^3] jerk histogram bin width
HIST_MAX = 8.0  # [m/s^3] outermost bin centres (jerks beyond are counted there)
HIST_EDGES = tuple(float(x) for x in np.arange(-HIST_MAX - HIST_STEP / 2, HIST_MAX + HIST_STEP, HIST_STEP))
N_BINS = len(HIST_EDGES) - 1


@dataclass(frozen=True)
class EvalSpec:
    """One benchmark run: a policy and a configuration on ``episodes`` seeded scenarios.

    ``checkpoint``: the agent's checkpoint (needed for ``dqn`` / ``iqn``); ``alpha``: CVaR
    level (IQN only); ``j_emg``: emergency jerk limit [m/s^3]; ``sigma_d`` [m] / ``p_coop``:
    fixed, or ``None`` = drawn per episode from the random-configuration set; ``env``: further
    :class:`examples.sim.WorldParams` overrides (e.g. ``time_limit`` for tiny test runs).
    """

    policy: str
    episodes: int
    seed: int = 0
    checkpoint: str | None = None
    alpha: float = 1.0
    j_emg: float = 5.0
    sigma_d: float | None = None
    p_coop: float | None = None
    env: tuple[tuple[str, Any], ...] = field(default_factory=tuple)

    def __post_init__(self) -> None:
        env = self.env.items() if isinstance(self.env, dict) else self.env
        object.__setattr__(  # hashable: lists (e.g. start_speed) become tuples
            self, "env", tuple(sorted((str(k), tuple(v) if isinstance(v, list) else v) for k, v in env))
        )
        if self.policy not in POLICIES:
            raise ValueError(f"policy must be one of {POLICIES}, got {self.policy!r}")
        if self.policy != "rule" and not self.checkpoint:
            raise ValueError(f"policy {self.policy!r} needs a checkpoint")
        if self.episodes < 1:
            raise ValueError("episodes must be >= 1")
        if not 0.0 < self.alpha <= 1.0:
            raise ValueError(f"alpha must be in (0, 1], got {self.alpha}")
        if not (math.isfinite(self.j_emg) and self.j_emg > 0):
            raise ValueError(f"jerk limit must be > 0, got {self.j_emg}")

    @property
    def policy_key(self) -> tuple[str, str | None, float]:
        return (self.policy, self.checkpoint, self.alpha if self.policy == "iqn" else 1.0)

    def env_kwargs(self, scenario: str) -> dict[str, Any]:
        kw: dict[str, Any] = dict(self.env)
        kw.update(scenario=scenario, j_emg=float(self.j_emg))
        if self.sigma_d is not None:
            kw["sigma_d"] = float(self.sigma_d)  # sigma_v = 2 sigma_d (WorldParams' rule)
        if self.p_coop is not None:
            kw["p_coop"] = float(self.p_coop)
        return kw

    def as_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["env"] = dict(self.env)
        return d


def episode_seed(seed: int, index: int) -> int:
    """The simulator seed of benchmark episode ``index`` of ``seed`` (independent streams)."""
    return int(np.random.SeedSequence([int(seed), int(index), 0x5E1D]).generate_state(1)[0])


# ---- checkpoints and policies ------------------------------------------------------------------
def resolve_checkpoint(path: str | Path) -> Path:
    """A checkpoint directory: ``path`` itself, or ``path/final`` / ``path/checkpoint`` (a
    ``examples.train`` output directory). Raises ``FileNotFoundError``."""
    path = Path(path)
    for cand in (path, path / "final", path / "checkpoint"):
        if (cand / "meta.json").is_file():
            return cand
    raise FileNotFoundError(f"{path}: no checkpoint (no meta.json in it, final/ or checkpoint/)")


def agent_observation_space() -> Any:
    """The observation space the agents see: the simulator's own, with its ``policy_mask`` entry
    (PSA under the policy's own jerk range, on by default)."""
    from examples.sim import OccludedIntersectionEnv

    return OccludedIntersectionEnv(policy_mask=True).observation_space


def load_agent(policy: str, checkpoint: str | Path) -> Any:
    """Build the agent of a verified checkpoint (raises ``FileNotFoundError`` /
    :class:`examples.agents.checkpoint.CheckpointError`)."""
    import torch

    import examples.sim  # noqa: F401
    from examples.agents import AGENTS
    from examples.agents.checkpoint import hyperparams_from_meta, load_checkpoint, read_meta
    from examples.agents.encoder import obs_signature

    directory = resolve_checkpoint(checkpoint)
    agent_cls, cfg_cls = AGENTS[policy]
    space = agent_observation_space()
    meta = read_meta(directory)
    ckpt = load_checkpoint(directory, agent=policy, config_cls=cfg_cls, obs_signature=obs_signature(space))
    cfg = hyperparams_from_meta(ckpt.meta, cfg_cls)
    agent = agent_cls(int(space["ego"].shape[0]), 3, cfg)
    agent.online.load_state_dict(ckpt.model)
    agent.online.eval()
    agent.meta = meta
    torch.set_num_threads(1)
    return agent


def checkpoint_info(policy: str, checkpoint: str | Path | None) -> tuple[bool, str]:
    """``(usable, message)`` for a checkpoint: loads and verifies it (never raises)."""
    if checkpoint is None:
        return False, "no checkpoint given"
    from examples.agents.checkpoint import CheckpointError

    try:
        agent = load_agent(policy, checkpoint)
    except CheckpointError as exc:
        text = str(exc)
        if "observation space mismatch" in text or "hyperparameters do not match" in text:
            return False, (
                f"made by an older version of the agents ({text}); incompatible with the current "
                "observation and agent code: retrain (README, Training)"
            )
        return False, f"CheckpointError: {text}"
    except Exception as exc:  # noqa: BLE001 - reported, not raised
        return False, f"{type(exc).__name__}: {exc}"
    m = agent.meta
    return (
        True,
        f"{resolve_checkpoint(checkpoint)} (step {m.get('step')}, seed {m.get('seed')}, "
        f"git {str(m.get('git_revision', '?'))[:12]})",
    )


def make_policy(policy: str, agent: Any, alpha: float) -> Callable[[Any, np.ndarray], int]:
    if policy == "rule":
        from examples.agents.rule_based import RuleBasedPolicy

        return RuleBasedPolicy()  # the fastest PSA action; the wrapper supplies the emergency action
    return lambda obs, mask: agent.greedy(obs, alpha, mask)


def make_env(spec: EvalSpec, scenario: str) -> Any:
    """The shielded eval-mode env of ``spec`` for one scenario (shield config from the world)."""
    import gymnasium as gym

    import examples.sim  # noqa: F401  (registers the env)
    from rl_adapters import ShieldWrapper

    env = gym.make(ENV_ID, use_shield=False, **spec.env_kwargs(scenario))
    return ShieldWrapper(env, env.unwrapped.shield_config, mode="eval", lam=1.0)


class Runner:
    """Per-process caches: agents (one load per checkpoint) and envs (one per configuration)."""

    def __init__(self, checkpoints: Iterable[tuple[str, str]] = ()) -> None:
        self.agents: dict[tuple[str, str], Any] = {}
        self.envs: dict[tuple[Any, ...], Any] = {}
        for policy, ckpt in checkpoints:
            self.agent(policy, ckpt)

    def agent(self, policy: str, checkpoint: str | None) -> Any:
        if policy == "rule" or checkpoint is None:
            return None
        key = (policy, checkpoint)
        if key not in self.agents:
            self.agents[key] = load_agent(policy, checkpoint)
        return self.agents[key]

    def env(self, spec: EvalSpec, scenario: str) -> Any:
        key = (scenario, spec.j_emg, spec.sigma_d, spec.p_coop, spec.env)
        if key not in self.envs:
            self.envs[key] = make_env(spec, scenario)
        return self.envs[key]

    def episode(self, spec: EvalSpec, index: int) -> dict[str, Any]:
        scenario = SCENARIO_OF[index % 2]
        env = self.env(spec, scenario)
        policy = make_policy(spec.policy, self.agent(spec.policy, spec.checkpoint), spec.alpha)
        return run_episode(env, policy, episode_seed(spec.seed, index), index)


def run_episode(
    env: Any, policy: Callable[[Any, np.ndarray], int], seed: int, index: int = 0
) -> dict[str, Any]:
    """One shielded episode; returns its record (JSON-able)."""
    obs, info = env.reset(seed=seed)
    ep = info["params"]
    steps = unverified = 0
    sum_abs = ret = 0.0
    hist = np.zeros(N_BINS, dtype=np.int64)
    contact = False
    while True:
        mask = env.get_wrapper_attr("action_masks")()  # reached through any wrappers on top
        obs, reward, terminated, truncated, info = env.step(policy(obs, mask))
        steps += 1
        ret += float(reward)
        jerk = float(info["jerk"])
        sum_abs += abs(jerk)
        b = int(np.clip(np.floor((jerk - HIST_EDGES[0]) / HIST_STEP), 0, N_BINS - 1))
        hist[b] += 1
        if info.get("interference") and not info.get("emergency_verified", True):
            unverified += 1
        contact = contact or bool(info.get("follower_contact", False))
        if terminated or truncated:
            break
    goal = bool(info.get("goal", False))
    return {
        "index": index,
        "seed": seed,
        **dataclasses.asdict(ep),
        "steps": steps,
        "time": float(info["time"]),
        "goal": goal,
        "collision": bool(info.get("collision", False)),
        "timeout": bool(truncated and not terminated) or bool(info.get("timeout", False)),
        "follower_contact": contact,
        "interferences": int(info["episode_interferences"]),
        "sum_sq_emergency_jerk": float(info["episode_sum_sq_jerk"]),
        "unverified_steps": unverified,
        "sum_abs_jerk": sum_abs,
        "mean_abs_jerk": sum_abs / steps,
        "return": ret,
        "jerk_hist": hist.tolist(),
    }


def evaluate_inline(
    spec: EvalSpec, policy: Callable[[Any, np.ndarray], int], runner: Runner | None = None
) -> dict[str, Any]:
    """Evaluate ``spec`` in this process with an in-memory ``policy(obs, mask) -> index`` (e.g.
    training's periodic evaluation); the same episodes and metrics as :func:`run_many`."""
    runner = Runner() if runner is None else runner
    records = [
        run_episode(runner.env(spec, SCENARIO_OF[i % 2]), policy, episode_seed(spec.seed, i), i)
        for i in range(spec.episodes)
    ]
    return summarize(spec, records)


# ---- aggregation -------------------------------------------------------------------------------
def _ci95(x: Sequence[float]) -> float | None:
    """Half-width of the normal 95% confidence interval of the mean (None below 2 samples)."""
    if len(x) < 2:
        return None
    return float(1.96 * np.std(x, ddof=1) / math.sqrt(len(x)))


def summarize(spec: EvalSpec, records: list[dict[str, Any]]) -> dict[str, Any]:
    """The metrics of one spec from its episode records (in episode order)."""
    n = len(records)
    times = [r["time"] for r in records if r["goal"]]
    steps = sum(r["steps"] for r in records)
    hist = np.sum([r["jerk_hist"] for r in records], axis=0).astype(int).tolist()
    return {
        "spec": spec.as_dict(),
        "episodes": n,
        "crossing_time": float(np.mean(times)) if times else None,
        "crossing_time_ci95": _ci95(times),
        "j_interference": sum(r["sum_sq_emergency_jerk"] for r in records) / n,
        "j_interference_ci95": _ci95([r["sum_sq_emergency_jerk"] for r in records]),
        "mean_abs_jerk": sum(r["sum_abs_jerk"] for r in records) / steps,
        "mean_abs_jerk_ci95": _ci95([r["mean_abs_jerk"] for r in records]),
        "success_rate": sum(r["goal"] for r in records) / n,
        "timeouts": sum(r["timeout"] for r in records),
        "collisions": sum(r["collision"] for r in records),
        "follower_contacts": sum(r["follower_contact"] for r in records),
        "unverified_steps": sum(r["unverified_steps"] for r in records),
        "interferences_per_episode": sum(r["interferences"] for r in records) / n,
        "steps": steps,
        "jerk_histogram": {"edges": list(HIST_EDGES), "counts": hist},
        "records": records,
    }


# ---- parallel execution ------------------------------------------------------------------------
_RUNNER: Runner | None = None


def _init_worker(checkpoints: list[tuple[str, str]]) -> None:
    global _RUNNER
    import torch

    torch.set_num_threads(1)
    _RUNNER = Runner(checkpoints)


def _work(task: tuple[int, int, EvalSpec]) -> tuple[int, int, dict[str, Any]]:
    k, index, spec = task
    assert _RUNNER is not None
    return k, index, _RUNNER.episode(spec, index)


def default_workers() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def run_many(
    specs: Sequence[EvalSpec], *, workers: int | None = None, progress: bool = True, desc: str = "episodes"
) -> list[dict[str, Any]]:
    """Evaluate every spec (all episodes of all specs share one pool); summaries in spec order."""
    import torch

    torch.set_num_threads(1)
    workers = default_workers() if workers is None else max(1, int(workers))
    tasks = [(k, i, s) for k, s in enumerate(specs) for i in range(s.episodes)]
    # learned policies cost more per step: start them first for a better load balance
    tasks.sort(key=lambda t: (t[2].policy == "rule", t[0], t[1]))
    ckpts = sorted({(s.policy, s.checkpoint) for s in specs if s.policy != "rule" and s.checkpoint})
    out: list[dict[int, dict[str, Any]]] = [{} for _ in specs]
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(tasks), desc=desc, unit="ep", dynamic_ncols=True, file=sys.stderr)
    try:
        if workers == 1 or len(tasks) == 1:
            runner = Runner(ckpts)
            for k, i, s in tasks:
                out[k][i] = runner.episode(s, i)
                if bar is not None:
                    bar.update(1)
        else:
            ctx = mp.get_context("spawn")
            with ctx.Pool(min(workers, len(tasks)), initializer=_init_worker, initargs=(ckpts,)) as pool:
                for k, i, rec in pool.imap_unordered(_work, tasks, chunksize=1):
                    out[k][i] = rec
                    if bar is not None:
                        bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    return [summarize(s, [out[k][i] for i in range(s.episodes)]) for k, s in enumerate(specs)]


def evaluate(spec: EvalSpec, *, workers: int | None = None, progress: bool = True) -> dict[str, Any]:
    """Evaluate one spec (see :func:`run_many`)."""
    return run_many([spec], workers=workers, progress=progress)[0]


def to_json(obj: Any, path: str | Path) -> Path:
    """Write strict JSON in the project's one convention (``shield.types.json_safe``: infinities
    as ``"inf"`` / ``"-inf"``; numpy scalars and arrays as plain numbers and lists)."""
    from shield.types import json_safe

    def plain(x: Any) -> Any:
        if isinstance(x, np.generic):
            return x.item()
        if isinstance(x, np.ndarray):
            return x.tolist()
        if isinstance(x, dict):
            return {str(k): plain(v) for k, v in x.items()}
        if isinstance(x, list | tuple):
            return [plain(v) for v in x]
        return x

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(json_safe(plain(obj)), indent=1, allow_nan=False) + "\n")
    return path


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m examples.evaluate", description=__doc__.split("\n\n")[0])
    p.add_argument("--policy", choices=POLICIES, required=True)
    p.add_argument("--checkpoint", help="checkpoint dir (or an examples.train output dir); dqn/iqn")
    p.add_argument("--alpha", type=float, default=1.0, help="CVaR level of the IQN policy (0, 1]")
    p.add_argument("--jerk-limit", type=float, default=5.0, help="emergency jerk limit j_emg [m/s^3]")
    p.add_argument("--sigma-d", type=float, default=None, help="fixed noise [m] (sigma_v = 2 sigma_d)")
    p.add_argument("--p-coop", type=float, default=None, help="fixed probability of cooperation")
    p.add_argument("--episodes", type=int, required=True)
    p.add_argument("--seed", type=int, required=True)
    p.add_argument("--json", type=Path, required=True)
    p.add_argument("--workers", type=int, default=None, help="processes (default: all cores)")
    p.add_argument("--env", type=json.loads, default={}, help="JSON WorldParams overrides")
    p.add_argument("--no-progress", action="store_true")
    args = p.parse_args(argv)
    try:
        spec = EvalSpec(
            policy=args.policy,
            episodes=args.episodes,
            seed=args.seed,
            checkpoint=args.checkpoint,
            alpha=args.alpha,
            j_emg=args.jerk_limit,
            sigma_d=args.sigma_d,
            p_coop=args.p_coop,
            env=args.env,
        )
    except ValueError as exc:
        p.error(str(exc))
    if spec.checkpoint is not None and spec.policy != "rule":
        ok, msg = checkpoint_info(spec.policy, spec.checkpoint)
        if not ok:
            raise SystemExit(f"cannot use the {spec.policy} checkpoint: {msg}")
    t0 = time.perf_counter()
    res = evaluate(spec, workers=args.workers, progress=not args.no_progress)
    res["wall_s"] = time.perf_counter() - t0
    to_json(res, args.json)
    keys = (
        "episodes",
        "success_rate",
        "crossing_time",
        "j_interference",
        "mean_abs_jerk",
        "timeouts",
        "collisions",
        "follower_contacts",
        "unverified_steps",
    )
    print(json.dumps({k: res[k] for k in keys}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
