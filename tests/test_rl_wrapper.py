"""rl_adapters: training / evaluation semantics of ShieldWrapper, SafePolicy, rule-based policy."""

from __future__ import annotations

import math
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import pytest
import torch

import shield
from examples.agents.rule_based import RandomSafePolicy, RuleBasedPolicy
from rl_adapters import SafePolicy, ShieldWrapper, safe_mask

torch.set_num_threads(1)
ACTIONS = (-1.5, 0.0, 1.5)


def scene_at(
    v: float = 8.0, a: float = 0.0, d_vehicle: float = 60.0, v_vehicle: float = 10.0
) -> shield.Scene:
    """Ego 20 m before a crossing zone, one observed vehicle on the crossing lane."""
    return shield.Scene(
        ego=shield.Ego(v, a),
        zones=(shield.Zone(20.0, 30.0, "x", 5.0),),
        lanes=(
            shield.Lane("x", 12.0, math.inf, (shield.Track(d_vehicle, v_vehicle, 0.0, 0.0, length=4.5),)),
        ),
    )


@dataclass
class Emg:
    jerk: float
    verified: bool = True


class ScriptedVerifier:
    """safe_actions from a per-step script; emergency = -j_emg * 0.7 (recognisable value)."""

    def __init__(self, script: list[tuple[float, ...]]) -> None:
        self.script = script
        self.calls = 0

    def safe_actions(self, scene, config=None):
        self.calls += 1
        return self.script[int(round(scene.ego.a * 10)) % len(self.script)]  # FakeEnv: a = step / 10

    def emergency_action(self, scene, config=None):
        return Emg(-0.7 * config.j_emg, verified=False)


class FakeEnv(gym.Env):
    """Counts steps; the scene encodes the step index (ego.a = step / 10); goal after `horizon`."""

    def __init__(self, horizon: int = 4) -> None:
        self.observation_space = gym.spaces.Dict({"t": gym.spaces.Box(0, 100, (1,), np.float32)})
        self.action_space = gym.spaces.Discrete(3)
        self.jerks = ACTIONS
        self.horizon = horizon
        self.executed: list[float] = []

    def _out(self):
        return {"t": np.array([self.t], np.float32)}, {"scene": scene_at(a=self.t / 10)}

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return self._out()

    def step(self, action):
        jerk = ACTIONS[action] if isinstance(action, int | np.integer) else float(action)
        self.executed.append(jerk)
        self.t += 1
        obs, info = self._out()
        goal = self.t >= self.horizon
        info.update(goal=goal, collision=False, timeout=False, jerk=jerk)
        return obs, float(goal), goal, False, info


SCRIPT = [(-1.5, 0.0, 1.5), (-1.5, 0.0), (), (1.5,)]  # step 0: all safe, 1: no +1.5, 2: none, 3: +1.5


def test_training_mode_unsafe_action_ends_episode_unexecuted():
    env = FakeEnv()
    w = ShieldWrapper(env, shield.Config(), mode="train", lam=2.5, verifier=ScriptedVerifier(SCRIPT))
    obs, info = w.reset(seed=0)
    assert w.action_masks().tolist() == [True, True, True]
    assert info["safe_actions"].tolist() == [True, True, True]
    obs1, r, term, trunc, info = w.step(2)  # safe at step 0
    assert (r, term, trunc) == (0.0, False, False) and env.executed == [1.5]
    assert w.action_masks().tolist() == [True, True, False]
    obs2, r, term, trunc, info = w.step(2)  # +1.5 unsafe at step 1
    assert r == -2.5 and term and not trunc
    assert env.executed == [1.5], "an unsafe action must not be executed in training mode"
    assert obs2["t"][0] == obs1["t"][0], "the observation stays that of the state where it was chosen"
    assert info["interference"] and info["proposed_action"] == 2 and info["emergency_jerk"] is None
    assert w.stats.interferences == 1 and w.stats.episodes == 1 and w.stats.sum_sq_jerk == 0.0
    # after the end: the last mask (that of the state the unsafe action was chosen in), no step
    assert w.action_masks().tolist() == [True, True, False]
    with pytest.raises(RuntimeError):
        w.step(0)


def test_training_mode_safe_actions_pass_through_to_goal():
    env = FakeEnv(horizon=2)
    w = ShieldWrapper(env, shield.Config(), mode="train", verifier=ScriptedVerifier(SCRIPT))
    w.reset()
    _, r0, t0, _, _ = w.step(1)
    _, r1, t1, _, info = w.step(0)
    assert (r0, t0, r1, t1) == (0.0, False, 1.0, True) and info["goal"]
    assert env.executed == [0.0, -1.5] and w.stats.interferences == 0


