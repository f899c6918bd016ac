"""Agents for the occluded-intersection benchmark: Deep Sets IQN and DQN, rule-based baselines.

* ``encoder``: the paper's Deep Sets encoder (phi/rho for real and ghost vehicles);
* ``iqn``: IQN with CVaR_alpha action selection; ``dqn``: the DQN baseline;
* ``rule_based``: fastest safe action / random safe action, emergency action otherwise;
* ``replay``: uniform replay buffer; ``checkpoint``: save/load with metadata and checksums;
* ``evaluate``: success rate, crossing time and J_interference on fixed seeds.
"""

from __future__ import annotations

from .dqn import DQNAgent, DQNConfig
from .iqn import IQNAgent, IQNConfig

AGENTS: dict[str, tuple[type, type]] = {"iqn": (IQNAgent, IQNConfig), "dqn": (DQNAgent, DQNConfig)}

__all__ = ["AGENTS", "DQNAgent", "DQNConfig", "IQNAgent", "IQNConfig"]
