"""Rendering: headless frames, PNG and GIF files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image

from examples.sim import OccludedIntersectionEnv
from examples.sim.rendering import record_episode, render_frame, save_png


def test_frame_is_a_non_empty_image(tmp_path: Path) -> None:
    env = OccludedIntersectionEnv(render_mode="rgb_array", scenario="merging", sigma_d=1.0, sigma_v=2.0)
    env.reset(seed=4)
    for _ in range(5):
        env.step(2)
    frame = env.render()
    assert frame is not None and frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.shape[0] > 200 and frame.shape[1] > 300
    colours = np.unique(frame.reshape(-1, 3), axis=0)
    assert len(colours) > 20  # roads, occluders, vehicles, text: not a blank canvas
    # the ego (red) and the occluders (orange) are drawn
    red = np.all(np.abs(frame.astype(int) - (214, 39, 40)) < 8, axis=-1)
    orange = np.all(np.abs(frame.astype(int) - (242, 142, 43)) < 8, axis=-1)
    assert red.sum() > 20 and (orange.sum() > 20 or not env.geo.occluders)
    path = save_png(frame, tmp_path / "frame.png")
    with Image.open(path) as im:
        assert im.size == (frame.shape[1], frame.shape[0])
    # render is off the hot path: without a render mode it draws nothing
    assert OccludedIntersectionEnv().render() is None


def test_episode_gif(tmp_path: Path) -> None:
    env = OccludedIntersectionEnv(scenario="crossing", time_limit=3.0)

    def policy(obs: dict, info: dict) -> int:
        ok = [i for i, m in enumerate(info["safe_actions"]) if m]
        return max(ok) if ok else 0

    path, info = record_episode(env, policy, tmp_path / "ep.gif", seed=1, every=2)
    with Image.open(path) as im:
        assert im.n_frames >= 3
        assert im.size[0] > 300


def test_render_frame_from_snapshot_only() -> None:
    env = OccludedIntersectionEnv()
    env.reset(seed=0)
    snap = env.snapshot()
    a = render_frame(snap)
    env.step(1)
    b = render_frame(env.snapshot())
    assert a.shape == b.shape and not np.array_equal(a, b)
