"""Baseline policies that need no learning (paper, section V-A).

``RuleBasedPolicy``: the fastest safe action of ``A`` (the largest PSA jerk), otherwise the
lowest-|jerk| emergency action within the configured emergency jerk limit ``j_emg`` (the
evaluation sweeps ``j_emg`` over 1..7 m/s^3). ``RandomSafePolicy``: a uniformly random PSA action
of ``A``, otherwise the same emergency action (the reference the learned agents must beat).

Both exist in two forms: as ``(obs, mask) -> index`` callables for an env wrapped by
``rl_adapters.ShieldWrapper(mode="eval")`` (the wrapper applies the emergency action when the
index is not safe, with its own ``config.j_emg``) and, through :meth:`shielded`, as a
``rl_adapters.SafePolicy`` that decides from a scene alone.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

import shield
from rl_adapters import SafePolicy


class RuleBasedPolicy:
    def __init__(self, config: Any = None, *, j_emg: float | None = None) -> None:
        config = shield.Config() if config is None else config
        if j_emg is not None:
            config = dataclasses.replace(config, j_emg=j_emg)
        self.config = config
        self._order = np.argsort(config.actions)[::-1]  # fastest (largest jerk) first

    def __call__(self, obs: Any, mask: np.ndarray) -> int:
        for i in self._order:
            if mask[i]:
                return int(i)
        return int(self._order[0])  # nothing is safe: the shield replaces it by the emergency action

    def shielded(self) -> SafePolicy:
        return SafePolicy(self, self.config, uses_mask=True)


class RandomSafePolicy:
    def __init__(self, seed: int, config: Any = None) -> None:
        self.config = shield.Config() if config is None else config
        self.rng = np.random.default_rng(seed)

    def __call__(self, obs: Any, mask: np.ndarray) -> int:
        safe = np.flatnonzero(mask)
        if safe.size == 0:
            return int(self.rng.integers(len(mask)))  # replaced by the emergency action
        return int(self.rng.choice(safe))

    def shielded(self) -> SafePolicy:
        return SafePolicy(self, self.config, uses_mask=True)
