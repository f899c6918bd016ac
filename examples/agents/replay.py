"""Uniform experience replay for dict observations (numpy storage, torch batches).

A transition is ``(obs, action, reward, next_obs, done, alpha)``: ``done`` is the env's
``terminated`` (goal, collision, interference: no bootstrap); a time-limit truncation is not
``done``. ``alpha`` is the CVaR level of the episode the transition came from (IQN logs it; the
target rule can use it, see ``iqn.py``). The buffer's state (contents, write position and the
sampling RNG) round-trips through ``state_dict`` so that a resumed run samples the same batches.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import torch


class ReplayBuffer:
    def __init__(self, obs_space: Any, capacity: int, seed: int) -> None:
        self.capacity = int(capacity)
        self.shapes = {k: (tuple(s.shape), s.dtype) for k, s in obs_space.spaces.items()}
        self.obs = {k: np.zeros((capacity, *sh), dt) for k, (sh, dt) in self.shapes.items()}
        self.next_obs = {k: np.zeros((capacity, *sh), dt) for k, (sh, dt) in self.shapes.items()}
        self.actions = np.zeros(capacity, np.int64)
        self.rewards = np.zeros(capacity, np.float32)
        self.dones = np.zeros(capacity, np.float32)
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
    ) -> None:
        i = self.pos
        for k in self.obs:
            self.obs[k][i] = obs[k]
            self.next_obs[k][i] = next_obs[k]
        self.actions[i], self.rewards[i], self.dones[i], self.alphas[i] = action, reward, done, alpha
        self.pos = (i + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def sample(self, batch_size: int) -> dict[str, Any]:
        idx = self.rng.integers(0, self.size, size=batch_size)
        return {
            "obs": {k: torch.from_numpy(v[idx]) for k, v in self.obs.items()},
            "next_obs": {k: torch.from_numpy(v[idx]) for k, v in self.next_obs.items()},
            "actions": torch.from_numpy(self.actions[idx]),
            "rewards": torch.from_numpy(self.rewards[idx]),
            "dones": torch.from_numpy(self.dones[idx]),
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
            actions=self.actions[:n], rewards=self.rewards[:n], dones=self.dones[:n], alphas=self.alphas[:n]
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
        self.dones[:n], self.alphas[:n] = a["dones"], a["alphas"]
        self.pos, self.size = int(state["pos"]), n
        self.rng.bit_generator.state = state["rng"]
