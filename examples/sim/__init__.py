"""The occluded-intersection simulator of the paper's section VI-A, built on ``shield``.

``import examples.sim`` registers the environment id ``"shield/OccludedIntersection-v0"``::

    import gymnasium as gym
    import examples.sim  # noqa: F401
    env = gym.make("shield/OccludedIntersection-v0", sigma_d=1.0, sigma_v=2.0)

Modules: :mod:`.config` (world parameters, :func:`shield_config`), :mod:`.geometry`,
:mod:`.visibility`, :mod:`.traffic` (IDM), :mod:`.perception` (the scene handed to the shield),
:mod:`.observation` (the policy's stacked observation), :mod:`.collision`, :mod:`.env`,
:mod:`.rendering` (imported lazily: matplotlib is needed only to draw).
"""

from __future__ import annotations

import gymnasium as gym

from .config import EpisodeParams, WorldParams, draw_episode, shield_config
from .env import MAX_LANES, MAX_VEHICLES, EpisodeLog, OccludedIntersectionEnv

ENV_ID = "shield/OccludedIntersection-v0"

if ENV_ID not in gym.registry:
    gym.register(id=ENV_ID, entry_point="examples.sim.env:OccludedIntersectionEnv")

__all__ = [
    "ENV_ID",
    "MAX_LANES",
    "MAX_VEHICLES",
    "EpisodeLog",
    "EpisodeParams",
    "OccludedIntersectionEnv",
    "WorldParams",
    "draw_episode",
    "shield_config",
]