def test_evaluation_mode_replaces_unsafe_action_and_records_j_interference():
    env = FakeEnv(horizon=4)
    cfg = shield.Config(j_emg=3.0)
    w = ShieldWrapper(env, cfg, mode="eval", lam=1.0, verifier=ScriptedVerifier(SCRIPT))
    for _ in range(2):
        w.reset()
        rewards = []
        for action in (2, 2, 1, 0):  # step 1: +1.5 unsafe; step 2: nothing safe; step 3: 0 unsafe
            _, r, term, _, info = w.step(action)
            rewards.append(r)
        assert term and info["goal"]
        assert info["episode_interferences"] == 3
    emg = -0.7 * 3.0
    assert env.executed == [1.5, emg, emg, emg] * 2, "unsafe actions are replaced by the emergency jerk"
    assert rewards == [0.0, -1.0, -1.0, 1.0 - 1.0]
    assert w.stats.episodes == 2 and w.stats.interferences == 6 and w.stats.unverified == 6
    assert w.stats.j_interference == pytest.approx(3 * emg**2)  # 6 * emg^2 over 2 episodes


def test_wrapper_rejects_mismatched_action_space_and_bad_action():
    env = FakeEnv()
    with pytest.raises(ValueError, match="Discrete"):
        ShieldWrapper(env, shield.Config(actions=(-1.0, 1.0)), mode="eval")
    env.jerks = (-2.0, 0.0, 2.0)
    with pytest.raises(ValueError, match="jerks"):
        ShieldWrapper(env, shield.Config(), mode="eval")
    env.jerks = ACTIONS
    w = ShieldWrapper(env, shield.Config(), mode="train", verifier=ScriptedVerifier(SCRIPT))
    w.reset()
    with pytest.raises(ValueError):
        w.step(3)
    for bad in (0.5, 1.0, True, np.float64(2.0)):
        with pytest.raises(ValueError):
            w.step(bad)
    w.step(np.array([1]))  # a size-1 integer array is an index
    assert env.executed == [0.0]


def test_real_shield_mask_and_emergency_limit():
    """With the real verifier: the mask is shield.safe_actions, the emergency jerk obeys j_emg."""
    # ego fast and close, vehicle about to arrive: some actions unsafe.
    scenes = [
        scene_at(v, a, d, vv)
        for v in (4.0, 8.0, 12.0)
        for a in (-1.0, 0.0, 1.5)
        for d in (8.0, 25.0, 60.0)
        for vv in (5.0, 11.0)
    ]
    saw_partial = False
    for j_emg in (1.0, 5.0):
        cfg = shield.Config(j_emg=j_emg)
        for sc in scenes:
            mask = safe_mask(shield.safe_actions(sc, cfg), cfg.actions)
            assert mask.tolist() == [a in shield.safe_actions(sc, cfg) for a in cfg.actions]
            saw_partial |= 0 < mask.sum() < 3
            dec = SafePolicy(lambda obs: 2, cfg)(None, sc)
            assert dec.interfered == (not mask[2])
            if dec.interfered:
                assert abs(dec.jerk) <= j_emg + 1e-9
                assert dec.jerk == shield.emergency_action(sc, cfg).jerk
            else:
                assert dec.env_action == 2 and dec.jerk == 1.5
    assert saw_partial, "the scene grid must contain states where only some actions are safe"


def test_safe_policy_and_rule_based():
    cfg = shield.Config(j_emg=4.0)
    v = ScriptedVerifier(SCRIPT)
    sp = SafePolicy(lambda obs: 2, cfg, verifier=v)
    d = sp(None, scene_at(a=0.0))
    assert (d.env_action, d.interfered, d.verified) == (2, False, True)
    d = sp(None, scene_at(a=0.1))  # +1.5 unsafe
    assert d.interfered and d.env_action == pytest.approx(-2.8) and not d.verified and d.proposed == 2

    rb = RuleBasedPolicy(cfg, j_emg=2.0)
    assert rb.config.j_emg == 2.0 and rb.config.actions == cfg.actions
    assert rb(None, np.array([True, True, True])) == 2
    assert rb(None, np.array([True, True, False])) == 1
    assert rb(None, np.array([True, False, False])) == 0
    shielded = SafePolicy(rb, rb.config, uses_mask=True, verifier=v)
    d = shielded(None, scene_at(a=0.2))  # nothing safe -> emergency within j_emg = 2
    assert d.interfered and d.jerk == pytest.approx(-1.4)
    d = shielded(None, scene_at(a=0.1))
    assert not d.interfered and d.env_action == 1

    rnd = RandomSafePolicy(0)
    picks = {rnd(None, np.array([True, False, True])) for _ in range(50)}
    assert picks == {0, 2}


def test_rule_based_with_real_shield_takes_lowest_jerk_emergency():
    cfg = shield.Config(j_emg=3.0)
    rb = RuleBasedPolicy(cfg).shielded()
    for sc in (scene_at(12.0, 1.5, 25.0, 11.0), scene_at(8.0, 0.0, 8.0, 5.0), scene_at(4.0, -1.0, 60.0, 5.0)):
        d = rb(None, sc)
        safe = shield.safe_actions(sc, cfg)
        if safe:
            assert not d.interfered and d.jerk == max(safe)
        else:
            emg = shield.emergency_action(sc, cfg)
            assert d.interfered and d.jerk == emg.jerk and abs(d.jerk) <= 3.0
