"""IQN pieces: quantile Huber loss, CVaR_alpha, risk-sensitive action choice, one full update."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest
import torch
from torch import nn

from examples.agents.dqn import DQNAgent, DQNConfig
from examples.agents.encoder import DeepSetsEncoder, masked_argmax
from examples.agents.iqn import IQNAgent, IQNConfig, cvar_taus, quantile_huber_loss

torch.set_num_threads(1)

OBS_SPACE = gym.spaces.Dict(
    {
        "ego": gym.spaces.Box(-np.inf, np.inf, (5, 4), np.float32),
        "vehicles": gym.spaces.Box(-np.inf, np.inf, (5, 12, 3), np.float32),
        "vehicles_mask": gym.spaces.Box(0, 1, (5, 12), np.float32),
        "ghosts": gym.spaces.Box(-np.inf, np.inf, (5, 2, 3), np.float32),
        "ghosts_mask": gym.spaces.Box(0, 1, (5, 2), np.float32),
        "front": gym.spaces.Box(-np.inf, np.inf, (5, 3), np.float32),
        "policy_mask": gym.spaces.Box(0, 1, (5, 3), np.float32),
    }
)


def mixture(n: int, rng: np.random.Generator) -> np.ndarray:
    """0.3 N(-10, 1) + 0.7 N(20, 2): bimodal, skewed."""
    low = rng.random(n) < 0.3
    return np.where(low, rng.normal(-10.0, 1.0, n), rng.normal(20.0, 2.0, n)).astype(np.float32)


def test_quantile_huber_loss_converges_to_known_quantiles():
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    taus = torch.tensor([[0.05, 0.15, 0.25, 0.5, 0.75, 0.9, 0.95]])
    theta = torch.zeros(1, taus.shape[1], requires_grad=True)
    opt = torch.optim.Adam([theta], lr=0.1)
    for _ in range(1500):
        y = torch.from_numpy(mixture(256, rng))[None]
        loss = quantile_huber_loss(theta, y, taus, kappa=1.0)
        opt.zero_grad()
        loss.backward()
        opt.step()
    true = np.quantile(mixture(400_000, np.random.default_rng(1)), taus[0].numpy())
    # kappa = 1 Huber quantiles differ from the quantiles by < kappa / 2 (and far less here)
    np.testing.assert_allclose(theta.detach()[0].numpy(), true, atol=0.6)


def test_quantile_loss_is_asymmetric_in_the_right_direction():
    # a prediction below the target costs tau per unit, above it (1 - tau)
    taus = torch.tensor([[0.9]])
    below = quantile_huber_loss(torch.tensor([[0.0]]), torch.tensor([[5.0]]), taus, 1.0)
    above = quantile_huber_loss(torch.tensor([[10.0]]), torch.tensor([[5.0]]), taus, 1.0)
    assert below.item() == pytest.approx(0.9 * 4.5) and above.item() == pytest.approx(0.1 * 4.5)


def empirical_quantile(samples: torch.Tensor):
    s = torch.sort(samples).values
    n = s.numel()
    return lambda taus: s[(taus * n).long().clamp(0, n - 1)]


@pytest.mark.parametrize("alpha", [1.0, 0.5, 0.1, 0.02])
def test_cvar_against_known_samples(alpha):
    torch.manual_seed(0)
    samples = torch.from_numpy(mixture(100_000, np.random.default_rng(2)))
    q = empirical_quantile(samples)
    s = torch.sort(samples).values
    expected = s[: int(alpha * s.numel())].mean().item()  # mean of the lowest alpha fraction
    if alpha == 1.0:
        assert expected == pytest.approx(samples.mean().item())
    mid = q(cvar_taus(alpha, 2000, sample=False)).mean().item()
    assert mid == pytest.approx(expected, abs=0.02)
    taus = cvar_taus(alpha, 20_000, sample=True)
    assert taus.min() >= 0.0 and taus.max() <= alpha
    assert q(taus).mean().item() == pytest.approx(expected, abs=0.35)  # Monte Carlo
    # a per-row alpha tensor draws each row from its own interval
    rows = cvar_taus(torch.tensor([0.1, 1.0]), 1000, 2)
    assert rows[0].max() <= 0.1 and rows[1].max() > 0.5


class KnownZ(nn.Module):
    """Action 0: Z = 0.4 surely. Action 1: Z = -1 w.p. 0.25, else +1 (mean 0.5, riskier).
    (0.25 is a multiple of 1/K, so the K = 32 midpoint quadrature is exact.)"""

    def forward(self, obs, taus, alpha=None):
        z0 = torch.full_like(taus, 0.4)
        z1 = torch.where(taus < 0.25, -1.0, 1.0)
        return torch.stack([z0, z1, torch.full_like(taus, -5.0)], dim=-1)


def zero_obs():
    return {k: np.zeros(s.shape, np.float32) for k, s in OBS_SPACE.spaces.items()}


def test_risk_sensitive_action_selection():
    # K = 4096 taus: the sampled CVaR of act() is within ~0.03 of the exact one (with K = 32 the
    # sampled mean of action 1 falls below 0.4 in ~30 % of the draws)
    torch.manual_seed(0)
    agent = IQNAgent(5, 3, IQNConfig(n_tau_policy=4096))
    agent.online = KnownZ()
    obs = zero_obs()
    assert agent.greedy(obs, 1.0) == 1  # risk neutral: the higher mean
    np.testing.assert_allclose(agent.risk_values(obs, 1.0)[:2], [0.4, 0.5], atol=1e-6)
    assert agent.greedy(obs, 0.5) == 0  # CVaR_0.5(a1) = (0.25 * -1 + 0.25 * 1) / 0.5 = 0
    np.testing.assert_allclose(agent.risk_values(obs, 0.5)[1], 0.0, atol=1e-6)
    np.testing.assert_allclose(agent.risk_values(obs, 0.2)[1], -1.0, atol=1e-6)
    assert agent.greedy(obs, 0.1) == 0
    rng = np.random.default_rng(0)
    assert agent.act(obs, epsilon=0.0, alpha=1.0, rng=rng) == 1
    assert agent.act(obs, epsilon=0.0, alpha=0.05, rng=rng) == 0
    mask = np.array([False, True, True])
    obs["policy_mask"][0] = [1.0, 1.0, 0.0]  # the policy mask of the newest frame: actions 0, 1
    safe_only = IQNAgent(5, 3, dataclasses.replace(IQNConfig(), explore="policy"))
    # random actions from the policy mask within A_PSA
    assert {safe_only.act(obs, epsilon=1.0, alpha=1.0, rng=rng, mask=mask) for _ in range(20)} == {1}
    psa = IQNAgent(5, 3, dataclasses.replace(IQNConfig(), explore="psa"))
    assert {psa.act(obs, epsilon=1.0, alpha=1.0, rng=rng, mask=mask) for _ in range(40)} == {1, 2}


class KnownTarget(nn.Module):
    """Target network, in every state: action 0: Z = 0 surely; action 1: Z = -1 w.p. 0.1, else +1
    (mean 0.8: far ahead with any K = 32 sampled taus; CVaR_0.1 = -1)."""

    def __init__(self):
        super().__init__()
        self.encoder = lambda obs: torch.zeros(obs["ego"].shape[0], 1)

    def condition(self, psi, alpha):
        return psi

    def quantiles(self, psi, taus):
        z1 = torch.where(taus < 0.1, -1.0, 1.0)
        return torch.stack([torch.zeros_like(taus), z1, torch.full_like(taus, -5.0)], dim=-1)


@pytest.mark.parametrize("rule", ["neutral", "episode"])
def test_target_action_rule(rule):
    """neutral: a* = argmax of the mean (action 1) for every stored alpha; episode: a* by the
    transition's own CVaR_alpha (alpha = 0.1 -> the sure action 0, alpha = 1 -> action 1)."""
    torch.manual_seed(0)
    agent = IQNAgent(5, 3, IQNConfig(target_alpha=rule, alpha_input=False, gamma=0.5, double_q=False))
    agent.target = KnownTarget()
    obs = {k: torch.zeros((4, *s.shape)) for k, s in OBS_SPACE.spaces.items()}
    batch = {
        "obs": obs,
        "next_obs": obs,
        "actions": torch.zeros(4, dtype=torch.long),
        "rewards": torch.tensor([1.0, 1.0, 1.0, 1.0]),
        "dones": torch.tensor([0.0, 0.0, 0.0, 1.0]),
        "next_masks": torch.ones(4, 3, dtype=torch.bool),
        "discounts": torch.full((4,), 0.5),
        "alphas": torch.tensor([0.1, 1.0, 0.1, 0.1]),
    }
    target = agent.td_target(batch)  # (4, N')
    assert target.shape == (4, 64)
    risky = {0.5, 1.5}  # 1 + 0.5 * {-1, +1}: Z(s', 1)
    sure = {1.0}  # 1 + 0.5 * 0: Z(s', 0)
    expect = [risky, risky, risky] if rule == "neutral" else [sure, risky, sure]
    for row, values in zip(target[:3], expect, strict=True):
        assert {round(float(x), 4) for x in row} <= values
    assert torch.equal(target[3], torch.ones(64))  # done: no bootstrap


