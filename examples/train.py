"""Train the Deep Sets IQN or DQN agent behind the shield.

    python -m examples.train --agent iqn --steps 300000 --seed 0 --out runs/iqn-s0
    python -m examples.train --agent iqn --steps 400000 --seed 0 --out runs/iqn-s0 --resume

The training env is ``rl_adapters.ShieldWrapper(mode="train")`` around the simulator: an action
outside A_PSA ends the episode with reward ``-lam`` (paper eq. 6) and is stored unchanged in the
replay buffer. The observation carries the simulator's policy mask (``obs['policy_mask']``); every
transition stores the acting mask ``A_PSA`` of its next state, over which the TD target
maximises (``dqn.py``, ``iqn.py``). IQN draws ``alpha ~ U(0, 1)`` once per episode and acts by
CVaR_alpha. One gradient update every ``train_every`` env steps; hard target copies every
``target_every`` steps.

Evaluation (``--eval-every``) is the validation protocol of ``examples.select``, run by the one
evaluator of ``examples.evaluate`` (:func:`examples.evaluate.evaluate_inline`: the same
``run_episode`` / ``summarize``, the same metric names): ``--eval-episodes`` episodes of the
random-configuration set seeded with ``--eval-seed`` (default: the validation seed 100, never the
benchmark's 0), greedy, for every ``--eval-alphas`` (IQN), behind the shield in ``"eval"`` mode
(unsafe action -> emergency action within ``--eval-j-emg``), in the world of ``--eval-env`` (default:
the benchmark world). The rule-based and random-safe baselines are evaluated once on the same
episodes for reference.

Outputs in ``--out``: ``episodes.csv`` (one row per training episode), ``updates.csv`` (mean loss
per ``log_every`` updates), ``eval.csv``, ``speed.json`` (steps/s overall and without evaluation
and checkpoints, env steps/s, updates/s), ``checkpoint/`` (the latest, with resume state; see
``examples/agents/checkpoint.py``), ``final/`` (the model at the end), ``snapshots/step-N/``
(model-only checkpoints every ``--snapshot-every`` steps, for model selection on validation
seeds: ``python -m examples.select``), and TensorBoard events when ``tensorboard`` is installed.

Reproducibility: with the same arguments and thread count a run gives the same numbers. Every
random draw comes from three seeded generators (torch: initialisation and tau samples; numpy:
epsilon, random actions and alpha; the replay's own numpy generator) and episode ``e`` is reset
with a seed derived from ``(seed, e)``. A checkpoint can be written at any step: it stores the
generators, the replay, and the actions taken so far in the current episode; ``--resume`` resets
the env with that episode's seed and replays those actions (the simulator is deterministic given
seed and actions; the resumed observation is checked against the stored one), so a resumed run
continues exactly as if it had not stopped.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import hashlib
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

import shield
from examples.agents import AGENTS
from examples.agents.checkpoint import (
    CheckpointError,
    git_revision,
    hyperparams_from_meta,
    load_checkpoint,
    save_checkpoint,
)
from examples.agents.encoder import obs_signature
from examples.agents.replay import ReplayBuffer
from examples.agents.rule_based import RandomSafePolicy, RuleBasedPolicy
from examples.evaluate import (
    BENCHMARK_SEED,
    VALIDATION_ALPHAS,
    VALIDATION_SEED,
    EvalSpec,
    Runner,
    evaluate_inline,
)
from rl_adapters import ShieldWrapper
from rl_adapters.wrapper import safe_mask
from shield.types import json_safe

ENV_ID = "shield/OccludedIntersection-v0"

EPISODE_FIELDS = [
    "step",
    "episode",
    "seed",
    "return",
    "length",
    "goal",
    "collision",
    "timeout",
    "interference",
    "alpha",
    "epsilon",
]
UPDATE_FIELDS = ["step", "updates", "loss", "q_mean"]
# the names of examples.evaluate.summarize
EVAL_FIELDS = [
    "step",
    "policy",
    "alpha",
    "episodes",
    "success_rate",
    "crossing_time",
    "j_interference",
    "mean_abs_jerk",
    "interferences_per_episode",
    "timeouts",
    "collisions",
    "follower_contacts",
    "unverified_steps",
]


@dataclasses.dataclass(frozen=True)
class RunSpec:
    """Everything that defines a run (stored in the checkpoint; ``--resume`` checks it)."""

    agent: str
    seed: int
    env_id: str = ENV_ID
    env_kwargs: dict[str, Any] = dataclasses.field(default_factory=dict)
    overrides: dict[str, Any] = dataclasses.field(default_factory=dict)
    eval_every: int = 10_000
    eval_episodes: int = 30
    eval_alphas: tuple[float, ...] = VALIDATION_ALPHAS
    eval_j_emg: float = 5.0
    eval_env_kwargs: dict[str, Any] = dataclasses.field(default_factory=dict)  # WorldParams overrides
    eval_seed: int = VALIDATION_SEED

    def __post_init__(self) -> None:
        if self.eval_seed == BENCHMARK_SEED:
            raise ValueError("eval_seed 0 is the benchmark's seed: evaluate training on validation seeds")


def training_seed(seed: int, episode: int) -> int:
    """The simulator seed of training episode ``episode`` of run seed ``seed`` (its own stream:
    ``examples.evaluate.episode_seed`` mixes a different constant)."""
    return int(np.random.SeedSequence([seed, episode]).generate_state(1)[0])


def linear_epsilon(cfg: Any, step: int) -> float:
    frac = min(1.0, step / max(1, cfg.eps_decay_steps))
    return cfg.eps_start + frac * (cfg.eps_end - cfg.eps_start)


def shield_config_of(env: gym.Env) -> shield.Config:
    """The shield configuration the simulator declares for its own physics (else the default)."""
    cfg = getattr(env.unwrapped, "shield_config", None)
    return cfg if isinstance(cfg, shield.Config) else shield.Config()


def make_env(
    env_id: str, env_kwargs: dict[str, Any], *, mode: str, lam: float, j_emg: float | None = None
) -> ShieldWrapper:
    """The training env: simulator (its observation carries ``policy_mask``) -> ``ShieldWrapper``."""
    if env_id == ENV_ID:
        import examples.sim  # noqa: F401  (registers the simulator)

        # the wrapper queries the shield itself (with its own j_emg): the env need not do it too
        env_kwargs = {"use_shield": False, **env_kwargs}
    env = gym.make(env_id, **env_kwargs)
    config = shield_config_of(env)
    if j_emg is not None:
        config = dataclasses.replace(config, j_emg=float(j_emg))
    return ShieldWrapper(env, config, mode=mode, lam=lam)  # type: ignore[arg-type]


def make_agent(spec: RunSpec, obs_space: Any, n_actions: int, cfg: Any = None) -> Any:
    agent_cls, cfg_cls = AGENTS[spec.agent]
    if cfg is None:
        cfg = cfg_cls(**spec.overrides)
    n_stack = int(obs_space["ego"].shape[0])
    return agent_cls(n_stack, n_actions, cfg)


def obs_digest(obs: dict[str, np.ndarray]) -> str:
    h = hashlib.sha256()
    for k in sorted(obs):
        h.update(np.ascontiguousarray(obs[k]).tobytes())
    return h.hexdigest()


class CsvLog:
    """Append-only CSV; on resume the rows written after the checkpoint step are dropped."""

    def __init__(self, path: Path, fields: list[str], *, resume_step: int | None) -> None:
        self.path, self.fields = path, fields
        rows: list[dict[str, str]] = []
        if resume_step is not None and path.exists():
            with path.open() as f:
                rows = [r for r in csv.DictReader(f) if int(r["step"]) <= resume_step]
        self.file = path.open("w", newline="")
        self.writer = csv.DictWriter(self.file, fieldnames=fields)
        self.writer.writeheader()
        self.writer.writerows(rows)

    def write(self, row: dict[str, Any]) -> None:
        self.writer.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in row.items()})
        self.file.flush()

    def close(self) -> None:
        self.file.close()


def _tensorboard(out: Path) -> Any:
    try:
        from torch.utils.tensorboard import SummaryWriter  # needs the optional tensorboard package
    except ImportError:
        return None
    return SummaryWriter(str(out / "tensorboard"))


def eval_spec(spec: RunSpec, policy: str, step: int, alpha: float = 1.0) -> EvalSpec:
    """The validation episodes of the training evaluation (see the module docstring)."""
    return EvalSpec(
        policy=policy,
        episodes=spec.eval_episodes,
        seed=spec.eval_seed,
        checkpoint=None if policy == "rule" else f"(in training, step {step})",
        alpha=alpha,
        j_emg=spec.eval_j_emg,
        env=spec.eval_env_kwargs,
    )


def _tb_scalars(tb: Any, row: dict[str, Any], step: int) -> None:
    if tb is None:
        return
    for k in ("success_rate", "crossing_time", "j_interference", "collisions"):
        if row[k] is not None:
            tb.add_scalar(f"eval_alpha{row['alpha']:g}/{k}", row[k], step)


def run_evaluation(
    agent: Any, spec: RunSpec, step: int, log: CsvLog | None, tb: Any, runner: Runner
) -> list[dict[str, Any]]:
    """Greedy evaluation on the validation episodes (one row per alpha for IQN, one for DQN)."""
    alphas = spec.eval_alphas if agent.risk_sensitive else (1.0,)
    rows = []
    for alpha in alphas:
        res = evaluate_inline(
            eval_spec(spec, agent.name, step, alpha),
            lambda obs, mask, a=alpha: agent.greedy(obs, a, mask),
            runner,
        )
        row = {"step": step, "policy": agent.name, "alpha": alpha, **{k: res[k] for k in EVAL_FIELDS[3:]}}
        rows.append(row)
        if log is not None:
            log.write(row)
        _tb_scalars(tb, row, step)
    return rows


def evaluate_baselines(spec: RunSpec, log: CsvLog, runner: Runner) -> None:
    """The rule-based and the random-safe policy on the same validation episodes."""
    for name, policy in (("rule_based", RuleBasedPolicy()), ("random_safe", RandomSafePolicy(spec.seed))):
        res = evaluate_inline(eval_spec(spec, "rule", 0), policy, runner)
        log.write({"step": 0, "policy": name, "alpha": "", **{k: res[k] for k in EVAL_FIELDS[3:]}})


def next_acting_mask(
    env: ShieldWrapper, info: dict[str, Any], terminated: bool, truncated: bool
) -> np.ndarray:
    """``A_PSA`` of the state a transition leads to: what the TD target maximises over. After a
    time-limit truncation the wrapper has no mask any more, but a bootstrapped truncation needs
    it (computed from the final scene); after a terminal it is never used (all False)."""
    if not (terminated or truncated):
        return env.action_masks()
    if truncated and not terminated and "scene" in info:
        return safe_mask(tuple(shield.safe_actions(info["scene"], env.config)), env.config.actions)
    return np.zeros(len(env.config.actions), dtype=bool)


def train(
    spec: RunSpec,
    steps: int,
    out: str | Path,
    *,
    resume: bool = False,
    checkpoint_every: int = 25_000,
    snapshot_every: int = 0,
    log_every: int = 250,
    progress: bool = True,
    baselines: bool = True,
    command: list[str] | None = None,
    log_evals: bool = False,
) -> dict[str, Any]:
    """Train until ``steps`` env steps in total; return a summary (speed, last evaluation)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    env = make_env(
        spec.env_id, spec.env_kwargs, mode="train", lam=AGENTS[spec.agent][1](**spec.overrides).lam
    )
    runner = Runner()  # the evaluation envs (examples.evaluate), cached across evaluations
    signature = obs_signature(env.observation_space)
    n_actions = int(env.action_space.n)
    env_meta = {"id": spec.env_id, "kwargs": spec.env_kwargs, "shield_config": env.config.to_dict()}
    spec_meta = json.loads(json.dumps(dataclasses.asdict(spec)))

    # ---- state: fresh, or restored from the checkpoint ------------------------------------
    torch.manual_seed(spec.seed)
    rng = np.random.default_rng(spec.seed)
    start, episode, ep_actions, ep_alpha = 0, 0, [], 1.0
    restored = None
    if resume:
        ckpt_dir = out / "checkpoint"
        _, cfg_cls = AGENTS[spec.agent]
        ckpt = load_checkpoint(
            ckpt_dir, agent=spec.agent, config_cls=cfg_cls, obs_signature=signature, with_resume=True
        )
        if ckpt.meta.get("run") != spec_meta:
            raise CheckpointError(
                f"{ckpt_dir}: made by another run configuration: {ckpt.meta.get('run')} != {spec_meta}"
            )
        agent = make_agent(spec, env.observation_space, n_actions, hyperparams_from_meta(ckpt.meta, cfg_cls))
        restored = ckpt
    else:
        agent = make_agent(spec, env.observation_space, n_actions)
    cfg = agent.cfg
    buffer = ReplayBuffer(env.observation_space, cfg.buffer_size, seed=spec.seed + 1, n_actions=n_actions)
    if restored is not None:
        r = restored.resume
        agent.load_state_dict(r["agent"])
        torch.set_rng_state(r["torch_rng"])
        rng.bit_generator.state = r["numpy_rng"]
        buffer.load_state_dict(restored.replay)
        start, episode, ep_actions, ep_alpha = (
            r["step"],
            r["episode"],
            list(r["episode_actions"]),
            r["episode_alpha"],
        )

    resume_step = start if resume else None
    ep_log = CsvLog(out / "episodes.csv", EPISODE_FIELDS, resume_step=resume_step)
    up_log = CsvLog(out / "updates.csv", UPDATE_FIELDS, resume_step=resume_step)
    ev_log = CsvLog(out / "eval.csv", EVAL_FIELDS, resume_step=resume_step)
    tb = _tensorboard(out)
    if baselines and start == 0:
        evaluate_baselines(spec, ev_log, runner)

    # ---- the current episode: a fresh reset, or the interrupted one replayed --------------
    obs, info = env.reset(seed=training_seed(spec.seed, episode))
    ep_return, ep_len = 0.0, 0
    for a in ep_actions:
        obs, reward, terminated, truncated, info = env.step(a)
        ep_return, ep_len = ep_return + float(reward), ep_len + 1
        if terminated or truncated:
            raise CheckpointError(
                "replaying the interrupted episode ended it early: the env is not deterministic"
            )
    if restored is not None and obs_digest(obs) != restored.resume["obs_digest"]:
        raise CheckpointError(
            "replaying the interrupted episode gave another observation: env or its version changed"
        )
    if restored is None:  # a restored run has the interrupted episode's alpha (already drawn)
        ep_alpha = float(rng.uniform(0.0, 1.0)) if agent.risk_sensitive else 1.0

    # the code that makes the weights: the checkout when the run (or its resumption) starts
    revision = git_revision()

    def save(directory: Path, with_resume: bool) -> None:
        resume_state = replay_state = None
        if with_resume:
            resume_state = {
                "agent": agent.state_dict(),
                "torch_rng": torch.get_rng_state(),
                "numpy_rng": rng.bit_generator.state,
                "step": step,
                "episode": episode,
                "episode_actions": list(ep_actions),
                "episode_alpha": ep_alpha,
                "obs_digest": obs_digest(obs),
                "losses": list(losses),
            }
            replay_state = buffer.state_dict()
        save_checkpoint(
            directory,
            agent=agent.name,
            hyperparams=cfg,
            obs_signature=signature,
            seed=spec.seed,
            step=step,
            model_state=agent.online.state_dict(),
            env=env_meta,
            command=command,
            resume_state=resume_state,
            replay_state=replay_state,
            extra={"run": spec_meta},
            revision=revision,
        )

    # ---- the loop ----------------------------------------------------------------------------
    losses: list[tuple[float, float]] = (
        [] if restored is None else [tuple(x) for x in restored.resume["losses"]]
    )
    t0, env_time, update_time, eval_time, updates0 = time.perf_counter(), 0.0, 0.0, 0.0, agent.updates
    recent_goals: list[bool] = []
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=steps, initial=start, unit="step", dynamic_ncols=True, file=sys.stderr)
    step = start
    while step < steps:
        epsilon = linear_epsilon(cfg, step)
        mask = env.get_wrapper_attr("action_masks")()  # reached through any wrappers on top
        action = agent.act(obs, epsilon=epsilon, alpha=ep_alpha, rng=rng, mask=mask)
        te = time.perf_counter()
        next_obs, reward, terminated, truncated, info = env.step(action)
        env_time += time.perf_counter() - te
        # the time limit is a truncation (bootstrapped) unless cfg.timeout_is_terminal
        done = bool(terminated) or (bool(truncated) and cfg.timeout_is_terminal)
        next_mask = next_acting_mask(env, info, bool(terminated), bool(truncated))
        buffer.add(
            obs,
            action,
            float(reward),
            next_obs,
            done,
            ep_alpha,
            end=terminated or truncated,
            next_mask=next_mask,
        )
        obs, step = next_obs, step + 1
        ep_actions.append(action)
        ep_return, ep_len = ep_return + float(reward), ep_len + 1

        if step >= cfg.learning_starts and step % cfg.train_every == 0:
            tu = time.perf_counter()
            stats = agent.update(buffer.sample(cfg.batch_size, cfg.n_step, cfg.gamma))
            update_time += time.perf_counter() - tu
            losses.append((stats["loss"], stats["q_mean"]))
            if len(losses) == log_every:
                loss, q_mean = (float(x) for x in np.mean(losses, axis=0))
                up_log.write({"step": step, "updates": agent.updates, "loss": loss, "q_mean": q_mean})
                if tb is not None:
                    tb.add_scalar("train/loss", loss, step)
                losses.clear()
        if step % cfg.target_every == 0:
            agent.sync_target()

        if terminated or truncated:
            goal = bool(info.get("goal", False))
            ep_log.write(
                {
                    "step": step,
                    "episode": episode,
                    "seed": training_seed(spec.seed, episode),
                    "return": ep_return,
                    "length": ep_len,
                    "goal": int(goal),
                    "collision": int(bool(info.get("collision", False))),
                    "timeout": int(bool(info.get("timeout", False)) or (truncated and not terminated)),
                    "interference": int(bool(info.get("interference", False))),
                    "alpha": ep_alpha,
                    "epsilon": epsilon,
                }
            )
            if tb is not None:
                tb.add_scalar("train/return", ep_return, step)
            recent_goals = (recent_goals + [goal])[-100:]
            episode += 1
            obs, info = env.reset(seed=training_seed(spec.seed, episode))
            ep_actions, ep_return, ep_len = [], 0.0, 0
            ep_alpha = float(rng.uniform(0.0, 1.0)) if agent.risk_sensitive else 1.0

        if step % spec.eval_every == 0 or step == steps:
            tv = time.perf_counter()
            rows = run_evaluation(agent, spec, step, ev_log, tb, runner)
            eval_time += time.perf_counter() - tv
            line = f"step {step}: " + ", ".join(
                f"alpha={r['alpha']:g} success={r['success_rate']:.2f} "
                f"time={'-' if r['crossing_time'] is None else format(r['crossing_time'], '.1f')}s "
                f"J={r['j_interference']:.1f}"
                for r in rows
            )
            if bar is not None:
                bar.write(line)
            elif log_evals:
                print(line, file=sys.stderr, flush=True)
        if step % checkpoint_every == 0 or step == steps:
            tv = time.perf_counter()
            save(out / "checkpoint", with_resume=True)
            eval_time += time.perf_counter() - tv
        if snapshot_every and step % snapshot_every == 0:
            tv = time.perf_counter()
            save(out / "snapshots" / f"step-{step}", with_resume=False)
            eval_time += time.perf_counter() - tv
        if bar is not None:
            bar.update(1)
            if step % 200 == 0:
                bar.set_postfix(
                    ep=episode,
                    eps=f"{epsilon:.2f}",
                    goal100=f"{np.mean(recent_goals) if recent_goals else 0:.2f}",
                )
    if bar is not None:
        bar.close()
    save(out / "final", with_resume=False)

    wall = time.perf_counter() - t0
    done_steps, done_updates = step - start, agent.updates - updates0
    speed = {
        "steps": done_steps,
        "updates": done_updates,
        "wall_s": wall,
        "eval_and_checkpoint_s": eval_time,
        "steps_per_s": done_steps / wall if wall else math.nan,
        "train_steps_per_s": done_steps / (wall - eval_time) if wall > eval_time else math.nan,
        "env_steps_per_s": done_steps / env_time if env_time else math.nan,
        "updates_per_s": done_updates / update_time if update_time else math.nan,
        "threads": torch.get_num_threads(),
    }
    (out / "speed.json").write_text(json.dumps(json_safe(speed), indent=2, allow_nan=False) + "\n")
    for log in (ep_log, up_log, ev_log):
        log.close()
    if tb is not None:
        tb.close()
    final_eval = []
    if ev_log.path.exists():
        with ev_log.path.open() as f:
            final_eval = [
                r for r in csv.DictReader(f) if int(r["step"]) == step and r["policy"] == agent.name
            ]
    return {"speed": speed, "eval": final_eval, "step": step, "episodes": episode}


