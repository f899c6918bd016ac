"""What the ego perceives: the scene handed to the shield, built from the true world each step.

Perception noise: truncated Gaussians scaled with the ego-vehicle distance (paper VI-A). A
measured distance is ``d + sigma_eff z`` with ``z ~ N_k^t(0, 1)`` (standard normal truncated to
``[-k, k]``), ``sigma_eff = sigma * r / r_ref`` where ``r`` [m] is the distance from the ego's
sensor to the measured point and ``r_ref`` = ``noise_ref_distance`` (300 m, calibrated in
docs/calibration.md so that the rule-based policy behind the tracked shield is nearly as fast
under the paper's noise as without; issue #4 had 50 m); speeds likewise. The shield is handed
the *effective* sigmas, so its ``k``-sigma box ``[d - k sigma_eff, d + k sigma_eff]`` contains
the true value.
The sampler truncates at ``k (1 - 1e-6)``: the box then contains the truth even after
floating-point rounding of ``d + sigma z`` and ``d - k sigma``.

The scene (:class:`Perception.perceive`; choices where the paper and the issue are silent):

* Sensor: one point, the ego's front centre, 360 degrees, ``sensor_range`` (80 m); only the
  corner boxes occlude. ``visible_until`` is this step's ray-cast value (the first point not
  seen, scanning upstream from the zone's end plus the longest vehicle), never more than the
  distance of the lane's entry (its spawn point; DESIGN.md, Scene: a lane seen whole puts the
  ghost at its entry), so never ``math.inf``: vehicles enter every lane. There is no memory
  here: what the ego saw before (a box beside its front that hides the lane behind only once the
  front is past the road, "visibility lost") is remembered by ``shield.Tracker``, which narrows
  each scene with the last one (the simulator's former memory lowered the bound to each
  vanished track's ``d_lo``, the broken variant of issue #11).
* Tracks: every observed vehicle (its front is seen) of a lane whose zone the ego has not yet
  cleared, with its effective sigmas and length and its ``id`` (the vehicle's id, stable for
  the episode: the tracker associates boxes by it); the shield decides from its box when it has
  surely left. A vehicle that no measurement could place in the zone any more is dropped, but
  a track of the last scene is reported once more first (its box then says it has surely left):
  a tracker that only saw it vanish would keep it as a hidden track, blocking its zone for as
  long as the spot it was last known at stays unseen.
* Front vehicle (merging): the true closest target-lane vehicle ahead of the ego front whose rear
  has passed the merge point (found by the caller), observed whenever its rear is within
  ``sensor_range`` (the ego's own lane ahead is not occluded: the shield has no "front ghost", so
  a hidden front vehicle would void its guarantee; beyond 80 m it is harmless). Its noise scales
  like the others'; its ``id`` is the vehicle's (the same as its merge-zone track's before).
* Zones the ego has cleared are left out of the scene (with their lanes).
"""

from __future__ import annotations

import math
import random
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import shield

from . import fastscene
from .config import EpisodeParams, WorldParams
from .geometry import Geometry
from .traffic import Vehicle
from .visibility import Interval, lane_view, visible_until

TRUNC_SHRINK = 1.0 - 1e-6
INF = math.inf

View = tuple[Interval | None, list[Interval]]


def truncated_normal(rng: random.Random, k: float) -> float:
    """A draw of ``N(0, 1)`` truncated to ``[-k (1 - 1e-6), k (1 - 1e-6)]`` (rejection; for
    ``k = 3`` 0.27 % of draws are rejected). ``k = 0`` returns 0."""
    lim = k * TRUNC_SHRINK
    if lim <= 0.0:
        return 0.0
    while True:
        z = rng.gauss(0.0, 1.0)
        if -lim <= z <= lim:
            return z


def effective_sigma(sigma: float, r: float, r_ref: float) -> float:
    """``sigma * r / r_ref``: the noise level at distance ``r`` [m] from the sensor."""
    return sigma * r / r_ref


