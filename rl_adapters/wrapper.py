"""A gymnasium wrapper that puts the proactive shield between an agent and any env.

The wrapped env must put a :class:`shield.Scene` in ``info[scene_key]`` after ``reset`` and
after every non-final ``step``: the scene of the state in which the *next* action is chosen
(the state the returned observation shows). Its discrete action ``i`` is the jerk
``config.actions[i]``; in evaluation mode it must also accept a float jerk (the emergency
action, which need not be one of ``config.actions``).

Two modes (paper, section V):

``"train"``
    An action outside ``A_PSA`` is *not executed*: the wrapper returns reward ``-lam``,
    ``terminated=True`` and the observation unchanged, so the replay buffer stores the unsafe
    action as it was (it is not replaced by the emergency action, which need not be in ``A``).
    Safe actions are passed through with the env's reward.
``"eval"``
    An action outside ``A_PSA`` is replaced by ``shield.emergency_action`` (the smallest-|jerk|
    PSA jerk within ``config.j_emg``); the episode goes on. The emergency jerk is recorded and
    ``stats.j_interference`` = sum of ``a_emg^2`` over all finished episodes / their number
    (the paper's J_interference). The reward is the env's reward minus ``lam`` per
    interference, so returns stay comparable with training.

``action_masks()`` returns the boolean ``A_PSA`` mask of the current state in the layout
sb3-contrib's ``MaskablePPO`` reads (one bool per discrete action). It is *not* patched when
no action is safe (all False): a masked distribution that gives all-False masks a uniform
choice (sb3-contrib does) and the wrapper then treats the choice as an interference. After an
episode has ended (``terminated`` or ``truncated``) it returns the *last* mask: that of the
final state when the env reported its scene there, else that of the state in which the last
action was chosen. It is then only a placeholder of the right shape (``step`` refuses to act
before ``reset``): gymnasium's vector envs ask every sub-env for its mask on every step, also
between an episode's end and the autoreset that ``gymnasium.make_vec`` does on the next step.
Reach it through ``env.get_wrapper_attr("action_masks")()`` when other wrappers (``RecordVideo``,
``TimeLimit``, ...) sit on top: gymnasium wrappers do not forward unknown attributes.

The shield's configuration. ``config=None`` takes ``env.unwrapped.shield_config``, the
configuration an env declares for its own physics (the project's simulator does); an env that
declares none needs an explicit ``config`` (the wrapper cannot guess the world's physics, and
``shield.Config()``'s defaults are no safe guess). A ``config`` given for an env that declares
one must agree with it on every field that describes the world (:data:`WORLD_FIELDS`: ``dt``,
``actions``, ``k``, the ego limits ``v_max``, ``a_max``, ``a_min`` and the other vehicles'
``other_a_max``, ``front_b_max``); the shield's own choices, the margins ``sg_d``, ``sg_t`` and
the emergency jerk limit ``j_emg``, may differ (e.g. the jerk-limit sweep of the evaluation).
Anything else is a ``ShieldInputError`` naming the fields.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Literal, Protocol, SupportsFloat, TypeVar

import gymnasium as gym
import numpy as np

import shield

Mode = Literal["train", "eval"]
ObsType = TypeVar("ObsType")
ActType = TypeVar("ActType")

WORLD_FIELDS = ("dt", "actions", "k", "v_max", "a_max", "a_min", "other_a_max", "front_b_max")
"""The :class:`shield.Config` fields that describe the world (its physics, its decision period,
its perception truncation): a wrapper's config must equal the env's own on each of them."""


class Verifier(Protocol):
    """What the wrapper needs of a verifier: the module :mod:`shield` itself satisfies it."""

    def safe_actions(self, scene: Any, config: Any = None) -> tuple[float, ...]: ...

    def emergency_action(self, scene: Any, config: Any = None) -> Any: ...


def safe_mask(safe: tuple[float, ...], actions: tuple[float, ...]) -> np.ndarray:
    """Boolean mask over ``actions`` of the jerks in ``safe`` (the PSA subset of them)."""
    return np.array([any(math.isclose(a, s, abs_tol=1e-12) for s in safe) for a in actions], dtype=bool)


def _declared_jerks(env: Any) -> tuple[float, ...] | None:
    """The jerk of each discrete action, if the env declares them (``jerks`` or ``actions``)."""
    for name in ("jerks", "actions"):
        value = getattr(env, name, None)
        try:
            return tuple(float(x) for x in value)  # type: ignore[union-attr]
        except (TypeError, ValueError):
            continue
    return None


def resolve_config(env: gym.Env[Any, Any], config: shield.Config | None) -> shield.Config:
    """The shield configuration for ``env``: ``config``, checked against the world's own
    (``env.unwrapped.shield_config``) on :data:`WORLD_FIELDS`, or the world's own when
    ``config`` is ``None``. Raises ``ShieldInputError`` when they differ, when the env declares
    no configuration and none is given, or when ``config`` is no :class:`shield.Config`."""
    declared = getattr(env.unwrapped, "shield_config", None)
    if declared is not None and not isinstance(declared, shield.Config):
        raise shield.ShieldInputError(
            "env.unwrapped.shield_config", f"must be a shield.Config, got {type(declared).__name__}"
        )
    if config is None:
        if declared is None:
            raise shield.ShieldInputError(
                "config",
                "the env declares no shield_config: pass the shield.Config that bounds the env's physics "
                "(the defaults of shield.Config() are no safe guess)",
            )
        return declared
    if not isinstance(config, shield.Config):
        raise shield.ShieldInputError("config", f"must be a shield.Config, got {type(config).__name__}")
    if declared is not None:
        differ = [
            f"{name}={getattr(config, name)!r} (env: {getattr(declared, name)!r})"
            for name in WORLD_FIELDS
            if getattr(config, name) != getattr(declared, name)
        ]
        if differ:
            raise shield.ShieldInputError(
                "config",
                "differs from env.unwrapped.shield_config on fields that describe the world: "
                + ", ".join(differ)
                + " (only sg_d, sg_t and j_emg are the shield's own choice; config=None takes the env's)",
            )
    return config


@dataclass
class InterferenceStats:
    """Running interference statistics of one wrapper (all modes).

    ``episodes`` counts finished episodes; ``interferences`` actions outside ``A_PSA``;
    ``sum_sq_jerk`` the sum of the squared emergency jerks actually applied (eval mode);
    ``unverified`` emergency actions for which no jerk was PSA (the fallback was applied).
    """

    episodes: int = 0
    interferences: int = 0
    unverified: int = 0
    sum_sq_jerk: float = 0.0
    jerks: list[float] = field(default_factory=list)

    @property
    def j_interference(self) -> float:
        """Paper's J_interference = sum a_emg^2 / N over the N finished episodes."""
        return self.sum_sq_jerk / self.episodes if self.episodes else 0.0


