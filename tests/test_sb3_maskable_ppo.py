"""sb3-contrib's MaskablePPO behind the shield, with no glue (issue 14, item 2): a tiny training
run through examples/sb3_maskable_ppo.py, the masks reach the policy, and the benchmark runs."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("sb3_contrib")

import torch  # noqa: E402
from sb3_contrib import MaskablePPO  # noqa: E402
from sb3_contrib.common.maskable.utils import get_action_masks, is_masking_supported  # noqa: E402

import shield  # noqa: E402
from examples import sb3_maskable_ppo as P  # noqa: E402
from rl_adapters import ShieldWrapper, safe_mask  # noqa: E402

torch.set_num_threads(1)
TINY = {"time_limit": 6.0}


def test_sb3_finds_the_masks_of_the_shielded_env():
    env = P.make_train_env(TINY)
    assert isinstance(env, ShieldWrapper) and env.mode == "train"
    assert is_masking_supported(env)
    _, info = env.reset(seed=0)
    mask = get_action_masks(env)
    assert (
        mask.tolist()
        == safe_mask(shield.safe_actions(info["scene"], env.config), env.config.actions).tolist()
    )


@pytest.mark.parametrize("gamma", [P.GAMMA, 1.0])
def test_progress_shaping_is_potential_based(gamma):
    """Sum of shaped rewards = sum of rewards + discounted telescoping potential: checked on an
    episode against the simulator's own distances (independent of the wrapper's bookkeeping);
    ``gamma = 1`` (``--shaping-gamma 1``) is plain progress."""
    env = P.make_train_env(TINY, shaping_gamma=gamma)
    raw = env.unwrapped
    env.reset(seed=1)
    phi0 = -max(0.0, raw.geo.s_goal - raw.ego_state()[0]) / P.PHI_SCALE
    shaped, plain, phis = [], [], [phi0]
    while True:
        mask = env.action_masks()
        obs, r, term, trunc, info = env.step(int(np.flatnonzero(mask)[-1]) if mask.any() else 0)
        if info["interference"]:  # train mode: not executed, -lam and the end (no shaping)
            assert r == -1.0 and term
            break
        s = raw.ego_state()[0]
        phi = 0.0 if term else -max(0.0, raw.geo.s_goal - s) / P.PHI_SCALE
        shaped.append(float(r))
        plain.append(float(r) - (gamma * phi - phis[-1]))
        phis.append(phi)
        assert np.all(np.abs(np.concatenate([np.ravel(v) for v in obs.values()])) <= 1.0)  # scaled
        if term or trunc:
            break
    assert all(abs(p) < 1e-9 or abs(p - 1.0) < 1e-9 for p in plain), plain  # the env's own rewards
    assert any(abs(s - p) > 1e-6 for s, p in zip(shaped, plain, strict=True))  # shaping did something


def test_tiny_training_run_and_benchmark(tmp_path):
    meta = P.train(256, 0, tmp_path, n_envs=1, env_kwargs=TINY, progress=False, n_steps=128, batch_size=64)
    assert meta["steps"] >= 256 and (tmp_path / "model.zip").is_file()
    assert json.loads((tmp_path / "train.json").read_text())["seed"] == 0
    model = MaskablePPO.load(str(tmp_path / "model.zip"), device="cpu")
    policy = P.ppo_policy(model)
    env = P.make_train_env(TINY)
    obs, info = env.reset(seed=2)
    raw_env = env.unwrapped
    for _ in range(15):  # the masked policy never picks an action the shield forbids
        mask = env.action_masks()
        a = policy(raw_env._obs, mask)  # the raw observation, as run_episode hands it
        assert mask[a] or not mask.any()
        obs, _, term, trunc, info = env.step(a)
        if term or trunc:
            break
    summary = P.benchmark_ppo(tmp_path / "model.zip", 2, 0, 0.0, 0.3)
    assert summary["episodes"] == 2 and summary["collisions"] == 0
    assert summary["spec"]["policy"] == "maskable_ppo"
