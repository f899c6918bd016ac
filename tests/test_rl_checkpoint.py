"""Checkpoint format: round trip, metadata, corrupt and mismatched checkpoints."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch

from examples.agents.checkpoint import (
    CheckpointError,
    hyperparams_from_meta,
    load_checkpoint,
    read_meta,
    save_checkpoint,
)
from examples.agents.dqn import DQNConfig
from examples.agents.encoder import obs_signature
from examples.agents.iqn import IQNAgent, IQNConfig
from examples.agents.replay import ReplayBuffer

torch.set_num_threads(1)
SPACE = gym.spaces.Dict(
    {
        "ego": gym.spaces.Box(-np.inf, np.inf, (5, 4), np.float32),
        "vehicles": gym.spaces.Box(-np.inf, np.inf, (5, 12, 3), np.float32),
        "vehicles_mask": gym.spaces.Box(0, 1, (5, 12), np.float32),
        "ghosts": gym.spaces.Box(-np.inf, np.inf, (5, 2, 3), np.float32),
        "ghosts_mask": gym.spaces.Box(0, 1, (5, 2), np.float32),
        "front": gym.spaces.Box(-np.inf, np.inf, (5, 3), np.float32),
    }
)
REPO = Path(__file__).resolve().parents[1]


def make(tmp_path: Path, *, resume: bool = False):
    torch.manual_seed(3)
    cfg = IQNConfig(hidden=32)
    agent = IQNAgent(5, 3, cfg)
    replay = ReplayBuffer(SPACE, 50, seed=0)
    rng = np.random.default_rng(0)
    for i in range(7):
        o = {k: rng.normal(size=s.shape).astype(np.float32) for k, s in SPACE.spaces.items()}
        replay.add(o, i % 3, float(i), o, i == 6, 0.5)
    replay.sample(4)  # advance its generator
    path = save_checkpoint(
        tmp_path / "ck",
        agent="iqn",
        hyperparams=cfg,
        obs_signature=obs_signature(SPACE),
        seed=11,
        step=1234,
        model_state=agent.online.state_dict(),
        env={"id": "x", "kwargs": {"p_coop": 0.4}},
        command=["python", "-m", "examples.train", "--seed", "11"],
        resume_state={"agent": agent.state_dict(), "numpy_rng": rng.bit_generator.state, "step": 1234}
        if resume
        else None,
        replay_state=replay.state_dict() if resume else None,
    )
    return path, agent, replay, cfg


def test_round_trip_and_metadata(tmp_path):
    path, agent, replay, cfg = make(tmp_path, resume=True)
    ck = load_checkpoint(
        path, agent="iqn", config_cls=IQNConfig, obs_signature=obs_signature(SPACE), with_resume=True
    )
    for k, v in agent.online.state_dict().items():
        torch.testing.assert_close(ck.model[k], v, rtol=0, atol=0)
    meta = ck.meta
    assert meta["seed"] == 11 and meta["step"] == 1234 and meta["agent"] == "iqn"
    assert meta["command"] == ["python", "-m", "examples.train", "--seed", "11"]
    head = subprocess.run(
        ["git", "rev-parse", "HEAD"], cwd=REPO, capture_output=True, text=True
    ).stdout.strip()
    assert meta["git_revision"].split("+")[0] == head
    assert hyperparams_from_meta(meta, IQNConfig) == cfg
    assert meta["obs_signature"]["vehicles"] == {"shape": [5, 12, 3], "dtype": "float32"}
    assert meta["env"]["kwargs"] == {"p_coop": 0.4}
    # the resume state and the replay buffer come back exactly
    restored = IQNAgent(5, 3, cfg)
    restored.load_state_dict(ck.resume["agent"])
    for k, v in agent.target.state_dict().items():
        torch.testing.assert_close(restored.target.state_dict()[k], v, rtol=0, atol=0)
    again = ReplayBuffer(SPACE, 50, seed=99)
    again.load_state_dict(ck.replay)
    assert again.size == replay.size and again.pos == replay.pos
    a, b = again.sample(16), replay.sample(16)  # same generator state -> same batch
    for k in SPACE.spaces:
        torch.testing.assert_close(a["obs"][k], b["obs"][k])
    torch.testing.assert_close(a["rewards"], b["rewards"])
    # the weights file stays small (a few hundred kB for these networks)
    assert (path / "model.pt").stat().st_size < 1_000_000


def test_load_without_resume_state_is_a_clear_error(tmp_path):
    path, *_ = make(tmp_path, resume=False)
    load_checkpoint(path)  # the model alone loads
    with pytest.raises(CheckpointError, match="no resume state"):
        load_checkpoint(path, with_resume=True)


@pytest.mark.parametrize(
    "damage",
    ["flip_model", "truncate_model", "delete_model", "bad_json", "no_meta", "wrong_format", "flip_replay"],
)
def test_corrupt_checkpoint_raises_checkpoint_error(tmp_path, damage):
    path, *_ = make(tmp_path, resume=True)
    model, meta = path / "model.pt", path / "meta.json"
    if damage == "flip_model":
        data = bytearray(model.read_bytes())
        data[len(data) // 2] ^= 0x01
        model.write_bytes(bytes(data))
    elif damage == "truncate_model":
        model.write_bytes(model.read_bytes()[:100])
    elif damage == "delete_model":
        model.unlink()
    elif damage == "bad_json":
        meta.write_text(meta.read_text()[:50])
    elif damage == "no_meta":
        meta.unlink()
    elif damage == "wrong_format":
        m = json.loads(meta.read_text())
        m["format"] = "something-else/9"
        meta.write_text(json.dumps(m))
    elif damage == "flip_replay":
        rp = path / "replay.npz"
        data = bytearray(rp.read_bytes())
        data[-200] ^= 0xFF
        rp.write_bytes(bytes(data))
    with pytest.raises(CheckpointError) as info:
        load_checkpoint(path, with_resume=True)
    assert str(path) in str(info.value) or "format" in str(info.value)


def test_mismatched_checkpoint_raises_checkpoint_error(tmp_path):
    path, *_ = make(tmp_path)
    other = gym.spaces.Dict(
        {**SPACE.spaces, "vehicles": gym.spaces.Box(-np.inf, np.inf, (5, 16, 3), np.float32)}
    )
    with pytest.raises(CheckpointError, match="observation space mismatch.*vehicles"):
        load_checkpoint(path, obs_signature=obs_signature(other))
    with pytest.raises(CheckpointError, match="agent 'iqn', not 'dqn'"):
        load_checkpoint(path, agent="dqn")
    with pytest.raises(CheckpointError, match="hyperparameters do not match DQNConfig"):
        load_checkpoint(path, config_cls=DQNConfig)
    m = json.loads((path / "meta.json").read_text())
    m["hyperparameters"]["not_a_field"] = 1
    (path / "meta.json").write_text(json.dumps(m))
    with pytest.raises(CheckpointError, match="unknown \\['not_a_field'\\]"):
        hyperparams_from_meta(read_meta(path), IQNConfig)


def test_save_is_atomic_over_a_previous_checkpoint(tmp_path):
    path, *_ = make(tmp_path)
    first = read_meta(path)["files"]["model.pt"]["sha256"]
    torch.manual_seed(5)
    agent = IQNAgent(5, 3, IQNConfig(hidden=32))
    save_checkpoint(
        path,
        agent="iqn",
        hyperparams=IQNConfig(hidden=32),
        obs_signature=obs_signature(SPACE),
        seed=1,
        step=2,
        model_state=agent.online.state_dict(),
    )
    assert read_meta(path)["files"]["model.pt"]["sha256"] != first
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ck"]  # no .tmp / .old left behind
