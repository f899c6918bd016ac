"""The occluded-intersection environment (paper VI-A) as a :class:`gymnasium.Env`.

One episode: a crossing or merging scenario (:mod:`.geometry`), corner occluders, IDM traffic on
both main-road lanes (:mod:`.traffic`), ray-cast visibility (:mod:`.visibility`), truncated
Gaussian perception noise (:mod:`.perception`), the ego driven by jerk commands through the
shield's own ego dynamics (:func:`shield.dynamics.run`), and exact continuous-time contact checks
(:mod:`.collision`). Every step hands the shield a :class:`shield.Scene` (``info["scene"]``).

Actions. ``action_space`` is ``Discrete(len(actions))`` (index into the jerk set
``(-1.5, 0, 1.5)`` m/s^3), or with ``action_mode="continuous"`` a ``Box(-j_emg, j_emg, (1,))``.
Either way :meth:`step` accepts

* an ``int`` / numpy integer: an index into ``actions``;
* a ``float`` / numpy float / a size-1 float array: a jerk [m/s^3] with
  ``|jerk| <= max(j_emg, max |actions|)`` (e.g. the shield's emergency action).

Observation (``gymnasium.spaces.Dict``; raw SI units; frame 0 = newest; ``n_stack`` frames, the
initial frame repeated before the first step):

* ``ego`` (F, 4): ``[d_stl, v, d_goal, a]`` (distance of the ego front to the stop line, negative
  past it; speed; distance to the goal position; acceleration);
* ``vehicles`` (F, 12, 3): ``[d_i, v_i, d_e_i]`` of every observed vehicle that has not surely
  left its zone (the scene's tracks): measured distance of its front to its zone entry, measured
  speed, the ego front's distance to that zone's entry; ``vehicles_mask`` (F, 12). A vehicle keeps
  its slot while it is observed, and a freed slot is reused only after the oldest free one
  (slots free for ``n_stack`` frames first), so slot ``j`` is one vehicle across the stack
  whenever 12 slots allow it. More than 12: the 12 closest to their zones.
* ``ghosts`` (F, 2, 3): per lane (0 = near, 1 = far/target) ``[visible_until, lane v_max, d_e]``;
  ``ghosts_mask`` (F, 2) is 0 once the ego has cleared that lane's zone;
* ``front`` (F, 3): ``[gap, v, present]`` of the front vehicle (merging), ``[cap, 0, 0]`` if none.

Every entry is clipped to ``[-obs_cap, obs_cap]`` (100), which also replaces infinities (the
observation space's bounds).

Info (every step; at reset ``verified=True``, ``jerk=0``): ``scene`` (:class:`shield.Scene` of the
new state), ``safe_actions`` (bool ``np.ndarray`` over ``actions``; all True when the env runs
with ``use_shield=False``), ``collision`` (contact with a vehicle the shield models: a zone
co-occupancy or a rear-end contact with the front vehicle), ``follower_contact`` (a target-lane
vehicle behind the merged ego ran into it; not modelled by the shield), ``goal``, ``timeout``,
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

What the shield is handed (choices where the paper and the issue are silent):

* Sensor: one point, the ego's front centre, 360 degrees, ``sensor_range`` (80 m); only the
  corner boxes occlude. ``visible_until`` is the ray-cast value, raised by a sound one-step
  occlusion memory (``occlusion_memory``): a vehicle hidden now was hidden beyond last step's
  bound or tracked last step, and moved at most ``v_max dt`` since. Without it, a box beside the
  ego's front (a far corner, once the front is past the road) would suddenly hide the lane behind
  and void the shield's last prediction ("visibility lost").
* Tracks: every observed vehicle (its front is seen) of a lane whose zone the ego has not yet
  cleared, with its effective sigmas and length; the shield decides from its box when it has
  surely left. Vehicles that no measurement could place in the zone any more are dropped.
* Front vehicle (merging): the true closest target-lane vehicle ahead of the ego front whose rear
  has passed the merge point, observed whenever its rear is within ``sensor_range`` (the ego's
  own lane ahead is not occluded: the shield has no "front ghost", so a hidden front vehicle
  would void its guarantee; beyond 80 m it is harmless). Its noise scales like the others'.
* Zones the ego has cleared are left out of the scene (with their lanes).
"""

from __future__ import annotations

import dataclasses
import math
import random
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

import shield
from shield.dynamics import Segment
from shield.dynamics import run as ego_run

