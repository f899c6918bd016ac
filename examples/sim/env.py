"""The occluded-intersection environment (paper VI-A) as a :class:`gymnasium.Env`.

One episode: a crossing or merging scenario (:mod:`.geometry`), corner occluders, IDM traffic on
both main-road lanes (:mod:`.traffic`), ray-cast visibility (:mod:`.visibility`), truncated
Gaussian perception noise (:mod:`.perception`), the ego driven by jerk commands through the
shield's own ego dynamics (:func:`shield.dynamics.run`), and exact continuous-time contact checks
(:mod:`.collision`). Every step hands the shield a :class:`shield.Scene` (``info["scene"]``): by
default the scene of a :class:`shield.Tracker` (DESIGN.md, "Tracking across steps"), which
narrows each step's fresh measurement with what the last scene could reach under H and remembers
hidden vehicles and occluded stretches, fed with the jerk the ego executed; ``tracker=False``
hands over the raw measurement (for comparison).

Actions. ``action_space`` is ``Discrete(len(actions))`` (index into the jerk set
``(-1.5, 0, 1.5)`` m/s^3), or with ``action_mode="continuous"`` a ``Box(-j_emg, j_emg, (1,))``.
Either way :meth:`step` accepts

* an ``int`` / numpy integer: an index into ``actions``;
* a ``float`` / numpy float / a size-1 float array: a jerk [m/s^3] with
  ``|jerk| <= max(j_emg, max |actions|)`` (e.g. the shield's emergency action).

Observation: :mod:`.observation` (the stacked ``gymnasium`` dict of the paper's matrix).

Info (every step; at reset ``verified=True``, ``jerk=0``): ``scene`` (:class:`shield.Scene` of the
new state that the shield checks: tracked, or the measurement with ``tracker=False``),
``measured_scene`` (this step's raw measurement), ``tracker_inconsistencies`` (boxes the tracker
returned as a hull this step because a measurement fell outside what H allowed: 0 in this world,
which obeys H; 0 without a tracker), ``safe_actions`` (bool ``np.ndarray`` over ``actions``: PSA
with ``shield_config``, ``j_emg`` = 5 m/s^3; all True when the env runs with ``use_shield=False``),
``policy_safe_actions`` (bool ``np.ndarray`` over ``actions``: PSA with ``policy_config``, the
emergency jerk limited to the policy's own range ``max |A|``, the observation's ``policy_mask``;
computed whether or not ``use_shield`` is on, ``None`` with ``policy_mask=False``),
``collision`` (contact with a vehicle the shield models: a zone co-occupancy or a rear-end
contact with the front vehicle), ``follower_contact`` (a target-lane vehicle behind the merged ego
ran into it; not modelled by the shield), ``goal``, ``timeout``,
``verified`` (the executed jerk was PSA for the scene it was chosen on; ``None`` without shield),
``jerk`` (executed), ``scenario``, ``time`` [s], ``params`` (:class:`EpisodeParams`).

Episodes end (``terminated``) at the goal (reward +1), at a collision or a follower contact
(reward 0), and are truncated at ``time_limit``. The start state is a PSS even for the
policy's own jerk range: the start speed is halved until :func:`shield.is_safe_state` holds with
``j_emg = max |A|`` (and some action of A is PSA): the stop (or leave) maneuver of the policy's
own jerk is feasible, so the start state itself does not force an interference on a policy
that holds it while the world moves as predicted (standing before the stop line qualifies).

Randomness: ``reset(seed=...)`` seeds independent streams for the episode parameters, the
geometry, the traffic, the perception noise and the start state, so the same seed gives the same
traffic whatever the noise level (the traffic still reacts to the ego: yielding, following).

What the shield is handed: :mod:`.perception` (sensor, occlusion, noise, tracks, front vehicle).
"""

from __future__ import annotations

import math
import random
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

import shield
from shield.dynamics import Segment
from shield.dynamics import run as ego_run

from .collision import (
    difference_range,
    ego_zone_interval,
    vehicle_first_time_at,
    vehicle_zone_interval,
    zone_collision,
)
from .config import WorldParams, draw_episode, policy_shield_config, shield_config
from .geometry import Geometry, make_geometry
from .observation import MAX_LANES, MAX_VEHICLES, ObservationEncoder, observation_space
from .perception import Percept, Perception
from .traffic import (
    DONE,
    IdmParams,
    Vehicle,
    draw_desired_speed,
    finish_lane,
    lane_accelerations,
    plan_lane,
    spawn_speed,
    update_yield,
)
from .visibility import is_seen

