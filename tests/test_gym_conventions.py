"""gymnasium conventions of the simulator and of rl_adapters.ShieldWrapper (issue 14, item 1).

The shield's config comes from the env (a differing one is refused), ``mode`` is required, the
wrapper records its constructor arguments (``check_env`` and ``gym.make(spec)`` work), the raw env
has ``action_masks()``, masks survive an episode's end (also under ``gymnasium.make_vec``'s default
autoreset), and ``run_episode`` reaches the mask through ``get_wrapper_attr`` under other wrappers
(``RecordVideo`` with moviepy).
"""

from __future__ import annotations

import dataclasses
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import examples.sim  # noqa: F401  (registers the env)
import shield
from examples.agents.rule_based import RuleBasedPolicy
from examples.evaluate import ENV_ID, run_episode
from rl_adapters import WORLD_FIELDS, ShieldWrapper, safe_mask

SHORT = {"time_limit": 3.0}  # episodes of 10 steps: these tests check plumbing, not driving


def shield_mask(scene: shield.Scene, config: shield.Config) -> list[bool]:
    """The PSA mask computed here from shield.safe_actions (the oracle of every mask below)."""
    return safe_mask(shield.safe_actions(scene, config), config.actions).tolist()


class NoConfigEnv(gym.Env):  # type: ignore[type-arg]
    """An env that declares no shield_config (a foreign env)."""

    observation_space = gym.spaces.Box(0.0, 1.0, (1,), np.float32)
    action_space = gym.spaces.Discrete(3)


def test_wrapper_takes_the_env_config_and_refuses_a_world_that_differs():
    env = gym.make(ENV_ID, idm_a_max=3.0, use_shield=False)
    own = env.unwrapped.shield_config
    assert own.other_a_max == 3.0
    w = ShieldWrapper(env, mode="eval")
    assert w.config is own
    # the probe: shield.Config() on a world with idm_a_max = 3 is refused, naming the field
    with pytest.raises(shield.ShieldInputError, match="other_a_max=1.0 .env: 3.0."):
        ShieldWrapper(env, shield.Config(), mode="eval")
    for name in WORLD_FIELDS:
        value = getattr(own, name)
        other = tuple(2.0 * x for x in value) if name == "actions" else value * 0.5
        with pytest.raises(shield.ShieldInputError, match=name):
            ShieldWrapper(env, dataclasses.replace(own, **{name: other}), mode="eval")
    # the shield's own choices may differ
    mine = dataclasses.replace(own, j_emg=2.0, sg_d=1.0, sg_t=0.8)
    assert ShieldWrapper(env, mine, mode="eval").config is mine
    with pytest.raises(shield.ShieldInputError, match="declares no shield_config"):
        ShieldWrapper(NoConfigEnv(), mode="eval")
    with pytest.raises(shield.ShieldInputError, match="must be a shield.Config"):
        ShieldWrapper(env, {"dt": 0.3}, mode="eval")  # type: ignore[arg-type]
    assert ShieldWrapper(NoConfigEnv(), shield.Config(), mode="train").config == shield.Config()


def test_mode_is_required():
    env = gym.make(ENV_ID, use_shield=False)
    with pytest.raises(TypeError, match="mode"):
        ShieldWrapper(env)  # type: ignore[call-arg]
    with pytest.raises(ValueError, match="mode"):
        ShieldWrapper(env, mode="evaluate")  # type: ignore[arg-type]


@pytest.mark.parametrize("mode", ["train", "eval"])
def test_check_env_passes_on_the_wrapper_and_the_spec_recreates_it(mode):
    w = ShieldWrapper(gym.make(ENV_ID, use_shield=False, **SHORT), mode=mode, lam=0.5)
    assert isinstance(w, gym.utils.RecordConstructorArgs)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "different from the unwrapped version": intended here
        check_env(w, skip_render_check=True)
    spec = w.spec
    assert spec is not None and spec.additional_wrappers[-1].kwargs == {
        "config": None,
        "mode": mode,
        "lam": 0.5,
        "scene_key": "scene",
    }
    again = gym.make(spec)
    assert isinstance(again, ShieldWrapper) and again.mode == mode and again.lam == 0.5


def test_check_env_passes_on_the_raw_env():
    check_env(gym.make(ENV_ID).unwrapped)
    check_env(gym.make(ENV_ID, use_shield=False, scenario="merging").unwrapped, skip_render_check=True)


@pytest.mark.parametrize("use_shield", [True, False])
def test_raw_env_action_masks_are_the_shield_mask_and_stay_after_the_end(use_shield):
    env = gym.make(ENV_ID, use_shield=use_shield, **SHORT)
    raw = env.unwrapped
    with pytest.raises(RuntimeError):
        raw.action_masks()
    _, info = env.reset(seed=3)
    for _ in range(50):
        mask = env.get_wrapper_attr("action_masks")()
        assert mask.dtype == bool and mask.tolist() == shield_mask(info["scene"], raw.shield_config)
        mask[:] = False  # a copy: the caller cannot change the env's mask
        _, _, term, trunc, info = env.step(2 if env.get_wrapper_attr("action_masks")()[2] else 0)
        if term or trunc:
            break
    assert term or trunc
    last = raw.action_masks()
    assert last.tolist() == shield_mask(info["scene"], raw.shield_config), "the final state's mask"
    assert raw.action_masks().tolist() == last.tolist()


def test_wrapper_mask_after_the_end_is_the_last_one():
    env = ShieldWrapper(gym.make(ENV_ID, use_shield=False, **SHORT), mode="eval")
    _, info = env.reset(seed=5)
    while True:
        mask = env.action_masks()
        _, _, term, trunc, info = env.step(int(np.flatnonzero(mask)[-1]) if mask.any() else 0)
        if term or trunc:
            break
    assert env.action_masks().tolist() == shield_mask(info["scene"], env.config)
    with pytest.raises(RuntimeError):
        env.step(0)
    env.reset(seed=6)
    env.step(1 if env.action_masks()[1] else 0)  # a new episode acts again


def test_make_vec_default_autoreset_reads_masks_at_every_step():
    """Under make_vec's default (next-step) autoreset every sub-env is asked for its mask at every
    step, also between an episode's end and its reset."""
    envs = gym.make_vec(
        ENV_ID,
        num_envs=2,
        vectorization_mode="sync",
        use_shield=False,
        time_limit=1.5,
        wrappers=[lambda e: ShieldWrapper(e, mode="eval")],
    )
    envs.reset(seed=0)
    ended = 0
    for _ in range(14):
        masks = np.stack(envs.call("action_masks"))
        assert masks.shape == (2, 3) and masks.dtype == bool
        actions = np.array([int(np.flatnonzero(m)[-1]) if m.any() else 0 for m in masks])
        _, _, term, trunc, _ = envs.step(actions)
        ended += int(np.sum(term | trunc))
    assert ended >= 2, "episodes must have ended (and been reset) during the run"
    envs.close()


def test_run_episode_under_record_video(tmp_path):
    pytest.importorskip("moviepy")
    from gymnasium.wrappers import RecordVideo

    base = ShieldWrapper(gym.make(ENV_ID, use_shield=False, render_mode="rgb_array", **SHORT), mode="eval")
    env = RecordVideo(base, str(tmp_path), episode_trigger=lambda i: True, disable_logger=True)
    record = run_episode(env, RuleBasedPolicy(), seed=1)
    env.close()
    assert record["steps"] >= 1 and record["collision"] is False
    videos = list(tmp_path.glob("*.mp4"))
    assert videos and videos[0].stat().st_size > 0
