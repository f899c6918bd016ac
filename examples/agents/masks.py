"""The two action masks a learning agent sees (issue 12, item 2).

* ``A_PSA`` (the *acting* mask): the actions of ``A`` that are PSA under the shield
  configuration of the world (``j_emg`` = 5 m/s^3): ``ShieldWrapper.action_masks()``. An action
  outside it is an interference (training: reward ``-lam``, the episode ends; evaluation: the
  emergency action replaces it). The greedy policy acts on it, so the TD target maximises over it
  in the next state, and an empty ``A_PSA(s')`` is worth the terminal ``-lam``.
* the *policy* mask: the actions of ``A`` that are PSA when the emergency maneuvers may only use
  the policy's own jerk range (``j_emg = max |A|`` = 1.5 m/s^3). Under consistent observations a
  state reached through it always has a PSA action of ``A`` again (recursive feasibility with the
  policy's own jerks), so random exploration over it does not run into dead ends, and as an
  observation input it tells the network which actions keep the agent inside its own means.

:func:`policy_config` and :func:`policy_mask` compute the second mask from a scene;
:class:`PolicyMaskObservation` adds it to the observation (key ``policy_mask``, ``(n_stack, A)``
float32, frame 0 newest, like every other key) and to ``info["policy_safe_actions"]``. It is a
thin stand-in until the simulator provides the key itself: when the wrapped env's observation
space already has ``policy_mask`` it passes everything through unchanged.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np

import shield

KEY = "policy_mask"
INFO_KEY = "policy_safe_actions"


def policy_config(config: shield.Config) -> shield.Config:
    """The shield configuration whose emergency jerk limit is the policy's own: ``max |A|``."""
    j = max((abs(a) for a in config.actions if a), default=config.j_emg)
    return dataclasses.replace(config, j_emg=float(j))


def mask_of(safe: Sequence[float], actions: Sequence[float]) -> np.ndarray:
    """Boolean mask over ``actions`` of the jerks listed in ``safe`` (exact: both come from
    ``config.actions``)."""
    return np.array([a in safe for a in actions], dtype=bool)


def policy_mask(scene: Any, config: shield.Config) -> np.ndarray:
    """PSA of every action of ``config.actions`` under :func:`policy_config` (bool array)."""
    pc = policy_config(config)
    return mask_of(shield.safe_actions(scene, pc), pc.actions)


class PolicyMaskObservation(gym.Wrapper):  # type: ignore[type-arg]
    """Adds ``obs["policy_mask"]`` (stacked like the env's frames) and
    ``info["policy_safe_actions"]``; computed from ``info["scene"]`` with the env's own
    ``shield_config`` (module docstring). Place it *inside* ``ShieldWrapper``."""

    def __init__(self, env: gym.Env) -> None:  # type: ignore[type-arg]
        super().__init__(env)
        space = env.observation_space
        self.passthrough = KEY in space.spaces  # type: ignore[attr-defined]
        base = env.unwrapped
        self.config: shield.Config = getattr(base, "shield_config", None) or shield.Config()
        self.n_stack = int(space["ego"].shape[0])  # type: ignore[index]
        self.n_actions = len(self.config.actions)
        if not self.passthrough:
            spaces = dict(space.spaces)  # type: ignore[attr-defined]
            spaces[KEY] = gym.spaces.Box(0.0, 1.0, (self.n_stack, self.n_actions), np.float32)
            self.observation_space = gym.spaces.Dict(spaces)
        self._stack: np.ndarray | None = None

    def _add(self, obs: dict[str, np.ndarray], info: dict[str, Any], first: bool) -> dict[str, Any]:
        if self.passthrough:
            return obs
        m = policy_mask(info["scene"], self.config)
        info[INFO_KEY] = m
        row = m.astype(np.float32)
        if first or self._stack is None:
            stack = np.tile(row, (self.n_stack, 1))
        else:  # a new array each step: returned observations are never mutated afterwards
            stack = np.empty_like(self._stack)
            stack[1:] = self._stack[:-1]
            stack[0] = row
        self._stack = stack
        return {**obs, KEY: stack}

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        return self._add(obs, info, first=True), info

    def step(self, action: Any) -> tuple[Any, Any, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        return self._add(obs, info, first=False), reward, terminated, truncated, info


def add_policy_mask(env: gym.Env) -> gym.Env:  # type: ignore[type-arg]
    """``env`` with the policy mask in its observations (a no-op when it has it already)."""
    return PolicyMaskObservation(env)