def test_iqn_update_learns_a_one_step_return_distribution():
    """Terminal transitions with a two-point reward (-10 w.p. 1/4, else +10): Z(s, a) -> its
        distribution. (With kappa = 1 the learned values are Huber quantiles: the tail converges to
        about -9.67, not -10, which is why the reward scale is large compared with kappa.) Width 32,
        lr 3e-3 and 600 updates: 6 of 6 seeds within the tolerances (width 16 at lr 1e-2 and 400
        updates, the earlier setting: 3 of 6 once the policy mask became an input). Alphas are drawn per
    transition, as in training: the network is conditioned on alpha (5 of 6 seeds with the gate)."""
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    cfg = IQNConfig(hidden=32, rho_hidden=64, features=32, lr=3e-3, adam_eps=1e-8)
    agent = IQNAgent(5, 3, cfg)
    o = zero_obs()
    o["policy_mask"][:] = 1.0  # every action safe
    obs = {k: torch.from_numpy(v).expand(32, *v.shape) for k, v in o.items()}
    for i in range(600):
        reward = torch.from_numpy(np.where(rng.random(32) < 0.25, -10.0, 10.0).astype(np.float32))
        batch = {
            "obs": obs,
            "next_obs": obs,
            "actions": torch.ones(32, dtype=torch.long),
            "rewards": reward,
            "dones": torch.ones(32),
            "next_masks": torch.ones(32, 3, dtype=torch.bool),
            "discounts": torch.full((32,), cfg.gamma),
            "alphas": torch.rand(32),  # a terminal reward's distribution is every alpha's
        }
        agent.update(batch)
        if i % 50 == 49:
            agent.sync_target()  # a bootstrap through "done" would now show (next_obs = obs)
    assert agent.risk_values(o, 1.0)[1] == pytest.approx(5.0, abs=0.6)  # mean
    assert agent.risk_values(o, 0.2)[1] == pytest.approx(-9.7, abs=0.6)  # lower tail


