"""Agents for the occluded-intersection benchmark: Deep Sets IQN and DQN, rule-based baselines.

* ``encoder``: the paper's Deep Sets encoder (phi/rho for real and ghost vehicles);
* ``iqn``: IQN with CVaR_alpha action selection; ``dqn``: the DQN baseline;
* ``rule_based``: fastest safe action / random safe action, emergency action otherwise;
* the two masks: the acting mask A_PSA (``ShieldWrapper.action_masks()``) and the policy mask
  (PSA under the policy's own jerk range: the simulator's ``obs['policy_mask']``);
* ``replay``: uniform replay buffer with n-step sampling; ``checkpoint``: save/load with metadata
  and checksums. (Evaluation: ``examples.evaluate``, the one evaluator.)
"""

from __future__ import annotations

from .dqn import DQNAgent, DQNConfig
from .iqn import IQNAgent, IQNConfig

AGENTS: dict[str, tuple[type, type]] = {"iqn": (IQNAgent, IQNConfig), "dqn": (DQNAgent, DQNConfig)}

__all__ = ["AGENTS", "DQNAgent", "DQNConfig", "IQNAgent", "IQNConfig"]