def measure(rng: random.Random, value: float, sigma_eff: float, k: float) -> float:
    """``value`` perturbed by truncated Gaussian noise of std ``sigma_eff`` (none when 0).

    Draws nothing when ``sigma_eff == 0`` so noise-free runs consume no perception randomness."""
    if sigma_eff <= 0.0:
        return value
    return value + sigma_eff * truncated_normal(rng, k)


class Percept(NamedTuple):
    """One step's perception.

    ``scene``: what the shield is handed; ``truth``: per scene lane, the true vehicle of each
    track (same order); ``front_truth``: the vehicle reported as front vehicle (or ``None``);
    ``views``: per geometry lane, the sensor's ``(range, shadows)`` in lane coordinates;
    ``items``: ``(measured d, measured v, ego distance to the zone entry, vehicle)`` of every
    track (the observation's vehicles); ``ghosts``: per geometry lane ``(visible_until, lane
    v_max, ego distance to the zone entry)``, ``None`` once the zone is cleared.
    """

    scene: shield.Scene
    truth: list[list[Vehicle]]
    front_truth: Vehicle | None
    views: list[View]
    items: list[tuple[float, float, float, Vehicle]]
    ghosts: list[tuple[float, float, float] | None]


class Perception:
    """The ego's sensor and perception pipeline for one world (see module docstring).

    Args:
        params: the world parameters.
        fast_scene: build the scene objects with :mod:`.fastscene` (equal objects, without
            re-running the shield's per-field validation); ``False``: the validated constructors.
    """

    def __init__(self, params: WorldParams, fast_scene: bool = True) -> None:
        self.params = params
        src: Any = fastscene if fast_scene else None
        self._mk_track: Callable[..., shield.Track] = src.make_track if src else fastscene.track
        self._mk_box: Callable[..., shield.Track] = src.make_track_box if src else fastscene.track_box
        self._mk_zone: Callable[..., shield.Zone] = src.make_zone if src else shield.Zone
        self._mk_lane: Callable[..., shield.Lane] = src.make_lane if src else shield.Lane
        self._mk_front: Callable[..., shield.FrontVehicle] = src.make_front if src else fastscene.front
        self._mk_ego: Callable[..., shield.Ego] = src.make_ego if src else shield.Ego
        self._mk_scene: Callable[..., shield.Scene] = src.make_scene if src else shield.Scene
        self._l_max = params.vehicle_length[1]
        # the sensor's view depends on the ego position alone (static occluders): kept while the
        # ego stands (a third of the steps of a typical run wait at the stop line)
        self._view_key: tuple[Geometry, float] | None = None
        self._view: tuple[float, float, list[View]] = (0.0, 0.0, [])
        self._reported: set[int] = set()  # ids of the last scene's tracks

    def reset(self) -> None:
        """Start a new episode (forget the last scene's tracks)."""
        self._reported = set()

    def perceive(
        self,
        geo: Geometry,
        episode: EpisodeParams,
        ego: tuple[float, float, float],
        lanes: Sequence[Sequence[Vehicle]],
        cleared: Sequence[bool],
        front_vehicle: Vehicle | None,
        merge_lane: int,
        rng: random.Random,
    ) -> Percept:
        """The scene of the true state: ego ``(s, v, a)``, the true vehicles of each lane
        (front-most first), which zones the ego has cleared, the true front vehicle (found by
        the caller) and the perception noise stream ``rng``.

        Tracks: every observed vehicle (front seen) on a lane whose zone the ego has not
        cleared, unless its *true* front is so far past the zone that no measurement could
        place it inside (``d + 2 k sigma < -(length_on_lane + length)``); the shield itself
        decides, from the measured box, when a vehicle has surely left."""
        p = self.params
        s, v, a = ego
        if self._view_key is not None and self._view_key[0] is geo and self._view_key[1] == s:
            sx, sy, views = self._view
        else:
            sx, sy = geo.path.point(s)
            views = [lane_view(sx, sy, geo.occluders, lg.y, lg.direction, p.sensor_range) for lg in geo.lanes]
            self._view_key, self._view = (geo, s), (sx, sy, views)
        rp, k = rng, p.noise_k
        sig_d, sig_v = episode.sigma_d / p.noise_ref_distance, episode.sigma_v / p.noise_ref_distance
        two_k_sd_max = 2.0 * k * sig_d * p.sensor_range
        mk_track, mk_box, mk_zone, mk_lane = self._mk_track, self._mk_box, self._mk_zone, self._mk_lane
        last, reported = self._reported, set()
        zones, scene_lanes = [], []
        clip_box, v_lane = p.speed_box_clip, p.lane_v_max
        items: list[tuple[float, float, float, Vehicle]] = []
        truth: list[list[Vehicle]] = []
        ghosts: list[tuple[float, float, float] | None] = []
        for i, lg in enumerate(geo.lanes):
            rng_iv, shadows = views[i]
            if cleared[i]:
                ghosts.append(None)
                continue
            enter = lg.s_enter - s
            u_in, zl, y, dirn = lg.u_in, lg.zone_len, lg.y, lg.direction
            vu = visible_until(u_in, u_in + zl + self._l_max, rng_iv, shadows)
            entry = u_in - lg.u_spawn  # vehicles enter the lane here: the ghost is no farther
            if vu > entry:
                vu = entry
            r_lo, r_hi = rng_iv if rng_iv is not None else (INF, -INF)
            tracks = []
            tv: list[Vehicle] = []
            dy2 = (y - sy) ** 2
            for veh in lanes[i]:
                u = veh.u
                if u < r_lo:
                    break  # out of range, and so is every vehicle behind it
                if u > r_hi:
                    continue
                d = u_in - u
                gone = -zl - veh.length  # d below this: surely left the zone
                if d + two_k_sd_max < gone and veh.vid not in last:
                    continue
                hidden = False
                for a_, b_ in shadows:
                    if a_ < u < b_:
                        hidden = True
                        break
                if hidden:
                    continue
                r = math.sqrt((dirn * u - sx) ** 2 + dy2)
                sd, sv = sig_d * r, sig_v * r
                left = d + 2.0 * k * sd < gone  # every measurement box says it has left
                if left and veh.vid not in last:
                    continue
                dm = d + sd * truncated_normal(rp, k) if sd > 0.0 else d
                vm = veh.v + sv * truncated_normal(rp, k) if sv > 0.0 else veh.v
                if clip_box and vm + k * sv > v_lane:
                    # the world's vehicles never exceed the lane limit (tested): the true speed
                    # lies in the k-sigma box cut to [0, v_lane]
                    tracks.append(mk_box(dm - k * sd, dm + k * sd, min(max(0.0, vm - k * sv), v_lane),
                                         v_lane, veh.length, veh.vid))
                else:
                    tracks.append(mk_track(dm, vm, sd, sv, veh.length, veh.vid))
                tv.append(veh)
                items.append((dm, vm, enter, veh))
                if not left:
                    reported.add(veh.vid)  # (a track that has left is reported this once)
            zones.append(mk_zone(enter, lg.s_exit - s, lg.id, zl))
            scene_lanes.append(mk_lane(lg.id, p.lane_v_max, vu, tuple(tracks)))
            truth.append(tv)
            ghosts.append((vu, p.lane_v_max, enter))
        front = None
        front_truth: Vehicle | None = None
        fv = front_vehicle
        if fv is not None:
            lg = geo.lanes[merge_lane]
            rear = fv.u - fv.length
            r = math.hypot(lg.u_to_x(rear) - sx, lg.y - sy)
            if r <= p.sensor_range:
                sd, sv = sig_d * r, sig_v * r
                gm = measure(rp, rear - geo.ego_u(s), sd, k)
                vm = measure(rp, fv.v, sv, k)
                front = self._mk_front(gm, vm, sd, sv, fv.vid)
                front_truth = fv
        scene = self._mk_scene(self._mk_ego(v, a), tuple(zones), tuple(scene_lanes), front)
        self._reported = reported
        return Percept(scene, truth, front_truth, views, items, ghosts)
