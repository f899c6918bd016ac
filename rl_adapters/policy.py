"""Put any policy behind the shield, without a wrapper around the env.

``SafePolicy(policy, config)(obs, scene)`` asks ``policy`` for an action index, keeps it when
it is PSA in ``scene`` and otherwise replaces it by ``shield.emergency_action(scene, config)``:
the same rule as :class:`~rl_adapters.ShieldWrapper` in ``"eval"`` mode. Use the wrapper for
training and benchmarking, this adapter to drive a deployed policy (or a simulator without the
wrapper).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

import shield

from .wrapper import Verifier, safe_mask


@dataclass(frozen=True)
class SafeDecision:
    """One shielded decision.

    ``env_action``: what to pass to ``env.step`` (the index when it was safe, else the float
    emergency jerk); ``jerk``: the jerk executed [m/s^3]; ``proposed``: the policy's index;
    ``interfered``: the proposal was not PSA; ``verified``: the executed jerk is PSA (False only
    for the shield's unverified fallback); ``mask``: the PSA mask over ``config.actions``.
    """

    env_action: int | float
    jerk: float
    proposed: int
    interfered: bool
    verified: bool
    mask: np.ndarray


class SafePolicy:
    """Shield ``policy`` (a callable ``obs -> index``, or ``(obs, mask) -> index`` when
    ``uses_mask``) with the shield ``config`` (``j_emg`` = emergency jerk limit)."""

    def __init__(
        self,
        policy: Callable[..., int],
        config: Any = None,
        *,
        uses_mask: bool = False,
        verifier: Verifier | None = None,
    ) -> None:
        self.policy = policy
        self.config = shield.Config() if config is None else config
        self.uses_mask = uses_mask
        self.verifier: Verifier = shield if verifier is None else verifier

    def mask(self, scene: Any) -> np.ndarray:
        """The PSA mask over ``config.actions`` in ``scene``."""
        return safe_mask(tuple(self.verifier.safe_actions(scene, self.config)), self.config.actions)

    def __call__(self, obs: Any, scene: Any) -> SafeDecision:
        mask = self.mask(scene)
        index = int(self.policy(obs, mask.copy()) if self.uses_mask else self.policy(obs))
        if not 0 <= index < len(self.config.actions):
            raise ValueError(f"policy returned {index}, not an index of config.actions")
        if mask[index]:
            return SafeDecision(index, float(self.config.actions[index]), index, False, True, mask)
        emg = self.verifier.emergency_action(scene, self.config)
        return SafeDecision(float(emg.jerk), float(emg.jerk), index, True, bool(emg.verified), mask)
