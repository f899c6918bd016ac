"""World parameters of the occluded-intersection simulator, and the shield configuration they imply.

Two layers:

* :class:`WorldParams` (frozen): everything the caller may fix. The six *episode-level*
  parameters of the paper (``scenario``, ``p_new``, ``mu``, ``sigma``, ``p_coop``, ``sigma_d``,
  ``sigma_v``) default to ``None`` = "draw per episode from the seed"; the physical constants
  (IDM, ego limits, sensor, geometry ranges) have fixed defaults.
* :class:`EpisodeParams` (frozen): the resolved values of one episode (:func:`draw_episode`).

:func:`shield_config` is the one place where the shield's :class:`shield.Config` is derived from
the world's own physics, so the assumptions the shield relies on (``other_a_max`` = IDM maximum
acceleration, ``front_b_max`` = IDM maximum deceleration, ``k`` = noise truncation, the ego
limits) are the world's and cannot drift apart.

Units: SI (m, s, m/s, m/s^2, m/s^3) everywhere.
"""

from __future__ import annotations

import dataclasses
import math
import random
from dataclasses import dataclass
from typing import Any

import shield

SCENARIOS = ("crossing", "merging")
P_NEW_CHOICES = (0.1, 0.4, 0.7)
MU_CHOICES = (6.0, 9.0, 12.0)
SIGMA_CHOICES = (2.0, 4.0, 6.0)
P_COOP_CHOICES = (0.1, 0.4, 0.7)
SIGMA_D_CHOICES = (0.0, 1.0, 2.0)  # paper's evaluation grid; sigma_v defaults to 2 sigma_d


@dataclass(frozen=True)
class WorldParams:
    """Parameters of the simulated world. ``None`` in an episode-level field means "draw".

    Episode level (paper VI-A): ``scenario`` in {"crossing", "merging"}; ``p_new`` [1/step]
    spawn probability per lane and step; ``mu``, ``sigma`` [m/s] of the desired-speed normal;
    ``p_coop`` in [0, 1]; ``sigma_d`` [m], ``sigma_v`` [m/s] perception noise at
    ``noise_ref_distance`` (training: 1 m, 2 m/s). If only ``sigma_d`` is given,
    ``sigma_v = 2 sigma_d`` (the paper's evaluation rule).
    """

    # --- episode level (None = draw per episode) ---
    scenario: str | None = None
    p_new: float | None = None
    mu: float | None = None
    sigma: float | None = None
    p_coop: float | None = None
    sigma_d: float | None = None
    sigma_v: float | None = None

    # --- ego and decisions ---
    dt: float = 0.3  # [s] decision period
    actions: tuple[float, ...] = (-1.5, 0.0, 1.5)  # [m/s^3] RL jerk commands
    j_emg: float = 5.0  # [m/s^3] emergency jerk limit
    ego_length: float = 4.5  # [m]
    ego_width: float = 1.8  # [m]
    ego_v_max: float = 14.0  # [m/s]
    ego_a_max: float = 2.0  # [m/s^2]
    ego_a_min: float = -8.0  # [m/s^2]
    sg_d: float = 0.5  # [m] shield distance margin
    sg_t: float = 0.5  # [s] shield time margin
    start_distance: tuple[float, float] = (8.0, 40.0)  # [m] ego front to stop line at t=0
    start_speed: tuple[float, float] = (0.0, 10.0)  # [m/s], resampled down until PSS
    time_limit: float = 40.0  # [s]
    merge_goal_extra: float = 10.0  # [m] merging: goal = ego rear this far past the merge point

    # --- other vehicles (IDM, paper VI-A) ---
    lane_v_max: float = 14.0  # [m/s] speed limit of the main road lanes
    v_des_min: float = 3.0  # [m/s] lower bound of the desired speed (docs/calibration.md; was 1)
    v_des_redraw: bool = True  # desired speed: truncated normal (redraw) instead of clipped
    spawn_headway: float = 15.0  # [s] minimum time between two spawns on a lane (docs/calibration.md; was 10)
    idm_a_max: float = 1.0  # [m/s^2]
    idm_b_comf: float = 1.6  # [m/s^2]
    idm_b_max: float = 10.0  # [m/s^2] IDM deceleration is clipped here
    idm_s0: float = 2.0  # [m]
    idm_T: float = 1.6  # [s]
    idm_delta: float = 4.0
    vehicle_length: tuple[float, float] = (4.0, 5.0)  # [m] uniform
    vehicle_width: float = 1.8  # [m]
    yield_trigger: float = 15.0  # [m] cooperative vehicles yield while ego d_stl <= this
    # [m] virtual obstacle this far before the zone entry (>= 10 m; docs/calibration.md)
    yield_distance: float = 25.0
    yield_timeout: float = 10.0  # [s] a yielding vehicle drives on after this long
    yield_notice: float = 10.0  # [m] drivers decide this far before their comfortable braking point

    # --- perception ---
    sensor_range: float = 80.0  # [m] (>= 60 m: see ``validate``)
    # [m] sigma_eff = sigma * r / noise_ref_distance: sigma is the value at this distance
    # (calibrated, docs/calibration.md round 2; issue #4 had 50 m)
    noise_ref_distance: float = 300.0
    speed_box_clip: bool = True  # hand the shield the k-sigma speed box cut to [0, lane_v_max]
    noise_k: float = 3.0  # truncation of the Gaussian noise, in sigmas (= shield's k)

    # --- geometry ranges (drawn per episode) ---
    lane_width: tuple[float, float] = (3.0, 3.75)  # [m]
    stop_line_gap: tuple[float, float] = (0.5, 2.0)  # [m] stop line to main-road edge
    turn_radius: tuple[float, float] = (1.0, 1.5)  # merging: left-turn radius / lane width
    occluder_p_near: float = 0.9  # probability of a box at each near corner
    occluder_p_far: float = 0.5  # probability of a box at each far corner
    occluder_setback: tuple[float, float] = (4.0, 12.0)  # [m] from the road edges (calibrated; was 0.5-6)
    occluder_size: tuple[float, float] = (3.0, 25.0)  # [m] each side

    # --- observation ---
    n_stack: int = 5
    obs_cap: float = 100.0  # [m] replaces infinities / caps distances in the observation

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        """Raise ``ValueError`` for parameters the simulator cannot honour."""
        if self.scenario is not None and self.scenario not in SCENARIOS:
            raise ValueError(f"scenario must be one of {SCENARIOS} or None, got {self.scenario!r}")
        for name in ("p_new", "p_coop"):
            x = getattr(self, name)
            if x is not None and not 0.0 <= x <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {x}")
        for name in ("mu", "sigma", "sigma_d", "sigma_v"):
            x = getattr(self, name)
            if x is not None and not (math.isfinite(x) and x >= 0.0):
                raise ValueError(f"{name} must be finite and >= 0, got {x}")
        # A front vehicle just beyond the sensor range must be harmless: the ego needs less
        # than ~50 m to stop from v_max (jerk ramp included), so the range must exceed that.
        if self.sensor_range < 60.0:
            raise ValueError("sensor_range must be >= 60 m (front vehicles beyond it are unseen)")
        if self.v_des_min <= 0 or self.v_des_min > self.lane_v_max:
            raise ValueError("need 0 < v_des_min <= lane_v_max")
        if not (math.isfinite(self.spawn_headway) and self.spawn_headway >= 0):
            raise ValueError("spawn_headway must be finite and >= 0")
        if self.yield_distance < 0 or self.yield_timeout < 0:
            raise ValueError("yield_distance and yield_timeout must be >= 0")
        if self.n_stack < 1:
            raise ValueError("n_stack must be >= 1")

    def replace(self, **changes: object) -> WorldParams:
        """A copy with ``changes`` applied (``dataclasses.replace``)."""
        return dataclasses.replace(self, **changes)  # type: ignore[arg-type]


