"""sb3-contrib's MaskablePPO behind the shield: train it, and benchmark it against the shipped agents.

    python -m examples.sb3_maskable_ppo train --steps 300000 --seed 0 --out runs/ppo
    python -m examples.sb3_maskable_ppo evaluate --model runs/ppo/model.zip --episodes 60 --seed 0 \\
        --compare --json runs/ppo/benchmark.json

Plumbing, no glue: the simulator inside :class:`rl_adapters.ShieldWrapper` (``mode="train"``: an
action outside A_PSA is not executed, it ends the episode with ``-lam``), whose ``action_masks()``
MaskablePPO finds by itself (sb3-contrib asks every sub-env through ``get_wrapper_attr``), so the
policy samples only PSA actions; when none is PSA the mask is all False, the masked distribution
is uniform and the wrapper counts the choice as an interference. The shield's configuration is the
simulator's own (``env.unwrapped.shield_config``, taken by the wrapper).

The recipe (against waiting: issue 14 measured 0-15 % success with the plain reward over
50k-300k steps; measured in the README's "Measured figures", on the 60 benchmark episodes of
seed 0 against 100 % for the rule-based policy: 90 % greedy after 300k steps with the default
``--shaping-gamma 1``; 35 % after 127k steps with the potential-based ``--shaping-gamma 0.99``):

* **progress shaping**: reward ``+ g phi(s') - phi(s)`` with ``phi = -d_goal / 50 m`` and
  ``phi = 0`` in terminal states: a step toward the goal pays at once instead of only when the
  goal is reached; without it PPO's advantage estimates see nothing but the rare ``-lam`` of an
  unavoidable interference and waiting wins. With ``g = gamma`` (``--shaping-gamma 0.99``) it is
  potential-based (Ng, Harada and Russell 1999: the optimal policy is unchanged), but a negative
  potential then pays ``(1 - gamma) d_goal / 50 m`` per step for standing still, and PPO learned
  to wait; the default ``g = 1`` is plain progress ``(d_goal - d_goal') / 50 m`` (standing still
  pays 0), no longer exactly policy-invariant under discounting;
* observations divided by ``obs_cap`` (100: every entry in [-1, 1]);
* 4 environments in a ``DummyVecEnv``, ``n_steps = 512`` each, ``batch_size = 256``,
  ``ent_coef = 0.01``, ``gamma = 0.99``, otherwise sb3's defaults; one torch thread;
* training on the random-configuration set (the simulator's defaults: ``sigma_d`` in {0, 1, 2}
  m, ``p_coop`` in {0.1, 0.4, 0.7}).

``evaluate`` runs the benchmark episodes of :mod:`examples.evaluate` (episode ``i`` of seed ``S``:
``episode_seed(S, i)``, crossing for even ``i``, merging for odd; ``make_env`` /
``run_episode``, the eval-mode shield with ``j_emg = 5``) with the deterministic policy; with
``--compare`` also the shipped agents (rule-based, DQN, IQN at ``--iqn-alpha``) on the same
episodes, through :func:`examples.evaluate.run_many`.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np

ENV_ID = "shield/OccludedIntersection-v0"
PHI_SCALE = 50.0  # [m] the progress potential's distance scale
GAMMA = 0.99
SHAPING_GAMMA = 1.0  # the recipe's shaping discount: plain progress (see the module docstring)


def scale_obs(obs: dict[str, np.ndarray], cap: float = 100.0) -> dict[str, np.ndarray]:
    """The simulator's observation divided by ``obs_cap`` (every entry in [-1, 1])."""
    return {k: np.asarray(v, np.float32) / np.float32(cap) for k, v in obs.items()}