def test_deep_sets_encoder_is_permutation_invariant_and_ignores_masked():
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    for history in ("element", "frame"):
        enc = DeepSetsEncoder(5, history=history)
        obs = {
            k: torch.from_numpy(rng.normal(10, 10, (2, *s.shape)).astype(np.float32))
            for k, s in OBS_SPACE.spaces.items()
        }
        obs["vehicles_mask"] = torch.from_numpy((rng.random((2, 5, 12)) < 0.5).astype(np.float32))
        obs["ghosts_mask"] = torch.ones(2, 5, 2)
        base = enc(obs)
        perm = torch.randperm(12)
        permuted = dict(
            obs, vehicles=obs["vehicles"][:, :, perm], vehicles_mask=obs["vehicles_mask"][:, :, perm]
        )
        torch.testing.assert_close(enc(permuted), base)
        garbage = dict(obs, vehicles=torch.where(obs["vehicles_mask"][..., None] > 0, obs["vehicles"], 1e6))
        torch.testing.assert_close(enc(garbage), base)  # masked entries never matter
        moved = dict(obs, ego=obs["ego"] + 5.0)
        assert not torch.allclose(enc(moved), base)
        inf = dict(obs, ghosts=torch.full_like(obs["ghosts"], float("inf")))
        assert torch.isfinite(enc(inf)).all()


def test_dqn_update_fits_terminal_rewards():
    torch.manual_seed(0)
    agent = DQNAgent(5, 3, DQNConfig(hidden=16, rho_hidden=32, features=16, lr=3e-3))
    obs = {k: torch.zeros((32, *s.shape)) for k, s in OBS_SPACE.spaces.items()}
    for i in range(300):
        batch = {
            "obs": obs,
            "next_obs": obs,
            "actions": torch.arange(32) % 3,
            "rewards": (torch.arange(32) % 3).float() - 1,
            "dones": torch.ones(32),
            "next_masks": torch.ones(32, 3, dtype=torch.bool),
            "discounts": torch.full((32,), 0.99),
            "alphas": torch.ones(32),
        }
        agent.update(batch)
        if i % 50 == 49:
            agent.sync_target()
    np.testing.assert_allclose(agent.risk_values(zero_obs()), [-1.0, 0.0, 1.0], atol=0.05)
    assert agent.greedy(zero_obs()) == 2
    # act_on_mask: the greedy choice is the best action the shield allows ...
    assert agent.greedy(zero_obs(), mask=np.array([True, True, False])) == 1
    assert agent.greedy(zero_obs(), mask=np.array([True, False, False])) == 0
    # ... the unmasked best when no action is PSA (the shield substitutes its emergency jerk) ...
    assert agent.greedy(zero_obs(), mask=np.zeros(3, dtype=bool)) == 2
    # ... and without the option the mask is ignored
    agent.cfg = dataclasses.replace(agent.cfg, act_on_mask=False)
    assert agent.greedy(zero_obs(), mask=np.array([True, False, False])) == 2


def test_masked_argmax():
    v = np.array([0.3, -1.0, 0.9, 0.5])
    assert masked_argmax(v, None, True) == 2
    assert masked_argmax(v, np.array([True, True, False, True]), True) == 3
    assert masked_argmax(v, np.array([False, True, False, False]), True) == 1
    assert masked_argmax(v, np.zeros(4, dtype=bool), True) == 2
    assert masked_argmax(v, np.array([True, False, False, False]), False) == 2
