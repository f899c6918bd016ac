"""The shield in front of any highway-env ``intersection-v0`` policy.

``HighwayIntersectionShield()`` is a gymnasium env with the observation and the action space of
``intersection-v0`` (``Kinematics`` observation; ``DiscreteMetaAction`` indices 0 SLOWER, 1 IDLE,
2 FASTER with target speeds 0, 4.5, 9 m/s): a policy written for ``intersection-v0`` runs on it
unchanged. Inside, one decision step (``config.dt = substeps / simulation_frequency``, 1/3 s):

1. the meta action becomes a jerk proposal through a speed controller (``a_des = clip((v_target -
   v) / tau)``, ``jerk = clip((a_des - a) / dt, +-j_max)``);
2. the scene is built from highway-env's road geometry with :mod:`shield.geometry` (the ego route
   ``o0 -> ir0 -> il2 -> o2``, straight through; every other approach with its three routes as
   virtual lanes, merges into the ego's exit lane included; the closest vehicle ahead inside the
   ego's corridor as the front vehicle) and inflated by :func:`shield.held_acceleration.allowance`;
3. ``shielded=True``: a proposal that is not PSA is replaced by ``shield.emergency_action``
   (counted in ``info["interference"]``); ``shielded=False`` executes it (and still counts what
   the shield would have done);
4. the jerk is executed through highway-env's own actuator, ``ContinuousAction`` (longitudinal,
   no steering: the route is straight), one held acceleration per simulation step from
   :func:`shield.held_acceleration.substep_commands`: the world's ego ends each decision step at
   the shield's predicted distance and speed (no state is ever written into the simulator).

What the shield is told (H for highway-env 1.12, from its source): other vehicles accelerate by
at most ``IDMVehicle.ACC_MAX = 6`` m/s^2 (``other_a_max``) and brake without bound; their lanes'
speed limit is 10 m/s but they spawn at ``8 + N(0, 1)`` m/s, so every lane's ``v_max`` is 14 m/s
(a 6-sigma spawn); new vehicles appear on an approach lane ``5 + N(0, 1)`` m from its start, so
the ghost sits 11 m into it (6 sigma); the front vehicle brakes by at most 15 m/s^2 (IDM clips at
6, a crashed car brakes at ``-v``, ``v <= 14``). Perception is exact (highway-env's truth), the
routes of vehicles still on their approach lane unknown (the worst case over the three).
``lateral_margin`` (0.5 m) widens every corridor for the vehicles' lateral tracking error.
Vehicles behind the ego on its own path (followers) are outside H; a crash with one is counted
apart (``info["follower_crash"]``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np

import shield
from shield import geometry as G
from shield import held_acceleration as HA

TARGET_SPEEDS = (0.0, 4.5, 9.0)  # intersection-v0's DiscreteMetaAction target speeds [m/s]
EGO_ROUTE = (("o0", "ir0", 0), ("ir0", "il2", 0), ("il2", "o2", 0))
LANE_V_MAX = 14.0  # [m/s] spawn speed 8 + N(0, 1): 6 sigma
OTHER_A_MAX = 6.0  # [m/s^2] IDMVehicle.ACC_MAX (clipped)
FRONT_B_MAX = 15.0  # [m/s^2] IDM clip 6; a crashed car brakes at -v
SPAWN_ENTRY = 11.0  # [m] into an approach lane: spawns at 5 + N(0, 1) m (6 sigma)
ROUTE_NAMES = {2: "straight", 1: "left", 3: "right"}  # exit corner = (approach + k) % 4


def sample_lane(lane: Any, step: float = 0.1) -> G.Polyline:
    """A highway-env lane's centreline as a polyline sampled every ``step`` [m]."""
    s = np.append(np.arange(0.0, lane.length, step), lane.length)
    return G.Polyline(np.array([lane.position(x, 0.0) for x in s]))


@dataclass
class _Route:
    lanes: tuple[tuple[str, str, int], ...]
    path: G.Polyline
    offsets: tuple[float, ...]  # arc length at which each lane starts