from . import fastscene
from .collision import (
    difference_range,
    ego_zone_interval,
    vehicle_first_time_at,
    vehicle_zone_interval,
    zone_collision,
)
from .config import WorldParams, draw_episode, shield_config
from .geometry import Geometry, make_geometry
from .perception import measure, truncated_normal
from .traffic import (
    DONE,
    IdmParams,
    Vehicle,
    draw_desired_speed,
    lane_accelerations,
    spawn_speed,
    update_yield,
)
from .visibility import is_seen, lane_view, visible_until

MAX_VEHICLES = 12
MAX_LANES = 2
INF = math.inf

# One frame is stored flat: ego (4) | vehicles (12 x 3) | vehicles_mask (12) | ghosts (2 x 3) |
# ghosts_mask (2) | front (3). The stack is one (n_stack, FRAME_SIZE) float32 buffer per step and
# the observation's arrays are views of it (one allocation and one copy per step).
OBS_LAYOUT = (
    ("ego", 4, (4,)),
    ("vehicles", 3 * MAX_VEHICLES, (MAX_VEHICLES, 3)),
    ("vehicles_mask", MAX_VEHICLES, (MAX_VEHICLES,)),
    ("ghosts", 3 * MAX_LANES, (MAX_LANES, 3)),
    ("ghosts_mask", MAX_LANES, (MAX_LANES,)),
    ("front", 3, (3,)),
)
_OFFSETS = {}
_o = 0
for _key, _size, _ in OBS_LAYOUT:
    _OFFSETS[_key] = _o
    _o += _size
FRAME_SIZE = _o
_VEH, _VMASK, _GHOST, _GMASK, _FRONT = (
    _OFFSETS[k] for k in ("vehicles", "vehicles_mask", "ghosts", "ghosts_mask", "front")
)


