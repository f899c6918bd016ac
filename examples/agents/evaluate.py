"""Evaluate a policy behind the shield on fixed scenario seeds (paper, section VI-B metrics).

The env must be a :class:`rl_adapters.ShieldWrapper` in ``"eval"`` mode: an unsafe action is
replaced by the emergency action within the wrapper's ``config.j_emg``. Metrics per run:

* ``success_rate``: episodes that reached the goal; ``collision_rate``, ``timeout_rate``;
* ``mean_time`` [s]: average crossing time of the successful episodes (steps x dt);
* ``j_interference``: sum of squared emergency jerks / episodes (paper's J_interference);
* ``interferences``: emergency actions per episode; ``unverified``: fallback actions (no PSA
  jerk existed) in total; ``mean_abs_jerk`` [m/s^3]: mean |executed jerk| over all steps;
* ``follower_contacts``: episodes with a contact from a vehicle behind (outside H, reported
  apart from collisions).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class EvalResult:
    episodes: int
    success_rate: float
    collision_rate: float
    timeout_rate: float
    mean_time: float
    j_interference: float
    interferences: float
    unverified: int
    mean_abs_jerk: float
    follower_contacts: int

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def evaluate(
    policy: Callable[[Any, np.ndarray], int], env: Any, seeds: Sequence[int], dt: float | None = None
) -> EvalResult:
    """Run one episode per seed with ``policy(obs, mask) -> index`` on a shielded eval env."""
    if getattr(env, "mode", None) != "eval":
        raise ValueError("evaluate() needs a ShieldWrapper in 'eval' mode")
    dt = env.config.dt if dt is None else dt
    actions = env.config.actions
    goals = collisions = timeouts = contacts = unverified = 0
    times: list[float] = []
    sum_sq = 0.0
    n_interf = 0
    abs_jerks: list[float] = []
    for seed in seeds:
        obs, info = env.reset(seed=int(seed))
        steps, contact = 0, False
        while True:
            index = policy(obs, env.get_wrapper_attr("action_masks")())
            obs, _, terminated, truncated, info = env.step(index)
            steps += 1
            jerk = info["emergency_jerk"] if info.get("interference") else actions[index]
            abs_jerks.append(abs(float(info.get("jerk", jerk))))
            unverified += 0 if info.get("emergency_verified", True) else 1
            contact = contact or bool(info.get("follower_contact", False))
            if terminated or truncated:
                break
        goals += bool(info.get("goal", False))
        collisions += bool(info.get("collision", False))
        timeouts += bool(info.get("timeout", False)) or (truncated and not terminated)
        contacts += contact
        sum_sq += float(info["episode_sum_sq_jerk"])
        n_interf += int(info["episode_interferences"])
        if info.get("goal", False):
            times.append(steps * dt)
    n = len(seeds)
    return EvalResult(
        episodes=n,
        success_rate=goals / n,
        collision_rate=collisions / n,
        timeout_rate=timeouts / n,
        mean_time=float(np.mean(times)) if times else float("nan"),
        j_interference=sum_sq / n,
        interferences=n_interf / n,
        unverified=unverified,
        mean_abs_jerk=float(np.mean(abs_jerks)) if abs_jerks else 0.0,
        follower_contacts=contacts,
    )