def make_route(network: Any, lanes: tuple[tuple[str, str, int], ...]) -> _Route:
    paths = [sample_lane(network.get_lane(ix)) for ix in lanes]
    offsets = tuple(float(x) for x in np.cumsum([0.0] + [p.length for p in paths[:-1]]))
    return _Route(lanes, G.concat(paths), offsets)


def vehicle_footprint(vehicle: Any) -> np.ndarray:
    """The (4, 2) rectangle of a highway-env vehicle (its position is its centre)."""
    c, h = np.asarray(vehicle.position, float), float(vehicle.heading)
    d = np.array([math.cos(h), math.sin(h)])
    n = np.array([-d[1], d[0]])
    lo, wi = 0.5 * vehicle.LENGTH * d, 0.5 * vehicle.WIDTH * n
    return np.array([c + lo + wi, c + lo - wi, c - lo - wi, c - lo + wi])


def route_coordinate(route: _Route, vehicle: Any) -> float | None:
    """Arc length of the vehicle's front centre along ``route``, if it is on one of its lanes."""
    key = tuple(vehicle.lane_index[:2])
    for ix, off in zip(route.lanes, route.offsets, strict=True):
        if key == ix[:2]:
            return off + float(vehicle.lane.local_coordinates(vehicle.position)[0]) + 0.5 * vehicle.LENGTH
    return None