class ScaledObservation(gym.ObservationWrapper[dict[str, np.ndarray], Any, dict[str, np.ndarray]]):
    """:func:`scale_obs` as a wrapper (the observation space scaled alike)."""

    def __init__(self, env: gym.Env[dict[str, np.ndarray], Any]) -> None:
        super().__init__(env)
        self.cap = float(env.unwrapped.params.obs_cap)  # type: ignore[attr-defined]
        space = env.observation_space
        assert isinstance(space, gym.spaces.Dict)
        self.observation_space = gym.spaces.Dict(
            {
                k: gym.spaces.Box(sp.low / self.cap, sp.high / self.cap, sp.shape, np.float32)  # type: ignore[attr-defined]
                for k, sp in space.spaces.items()
            }
        )

    def observation(self, observation: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        return scale_obs(observation, self.cap)


class ProgressShaping(gym.Wrapper[Any, Any, Any, Any]):
    """Potential-based shaping ``gamma phi(s') - phi(s)``, ``phi = -d_goal / scale`` (0 when
    terminal); ``d_goal`` [m] is read from the simulator's state, not from the observation."""

    def __init__(
        self,
        env: gym.Env[Any, Any],
        gamma: float = GAMMA,
        scale: float = PHI_SCALE,
        step_penalty: float = 0.0,
    ) -> None:
        super().__init__(env)
        self.gamma, self.scale, self.step_penalty = float(gamma), float(scale), float(step_penalty)
        self._phi = 0.0

    def _potential(self) -> float:
        raw = self.env.unwrapped
        s, _, _ = raw.ego_state()  # type: ignore[attr-defined]
        return -max(0.0, raw.geo.s_goal - s) / self.scale  # type: ignore[attr-defined]

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        self._phi = self._potential()
        return obs, info

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        phi = 0.0 if terminated else self._potential()
        shaped = float(reward) + self.gamma * phi - self._phi - self.step_penalty
        self._phi = phi
        return obs, shaped, terminated, truncated, info


def make_train_env(
    env_kwargs: dict[str, Any] | None = None,
    lam: float = 1.0,
    step_penalty: float = 0.0,
    mode: str = "train",
    shaping_gamma: float = SHAPING_GAMMA,
) -> gym.Env[Any, Any]:
    """The training env: simulator -> shaping -> scaled observation -> ShieldWrapper("train").
    ``shaping_gamma``: the shaping's discount (``GAMMA``: potential-based, policy-invariant; 1:
    plain progress ``(d_goal - d_goal') / scale``, without the ``(1 - gamma) d_goal / scale`` a
    negative potential pays per step for standing still)."""
    import examples.sim  # noqa: F401  (registers the simulator)
    from rl_adapters import ShieldWrapper

    env = gym.make(ENV_ID, use_shield=False, **(env_kwargs or {}))
    shaped = ProgressShaping(env, gamma=shaping_gamma, step_penalty=step_penalty)
    return ShieldWrapper(ScaledObservation(shaped), mode=mode, lam=lam)  # type: ignore[arg-type]


def train(
    steps: int,
    seed: int,
    out: Path,
    *,
    n_envs: int = 4,
    env_kwargs: dict[str, Any] | None = None,
    threads: int = 1,
    progress: bool = True,
    budget: float | None = None,
    n_steps: int = 512,
    batch_size: int = 256,
    step_penalty: float = 0.0,
    mode: str = "train",
    shaping_gamma: float = SHAPING_GAMMA,
) -> dict[str, Any]:
    """Train MaskablePPO for ``steps`` env steps, or until ``budget`` seconds of wall-clock time
    have passed (checked after every rollout); saves ``out/model.zip`` (also after every 20
    rollouts, so a stopped run leaves its last model) and ``out/train.json``."""
    import torch
    from sb3_contrib import MaskablePPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    class Budget(BaseCallback):  # type: ignore[misc]
        def __init__(self) -> None:
            super().__init__()
            self.rollouts = 0

        def _on_step(self) -> bool:
            return True

        def _on_rollout_end(self) -> None:
            self.rollouts += 1
            if self.rollouts % 20 == 0:
                self.model.save(out / "model.zip")

        def _on_rollout_start(self) -> None:
            if budget is not None and time.monotonic() - t0 > budget:
                self.model.save(out / "model.zip")
                raise _BudgetSpent

    torch.set_num_threads(threads)
    out.mkdir(parents=True, exist_ok=True)
    venv = DummyVecEnv(
        [
            lambda: Monitor(
                make_train_env(env_kwargs, step_penalty=step_penalty, mode=mode, shaping_gamma=shaping_gamma)
            )
            for _ in range(n_envs)
        ]
    )
    venv.seed(seed)
    model = MaskablePPO(
        "MultiInputPolicy",
        venv,
        n_steps=n_steps,
        batch_size=batch_size,
        gamma=GAMMA,
        ent_coef=0.01,
        seed=seed,
        device="cpu",
        verbose=0,
    )
    t0 = time.monotonic()
    with contextlib.suppress(_BudgetSpent):  # the budget is spent: the model was saved
        model.learn(total_timesteps=steps, progress_bar=progress, callback=Budget())
    wall = time.monotonic() - t0
    steps_done = int(model.num_timesteps)
    model.save(out / "model.zip")
    episodes = [ep for env in venv.envs for ep in env.get_episode_rewards()]  # type: ignore[attr-defined]
    meta = {
        "command": f"python -m examples.sb3_maskable_ppo train --steps {steps} --seed {seed} --out {out}"
        + (f" --budget {budget:g}" if budget is not None else "")
        + (f" --step-penalty {step_penalty:g}" if step_penalty else "")
        + (f" --wrapper-mode {mode}" if mode != "train" else "")
        + (f" --shaping-gamma {shaping_gamma:g}" if shaping_gamma != SHAPING_GAMMA else ""),
        "step_penalty": step_penalty,
        "shaping_gamma": shaping_gamma,
        "wrapper_mode": mode,
        "steps": steps_done,
        "steps_asked": steps,
        "budget_s": budget,
        "seed": seed,
        "n_envs": n_envs,
        "env_kwargs": env_kwargs or {},
        "wall_s": wall,
        "steps_per_s": steps_done / wall if wall > 0 else None,
        "episodes": len(episodes),
    }
    (out / "train.json").write_text(json.dumps(meta, indent=2) + "\n")
    return meta


class _BudgetSpent(Exception):
    """Raised by the training callback when the wall-clock budget is spent."""


def ppo_policy(model: Any, deterministic: bool = True) -> Callable[[Any, np.ndarray], int]:
    """``(obs, mask) -> index``: the masked policy (its argmax, or sampled) on the raw observation."""

    def act(obs: Any, mask: np.ndarray) -> int:
        action, _ = model.predict(scale_obs(obs), action_masks=mask, deterministic=deterministic)
        return int(action)

    return act


def benchmark_ppo(
    model_path: str | Path,
    episodes: int,
    seed: int,
    sigma_d: float | None,
    p_coop: float | None,
    deterministic: bool = True,
) -> dict[str, Any]:
    """The PPO policy on the benchmark episodes of :mod:`examples.evaluate` (summary dict)."""
    import torch
    from sb3_contrib import MaskablePPO

    from examples.evaluate import SCENARIO_OF, EvalSpec, episode_seed, make_env, run_episode, summarize

    torch.set_num_threads(1)
    model = MaskablePPO.load(str(model_path), device="cpu")
    # the episodes' spec: make_env reads only its env kwargs (the policy field names no agent here)
    spec = EvalSpec("rule", episodes, seed, sigma_d=sigma_d, p_coop=p_coop)
    envs = {sc: make_env(spec, sc) for sc in SCENARIO_OF}
    if not deterministic:
        model.set_random_seed(seed)
    policy = ppo_policy(model, deterministic)
    records = [
        run_episode(envs[SCENARIO_OF[i % 2]], policy, episode_seed(seed, i), i) for i in range(episodes)
    ]
    summary = summarize(spec, records)
    summary["spec"]["policy"] = "maskable_ppo"
    summary["spec"]["checkpoint"] = str(model_path)
    return summary


def compare(
    episodes: int, seed: int, sigma_d: float | None, p_coop: float | None, iqn_alpha: float, workers: int
) -> tuple[list[dict[str, Any]], dict[str, str]]:
    """The shipped agents on the same episodes (rule-based, DQN, IQN): their summaries, and for
    each shipped checkpoint that does not load on this simulator why (it is skipped, not failed:
    a checkpoint trained on an older observation layout is refused by its signature check)."""
    from examples.evaluate import EvalSpec, checkpoint_info, run_many

    kw = {"episodes": episodes, "seed": seed, "sigma_d": sigma_d, "p_coop": p_coop}
    specs = [
        EvalSpec("rule", **kw),  # type: ignore[arg-type]
        EvalSpec("dqn", checkpoint="checkpoints/dqn", **kw),  # type: ignore[arg-type]
        EvalSpec("iqn", checkpoint="checkpoints/iqn", alpha=iqn_alpha, **kw),  # type: ignore[arg-type]
    ]
    skipped: dict[str, str] = {}
    usable = []
    for spec in specs:
        ok, msg = (True, "") if spec.checkpoint is None else checkpoint_info(spec.policy, spec.checkpoint)
        if ok:
            usable.append(spec)
        else:
            skipped[spec.policy] = msg
    return run_many(usable, workers=workers, progress=False), skipped


def _row(name: str, s: dict[str, Any]) -> str:
    t = s["crossing_time"]
    return (
        f"{name:<14} success {s['success_rate']:6.1%}  time {f'{t:.1f} s' if t is not None else '   -  '}"
        f"  J_int {s['j_interference']:7.1f}  collisions {s['collisions']}  timeouts {s['timeouts']}"
    )


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m examples.sb3_maskable_ppo", description="MaskablePPO behind the shield"
    )
    sub = p.add_subparsers(dest="command", required=True)
    t = sub.add_parser("train", help="train MaskablePPO behind the shield")
    t.add_argument("--steps", type=int, default=300_000)
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--out", type=Path, required=True)
    t.add_argument("--n-envs", type=int, default=4)
    t.add_argument("--env-kwargs", type=json.loads, default=None, help="simulator overrides (JSON object)")
    t.add_argument(
        "--wrapper-mode",
        choices=("train", "eval"),
        default="train",
        help="ShieldWrapper mode while training (eval: an interference is replaced by the emergency action "
        "and penalised, the episode goes on)",
    )
    t.add_argument("--step-penalty", type=float, default=0.0, help="reward per step subtracted (0: none)")
    t.add_argument(
        "--shaping-gamma",
        type=float,
        default=SHAPING_GAMMA,
        help=f"discount of the progress shaping (default {SHAPING_GAMMA:g}: plain progress, no reward for "
        f"waiting; {GAMMA}: potential-based)",
    )
    t.add_argument("--budget", type=float, default=None, help="wall-clock budget [s] (stops and saves)")
    t.add_argument("--no-progress", action="store_true")
    e = sub.add_parser("evaluate", help="benchmark a trained model (and the shipped agents)")
    e.add_argument("--model", type=Path, required=True)
    e.add_argument("--episodes", type=int, default=60)
    e.add_argument("--seed", type=int, default=0)
    e.add_argument("--sigma-d", type=float, default=None)
    e.add_argument("--p-coop", type=float, default=None)
    e.add_argument("--compare", action="store_true", help="also run the shipped agents on the same episodes")
    e.add_argument("--iqn-alpha", type=float, default=1.0)
    e.add_argument("--workers", type=int, default=1)
    e.add_argument("--json", type=Path, default=None)
    e.add_argument("--stochastic", action="store_true", help="sample the policy instead of its argmax")
    args = p.parse_args(argv)
    if args.command == "train":
        meta = train(
            args.steps,
            args.seed,
            args.out,
            n_envs=args.n_envs,
            env_kwargs=args.env_kwargs,
            progress=not args.no_progress,
            budget=args.budget,
            step_penalty=args.step_penalty,
            mode=args.wrapper_mode,
            shaping_gamma=args.shaping_gamma,
        )
        print(json.dumps(meta, indent=2))
        return 0
    ppo = benchmark_ppo(args.model, args.episodes, args.seed, args.sigma_d, args.p_coop, not args.stochastic)
    results = {"maskable_ppo": ppo}
    skipped: dict[str, str] = {}
    if args.compare:
        ran, skipped = compare(
            args.episodes, args.seed, args.sigma_d, args.p_coop, args.iqn_alpha, args.workers
        )
        for s in ran:
            results[s["spec"]["policy"]] = s
    cfg = f"sigma_d={args.sigma_d if args.sigma_d is not None else 'random'}, " + (
        f"p_coop={args.p_coop if args.p_coop is not None else 'random'}"
    )
    print(f"{args.episodes} benchmark episodes, seed {args.seed}, {cfg}")
    for name, s in results.items():
        print(_row(name, s))
    for name, why in skipped.items():
        print(f"{name:<14} not run: the shipped checkpoint does not load ({why})")
    if args.json is not None:
        from shield.types import json_safe

        slim: dict[str, Any] = {
            k: {kk: vv for kk, vv in v.items() if kk != "records"} for k, v in results.items()
        }
        slim.update({k: {"not_run": why} for k, why in skipped.items()})
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(json_safe(slim), indent=2, allow_nan=False) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