def _views(buf: np.ndarray) -> dict[str, np.ndarray]:
    """The observation dict as views of a ``(n_stack, FRAME_SIZE)`` buffer (written out: this
    runs every step)."""
    n = buf.shape[0]
    return {
        "ego": buf[:, 0:4],
        "vehicles": buf[:, _VEH:_VMASK].reshape(n, MAX_VEHICLES, 3),
        "vehicles_mask": buf[:, _VMASK:_GHOST],
        "ghosts": buf[:, _GHOST:_GMASK].reshape(n, MAX_LANES, 3),
        "ghosts_mask": buf[:, _GMASK:_FRONT],
        "front": buf[:, _FRONT:FRAME_SIZE],
    }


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
        **overrides: Any,
    ) -> None:
        params = params or WorldParams()
        if overrides:
            params = params.replace(**overrides)
        self.params = params
        self.shield_config = shield_config(params)
        # the start-state check of reset(): PSS with the emergency jerk of the policy itself
        self._start_config = dataclasses.replace(
            self.shield_config,
            j_emg=max([abs(x) for x in self.shield_config.actions if x] or [self.shield_config.j_emg]),
        )
        self.use_shield = use_shield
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
        n = params.n_stack
        cap = float(params.obs_cap)

        def box(*shape: int) -> spaces.Box:
            return spaces.Box(-cap, cap, shape, np.float32)

        self.observation_space: spaces.Dict = spaces.Dict(  # type: ignore[assignment]
            {
                "ego": box(n, 4),
                "vehicles": box(n, MAX_VEHICLES, 3),
                "vehicles_mask": spaces.Box(0.0, 1.0, (n, MAX_VEHICLES), np.float32),
                "ghosts": box(n, MAX_LANES, 3),
                "ghosts_mask": spaces.Box(0.0, 1.0, (n, MAX_LANES), np.float32),
                "front": box(n, 3),
            }
        )
        self.idm = IdmParams.from_world(params)
        src = fastscene if fast_scene else None
        self._mk_track = src.make_track if src else shield.Track
        self._mk_zone = src.make_zone if src else shield.Zone
        self._mk_lane = src.make_lane if src else shield.Lane
        self._mk_front = src.make_front if src else shield.FrontVehicle
        self._mk_ego = src.make_ego if src else shield.Ego
        self._mk_scene = src.make_scene if src else shield.Scene
        self._l_max = params.vehicle_length[1]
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
        self._slot_of: dict[int, int] = {}
        self._slot_free_since = [-(10**9)] * MAX_VEHICLES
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
            # no occlusion memory before the first observation
            self._vis_memory: list[tuple[float, dict[int, float]] | None] = [None for _ in geo.lanes]
            self._perceive()
            if shield.is_safe_state(self._scene, self._start_config) and shield.safe_actions(
                self._scene, self.shield_config
            ):
                break
        else:  # pragma: no cover - a standing ego before the stop line always qualifies
            raise RuntimeError("no start state with a PSA action found")
        self.log = EpisodeLog(len(geo.lanes))
        self._done = False
        self._compute_mask()
        self._init_stack()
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
        self._perceive()
        self._compute_mask()
        self._push_frame()
        info = self._info(collision=collision, follower=follower, goal=goal, timeout=truncated,
                          verified=verified, jerk=jerk)
        return self._obs, (1.0 if goal else 0.0), terminated, truncated, info

    def _parse_action(self, action: Any) -> tuple[float, int | None]:
        """``(jerk, index)``: an integer is an index into ``actions``, a float a jerk."""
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
        return bool(shield.check(self._scene, jerk, self.shield_config).safe)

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
        # 1. yielding decisions (the ego is "close" while d_stl <= trigger and its zone is not clear)
        close = present and -s <= p.yield_trigger
        for i, lg in enumerate(geo.lanes):
            active = close and not self._cleared[i]
            u_y = lg.u_in - p.yield_distance
            for veh in lanes[i]:
                if veh.coop and veh.yield_state != DONE:
                    update_yield(veh, active, t, u_y, idm, p.yield_timeout, p.yield_notice)
        # 2. IDM accelerations (synchronous), fixed for the step
        for i, lg in enumerate(geo.lanes):
            leader = (geo.ego_u(s) - L, v) if (merged and i == mi) else None
            vehicles = lanes[i]
            accs = lane_accelerations(vehicles, idm, p.lane_v_max, dt, lg.u_in - p.yield_distance, leader)
            for veh, acc in zip(vehicles, accs, strict=True):
                # plan_step inlined: constant acceleration, stop time if it stops in the step
                veh.u0, veh.v0, veh.acc = veh.u, veh.v, acc
                veh.t_stop = -veh.v / acc if (acc < 0.0 and veh.v + acc * dt < 0.0) else INF
        collision = follower = False
        if ego is not None:
            # 3. the ego's exact trajectory for the step
            segs: list[Segment] = []
            s1, v1, a1 = ego_run(v, a, ego, dt, self.shield_config, segs, 0.0, s)
            collision, follower = self._contacts(segs, merged)
            self._s, self._v, self._a = s1, v1, a1
            for i, lg in enumerate(geo.lanes):
                if s1 >= lg.s_exit:
                    self._cleared[i] = True
            self._step_count += 1
        # 4. move, remove, spawn (the spawn draws are made whatever the lane state, so the traffic
        #    stream does not depend on the ego)
        rt, ep = self._rng_traffic, self.episode
        for i, lg in enumerate(geo.lanes):
            vehicles = lanes[i]
            for veh in vehicles:  # finish_step inlined (exact end of the planned step)
                ts = veh.t_stop
                if ts <= dt:
                    veh.u = veh.u0 + ts * (veh.v0 + 0.5 * veh.acc * ts)
                    veh.v = 0.0
                else:
                    veh.u = veh.u0 + dt * (veh.v0 + 0.5 * veh.acc * dt)
                    vn = veh.v0 + veh.acc * dt
                    veh.v = vn if vn > 0.0 else 0.0
            while vehicles and vehicles[0].u - vehicles[0].length > lg.u_remove:
                vehicles.pop(0)
            self._since_spawn[i] += dt
            if rt.random() < ep.p_new:
                v_des = draw_desired_speed(rt, ep.mu, ep.sigma, p.v_des_min, p.lane_v_max, p.v_des_redraw)
                length = rt.uniform(*p.vehicle_length)
                coop = rt.random() < ep.p_coop
                if self._since_spawn[i] >= p.spawn_headway - 1e-9:
                    v0 = spawn_speed(vehicles, lg.u_spawn, v_des, idm)
                    if v0 is not None:
                        vehicles.append(self._new_vehicle(lg.u_spawn, v0, length, v_des, coop))
                        self._since_spawn[i] = 0.0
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
            if not self._cleared[i]:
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
    def _perceive(self) -> None:
        """Build the shield scene of the current state (and what the observation needs).

        Tracks: every observed vehicle (front seen) on a lane whose zone the ego has not
        cleared, unless its *true* front is so far past the zone that no measurement could
        place it inside (``d + 2 k sigma < -(length_on_lane + length)``); the shield itself
        decides, from the measured box, when a vehicle has surely left."""
        geo, p, ep = self.geo, self.params, self.episode
        assert geo is not None
        s = self._s
        sx, sy = geo.path.point(s)
        rp, k = self._rng_percep, p.noise_k
        sig_d, sig_v = ep.sigma_d / p.noise_ref_distance, ep.sigma_v / p.noise_ref_distance
        two_k_sd_max = 2.0 * k * sig_d * p.sensor_range
        mk_track, mk_zone, mk_lane = self._mk_track, self._mk_zone, self._mk_lane
        hypot = math.hypot
        zones, lanes = [], []
        memory = self._vis_memory if p.occlusion_memory else None
        new_memory: list[tuple[float, dict[int, float]] | None] = [None for _ in geo.lanes]
        v_max_dt = p.lane_v_max * p.dt * (1.0 + 1e-12)
        clip_box, v_lane = p.speed_box_clip, p.lane_v_max
        items: list[tuple[float, float, float, Vehicle]] = []
        truth: list[list[Vehicle]] = []
        ghosts: list[tuple[float, float, float] | None] = []
        views = []
        for i, lg in enumerate(geo.lanes):
            rng_iv, shadows = lane_view(sx, sy, geo.occluders, lg.y, lg.direction, p.sensor_range)
            views.append((rng_iv, shadows))
            if self._cleared[i]:
                ghosts.append(None)
                continue
            enter = lg.s_enter - s
            u_in, zl, y, dirn = lg.u_in, lg.zone_len, lg.y, lg.direction
            vu = visible_until(u_in, u_in + zl + self._l_max, rng_iv, shadows)
            box_lo: dict[int, float] = {}
            r_lo, r_hi = rng_iv if rng_iv is not None else (INF, -INF)
            tracks = []
            tv: list[Vehicle] = []
            dy2 = (y - sy) ** 2
            seen_ids = set()
            for veh in self._lanes[i]:
                u = veh.u
                if u < r_lo:
                    break  # out of range, and so is every vehicle behind it
                if u > r_hi:
                    continue
                d = u_in - u
                gone = -zl - veh.length  # d below this: surely left the zone
                if d + two_k_sd_max < gone:
                    continue
                hidden = False
                for a_, b_ in shadows:
                    if a_ < u < b_:
                        hidden = True
                        break
                if hidden:
                    continue
                seen_ids.add(veh.vid)
                r = math.sqrt((dirn * u - sx) ** 2 + dy2)
                sd, sv = sig_d * r, sig_v * r
                if d + 2.0 * k * sd < gone:
                    continue
                dm = d + sd * truncated_normal(rp, k) if sd > 0.0 else d
                vm = veh.v + sv * truncated_normal(rp, k) if sv > 0.0 else veh.v
                if clip_box and vm + k * sv > v_lane:
                    # the world's vehicles never exceed the lane limit (tested): the true speed
                    # lies in the k-sigma box cut to [0, v_lane]
                    tracks.append(shield.Track.from_bounds(
                        dm - k * sd, dm + k * sd, min(max(0.0, vm - k * sv), v_lane), v_lane, veh.length))
                else:
                    tracks.append(mk_track(dm, vm, sd, sv, veh.length))
                box_lo[veh.vid] = dm - k * sd
                tv.append(veh)
                items.append((dm, vm, enter, veh))
            mem = memory[i] if memory is not None else None
            if mem is not None:
                # One-step occlusion memory (sound): a vehicle hidden now was either hidden
                # beyond last step's bound, or tracked last step (then its box is known); in
                # dt it covers at most v_max dt. So nothing hidden is closer than this bound.
                vu_prev, lost_lo = mem[0], mem[1]
                bound = vu_prev
                for vid, d_lo in lost_lo.items():
                    if d_lo < bound and vid not in seen_ids:  # tracked last step, hidden now
                        bound = d_lo
                bound -= v_max_dt
                if bound > vu:
                    vu = bound
            new_memory[i] = (vu, box_lo)
            zones.append(mk_zone(enter, lg.s_exit - s, lg.id, zl))
            lanes.append(mk_lane(lg.id, p.lane_v_max, vu, tuple(tracks)))
            truth.append(tv)
            ghosts.append((vu, p.lane_v_max, enter))
        front = None
        self._front_truth: Vehicle | None = None
        fv = self._front_vehicle(s)
        self._front_cache = (s, fv)  # the state does not change until the next step begins
        if fv is not None:
            lg = geo.lanes[self._merge_lane]
            rear = fv.u - fv.length
            r = hypot(lg.u_to_x(rear) - sx, lg.y - sy)
            if r <= p.sensor_range:
                sd, sv = sig_d * r, sig_v * r
                gm = measure(rp, rear - geo.ego_u(s), sd, k)
                vm = measure(rp, fv.v, sv, k)
                front = self._mk_front(gm, vm, sd, sv)
                self._front_truth = fv
        self._scene = self._mk_scene(self._mk_ego(self._v, self._a), tuple(zones), tuple(lanes), front)
        self._scene_truth = truth
        self._views = views
        self._vis_memory = new_memory
        self._obs_items = items
        self._ghost_items = ghosts

    def _compute_mask(self) -> None:
        if self.use_shield:
            safe = shield.safe_actions(self._scene, self.shield_config)
            self._mask = np.array([a in safe for a in self.actions], dtype=bool)
        else:
            self._mask = np.ones(len(self.actions), dtype=bool)

    # ------------------------------------------------------------------ observation
    def _frame(self) -> list[float]:
        """The newest frame as one flat list in the layout of :data:`OBS_LAYOUT`, every entry
        clipped to ``[-obs_cap, obs_cap]`` (speeds and accelerations are far inside)."""
        geo, p = self.geo, self.params
        assert geo is not None
        cap = p.obs_cap
        ncap = -cap
        s = self._s
        row = [0.0] * FRAME_SIZE
        d_stl, d_goal = -s, geo.s_goal - s
        row[0:4] = (ncap if d_stl < ncap else (cap if d_stl > cap else d_stl), self._v,
                    ncap if d_goal < ncap else (cap if d_goal > cap else d_goal), self._a)
        items = self._obs_items
        if len(items) > MAX_VEHICLES:
            items = sorted(items, key=lambda it: it[0])[:MAX_VEHICLES]
        slot_of, free_since = self._slot_of, self._slot_free_since
        now = self._step_count
        if len(slot_of) > len(items) or any(it[3].vid not in slot_of for it in items):
            keep = {it[3].vid for it in items}
            for vid in [vid for vid in slot_of if vid not in keep]:
                free_since[slot_of.pop(vid)] = now
        for dm, vm, de, vh in items:
            j = slot_of.get(vh.vid)
            if j is None:
                used = set(slot_of.values())
                # the slot free for longest: a vehicle never inherits a slot whose previous
                # owner is still in the stacked frames while another slot is available
                j = min((x for x in range(MAX_VEHICLES) if x not in used), key=free_since.__getitem__)
                slot_of[vh.vid] = j
            o = _VEH + 3 * j
            row[o] = ncap if dm < ncap else (cap if dm > cap else dm)
            row[o + 1] = ncap if vm < ncap else (cap if vm > cap else vm)
            row[o + 2] = ncap if de < ncap else (cap if de > cap else de)
            row[_VMASK + j] = 1.0
        for i, g in enumerate(self._ghost_items):
            if g is not None:
                o = _GHOST + 3 * i
                row[o] = ncap if g[0] < ncap else (cap if g[0] > cap else g[0])
                row[o + 1] = g[1] if g[1] < cap else cap
                row[o + 2] = ncap if g[2] < ncap else (cap if g[2] > cap else g[2])
                row[_GMASK + i] = 1.0
        f = self._scene.front
        if f is None:
            row[_FRONT] = cap
        else:
            gap, fv = f.gap, f.v
            row[_FRONT : _FRONT + 3] = (ncap if gap < ncap else (cap if gap > cap else gap),
                                        ncap if fv < ncap else (cap if fv > cap else fv), 1.0)
        return row

    def _init_stack(self) -> None:
        row = np.asarray(self._frame(), np.float32)
        self._buf = np.tile(row, (self.params.n_stack, 1))
        self._obs = _views(self._buf)

    def _push_frame(self) -> None:
        """Shift the stack by one frame into a *new* buffer (returned observations are never
        mutated afterwards, so agents may keep them)."""
        old = self._buf
        buf = np.empty(old.shape, np.float32)
        buf[1:] = old[:-1]
        buf[0] = self._frame()  # already clipped to [-obs_cap, obs_cap]
        self._buf = buf
        self._obs = _views(buf)

    def _info(self, *, collision: bool, follower: bool, goal: bool, timeout: bool,
              verified: bool | None, jerk: float) -> dict[str, Any]:
        return {
            "scene": self._scene,
            "safe_actions": self._mask,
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
            self._lazy_mask = np.array([a in safe for a in self.actions], dtype=bool)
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
        """The true vehicles behind the current scene: per scene lane, the vehicle of each track
        (same order); and the vehicle reported as front vehicle (or ``None``)."""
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