class HighwayIntersectionShield(gym.Env[np.ndarray, int]):
    """``intersection-v0`` behind the shield (module docstring).

    Args:
        shielded: replace non-PSA proposals by the emergency action (``False``: execute them).
        substeps: simulation steps per decision step (``dt = substeps / simulation_frequency``).
        config: highway-env config overrides (``action``, ``policy_frequency`` and
            ``spawn_probability`` are the adapter's: the spawn probability per simulation step
            is intersection-v0's 0.6 per second spread over its steps).
        sg_d, sg_t, j_emg: the shield's margins and emergency jerk limit.
    """

    metadata = {"render_modes": ["rgb_array"]}

    def __init__(
        self,
        *,
        shielded: bool = True,
        substeps: int = 5,
        config: dict[str, Any] | None = None,
        sg_d: float = 0.5,
        sg_t: float = 0.5,
        j_emg: float = 5.0,
        j_max: float = 3.0,
        tau: float = 1.0,
        lateral_margin: float = 0.5,
        render_mode: str | None = None,
    ) -> None:
        import highway_env  # noqa: F401  (registers intersection-v0)

        self.sim_hz = 15
        self.accel_range = 48.0
        cfg = {
            "action": {
                "type": "ContinuousAction",
                "longitudinal": True,
                "lateral": False,
                "acceleration_range": [-self.accel_range, self.accel_range],
            },
            "simulation_frequency": self.sim_hz,
            "policy_frequency": self.sim_hz,
            "spawn_probability": 0.6 / self.sim_hz,
            **(config or {}),
        }
        self.env = gym.make("intersection-v0", config=cfg, render_mode=render_mode)
        self.render_mode = render_mode
        self.observation_space = self.env.observation_space
        self.action_space = gym.spaces.Discrete(len(TARGET_SPEEDS))
        self.shielded = shielded
        self.substeps = HA._check_substeps(substeps)
        self.config = shield.Config(
            dt=substeps / self.sim_hz,
            actions=(-1.5, 0.0, 1.5),
            j_emg=j_emg,
            sg_d=sg_d,
            sg_t=sg_t,
            k=0.0,
            v_max=10.0,
            a_max=2.0,
            a_min=-8.0,
            other_a_max=OTHER_A_MAX,
            front_b_max=FRONT_B_MAX,
        )
        self.delta = HA.allowance(self.config, substeps)
        self.j_max, self.tau, self.margin = float(j_max), float(tau), float(lateral_margin)
        self._a = 0.0
        self._built = False

    # ---- geometry (once per env: the road is the same in every episode) -------------------
    def _build(self) -> None:
        net = self.env.unwrapped.road.network
        self.ego_route = make_route(net, EGO_ROUTE)
        self.routes: dict[str, _Route] = {}
        self.conflicts: dict[str, G.Conflict] = {}
        sizes = {
            "ego_length": 5.0,
            "ego_width": 2.0,
            "other_length": 5.0,
            "other_width": 2.0,
            "margin": self.margin,
            "step": 0.25,
        }
        for c in (1, 2, 3):
            paths = {}
            for k, name in ROUTE_NAMES.items():
                x = (c + k) % 4
                r = make_route(net, ((f"o{c}", f"ir{c}", 0), (f"ir{c}", f"il{x}", 0), (f"il{x}", f"o{x}", 0)))
                paths[name] = r
            found = G.virtual_lanes(self.ego_route.path, c, {n: r.path for n, r in paths.items()}, **sizes)
            for lane_id, conf in found.items():
                self.routes[lane_id] = paths[lane_id.split(":")[1]]
                self.conflicts[lane_id] = conf
        self.ego_corridor = G._corridor(self.ego_route.path, 2.0 + 2.0 * self.margin, 0.5)
        own = {ix[:2] for ix in EGO_ROUTE}
        self.front_lanes = own | {("ir0", "il1"), ("ir0", "il3")}  # the ego approach's other turns
        self._built = True

    # ---- the scene ------------------------------------------------------------------------
    def ego_front(self) -> float:
        ego = self.env.unwrapped.vehicle
        return self.ego_route.path.project(ego.position)[0] + 0.5 * ego.LENGTH

    def scene(self) -> shield.Scene:
        """The scene of the current state (not inflated)."""
        u = self.env.unwrapped
        ego = u.vehicle
        s0 = self.ego_front()
        v = min(max(float(ego.speed), 0.0), self.config.v_max)
        zones, lanes = [], []
        others = [veh for veh in u.road.vehicles if veh is not ego]
        for lane_id, conf in self.conflicts.items():
            if conf.s_exit - s0 <= 0.0:
                continue  # cleared
            route = self.routes[lane_id]
            tracks = []
            for veh in others:
                uf = route_coordinate(route, veh)
                if uf is None:
                    continue
                d = conf.u_enter - uf
                if d < -(conf.length_on_lane + veh.LENGTH) - 1.0:
                    continue  # far past the zone (the shield drops those it knows have left)
                tracks.append(
                    shield.Track(d, max(0.0, float(veh.speed)), 0.0, 0.0, float(veh.LENGTH), id=id(veh))
                )
            zones.append(shield.Zone(conf.s_enter - s0, conf.s_exit - s0, lane_id, conf.length_on_lane))
            lanes.append(shield.Lane(lane_id, LANE_V_MAX, conf.u_enter - SPAWN_ENTRY, tuple(tracks)))
        return shield.Scene(shield.Ego(v, self._a), tuple(zones), tuple(lanes), self._front(others, s0))

    def _front(self, others: list[Any], s0: float) -> shield.FrontVehicle | None:
        """The closest vehicle ahead on the ego's own lanes (its approach, its turn lanes, its
        exit lane: a merged car is on it) whose footprint overlaps the ego's corridor (the ego's
        width plus ``lateral_margin`` each side): gap from the ego front to its nearest corner
        along the ego path, speed its velocity's component along the path."""
        path = self.ego_route.path
        best: tuple[float, float] | None = None
        for veh in others:
            if tuple(veh.lane_index[:2]) not in self.front_lanes:
                continue  # crossing and merging cars are tracks of their zones until they merge
            fp = vehicle_footprint(veh)
            if not G._sat_overlap(fp[None], self.ego_corridor).any():
                continue
            s_near = min(path.project(p)[0] for p in fp)
            gap = s_near - s0
            if s_near + veh.LENGTH < s0 - 5.0:  # wholly behind the ego: a follower (not modelled)
                continue
            if gap < -0.5:  # beside or behind the ego front, overlapping: a follower's contact
                continue
            v_along = max(0.0, float(np.dot(veh.velocity, path.direction(s_near))))
            if best is None or gap < best[0]:
                best = (gap, v_along)
        if best is None:
            return None
        return shield.FrontVehicle(best[0], best[1], 0.0, 0.0)

    # ---- gymnasium API --------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        obs, info = self.env.reset(seed=seed, options=options)
        if not self._built:
            self._build()
        self._a = 0.0
        self.episode = {"interferences": 0, "unverified": 0, "steps": 0}
        info = dict(info)
        info["scene"] = self.scene()
        return obs, info

    def proposal(self, action: int) -> float:
        """The jerk [m/s^3] the speed controller proposes for meta action ``action``."""
        v = float(self.env.unwrapped.vehicle.speed)
        a_des = min(max((TARGET_SPEEDS[int(action)] - v) / self.tau, -3.0), self.config.a_max)
        return min(max((a_des - self._a) / self.config.dt, -self.j_max), self.j_max)

    def step(self, action: int) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        jerk = self.proposal(action)
        scene = self.scene()
        checked = HA.inflate(scene, self.delta)
        safe = shield.check(checked, jerk, self.config).safe
        interference = not safe
        verified = True
        if interference:
            self.episode["interferences"] += 1
            if self.shielded:
                emg = shield.emergency_action(checked, self.config)
                jerk, verified = float(emg.jerk), bool(emg.verified)
                self.episode["unverified"] += 0 if verified else 1
        ego_state = shield.Ego(scene.ego.v, scene.ego.a)
        commands = HA.substep_commands(ego_state, jerk, self.config, self.substeps)
        reward = 0.0
        terminated = truncated = False
        info: dict[str, Any] = {}
        for c in commands:
            if abs(c) > self.accel_range:  # pragma: no cover - |c| <= 13 A / 8 by construction
                raise RuntimeError(f"held acceleration {c} outside the actuator's range")
            obs, r, terminated, truncated, info = self.env.step(np.array([c / self.accel_range]))
            reward += float(r)
            if terminated or truncated:
                break
        self._a = shield.step_ego(ego_state, jerk, self.config.dt, self.config).a
        self.episode["steps"] += 1
        info = dict(info)
        u = self.env.unwrapped
        crashed = bool(u.vehicle.crashed)
        follower = crashed and self._follower_crash()
        info.update(
            jerk=jerk,
            interference=interference,
            emergency_verified=verified,
            crash=crashed and not follower,
            follower_crash=follower,
            arrived=bool(u.has_arrived(u.vehicle)),
            episode=dict(self.episode),
        )
        if not (terminated or truncated):
            info["scene"] = self.scene()
        return obs, reward, terminated, truncated, info

    def _follower_crash(self) -> bool:
        """Whether every vehicle the ego touched is behind it on its own path (a rear-end from
        behind, outside H)."""
        u = self.env.unwrapped
        ego = u.vehicle
        s_rear = self.ego_front() - ego.LENGTH
        touched = [
            v
            for v in u.road.vehicles
            if v is not ego and v.crashed and np.linalg.norm(v.position - ego.position) < 8.0
        ]
        if not touched:
            return False
        for veh in touched:
            s, lat = self.ego_route.path.project(veh.position)
            if not (abs(lat) < 1.5 and s + 0.5 * veh.LENGTH <= s_rear + 1.0):
                return False
        return True

    def render(self) -> Any:
        return self.env.render()

    def close(self) -> None:
        self.env.close()


def run_episode(env: HighwayIntersectionShield, policy: Any, seed: int) -> dict[str, Any]:
    """One episode of ``policy(obs) -> meta action``; its goal, crash and interference counts."""
    obs, info = env.reset(seed=seed)
    info = {}
    while True:
        obs, _, terminated, truncated, info = env.step(int(policy(obs)))
        if terminated or truncated:
            break
    ep = info["episode"]
    return {
        "seed": seed,
        "goal": bool(info["arrived"]),
        "crash": bool(info["crash"]),
        "follower_crash": bool(info["follower_crash"]),
        "interferences": int(ep["interferences"]),
        "unverified": int(ep["unverified"]),
        "steps": int(ep["steps"]),
        "time": float(env.env.unwrapped.time),
    }
