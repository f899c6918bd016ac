"""Deep Sets IQN with risk-sensitive (CVaR_alpha) action selection (paper, section V-C).

Implicit Quantile Networks (Dabney et al. 2018), read top to bottom:

1. ``psi = DeepSetsEncoder(obs)`` (``encoder.py``; the simulator's ``policy_mask`` enters
   beside the ego state), computed once per state.
2. Quantile embedding: ``phi(tau) = ReLU(W cos(pi * i * tau) + b)``, ``i = 1..n_cos`` (64
   cosines; ``i`` starts at 1 as in Dopamine and pfrl: ``i = 0`` is a constant the bias already
   provides).
3. ``Z_tau(s, .) = head(psi * phi(tau))``: one quantile value per action for every ``tau``.
4. Loss: quantile Huber loss (kappa = 1) between ``N = 64`` online quantiles and ``N' = 64``
   target samples (below), summed over the online quantiles and averaged over the target samples
   and the batch (IQN eq. 3, as in Dopamine).
5. Acting: ``CVaR_alpha(s, a) = E_{tau ~ U(0, alpha)} Z_tau(s, a)`` with ``K = 32`` taus;
   ``pi_alpha(s) = argmax_a CVaR_alpha(s, a)`` over ``A_PSA(s)``; exploration draws uniformly
   from the policy mask (``encoder.exploration_set``). During training ``alpha ~ U(0, 1)`` is
   drawn once per episode (``train.py``) and the taus are sampled; at evaluation the taus are the
   midpoints ``alpha (k + 1/2) / K`` (the same integral without sampling noise, so a greedy
   evaluation is deterministic). One network serves every ``alpha`` at run time.

Target. ``R + gamma^m (1 - done) Z_target(s', a*; tau')`` with ``a*`` chosen among the actions the
greedy policy can take in the next state, the acting mask ``A_PSA(s')`` stored with the
transition; an empty mask means the next action is surely an interference, so the
target is the point mass ``R + gamma^m (-lam)``. ``R``, ``m``: the n-step return and its length
(``replay.py``). With ``double_q`` (default) the online network picks ``a*`` and the target
network evaluates it (van Hasselt et al. 2016); ``masked_target=False`` picks over all actions
(the old target, kept to measure against).

Risk level as an input (``alpha_input``, default on) and the target action rule
(``target_alpha``). A network that is not conditioned on alpha holds one return distribution per
(s, a), that of *one* continuation policy; with the risk-neutral continuation (``"neutral"``: ``a* =
argmax_a mean Z(s', a)``, Dopamine's IQN) CVaR_alpha ranks the actions now by the lower tail of
"take a, then continue risk-neutrally". For a small alpha that is time-inconsistent: the cautious
policy fears the risks its reckless continuation would take, so delaying always looks better
(measured, ``s0-iqn-n3`` in ``examples/agents/README.md``: at alpha = 0.1 the greedy policy stood
still 20-35 m before the stop line with every action safe until the time limit in 16 of 30
validation episodes, CVaR_0.1 of accelerating below that of braking). So the network takes alpha
as an input: ``Z(s, a; tau | alpha)`` is the return distribution of the alpha-policy itself, and the
target picks ``a*`` by CVaR at the transition's own alpha (``"own"``, the episode's alpha stored in
the replay) and evaluates ``Z_target(s', a*; tau' | alpha)``. The embedding is a gate ``psi * (1 +
W' cos(pi i alpha) + b')`` with ``W'``, ``b'`` zero at initialisation: the network starts as the
unconditioned one and grows an alpha-dependence where the returns of the alpha-policies differ (a
ReLU embedding like tau's, measured on the one-step distribution test of ``tests/test_rl_iqn.py``:
0 of 6 seeds within its tolerances, the gate 5 of 6). One network still serves every alpha
at run time (paper V-C); alpha ~ U(0, 1) per training episode. Without ``alpha_input`` the rules
``"neutral"`` and ``"episode"`` (a* by CVaR at the stored alpha, which then regresses one
distribution onto a mixture of continuation policies) remain, to measure against.

Every hyperparameter is in :class:`IQNConfig`.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import nn

from .encoder import DeepSetsEncoder, exploration_set, masked_argmax, obs_to_torch


@dataclass(frozen=True)
class IQNConfig:
    # reward and return
    lam: float = 1.0  # interference penalty lambda (paper: 1)
    gamma: float = 0.99
    # network
    hidden: int = 64  # phi width and pooled size
    rho_hidden: int = 128
    features: int = 64  # per rho; psi has 2 * features
    history: str = "element"  # how the 5 stacked frames enter the Deep Sets (encoder.py)
    n_cos: int = 64  # cosine features of the tau (and alpha) embedding
    # IQN
    n_tau: int = 64  # N: online quantile samples per update
    n_tau_target: int = 64  # N': target quantile samples
    n_tau_policy: int = 32  # K: taus for the risk measure when acting
    kappa: float = 1.0  # Huber threshold
    alpha_input: bool = True  # Z(s, a; tau | alpha): the alpha-policy's own distribution (docstring)
    target_alpha: str = "own"  # target action rule: "own" (needs alpha_input), "neutral", "episode"
    # optimisation
    lr: float = 5e-4
    # Adam's eps: Dopamine's 0.01 / 32 suits Atari value scales; with the rare +-1 rewards here the
    # gradients are ~1e-4 and that eps shrinks the steps (measured, IQN on the tiny run of
    # tests/test_rl_train.py: 2 of 3 seeds learned with 3.1e-4, 6 of 6 with 1e-8).
    adam_eps: float = 1e-8
    batch_size: int = 32
    grad_clip: float = 10.0
    buffer_size: int = 100_000
    learning_starts: int = 2_000  # env steps before the first update
    train_every: int = 4  # env steps per gradient update
    target_every: int = 2_000  # env steps per hard target-network copy
    # exploration (epsilon-greedy, linear decay)
    eps_start: float = 1.0
    eps_end: float = 0.02
    eps_decay_steps: int = 50_000
    explore: str = "policy"  # random actions from: "policy" mask, "psa" (A_PSA), "all" (paper: A)
    act_on_mask: bool = True  # greedy over A_PSA when it is not empty (train and eval)
    timeout_is_terminal: bool = True  # store the time limit as a terminal (no bootstrap)
    # the learning problem (issue 12): inputs and targets
    mask_input: bool = True  # the policy mask (n_stack x A) as a network input
    masked_target: bool = True  # a* among A_PSA(s'); an empty mask is worth -lam
    double_q: bool = True  # the online network picks a*, the target network evaluates it
    n_step: int = 1  # n-step returns (replay.py)


def quantile_huber_loss(
    pred: torch.Tensor, target: torch.Tensor, taus: torch.Tensor, kappa: float
) -> torch.Tensor:
    """IQN loss: pred (B, N) quantile values at taus (B, N); target (B, N') samples.

    ``rho_tau(u) = |tau - 1{u < 0}| * Huber_kappa(u) / kappa`` with ``u = target - pred``;
    sum over the N online quantiles, mean over the N' target samples and the batch.
    """
    u = target[:, None, :] - pred[:, :, None]  # (B, N, N')
    abs_u = u.abs()
    huber = torch.where(abs_u <= kappa, 0.5 * u.pow(2), kappa * (abs_u - 0.5 * kappa))
    weight = (taus[:, :, None] - (u.detach() < 0).float()).abs()
    return (weight * huber / kappa).sum(dim=1).mean(dim=1).mean()


def cvar_taus(alpha: float | torch.Tensor, k: int, batch: int = 1, *, sample: bool = True) -> torch.Tensor:
    """(batch, k) quantile fractions for CVaR_alpha: ``U(0, alpha)`` samples or midpoints.

    ``alpha`` may be a tensor of shape (batch,) (one level per row); ``alpha = 1`` is the mean.
    """
    alpha = torch.as_tensor(alpha, dtype=torch.float32).reshape(-1, 1)
    if sample:
        u = torch.rand(batch, k)
    else:
        u = ((torch.arange(k, dtype=torch.float32) + 0.5) / k).expand(batch, k)
    return alpha * u


class IQNNetwork(nn.Module):
    def __init__(self, n_stack: int, n_actions: int, cfg: IQNConfig) -> None:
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
        self.register_buffer("i_pi", torch.arange(1, cfg.n_cos + 1, dtype=torch.float32) * math.pi)
        self.tau_embedding = nn.Linear(cfg.n_cos, d)
        self.alpha_embedding = nn.Linear(cfg.n_cos, d) if cfg.alpha_input else None
        if self.alpha_embedding is not None:  # starts as the unconditioned network (gate = 1)
            nn.init.zeros_(self.alpha_embedding.weight)
            nn.init.zeros_(self.alpha_embedding.bias)
        self.head = nn.Sequential(
            nn.Linear(d, cfg.rho_hidden), nn.ReLU(), nn.Linear(cfg.rho_hidden, n_actions)
        )

    def condition(self, psi: torch.Tensor, alpha: torch.Tensor | None) -> torch.Tensor:
        """psi (B, d) gated by the risk level's embedding (alpha (B,)); unchanged without
        ``alpha_input``."""
        if self.alpha_embedding is None:
            return psi
        if alpha is None:
            raise ValueError("this network is conditioned on alpha: pass the risk level")
        alpha = torch.as_tensor(alpha, dtype=torch.float32).reshape(-1, 1).expand(psi.shape[0], 1)
        return psi * (1.0 + self.alpha_embedding(torch.cos(alpha * self.i_pi)))

    def quantiles(self, psi: torch.Tensor, taus: torch.Tensor) -> torch.Tensor:
        """psi (B, d), taus (B, T) -> quantile values (B, T, n_actions)."""
        phi = torch.relu(self.tau_embedding(torch.cos(taus[..., None] * self.i_pi)))
        return self.head(psi[:, None, :] * phi)

    def forward(
        self, obs: dict[str, torch.Tensor], taus: torch.Tensor, alpha: torch.Tensor | float | None = None
    ) -> torch.Tensor:
        return self.quantiles(self.condition(self.encoder(obs), alpha), taus)


class IQNAgent:
    name = "iqn"
    risk_sensitive = True

    def __init__(self, n_stack: int, n_actions: int, cfg: IQNConfig) -> None:
        if cfg.target_alpha not in ("own", "neutral", "episode"):
            raise ValueError(f"target_alpha must be 'own', 'neutral' or 'episode', got {cfg.target_alpha!r}")
        if (cfg.target_alpha == "own") != cfg.alpha_input:
            raise ValueError("target_alpha 'own' goes with alpha_input=True, 'neutral'/'episode' without it")
        self.cfg, self.n_actions = cfg, n_actions
        self.online = IQNNetwork(n_stack, n_actions, cfg)
        self.target = copy.deepcopy(self.online).requires_grad_(False)
        self.optimizer = torch.optim.Adam(self.online.parameters(), lr=cfg.lr, eps=cfg.adam_eps)
        self.updates = 0

    # ---- acting ----------------------------------------------------------------------------
    @torch.no_grad()
    def risk_values(self, obs: dict[str, Any], alpha: float = 1.0, *, sample: bool = False) -> np.ndarray:
        """CVaR_alpha of every action in one observation (array of n_actions)."""
        taus = cvar_taus(alpha, self.cfg.n_tau_policy, sample=sample)
        return self.online(obs_to_torch(obs), taus, alpha).mean(dim=1)[0].numpy()

    @torch.no_grad()
    def quantile_values(self, obs: dict[str, Any], taus: torch.Tensor, alpha: float = 1.0) -> np.ndarray:
        """(T, n_actions) quantile values of one observation at ``taus`` (1, T) for the
        alpha-policy (figures)."""
        return self.online(obs_to_torch(obs), taus, alpha)[0].numpy()

    def greedy(self, obs: dict[str, Any], alpha: float = 1.0, mask: np.ndarray | None = None) -> int:
        """Evaluation policy: argmax_a CVaR_alpha (midpoint taus, deterministic)."""
        return masked_argmax(self.risk_values(obs, alpha, sample=False), mask, self.cfg.act_on_mask)

    def act(
        self,
        obs: dict[str, Any],
        *,
        epsilon: float,
        alpha: float,
        rng: np.random.Generator,
        mask: np.ndarray | None = None,
    ) -> int:
        """Training policy: epsilon-greedy around argmax_a CVaR_alpha with U(0, alpha) taus."""
        if rng.random() < epsilon:
            return int(rng.choice(exploration_set(obs, mask, self.cfg.explore, self.n_actions)))
        return masked_argmax(self.risk_values(obs, alpha, sample=True), mask, self.cfg.act_on_mask)

    # ---- learning ------------------------------------------------------------------------
    @torch.no_grad()
    def td_target(self, batch: dict[str, Any]) -> torch.Tensor:
        """(B, N') samples of ``R + gamma^m (1 - done) Z_target(s', a*)``, a* as in the docstring."""
        cfg, b = self.cfg, batch["actions"].shape[0]
        alpha = torch.ones(b) if cfg.target_alpha == "neutral" else batch["alphas"]
        cond = batch["alphas"] if cfg.alpha_input else None  # the alpha-policy's own continuation
        psi_next = self.target.condition(self.target.encoder(batch["next_obs"]), cond)
        taus_pick = cvar_taus(alpha, cfg.n_tau_policy, b)
        if cfg.double_q:
            z_pick = self.online(batch["next_obs"], taus_pick, cond)  # (B, K, A)
        else:
            z_pick = self.target.quantiles(psi_next, taus_pick)
        value = z_pick.mean(dim=1)  # (B, A)
        if cfg.masked_target:
            value = value.masked_fill(~batch["next_masks"], -torch.inf)
        a_star = value.argmax(dim=1)  # an all -inf row picks 0: replaced below
        z_next = self.target.quantiles(psi_next, torch.rand(b, cfg.n_tau_target))  # (B, N', A)
        z_next = z_next.gather(2, a_star[:, None, None].expand(b, cfg.n_tau_target, 1)).squeeze(2)
        if cfg.masked_target:
            empty = ~batch["next_masks"].any(dim=1, keepdim=True)
            z_next = torch.where(empty, torch.full_like(z_next, -cfg.lam), z_next)
        not_done = (1.0 - batch["dones"])[:, None]
        return batch["rewards"][:, None] + batch["discounts"][:, None] * not_done * z_next

    def update(self, batch: dict[str, Any]) -> dict[str, float]:
        cfg, b = self.cfg, batch["actions"].shape[0]
        target = self.td_target(batch)
        taus = torch.rand(b, cfg.n_tau)
        z = self.online(batch["obs"], taus, batch["alphas"] if cfg.alpha_input else None)  # (B, N, A)
        z = z.gather(2, batch["actions"][:, None, None].expand(b, cfg.n_tau, 1)).squeeze(2)
        loss = quantile_huber_loss(z, target, taus, cfg.kappa)
        self.optimizer.zero_grad()
        loss.backward()
        nn.utils.clip_grad_norm_(self.online.parameters(), cfg.grad_clip)
        self.optimizer.step()
        self.updates += 1
        return {"loss": loss.item(), "q_mean": z.detach().mean().item()}

    def sync_target(self) -> None:
        self.target.load_state_dict(self.online.state_dict())

    # ---- persistence ---------------------------------------------------------------------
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
