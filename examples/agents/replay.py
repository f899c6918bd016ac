"""Uniform experience replay for dict observations (numpy storage, torch batches), n-step aware.

A stored transition is ``(obs, action, reward, next_obs, done, end, next_mask, alpha)``:

* ``done``: no bootstrap after it (goal, collision, interference; the time limit too when the
  agent stores it as a terminal);
* ``end``: the episode ended here (``done`` or a bootstrapped time-limit truncation), so the
  next stored transition belongs to another episode;
* ``next_mask``: the acting mask ``A_PSA(s')`` of the next state, over which the TD target
  maximises (empty: the next action is surely an interference, worth ``-lam``);
* ``alpha``: the CVaR level of the episode (IQN logs it; ``target_alpha="episode"`` uses it).

``sample(batch, n_step, gamma)`` returns n-step transitions assembled from consecutive stored
ones at sampling time (no pending state to checkpoint): ``rewards`` = ``sum_k gamma^k r_{t+k}``
over up to ``n_step`` steps, stopping after an episode end or at the newest stored transition;
``next_obs``/``dones``/``next_masks`` of the last step used and ``discounts`` = ``gamma^m`` (m
steps used). With ``n_step = 1`` it is the ordinary one-step batch with ``discounts = gamma``.
The buffer's state (contents, write position and the sampling RNG) round-trips through
``state_dict`` so that a resumed run samples the same batches.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import torch


class ReplayBuffer:
    def __init__(self, obs_space: Any, capacity: int, seed: int, n_actions: int = 3) -> None:
        self.capacity = int(capacity)
        self.shapes = {k: (tuple(s.shape), s.dtype) for k, s in obs_space.spaces.items()}
        self.obs = {k: np.zeros((capacity, *sh), dt) for k, (sh, dt) in self.shapes.items()}
        self.next_obs = {k: np.zeros((capacity, *sh), dt) for k, (sh, dt) in self.shapes.items()}
        self.actions = np.zeros(capacity, np.int64)
        self.rewards = np.zeros(capacity, np.float32)
        self.dones = np.zeros(capacity, np.float32)
        self.ends = np.zeros(capacity, bool)
        self.next_masks = np.ones((capacity, n_actions), bool)
        self.alphas = np.ones(capacity, np.float32)
        self.pos = 0
        self.size = 0
        self.rng = np.random.default_rng(seed)

    def __len__(self) -> int:
        return self.size

    def add(
        self,
        obs: Mapping[str, np.ndarray],
        action: int,
        reward: float,
        next_obs: Mapping[str, np.ndarray],
        done: bool,
        alpha: float = 1.0,
        *,
        end: bool | None = None,
        next_mask: np.ndarray | None = None,
    ) -> None:
        i = self.pos
        for k in self.obs:
            self.obs[k][i] = obs[k]
            self.next_obs[k][i] = next_obs[k]
        self.actions[i], self.rewards[i], self.dones[i], self.alphas[i] = action, reward, done, alpha
        self.ends[i] = bool(done) if end is None else bool(end) or bool(done)
        self.next_masks[i] = True if next_mask is None else next_mask
        self.pos = (i + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def nstep_indices(
        self, idx: np.ndarray, n_step: int, gamma: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """For start indices ``idx``: (discounted reward sums, index of the last transition used,
        gamma^m with m the steps used)."""
        ret = np.zeros(idx.shape, np.float64)
        disc = np.ones(idx.shape, np.float64)
        last = idx.copy()
        alive = np.ones(idx.shape, bool)
        for k in range(n_step):
            j = (idx + k) % self.capacity
            if k > 0:  # the next stored transition continues the episode unless one ended or
                alive &= j != self.pos  # we reached the newest one (the write head)
            ret += np.where(alive, disc * self.rewards[j], 0.0)
            last = np.where(alive, j, last)
            disc = np.where(alive, disc * gamma, disc)
            alive &= ~self.ends[j]
        return ret.astype(np.float32), last, disc.astype(np.float32)

    def sample(self, batch_size: int, n_step: int = 1, gamma: float = 0.99) -> dict[str, Any]:
        idx = self.rng.integers(0, self.size, size=batch_size)
        ret, last, disc = self.nstep_indices(idx, n_step, gamma)
        return {
            "obs": {k: torch.from_numpy(v[idx]) for k, v in self.obs.items()},
            "next_obs": {k: torch.from_numpy(v[last]) for k, v in self.next_obs.items()},
            "actions": torch.from_numpy(self.actions[idx]),
            "rewards": torch.from_numpy(ret),
            "dones": torch.from_numpy(self.dones[last]),
            "next_masks": torch.from_numpy(self.next_masks[last]),
            "discounts": torch.from_numpy(disc),
            "alphas": torch.from_numpy(self.alphas[idx]),
        }

    # ---- persistence (only the filled part is stored) -----------------------------------
    def state_dict(self) -> dict[str, Any]:
        n = self.size
        arrays: dict[str, np.ndarray] = {}
        for k in self.obs:
            arrays[f"obs.{k}"] = self.obs[k][:n]
            arrays[f"next_obs.{k}"] = self.next_obs[k][:n]
        arrays.update(
            actions=self.actions[:n],
            rewards=self.rewards[:n],
            dones=self.dones[:n],
            ends=self.ends[:n],
            next_masks=self.next_masks[:n],
            alphas=self.alphas[:n],
        )
        return {
            "arrays": arrays,
            "pos": self.pos,
            "size": n,
            "capacity": self.capacity,
            "rng": self.rng.bit_generator.state,
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        if int(state["capacity"]) != self.capacity:
            raise ValueError(f"replay capacity {state['capacity']} != {self.capacity}")
        n = int(state["size"])
        a = state["arrays"]
        for k in self.obs:
            self.obs[k][:n] = a[f"obs.{k}"]
            self.next_obs[k][:n] = a[f"next_obs.{k}"]
        self.actions[:n], self.rewards[:n] = a["actions"], a["rewards"]
        self.dones[:n], self.ends[:n], self.alphas[:n] = a["dones"], a["ends"], a["alphas"]
        self.next_masks[:n] = a["next_masks"]
        self.pos, self.size = int(state["pos"]), n
        self.rng.bit_generator.state = state["rng"]