@dataclass(frozen=True)
class EpisodeParams:
    """The resolved episode-level parameters of one episode (no ``None``)."""

    scenario: str
    p_new: float
    mu: float
    sigma: float
    p_coop: float
    sigma_d: float
    sigma_v: float


def draw_episode(params: WorldParams, rng: random.Random) -> EpisodeParams:
    """Resolve every ``None`` of ``params`` by a draw from ``rng`` (paper's grids).

    Draws are made in a fixed order whether or not the field is fixed, so fixing one
    parameter does not change the draws of the others (useful for paired comparisons).
    """
    draws = {
        "scenario": rng.choice(SCENARIOS),
        "p_new": rng.choice(P_NEW_CHOICES),
        "mu": rng.choice(MU_CHOICES),
        "sigma": rng.choice(SIGMA_CHOICES),
        "p_coop": rng.choice(P_COOP_CHOICES),
        "sigma_d": rng.choice(SIGMA_D_CHOICES),
    }
    out: dict[str, Any] = {k: (v if getattr(params, k) is None else getattr(params, k))
                           for k, v in draws.items()}
    sigma_d = float(out["sigma_d"])
    sigma_v = 2.0 * sigma_d if params.sigma_v is None else float(params.sigma_v)
    return EpisodeParams(
        scenario=str(out["scenario"]),
        p_new=float(out["p_new"]),
        mu=float(out["mu"]),
        sigma=float(out["sigma"]),
        p_coop=float(out["p_coop"]),
        sigma_d=sigma_d,
        sigma_v=sigma_v,
    )


def policy_shield_config(params: WorldParams) -> shield.Config:
    """:func:`shield_config` with the emergency jerk limited to the policy's own jerk range,
    ``j_emg = max |A|`` (issue #12): PSA under it says that the next state can be rescued with
    the policy's own actions, not only with the +-5 m/s^3 emergency maneuvers. (All-zero actions
    keep ``j_emg``.)"""
    cfg = shield_config(params)
    j = max((abs(float(a)) for a in params.actions), default=0.0)
    return dataclasses.replace(cfg, j_emg=j) if j > 0.0 else cfg


def shield_config(params: WorldParams) -> shield.Config:
    """The shield's :class:`shield.Config` for this world, derived from the world's own physics.

    ``other_a_max`` is the IDM maximum acceleration (IDM never exceeds it), ``front_b_max`` the
    IDM maximum deceleration (the simulator clips IDM there), ``k`` the truncation of the
    perception noise, and the ego limits are the ones the world applies to the ego.
    """
    return shield.Config(
        dt=params.dt,
        actions=tuple(params.actions),
        j_emg=params.j_emg,
        sg_d=params.sg_d,
        sg_t=params.sg_t,
        k=params.noise_k,
        v_max=params.ego_v_max,
        a_max=params.ego_a_max,
        a_min=params.ego_a_min,
        other_a_max=params.idm_a_max,
        front_b_max=params.idm_b_max,
    )
