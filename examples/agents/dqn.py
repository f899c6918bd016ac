"""Deep Sets DQN baseline (paper, section V-B: "a balanced policy by DQN with lambda = 1").

Read top to bottom:

1. ``psi = DeepSetsEncoder(obs)`` (the same encoder as IQN, ``encoder.py``; the simulator's
   ``policy_mask`` enters beside the ego state).
2. ``Q(s, .) = head(psi)``.
3. Target, over the actions the greedy policy can take in the next state (the acting mask
   ``A_PSA(s')`` stored with the transition)::

       a* = argmax_{a' in A_PSA(s')} Q_online(s', a')         (double Q-learning)
       y  = R + gamma^m (1 - done) Q_target(s', a*)            if A_PSA(s') is not empty
       y  = R + gamma^m (1 - done) (-lam)                      if it is empty

   (an empty mask: whatever the agent does next is an interference, reward ``-lam``, and the
   episode ends). ``R`` and ``m`` are the n-step return and its length (``replay.py``; ``n_step
   = 1``: ``R = r``, ``m = 1``). With ``double_q=False`` the target network picks ``a*`` (Mnih
   et al. 2015); with ``masked_target=False`` the max runs over all actions (the old target, kept
   to measure against).
4. Loss: Huber (smooth L1, delta = 1) on the TD error; Adam; gradient-norm clipping.
5. Acting: greedy ``argmax_a Q`` over ``A_PSA(s)``; exploration draws uniformly from the policy
   mask (``encoder.exploration_set``); ``alpha`` is accepted and ignored (risk neutral).

Every hyperparameter is in :class:`DQNConfig` (the shared ones equal IQN's defaults).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import nn

from .encoder import DeepSetsEncoder, exploration_set, masked_argmax, obs_to_torch


@dataclass(frozen=True)
class DQNConfig:
    # reward and return
    lam: float = 1.0  # interference penalty lambda (paper: 1)
    gamma: float = 0.99
    # network
    hidden: int = 64
    rho_hidden: int = 128
    features: int = 64
    history: str = "element"
    # optimisation
    lr: float = 5e-4
    # Adam's eps: Dopamine's 0.01 / 32 suits Atari value scales; with the rare +-1 rewards here the
    # gradients are ~1e-4 and that eps shrinks the steps (measured, IQN on the tiny run of
    # tests/test_rl_train.py: 2 of 3 seeds learned with 3.1e-4, 6 of 6 with 1e-8).
    adam_eps: float = 1e-8
    batch_size: int = 32
    grad_clip: float = 10.0
    buffer_size: int = 100_000
    learning_starts: int = 2_000
    train_every: int = 4
    target_every: int = 2_000
    # exploration
    eps_start: float = 1.0
    eps_end: float = 0.02
    eps_decay_steps: int = 50_000
    explore: str = "policy"  # random actions from: "policy" mask, "psa" (A_PSA), "all" (paper: A)
    act_on_mask: bool = True  # greedy over A_PSA when it is not empty (train and eval)
    timeout_is_terminal: bool = True  # store the time limit as a terminal (no bootstrap)
    # the learning problem (issue 12): inputs and targets
    mask_input: bool = True  # the policy mask (n_stack x A) as a network input
    masked_target: bool = True  # target max over A_PSA(s'); an empty mask is worth -lam
    double_q: bool = True  # the online network picks a*, the target network evaluates it
    n_step: int = 1  # n-step returns (replay.py)


class QNetwork(nn.Module):
    def __init__(self, n_stack: int, n_actions: int, cfg: DQNConfig) -> None:
        super().__init__()
        self.encoder = DeepSetsEncoder(
            n_stack,
            hidden=cfg.hidden,
            rho_hidden=cfg.rho_hidden,
            features=cfg.features,
            history=cfg.history,
            n_mask=n_stack * n_actions if cfg.mask_input else 0,
        )
        d = self.encoder.out_dim
        self.head = nn.Sequential(
            nn.Linear(d, cfg.rho_hidden), nn.ReLU(), nn.Linear(cfg.rho_hidden, n_actions)
        )

    def forward(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        return self.head(self.encoder(obs))


class DQNAgent:
    name = "dqn"
    risk_sensitive = False

    def __init__(self, n_stack: int, n_actions: int, cfg: DQNConfig) -> None:
        self.cfg, self.n_actions = cfg, n_actions
        self.online = QNetwork(n_stack, n_actions, cfg)
        self.target = copy.deepcopy(self.online).requires_grad_(False)
        self.optimizer = torch.optim.Adam(self.online.parameters(), lr=cfg.lr, eps=cfg.adam_eps)
        self.updates = 0

    @torch.no_grad()
    def risk_values(self, obs: dict[str, Any], alpha: float = 1.0, *, sample: bool = False) -> np.ndarray:
        """Q of every action (alpha is ignored: DQN is risk neutral)."""
        return self.online(obs_to_torch(obs))[0].numpy()

    def greedy(self, obs: dict[str, Any], alpha: float = 1.0, mask: np.ndarray | None = None) -> int:
        return masked_argmax(self.risk_values(obs), mask, self.cfg.act_on_mask)

    def act(
        self,
        obs: dict[str, Any],
        *,
        epsilon: float,
        alpha: float,
        rng: np.random.Generator,
        mask: np.ndarray | None = None,
    ) -> int:
        if rng.random() < epsilon:
            return int(rng.choice(exploration_set(obs, mask, self.cfg.explore, self.n_actions)))
        return self.greedy(obs, mask=mask)

    @torch.no_grad()
    def td_target(self, batch: dict[str, Any]) -> torch.Tensor:
        """(B,) targets ``R + gamma^m (1 - done) V(s')`` as in the module docstring."""
        cfg = self.cfg
        q_target = self.target(batch["next_obs"])
        q_pick = self.online(batch["next_obs"]) if cfg.double_q else q_target
        if cfg.masked_target:
            q_pick = q_pick.masked_fill(~batch["next_masks"], -torch.inf)
        a_star = q_pick.argmax(dim=1, keepdim=True)  # an all -inf row picks 0: replaced below
        v_next = q_target.gather(1, a_star).squeeze(1)
        if cfg.masked_target:
            v_next = torch.where(batch["next_masks"].any(dim=1), v_next, torch.full_like(v_next, -cfg.lam))
        return batch["rewards"] + batch["discounts"] * (1.0 - batch["dones"]) * v_next

    def update(self, batch: dict[str, Any]) -> dict[str, float]:
        cfg = self.cfg
        target = self.td_target(batch)
        q = self.online(batch["obs"]).gather(1, batch["actions"][:, None]).squeeze(1)
        loss = nn.functional.smooth_l1_loss(q, target)
        self.optimizer.zero_grad()
        loss.backward()
        nn.utils.clip_grad_norm_(self.online.parameters(), cfg.grad_clip)
        self.optimizer.step()
        self.updates += 1
        return {"loss": loss.item(), "q_mean": q.detach().mean().item()}

    def sync_target(self) -> None:
        self.target.load_state_dict(self.online.state_dict())

    def state_dict(self) -> dict[str, Any]:
        return {
            "online": self.online.state_dict(),
            "target": self.target.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "updates": self.updates,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.online.load_state_dict(state["online"])
        self.target.load_state_dict(state["target"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.updates = int(state["updates"])
