"""The learning problem of issue 12: the policy mask, the exploration set, the masked double-Q
targets (an empty mask is worth -lam) and n-step returns, each against an independent oracle."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from oracles import n_examples
from torch import nn

import shield
from examples.agents.dqn import DQNAgent, DQNConfig
from examples.agents.encoder import MASK_KEY as KEY
from examples.agents.encoder import DeepSetsEncoder, exploration_set
from examples.agents.iqn import IQNAgent, IQNConfig
from examples.agents.replay import ReplayBuffer

torch.set_num_threads(1)
B = 4


def space(n_stack: int = 5, with_mask: bool = True) -> gym.spaces.Dict:
    d = {
        "ego": gym.spaces.Box(-np.inf, np.inf, (n_stack, 4), np.float32),
        "vehicles": gym.spaces.Box(-np.inf, np.inf, (n_stack, 12, 3), np.float32),
        "vehicles_mask": gym.spaces.Box(0, 1, (n_stack, 12), np.float32),
        "ghosts": gym.spaces.Box(-np.inf, np.inf, (n_stack, 2, 3), np.float32),
        "ghosts_mask": gym.spaces.Box(0, 1, (n_stack, 2), np.float32),
        "front": gym.spaces.Box(-np.inf, np.inf, (n_stack, 3), np.float32),
    }
    if with_mask:
        d[KEY] = gym.spaces.Box(0, 1, (n_stack, 3), np.float32)
    return gym.spaces.Dict(d)


def batch(next_masks: list[list[bool]], dones: list[float], rewards: list[float]) -> dict:
    obs = {k: torch.zeros((len(dones), *s.shape)) for k, s in space().spaces.items()}
    return {
        "obs": obs,
        "next_obs": obs,
        "actions": torch.zeros(len(dones), dtype=torch.long),
        "rewards": torch.tensor(rewards),
        "dones": torch.tensor(dones),
        "next_masks": torch.tensor(next_masks),
        "discounts": torch.full((len(dones),), 0.5),
        "alphas": torch.ones(len(dones)),
    }


class ConstQ(nn.Module):
    """Q(s, .) = values in every state."""

    def __init__(self, values: list[float]) -> None:
        super().__init__()
        self.values = torch.tensor(values)

    def forward(self, obs):
        return self.values.expand(obs["ego"].shape[0], -1)


# rows: A_PSA(s') = {0, 1}; {2}; empty; any (done)
MASKS = [[True, True, False], [False, False, True], [False, False, False], [True, True, True]]
DONES = [0.0, 0.0, 0.0, 1.0]
REWARDS = [0.0, 0.0, 0.0, 1.0]


def test_dqn_target_maximises_over_the_next_acting_mask_with_double_q():
    """online prefers action 0 over 1, target network prefers 1: double Q evaluates the online
    pick with the target net. Action 2 is the best of all but masked out in row 0."""
    agent = DQNAgent(5, 3, DQNConfig(lam=1.0))
    agent.online, agent.target = ConstQ([0.3, 0.2, 0.9]), ConstQ([0.1, 0.6, 0.8])
    y = agent.td_target(batch(MASKS, DONES, REWARDS))
    # row 0: a* = 0 (online, within {0, 1}), Q_target = 0.1; row 1: a* = 2, 0.8;
    # row 2: empty mask -> -lam; row 3: done -> r
    torch.testing.assert_close(y, torch.tensor([0.5 * 0.1, 0.5 * 0.8, 0.5 * -1.0, 1.0]))
    # without double Q the target network picks (and evaluates) within the mask: 0.6
    agent.cfg = dataclasses.replace(agent.cfg, double_q=False)
    assert agent.td_target(batch(MASKS, DONES, REWARDS))[0].item() == pytest.approx(0.5 * 0.6)
    # the old target (max over all actions, no -lam for an empty mask) gives other numbers:
    # the test above can fail
    agent.cfg = dataclasses.replace(agent.cfg, masked_target=False)
    old = agent.td_target(batch(MASKS, DONES, REWARDS))
    assert old[0].item() == pytest.approx(0.5 * 0.8) and old[2].item() == pytest.approx(0.5 * 0.8)


class ConstZ(nn.Module):
    """Quantile network whose Z(s, a; tau) = mean[a] + spread[a] * (tau - 1/2) in every state."""

    def __init__(self, mean: list[float], spread: list[float]) -> None:
        super().__init__()
        self.mean, self.spread = torch.tensor(mean), torch.tensor(spread)
        self.encoder = lambda obs: torch.zeros(obs["ego"].shape[0], 1)

    def condition(self, psi, alpha):
        return psi

    def quantiles(self, psi, taus):
        return self.mean + self.spread * (taus[..., None] - 0.5)

    def forward(self, obs, taus, alpha=None):
        return self.quantiles(self.encoder(obs), taus)


class AlphaZ(nn.Module):
    """Quantile network whose distribution depends on the risk level it is conditioned on, the
    way an alpha-policy's own return does: Z(s, 0 | alpha) = 0.5 surely; Z(s, 1 | alpha) = -1 below
    tau = 0.2, else 1 when alpha < 0.5 (a cautious policy's continuation), and 0.9 surely when
    alpha >= 0.5. psi carries alpha (condition) so quantiles() can read it."""

    def __init__(self) -> None:
        super().__init__()
        self.encoder = lambda obs: torch.zeros(obs["ego"].shape[0], 1)
        self.seen: list[torch.Tensor] = []

    def condition(self, psi, alpha):
        self.seen.append(torch.as_tensor(alpha).clone())
        return torch.as_tensor(alpha, dtype=torch.float32).reshape(-1, 1).expand(psi.shape[0], 1)

    def quantiles(self, psi, taus):
        a = psi[:, :1].expand_as(taus)
        z1 = torch.where(a < 0.5, torch.where(taus < 0.2, -1.0, 1.0), torch.full_like(taus, 0.9))
        return torch.stack([torch.full_like(taus, 0.5), z1, torch.full_like(taus, -5.0)], dim=-1)

    def forward(self, obs, taus, alpha=None):
        return self.quantiles(self.condition(self.encoder(obs), alpha), taus)


def test_iqn_target_follows_the_alpha_policy_it_is_conditioned_on():
    """alpha_input: the target picks a* by CVaR at each transition's own alpha and evaluates the
    network conditioned on that alpha. alpha = 0.1: CVaR_0.1(a1 | 0.1) = -1 < 0.5 -> a* = 0;
    alpha = 0.9: a1 is a sure 0.9 -> a* = 1 (the same states, other policies)."""
    torch.manual_seed(0)
    agent = IQNAgent(5, 3, IQNConfig())
    assert agent.cfg.alpha_input and agent.cfg.target_alpha == "own"
    agent.online, agent.target = AlphaZ(), AlphaZ()
    b = batch([[True, True, True]] * 2, [0.0, 0.0], [0.0, 0.0])
    b["alphas"] = torch.tensor([0.1, 0.9])
    y = agent.td_target(b)
    torch.testing.assert_close(y[0], torch.full((64,), 0.5 * 0.5))  # Z(s', 0 | 0.1)
    torch.testing.assert_close(y[1], torch.full((64,), 0.5 * 0.9))  # Z(s', 1 | 0.9)
    assert all(torch.equal(s, b["alphas"]) for s in agent.target.seen + agent.online.seen)
    # the network is conditioned on alpha when it learns and acts too; it starts as the
    # unconditioned network (zero gate) and depends on alpha once the gate has weights
    net = IQNAgent(5, 3, IQNConfig(hidden=16, rho_hidden=32, features=16)).online
    obs = {k: torch.rand((2, *s.shape)) for k, s in space().spaces.items()}
    taus = torch.rand(2, 8)
    lo, hi = torch.tensor([0.1, 0.1]), torch.tensor([0.9, 0.9])
    torch.testing.assert_close(net(obs, taus, lo), net.quantiles(net.encoder(obs), taus))
    nn.init.normal_(net.alpha_embedding.weight)
    assert not torch.allclose(net(obs, taus, lo), net(obs, taus, hi))
    with pytest.raises(ValueError, match="conditioned on alpha"):
        net(obs, taus)
    with pytest.raises(ValueError, match="alpha_input"):
        IQNAgent(5, 3, IQNConfig(target_alpha="neutral"))


def test_iqn_target_picks_within_the_mask_and_empty_is_a_point_mass_at_minus_lam():
    torch.manual_seed(0)
    agent = IQNAgent(5, 3, IQNConfig(lam=2.0))
    agent.online = ConstZ([0.3, 0.2, 0.9], [0.0, 0.0, 0.0])
    agent.target = ConstZ([0.1, 0.6, 0.8], [0.4, 0.4, 0.4])
    y = agent.td_target(batch(MASKS, DONES, REWARDS))  # (B, N')
    assert y.shape == (4, 64)
    # the target samples are 0.5 * (mean[a*] + 0.4 (tau' - 1/2)) with tau' ~ U(0, 1)
    for row, mean in ((0, 0.1), (1, 0.8)):
        assert y[row].min() >= 0.5 * (mean - 0.2) - 1e-6 and y[row].max() <= 0.5 * (mean + 0.2) + 1e-6
        assert y[row].std() > 0.01  # a distribution, not a point
    torch.testing.assert_close(y[2], torch.full((64,), 0.5 * -2.0))  # empty mask: -lam surely
    torch.testing.assert_close(y[3], torch.ones(64))  # done: the reward alone
    # the old target bootstraps from the best action over all of A (0.8) even in row 0 and 2
    agent.cfg = dataclasses.replace(agent.cfg, masked_target=False)
    old = agent.td_target(batch(MASKS, DONES, REWARDS))
    assert old[0].mean().item() == pytest.approx(0.5 * 0.8, abs=0.03)
    assert old[2].mean().item() == pytest.approx(0.5 * 0.8, abs=0.03)


# ---- n-step sampling against a brute-force walk over the chronological history -------------
def oracle_nstep(history: list[tuple[float, bool]], capacity: int, n: int, gamma: float):
    """For every retained transition (chronological position p >= total - capacity): the
    discounted sum over up to n steps of its episode, stopping after an end or at the newest."""
    total = len(history)
    out = {}
    for p in range(max(0, total - capacity), total):
        ret, disc, last = 0.0, 1.0, p
        for k in range(n):
            q = p + k
            if q >= total:
                break
            ret += disc * history[q][0]
            disc *= gamma
            last = q
            if history[q][1]:
                break
        out[p % capacity] = (ret, last % capacity, disc)
    return out


@settings(max_examples=n_examples(60))
@given(
    steps=st.lists(st.tuples(st.integers(-2, 2), st.booleans()), min_size=1, max_size=40),
    capacity=st.integers(1, 12),
    n=st.integers(1, 5),
    gamma=st.sampled_from([0.5, 0.9, 1.0]),
)
def test_nstep_sampling_matches_a_walk_over_the_history(steps, capacity, n, gamma):
    sp = gym.spaces.Dict({"x": gym.spaces.Box(-1, 1, (1,), np.float32)})
    buf = ReplayBuffer(sp, capacity, seed=0)
    history = []
    for r, end in steps:
        o = {"x": np.zeros(1, np.float32)}
        buf.add(o, 0, float(r), o, done=end and r > 0, end=end)  # a done is an end too
        history.append((float(r), end))
    expect = oracle_nstep(history, capacity, n, gamma)
    idx = np.array(sorted(expect))
    ret, last, disc = buf.nstep_indices(idx, n, gamma)
    np.testing.assert_allclose(ret, [expect[i][0] for i in idx], rtol=1e-6, atol=1e-6)
    np.testing.assert_array_equal(last, [expect[i][1] for i in idx])
    np.testing.assert_allclose(disc, [expect[i][2] for i in idx], rtol=1e-6)


def test_nstep_oracle_catches_a_sampler_that_crosses_episodes_or_the_write_head():
    """Broken variants (data made to lie to the sampler): the comparison above can fail."""
    sp = gym.spaces.Dict({"x": gym.spaces.Box(-1, 1, (1,), np.float32)})
    history = [(1.0, False), (2.0, True), (3.0, False), (4.0, False), (5.0, False)]
    buf = ReplayBuffer(sp, 4, seed=0)  # wrapped: the first transition is overwritten
    for r, end in history:
        buf.add({"x": np.zeros(1, np.float32)}, 0, r, {"x": np.zeros(1, np.float32)}, False, end=end)
    expect = oracle_nstep(history, 4, 3, 0.5)
    idx = np.array(sorted(expect))
    assert np.allclose(buf.nstep_indices(idx, 3, 0.5)[0], [expect[i][0] for i in idx])
    ends = buf.ends.copy()
    buf.ends[:] = False  # a sampler that runs past the episode end
    assert not np.allclose(buf.nstep_indices(idx, 3, 0.5)[0], [expect[i][0] for i in idx])
    buf.ends[:] = ends  # restored; now misplace the write head
    assert np.allclose(buf.nstep_indices(idx, 3, 0.5)[0], [expect[i][0] for i in idx])
    buf.pos = (buf.pos + 2) % 4  # a sampler that wraps from the newest into the oldest
    assert not np.allclose(buf.nstep_indices(idx, 3, 0.5)[0], [expect[i][0] for i in idx])


def test_one_step_sample_is_the_plain_transition():
    buf = ReplayBuffer(space(), 10, seed=0)
    rng = np.random.default_rng(0)
    for i in range(6):
        o = {k: rng.normal(size=s.shape).astype(np.float32) for k, s in space().spaces.items()}
        buf.add(o, i % 3, float(i), o, i == 5, next_mask=np.array([i % 2 == 0, True, False]))
    b = buf.sample(32, 1, 0.9)
    torch.testing.assert_close(b["discounts"], torch.full((32,), 0.9))
    idx = [int(np.flatnonzero(buf.rewards == r)[0]) for r in b["rewards"].tolist()]
    torch.testing.assert_close(b["next_masks"], torch.from_numpy(buf.next_masks[idx]))


# ---- the exploration set and the mask as an input --------------------------------------------
def test_exploration_set_prefers_the_policy_mask_within_a_psa():
    obs = {KEY: np.array([[1, 0, 1], [0, 0, 0]], np.float32)}  # newest frame: actions 0 and 2
    psa = np.array([False, True, True])
    assert exploration_set(obs, psa, "policy", 3).tolist() == [2]
    assert exploration_set(obs, psa, "psa", 3).tolist() == [1, 2]
    assert exploration_set(obs, psa, "all", 3).tolist() == [0, 1, 2]
    # empty intersection -> A_PSA; empty A_PSA -> every action
    assert exploration_set({KEY: np.array([[1, 0, 0]], np.float32)}, psa, "policy", 3).tolist() == [1, 2]
    assert exploration_set(obs, np.zeros(3, bool), "policy", 3).tolist() == [0, 1, 2]
    with pytest.raises(ValueError, match="explore"):
        exploration_set(obs, psa, "safe", 3)


def test_encoder_reads_the_policy_mask_only_when_built_for_it():
    torch.manual_seed(0)
    obs = {k: torch.rand((2, *s.shape)) for k, s in space().spaces.items()}
    flipped = dict(obs, **{KEY: 1.0 - obs[KEY]})
    with_mask, without = DeepSetsEncoder(5, n_mask=15), DeepSetsEncoder(5)
    assert not torch.allclose(with_mask(obs), with_mask(flipped))
    torch.testing.assert_close(without(obs), without(flipped))


# ---- the policy mask on the real simulator ------------------------------------------------------
def test_policy_mask_observation_is_psa_under_the_policys_own_jerk_range():
    """The agents read the simulator's own ``policy_mask`` (one implementation): it equals PSA
    under ``j_emg = max |A|`` computed here independently from the tracked ``info["scene"]``,
    frame 0 newest, and it is the observation the agents' checkpoints are built for."""
    import examples.sim  # noqa: F401
    from examples.evaluate import agent_observation_space

    env = gym.make("shield/OccludedIntersection-v0", sigma_d=1.0, time_limit=12.0)
    assert env.observation_space[KEY].shape == (5, 3)
    assert agent_observation_space()[KEY].shape == (5, 3)
    cfg = env.unwrapped.shield_config
    assert cfg.j_emg == 5.0 and max(abs(a) for a in cfg.actions) == 1.5
    own = dataclasses.replace(cfg, j_emg=1.5)
    rng = np.random.default_rng(1)
    seen_differ = 0
    for seed in range(3):
        obs, info = env.reset(seed=seed)
        history = []
        while True:
            expect = np.array([a in shield.safe_actions(info["scene"], own) for a in cfg.actions])
            history.insert(0, expect)
            np.testing.assert_array_equal(info["policy_safe_actions"], expect)
            frames = [history[min(i, len(history) - 1)] for i in range(5)]
            np.testing.assert_array_equal(obs[KEY], np.array(frames, np.float32))
            seen_differ += bool((expect != info["safe_actions"]).any())
            safe = np.flatnonzero(info["safe_actions"])
            obs, _, term, trunc, info = env.step(int(rng.choice(safe)) if safe.size else 1)
            if term or trunc:
                break
    assert seen_differ > 0, "the test needs states where the two masks differ"