__all__ = ["MAX_LANES", "MAX_VEHICLES", "EpisodeLog", "OccludedIntersectionEnv"]

INF = math.inf


class OccludedIntersectionEnv(gym.Env[dict[str, np.ndarray], Any]):
    """High-level occluded crossing / merging simulator (see module docstring).

    Args:
        params: the world parameters (``None`` fields are drawn per episode).
        use_shield: compute ``info["safe_actions"]`` / ``info["verified"]`` with the shield
            (turn off when a wrapper calls the shield itself, or to time the world alone).
        action_mode: ``"discrete"`` (default) or ``"continuous"`` (the action space only; both
            kinds of action are always accepted).
        render_mode: ``None`` or ``"rgb_array"``.
        fast_scene: build the scene objects with :mod:`.fastscene` (equal objects, without
            re-running the shield's per-field validation); ``False``: the validated constructors.
        policy_mask: compute the mask of the policy's own jerk range (``policy_config``) every
            step, as the observation's ``policy_mask`` and ``info["policy_safe_actions"]``
            (default on; a learning agent uses it as input and exploration set, issue #12).
            It is an input of the policy, so ``use_shield=False`` does not turn it off.
        tracker: hand the shield (``info["scene"]``, both masks) the tracked scene of a
            :class:`shield.Tracker` with ``shield_config`` (default); ``False``: the raw
            measurement of each step. The observation is the measurement either way.
        **overrides: fields of :class:`WorldParams` (e.g. ``sigma_d=1.0``), applied to ``params``.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        params: WorldParams | None = None,
        *,
        use_shield: bool = True,
        action_mode: str = "discrete",
        render_mode: str | None = None,
        fast_scene: bool = True,
        policy_mask: bool = True,
        tracker: bool = True,
        **overrides: Any,
    ) -> None:
        params = params or WorldParams()
        if overrides:
            params = params.replace(**overrides)
        self.params = params
        self.shield_config = shield_config(params)
        # the policy's own jerk range (the start-state check of reset() and the policy mask)
        self.policy_config = policy_shield_config(params)
        self.use_shield = use_shield
        self.policy_mask = policy_mask
        self.tracker: shield.Tracker | None = shield.Tracker(self.shield_config) if tracker else None
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"unsupported render_mode {render_mode!r}")
        self.render_mode = render_mode
        self.actions = tuple(float(a) for a in params.actions)
        self._jerk_limit = max(params.j_emg, max(abs(a) for a in self.actions))
        if action_mode == "discrete":
            self.action_space: spaces.Space[Any] = spaces.Discrete(len(self.actions))
        elif action_mode == "continuous":
            self.action_space = spaces.Box(-params.j_emg, params.j_emg, (1,), np.float32)
        else:
            raise ValueError(f"action_mode must be 'discrete' or 'continuous', got {action_mode!r}")
        n_pm = len(self.actions) if policy_mask else 0
        self.observation_space: spaces.Dict = observation_space(  # type: ignore[assignment]
            params.n_stack, params.obs_cap, n_pm)
        self.idm = IdmParams.from_world(params)
        self._perception = Perception(params, fast_scene)
        self._encoder = ObservationEncoder(params.n_stack, params.obs_cap, n_pm)
        self._all_safe = np.ones(len(self.actions), dtype=bool)  # the mask without shield
        self._masks: dict[tuple[float, ...], np.ndarray] = {}  # _mask_over_actions' templates
        self._done = True
        self.geo: Geometry | None = None

    # ------------------------------------------------------------------ reset
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        super().reset(seed=seed)
        seeds = self.np_random.integers(0, 2**63 - 1, size=5)
        r_par, r_geo, r_traf, r_perc, r_start = (random.Random(int(x)) for x in seeds)
        p = self.params
        self.episode = draw_episode(p, r_par)
        self.geo = geo = make_geometry(self.episode.scenario, r_geo, p)
        self._rng_traffic = r_traf
        self._rng_percep = r_perc
        self._t = 0.0
        self._step_count = 0
        self._next_vid = 0
        self._lanes: list[list[Vehicle]] = [[] for _ in geo.lanes]
        self._cleared = [False] * len(geo.lanes)
        self._since_spawn = [INF] * len(geo.lanes)  # [s] since the last spawn on each lane
        self._merge_lane = next((i for i, lg in enumerate(geo.lanes) if lg.merge), -1)
        self._encoder.reset()
        self._perception.reset()
        if self.tracker is not None:
            self.tracker.reset()
        self._populate()
        # Ego start: distance to the stop line and speed drawn; the speed is halved until the
        # state is a PSS even for the policy's own jerk range (the emergency stop or leave
        # with j_emg = max |A| is feasible), so the start state does not hand the policy an
        # interference it cannot avoid with its own actions. Standing before the stop line
        # always qualifies.
        d0 = r_start.uniform(*p.start_distance)
        v0 = r_start.uniform(*p.start_speed)
        self._s, self._a = -d0, 0.0
        for v_try in (v0, 0.5 * v0, 0.25 * v0, 0.0):
            self._v = min(v_try, p.ego_v_max)
            self._perceive(None)  # the tracker starts afresh at every try
            if shield.is_safe_state(self._scene, self.policy_config):
                safe = shield.safe_actions(self._scene, self.shield_config)
                if safe:
                    break
        else:  # pragma: no cover - a standing ego before the stop line always qualifies
            raise RuntimeError("no start state with a PSA action found")
        self.log = EpisodeLog(len(geo.lanes))
        self._done = False
        self._compute_mask(safe)
        self._obs = self._observe(first=True)
        info = self._info(collision=False, follower=False, goal=False, timeout=False, verified=True, jerk=0.0)
        return self._obs, info

    def _populate(self) -> None:
        """Initial traffic: a free-flow snapshot of each lane from its downstream end back to its
        spawn point. Every vehicle drives at its own desired speed; the spacing is what the spawn
        process produces (a geometric number of steps between arrivals, times the speed), but
        never less than IDM's desired gap ``s*(v, v - v_ahead)`` to the car ahead, so no car
        starts in a braking conflict. (Chaining speeds into converged platoons instead would put
        one slow car's crawl, 20 % of cars at mu = 6, sigma = 6 m/s, on the whole lane at t = 0.)
        A few IDM steps then settle the snapshot. No vehicle is ever created later inside the
        sensor's reach."""
        p, ep, idm, rt = self.params, self.episode, self.idm, self._rng_traffic
        root_ab = 2.0 * math.sqrt(idm.a * idm.b)
        for i, lg in enumerate(self.geo.lanes):  # type: ignore[union-attr]
            vehicles = self._lanes[i]
            u = lg.u_remove
            v_ahead = None
            while True:
                v = draw_desired_speed(rt, ep.mu, ep.sigma, p.v_des_min, p.lane_v_max, p.v_des_redraw)
                length = rt.uniform(*p.vehicle_length)
                coop = rt.random() < ep.p_coop
                k = 1
                while k < 1000 and rt.random() >= ep.p_new:
                    k += 1
                spacing = v * (p.dt * k + p.spawn_headway)
                if v_ahead is None:
                    u -= rt.random() * spacing
                else:
                    s_star = idm.s0 + max(0.0, v * idm.T + v * (v - v_ahead) / root_ab)
                    u -= max(spacing, s_star)
                if u < lg.u_spawn:
                    break
                vehicles.append(self._new_vehicle(u, v, length, v, coop))
                u -= length
                v_ahead = v
            # time since the upstream-most car of the snapshot passed the spawn point
            self._since_spawn[i] = (vehicles[-1].u - lg.u_spawn) / vehicles[-1].v if vehicles else INF
        for _ in range(10):
            self._traffic_step(ego=None)

    def _new_vehicle(self, u: float, v: float, length: float, v_des: float, coop: bool) -> Vehicle:
        veh = Vehicle(self._next_vid, u, v, length, v_des, coop)
        self._next_vid += 1
        return veh

    # ------------------------------------------------------------------ step
    def step(self, action: Any) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        if self._done:
            raise RuntimeError("step() called on a finished episode: call reset() first")
        jerk, index = self._parse_action(action)
        verified = self._verified(jerk, index)
        collision, follower = self._traffic_step(ego=jerk)
        self._t = self._step_count * self.params.dt
        geo = self.geo
        assert geo is not None
        goal = self._s >= geo.s_goal and not collision
        timeout = self._t >= self.params.time_limit - 1e-9
        terminated = collision or follower or goal
        truncated = timeout and not terminated
        self._done = terminated or truncated
        self._perceive(jerk)
        self._compute_mask()
        self._obs = self._observe()
        info = self._info(collision=collision, follower=follower, goal=goal, timeout=truncated,
                          verified=verified, jerk=jerk)
        return self._obs, (1.0 if goal else 0.0), terminated, truncated, info

    def _parse_action(self, action: Any) -> tuple[float, int | None]:
        """``(jerk, index)``: an integer is an index into ``actions``, a float a jerk."""
        kind = type(action)  # the common cases first (what the checks below do to them)
        if kind is int:
            if not 0 <= action < len(self.actions):
                raise ValueError(f"action index {action} outside 0..{len(self.actions) - 1}")
            return self.actions[action], action
        if kind is float:
            if not (math.isfinite(action) and abs(action) <= self._jerk_limit):
                raise ValueError(f"jerk {action} outside [-{self._jerk_limit}, {self._jerk_limit}]")
            return action, None
        if isinstance(action, np.ndarray):
            if action.size != 1:
                raise ValueError(f"action array must have one element, got shape {action.shape}")
            action = action.reshape(()).item() if action.dtype.kind in "iuf" else action
        if isinstance(action, bool | np.bool_):
            raise ValueError("a bool is not an action")
        if isinstance(action, int | np.integer):
            i = int(action)
            if not 0 <= i < len(self.actions):
                raise ValueError(f"action index {i} outside 0..{len(self.actions) - 1}")
            return self.actions[i], i
        if isinstance(action, float | np.floating):
            jerk = float(action)
            if not (math.isfinite(jerk) and abs(jerk) <= self._jerk_limit):
                raise ValueError(f"jerk {jerk} outside [-{self._jerk_limit}, {self._jerk_limit}]")
            return jerk, None
        raise ValueError(f"unsupported action {action!r}")

    def _verified(self, jerk: float, index: int | None) -> bool | None:
        if not self.use_shield:
            return None
        if index is None and jerk in self.actions:
            index = self.actions.index(jerk)
        if index is not None:
            return bool(self._mask[index])
        return shield.is_safe_action(self._scene, jerk, self.shield_config)

    def _traffic_step(self, ego: float | None) -> tuple[bool, bool]:
        """Advance the world by one decision step; ``ego`` = the ego's jerk (``None``: the ego is
        absent, during the initial settling). Returns ``(collision, follower_contact)``."""
        geo, p, idm = self.geo, self.params, self.idm
        assert geo is not None
        dt = p.dt
        t = self._t
        lanes = self._lanes
        present = ego is not None
        s, v, a = (self._s, self._v, self._a) if present else (-INF, 0.0, 0.0)
        L = p.ego_length
        mi = self._merge_lane
        merged = present and mi >= 0 and s >= geo.lanes[mi].s_exit
        close = present and -s <= p.yield_trigger
        cleared = self._cleared
        y_dist, v_lane = p.yield_distance, p.lane_v_max
        for i, lg in enumerate(geo.lanes):
            vehicles = lanes[i]
            if not vehicles:
                continue
            # (lanes do not interact: each lane's yielding and IDM step in one pass)
            # 1. yielding decisions (the ego is "close" while d_stl <= trigger and its zone is not clear)
            u_y = lg.u_in - y_dist
            active = close and not cleared[i]
            for veh in vehicles:
                if veh.coop and veh.yield_state != DONE:
                    update_yield(veh, active, t, u_y, idm, p.yield_timeout, p.yield_notice)
            # 2. IDM accelerations (synchronous within the lane), fixed for the step
            leader = (geo.ego_u(s) - L, v) if (merged and i == mi) else None
            plan_lane(vehicles, lane_accelerations(vehicles, idm, v_lane, dt, u_y, leader), dt)
        collision = follower = False
        if ego is not None:
            # 3. the ego's exact trajectory for the step
            segs: list[Segment] = []
            s1, v1, a1 = ego_run(v, a, ego, dt, self.shield_config, segs, 0.0, s)
            collision, follower = self._contacts(segs, merged)
            self._s, self._v, self._a = s1, v1, a1
            for i, lg in enumerate(geo.lanes):
                if s1 >= lg.s_exit:
                    cleared[i] = True
            self._step_count += 1
        # 4. move, remove, spawn (the spawn draws are made whatever the lane state, so the traffic
        #    stream does not depend on the ego)
        rt, ep = self._rng_traffic, self.episode
        since_spawn = self._since_spawn
        for i, lg in enumerate(geo.lanes):
            vehicles = lanes[i]
            finish_lane(vehicles, dt)
            while vehicles and vehicles[0].u - vehicles[0].length > lg.u_remove:
                vehicles.pop(0)
            since_spawn[i] += dt
            if rt.random() < ep.p_new:
                v_des = draw_desired_speed(rt, ep.mu, ep.sigma, p.v_des_min, p.lane_v_max, p.v_des_redraw)
                length = rt.uniform(*p.vehicle_length)
                coop = rt.random() < ep.p_coop
                if since_spawn[i] >= p.spawn_headway - 1e-9:
                    v0 = spawn_speed(vehicles, lg.u_spawn, v_des, idm)
                    if v0 is not None:
                        vehicles.append(self._new_vehicle(lg.u_spawn, v0, length, v_des, coop))
                        since_spawn[i] = 0.0
        return collision, follower

    def _contacts(self, segs: list[Segment], merged: bool) -> tuple[bool, bool]:
        """Continuous-time contacts of the step (vehicles' motion already planned)."""
        geo, dt, log = self.geo, self.params.dt, self.log
        assert geo is not None
        s = segs[0].s0
        s_end = segs[-1].position(segs[-1].t1)
        t0 = self._t
        collision = False
        for i, lg in enumerate(geo.lanes):
            if self._cleared[i] and t0 - log.ego_exit[i] > 2.0:
                continue
            ego_iv = None
            # (ego_zone_interval's own first test, done here: in most steps the ego is nowhere
            # near a zone)
            if not self._cleared[i] and s_end > lg.s_enter and s < lg.s_exit:
                ego_iv = ego_zone_interval(segs, lg.s_enter, lg.s_exit)
                if ego_iv is not None:
                    log.ego_enter[i] = min(log.ego_enter[i], t0 + ego_iv[0])
                    if s_end >= lg.s_exit:
                        log.ego_exit[i] = t0 + ego_iv[1]
            u_in, u_out = lg.u_in, lg.u_in + lg.zone_len
            for veh in self._lanes[i]:
                if veh.u0 < u_in - 5.0:  # >= 5 m before the zone: cannot reach it in one step
                    break
                if veh.u0 >= u_out + veh.length:
                    continue  # has left the zone
                if veh.u0 < u_in:
                    ta = vehicle_first_time_at(veh, u_in, dt)
                    if ta != INF:
                        log.arrivals[i].append((veh.vid, t0 + ta))
                if ego_iv is not None:
                    tc = zone_collision(ego_iv, vehicle_zone_interval(veh, u_in, u_out, dt))
                    if tc is not None:
                        collision = True
                        log.collisions.append((t0 + tc, veh.vid, lg.id))
        follower = False
        mi = self._merge_lane
        if mi >= 0:
            offset = geo.u_merge - geo.s_merge
            fv = self._front_cache[1] if self._front_cache[0] == s else self._front_vehicle(s)
            if fv is not None:
                gap_lo, _ = difference_range(segs, fv, -fv.length - offset)
                log.min_front_gap = min(log.min_front_gap, gap_lo)
                if gap_lo <= 0.0:
                    collision = True
                    log.collisions.append((t0, fv.vid, "front"))
            if merged:
                fol = self._follower(s)
                if fol is not None:
                    _, hi = difference_range(segs, fol, self.params.ego_length - offset)
                    if hi >= 0.0:
                        follower = True
                        log.follower_contacts.append((t0, fol.vid))
        return collision, follower

    def _front_vehicle(self, s: float) -> Vehicle | None:
        """The closest target-lane vehicle ahead of the ego front (true state) that has left the
        merge zone (rear past the merge point); ``None`` when crossing or if there is none."""
        mi = self._merge_lane
        if mi < 0:
            return None
        geo = self.geo
        assert geo is not None
        ego_u = geo.ego_u(s)
        lim = ego_u if ego_u > geo.u_merge else geo.u_merge
        best, best_rear = None, INF
        for veh in self._lanes[mi]:
            rear = veh.u - veh.length
            if rear > lim and rear < best_rear:
                best, best_rear = veh, rear
        return best

    def _follower(self, s: float) -> Vehicle | None:
        """The target-lane vehicle closest behind the ego's rear (true state): the one with the
        largest front among those whose rear is behind the ego's rear."""
        geo = self.geo
        assert geo is not None
        rear = geo.ego_u(s) - self.params.ego_length
        best, best_u = None, -INF
        for veh in self._lanes[self._merge_lane]:
            if veh.u - veh.length < rear and veh.u > best_u:
                best, best_u = veh, veh.u
        return best

    # ------------------------------------------------------------------ perception
    def _perceive(self, executed_jerk: float | None) -> None:
        """Build the scene of the current state (:mod:`.perception`), tracked when the env has a
        tracker (``executed_jerk`` [m/s^3]: the jerk the ego executed since the last scene;
        ``None`` starts the tracker afresh), and keep what the observation, the contact checks
        and the introspection need."""
        geo = self.geo
        assert geo is not None
        s = self._s
        fv = self._front_vehicle(s)
        self._front_cache = (s, fv)  # the state does not change until the next step begins
        pc = self._perception.perceive(geo, self.episode, (s, self._v, self._a), self._lanes,
                                       self._cleared, fv, self._merge_lane, self._rng_percep)
        self._percept: Percept = pc
        self._measured = pc.scene
        if self.tracker is not None:
            self._scene = self.tracker.update(pc.scene, executed_jerk)
            self._inconsistent = len(self.tracker.last_inconsistencies)
        else:
            self._scene = pc.scene
            self._inconsistent = 0
        self._scene_truth = pc.truth
        self._front_truth = pc.front_truth
        self._views = pc.views

    def _compute_mask(self, safe: tuple[float, ...] | None = None) -> None:
        """The two action masks of the current scene (see the module docstring's info);
        ``safe``: ``safe_actions(scene, shield_config)`` when the caller has it already."""
        policy_safe: tuple[float, ...] | None = None
        if self.use_shield and safe is None and self.policy_mask:
            # both masks in one call: the scene's worst cases are computed once for the two
            configs = (self.shield_config, self.policy_config)
            safe, policy_safe = shield.safe_actions_under(self._scene, configs)
        if self.use_shield:
            if safe is None:
                safe = shield.safe_actions(self._scene, self.shield_config)
            self._mask = self._mask_over_actions(safe)
        else:
            # a new array each step: gymnasium's check_env requires that reset and step return
            # infos sharing no object (one shared read-only array failed it); a copy of a
            # template costs a fifth of np.ones
            self._mask = self._all_safe.copy()
        if self.policy_mask:
            if policy_safe is None:
                policy_safe = shield.safe_actions(self._scene, self.policy_config)
            self._policy_mask: np.ndarray | None = self._mask_over_actions(policy_safe)
        else:
            self._policy_mask = None

    def _mask_over_actions(self, safe: tuple[float, ...]) -> np.ndarray:
        """A new bool array over ``actions``: True where the action is in ``safe``. A copy of a
        template kept per ``safe`` (a subset of the config's actions: at most 2^|A| of them; a
        copy costs a third of building the array from a list every step)."""
        template = self._masks.get(safe)
        if template is None:
            template = self._masks[safe] = np.array([a in safe for a in self.actions], dtype=bool)
        return template.copy()

    # ------------------------------------------------------------------ observation
    def _observe(self, first: bool = False) -> dict[str, np.ndarray]:
        """The stacked observation with the current state as its newest frame (:mod:`.observation`)."""
        geo = self.geo
        assert geo is not None
        s = self._s
        return self._encoder.observe(-s, self._v, geo.s_goal - s, self._a, self._percept,
                                     self._step_count, self._policy_mask, first)

    def _info(self, *, collision: bool, follower: bool, goal: bool, timeout: bool,
              verified: bool | None, jerk: float) -> dict[str, Any]:
        return {
            "scene": self._scene,
            "measured_scene": self._measured,
            "tracker_inconsistencies": self._inconsistent,
            "safe_actions": self._mask,
            "policy_safe_actions": self._policy_mask,
            "collision": collision,
            "follower_contact": follower,
            "goal": goal,
            "timeout": timeout,
            "verified": verified,
            "jerk": jerk,
            "scenario": self.episode.scenario,
            "time": self._t,
            "params": self.episode,
        }

    # ------------------------------------------------------------------ action masks
    def action_masks(self) -> np.ndarray:
        """The PSA mask over ``actions`` (one bool per discrete action, sb3-contrib's layout) of
        the current state, under ``shield_config``. With ``use_shield=False`` it is computed on
        demand (``info["safe_actions"]`` is all True then, but a mask never is unless the shield
        says so). After the episode's end: the mask of its final state, the last mask (a
        placeholder of the right shape; ``step`` refuses to act before ``reset``)."""
        if self.geo is None:
            raise RuntimeError("action_masks() before the first reset()")
        if self.use_shield:
            return self._mask.copy()
        if getattr(self, "_mask_of", None) is not self._scene:
            safe = shield.safe_actions(self._scene, self.shield_config)
            self._lazy_mask = self._mask_over_actions(safe)
            self._mask_of = self._scene
        return self._lazy_mask.copy()

    # ------------------------------------------------------------------ introspection / render
    @property
    def time(self) -> float:
        """Simulated time [s] since the episode started."""
        return self._t

    def ego_state(self) -> tuple[float, float, float]:
        """The ego's ``(s, v, a)``: path coordinate of its front [m] (0 at the stop line), speed
        [m/s], acceleration [m/s^2]."""
        return self._s, self._v, self._a

    def vehicles(self) -> list[list[Vehicle]]:
        """The true vehicles per lane (front-most first). Read-only by convention."""
        return self._lanes

    def scene_truth(self) -> tuple[list[list[Vehicle]], Vehicle | None]:
        """The true vehicles behind the current *measured* scene (``info["measured_scene"]``):
        per scene lane, the vehicle of each track (same order); and the vehicle measured as front
        vehicle (or ``None``). A tracked scene names its vehicles by id (the vehicle's ``vid``)."""
        return self._scene_truth, self._front_truth

    def snapshot(self) -> dict[str, Any]:
        """A self-contained record of the current state for rendering (not used by ``step``)."""
        geo = self.geo
        assert geo is not None
        tracked = {vh.vid for lane in self._scene_truth for vh in lane}
        if self._front_truth is not None:
            tracked.add(self._front_truth.vid)
        vehicles = []
        for i in range(len(geo.lanes)):
            rng_iv, shadows = self._views[i]
            for vh in self._lanes[i]:
                vehicles.append(
                    {"lane": i, "vid": vh.vid, "u": vh.u, "v": vh.v, "length": vh.length,
                     "seen": is_seen(vh.u, rng_iv, shadows), "tracked": vh.vid in tracked,
                     "yielding": vh.yield_state == 1}
                )
        return {
            "geometry": geo, "s": self._s, "v": self._v, "a": self._a, "time": self._t,
            "vehicles": vehicles, "views": list(self._views), "scene": self._scene,
            "safe_actions": self._mask.copy(), "actions": self.actions,
            "sensor_range": self.params.sensor_range, "params": self.episode,
        }

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        from .rendering import render_frame

        return render_frame(self.snapshot())


class EpisodeLog:
    """Ground-truth records of one episode (for tests and evaluation; cheap to keep).

    ``ego_enter[i]`` / ``ego_exit[i]`` [s]: when the ego body entered / left zone ``i``;
    ``arrivals[i]``: ``(vehicle id, time)`` at which a vehicle front reached the zone entry;
    ``collisions``: ``(time, vehicle id, lane id or "front")``; ``follower_contacts``;
    ``min_front_gap`` [m]: the smallest true gap to the front vehicle over the episode.
    """

    def __init__(self, n_zones: int) -> None:
        self.ego_enter = [INF] * n_zones
        self.ego_exit = [INF] * n_zones
        self.arrivals: list[list[tuple[int, float]]] = [[] for _ in range(n_zones)]
        self.collisions: list[tuple[float, int, str]] = []
        self.follower_contacts: list[tuple[float, int]] = []
        self.min_front_gap = INF

    def headways(self, zone: int) -> list[float]:
        """For vehicles that reached zone ``zone`` after the ego entered it: arrival time minus
        the time the ego's rear left it [s] (DESIGN.md item 3: > sg_t under H)."""
        t_in, t_out = self.ego_enter[zone], self.ego_exit[zone]
        return [t - t_out for _, t in self.arrivals[zone] if t >= t_in]