class ShieldWrapper(
    gym.Wrapper[ObsType, int, ObsType, ActType],
    gym.utils.RecordConstructorArgs,
):
    """Shield an env whose ``info`` carries a :class:`shield.Scene` (see module docstring).

    Args:
        env: the env to wrap; ``Discrete(len(config.actions))`` actions.
        config: the shield configuration (``j_emg`` is the emergency jerk limit used in eval
            mode); ``None`` (the default) takes ``env.unwrapped.shield_config``. A config that
            differs from the env's on :data:`WORLD_FIELDS` is refused (``ShieldInputError``).
        mode: ``"train"`` or ``"eval"`` (required: the two modes treat an unsafe action in
            opposite ways, neither is a safe default).
        lam: the interference penalty lambda >= 0 (paper: 1).
        scene_key: the ``info`` key holding the scene.
        verifier: object with ``safe_actions``/``emergency_action`` (default: :mod:`shield`).
        to_env_action: maps an emergency jerk to what the env's ``step`` accepts.
    """

    def __init__(
        self,
        env: gym.Env[ObsType, ActType],
        config: shield.Config | None = None,
        *,
        mode: Mode,
        lam: float = 1.0,
        scene_key: str = "scene",
        verifier: Verifier | None = None,
        to_env_action: Callable[[float], Any] = float,
    ) -> None:
        recorded: dict[str, Any] = {"config": config, "mode": mode, "lam": lam, "scene_key": scene_key}
        if verifier is not None:
            recorded["verifier"] = verifier
        if to_env_action is not float:
            recorded["to_env_action"] = to_env_action
        gym.utils.RecordConstructorArgs.__init__(self, **recorded)
        gym.Wrapper.__init__(self, env)
        if mode not in ("train", "eval"):
            raise ValueError(f"mode must be 'train' or 'eval', got {mode!r}")
        if not (isinstance(lam, int | float) and math.isfinite(lam) and lam >= 0):
            raise ValueError(f"lam must be a finite number >= 0, got {lam!r}")
        self.config: shield.Config = resolve_config(env, config)
        self.mode: Mode = mode
        self.lam = float(lam)
        self.scene_key = scene_key
        self.verifier: Verifier = shield if verifier is None else verifier
        self.to_env_action = to_env_action
        n = len(self.config.actions)
        space = env.action_space
        if not isinstance(space, gym.spaces.Discrete) or int(space.n) != n:
            raise ValueError(f"env action space must be Discrete({n}) (one per config.actions), got {space}")
        env_jerks = _declared_jerks(env.unwrapped)
        if env_jerks is not None and (len(env_jerks) != n or not np.allclose(env_jerks, self.config.actions)):
            raise ValueError(f"env jerks {env_jerks} differ from config.actions {self.config.actions}")
        self.action_space = gym.spaces.Discrete(n)  # type: ignore[assignment]
        self.stats = InterferenceStats()
        self._scene: Any = None
        self._mask: np.ndarray | None = None
        self._done = True
        self._obs: Any = None
        self._episode_sq = 0.0
        self._episode_count = 0

    # ---- shield queries -------------------------------------------------------------------
    def _update(self, info: dict[str, Any]) -> None:
        if self.scene_key not in info:
            raise KeyError(f"info has no {self.scene_key!r}: the wrapped env must report its shield.Scene")
        self._scene = info[self.scene_key]
        safe = self.verifier.safe_actions(self._scene, self.config)
        self._mask = safe_mask(tuple(safe), self.config.actions)
        info["safe_actions"] = self._mask.copy()

    def action_masks(self) -> np.ndarray:
        """Boolean mask of the PSA actions in the current state (sb3-contrib layout); after the
        episode's end the last mask (module docstring)."""
        if self._mask is None:
            raise RuntimeError("action_masks() before the first reset()")
        return self._mask.copy()

    @property
    def scene(self) -> Any:
        """The shield.Scene of the current state (None before reset; after the end, the last one
        the env reported)."""
        return self._scene

    # ---- gymnasium API -------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[ObsType, dict[str, Any]]:
        obs, info = self.env.reset(seed=seed, options=options)
        self._episode_sq = 0.0
        self._episode_count = 0
        self._update(info)
        self._obs = obs
        self._done = False
        return obs, info

    def step(self, action: int) -> tuple[ObsType, SupportsFloat, bool, bool, dict[str, Any]]:
        if self._done or self._mask is None:
            raise RuntimeError("step() before reset() or after the episode ended")
        act: Any = action
        if isinstance(act, np.ndarray) and act.size == 1:
            act = act.reshape(()).item()  # e.g. a policy's array([2])
        n = len(self.config.actions)
        if isinstance(act, bool | np.bool_) or not isinstance(act, int | np.integer) or not 0 <= act < n:
            # a float would be ambiguous: the env reads floats as jerks, this wrapper takes indices
            raise ValueError(f"action must be an integer index in 0..{n - 1}, got {action!r}")
        index = int(act)
        safe = bool(self._mask[index])
        info: dict[str, Any]
        reward: SupportsFloat
        if safe:
            obs, reward, terminated, truncated, info = self.env.step(index)  # type: ignore[arg-type]
            info.update(interference=False, emergency_jerk=None, proposed_action=index)
        elif self.mode == "train":
            # Not executed: the transition (s, a_unsafe, -lam, terminal) goes to the replay.
            self._episode_count += 1
            self.stats.interferences += 1
            obs, reward, terminated, truncated = self._obs, -self.lam, True, False
            info = {
                "interference": True,
                "emergency_jerk": None,
                "proposed_action": index,
                "goal": False,
                "collision": False,
                "timeout": False,
                self.scene_key: self._scene,
            }
        else:
            emg = self.verifier.emergency_action(self._scene, self.config)
            jerk = float(emg.jerk)
            self._episode_count += 1
            self._episode_sq += jerk * jerk
            self.stats.interferences += 1
            self.stats.unverified += 0 if emg.verified else 1
            self.stats.jerks.append(jerk)
            obs, reward, terminated, truncated, info = self.env.step(self.to_env_action(jerk))
            reward = float(reward) - self.lam
            info.update(
                interference=True,
                emergency_jerk=jerk,
                emergency_verified=bool(emg.verified),
                proposed_action=index,
            )
        self._obs = obs
        if terminated or truncated:
            self.stats.episodes += 1
            self.stats.sum_sq_jerk += self._episode_sq
            info["episode_interferences"] = self._episode_count
            info["episode_sum_sq_jerk"] = self._episode_sq
            self._done = True
            if self.scene_key in info:  # the final state's mask: the last mask (module docstring)
                self._update(info)
        else:
            self._update(info)
        return obs, reward, terminated, truncated, info