# ---- command line ------------------------------------------------------------------------------
def _parse_overrides(items: list[str], cfg_cls: type) -> dict[str, Any]:
    fields = {f.name: f for f in dataclasses.fields(cfg_cls)}
    out: dict[str, Any] = {}
    defaults = cfg_cls()
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or key not in fields:
            raise SystemExit(f"--set {item!r}: expected KEY=VALUE with KEY in {sorted(fields)}")
        kind = type(getattr(defaults, key))
        if kind is bool:
            out[key] = value.lower() in ("1", "true", "yes")
        else:
            out[key] = kind(value)
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m examples.train", description=__doc__.split("\n\n")[0])
    p.add_argument("--agent", choices=sorted(AGENTS), required=True)
    p.add_argument(
        "--steps", type=int, required=True, help="total env steps (a resumed run continues to this)"
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--resume", action="store_true", help="continue from OUT/checkpoint")
    p.add_argument("--env-kwargs", type=json.loads, default={}, help="JSON kwargs for the simulator")
    p.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE", help="override a hyperparameter"
    )
    p.add_argument("--eval-every", type=int, default=10_000)
    p.add_argument("--eval-episodes", type=int, default=30)
    p.add_argument(
        "--eval-alphas", type=lambda s: tuple(float(x) for x in s.split(",")), default=VALIDATION_ALPHAS
    )
    p.add_argument("--eval-seed", type=int, default=VALIDATION_SEED, help="validation seed (never 0)")
    p.add_argument("--eval-env", type=json.loads, default={}, help="JSON WorldParams overrides at evaluation")
    p.add_argument("--eval-j-emg", type=float, default=5.0, help="emergency jerk limit at evaluation")
    p.add_argument("--checkpoint-every", type=int, default=25_000)
    p.add_argument(
        "--snapshot-every", type=int, default=0, help="model-only snapshots for model selection (0: none)"
    )
    p.add_argument("--threads", type=int, default=1, help="torch threads (the machine has 2 cores)")
    p.add_argument("--no-progress", action="store_true")
    args = p.parse_args(argv)

    torch.set_num_threads(args.threads)
    try:
        spec = RunSpec(
            agent=args.agent,
            seed=args.seed,
            env_kwargs=args.env_kwargs,
            overrides=_parse_overrides(args.set, AGENTS[args.agent][1]),
            eval_every=args.eval_every,
            eval_episodes=args.eval_episodes,
            eval_alphas=args.eval_alphas,
            eval_j_emg=args.eval_j_emg,
            eval_env_kwargs=args.eval_env,
            eval_seed=args.eval_seed,
        )
    except ValueError as exc:
        p.error(str(exc))
    if not args.resume and (args.out / "checkpoint").exists():
        raise SystemExit(
            f"{args.out} already holds a run; pass --resume to continue it or choose another --out"
        )
    try:
        summary = train(
            spec,
            args.steps,
            args.out,
            resume=args.resume,
            checkpoint_every=args.checkpoint_every,
            snapshot_every=args.snapshot_every,
            progress=not args.no_progress,
            command=[sys.executable, "-m", "examples.train", *(argv or sys.argv[1:])],
            log_evals=True,
        )
    except CheckpointError as exc:
        raise SystemExit(f"cannot resume: {exc}") from None
    print(json.dumps(json_safe(summary), indent=2, allow_nan=False))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
