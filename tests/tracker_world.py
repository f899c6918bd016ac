"""Random admissible world histories under H for the tracker tests, in exact rational arithmetic.

Nothing here calls the tracker (nor the shield's kinematics): a history is generated, observed
and then judged with exact ``Fraction`` arithmetic.

* Crossing lanes (one per zone), each with a speed limit ``v_max`` and an entry at
  ``ENTRY`` m before its zone; vehicles enter at the entry (at a decision instant), drive
  toward the zone with a random acceleration per step in ``[-50, other_a_max]`` m/s^2 (cross
  traffic may brake without bound), their speed saturated exactly in ``[0, v_max]`` (the
  saturation instant is solved exactly), and leave the history once surely past the zone.
* Visibility per lane and step: a base value that changes now and then (never beyond the
  entry; sometimes the whole lane, sometimes nothing), and occlusions that end just before a
  seen vehicle (hiding it and everything beyond) for a few steps and then come back.
* Observations: every vehicle whose front is in the seen part (``d <= visible_until``) is
  reported, with a random exact box that contains the truth (some sides tight at the truth,
  some wide), rounded outward to floats; its id is stable, except that a vehicle seen again
  after hiding (or now and then while seen) gets a fresh id, and now and then a report has no
  id. The front vehicle brakes with at most ``front_b_max`` (it may accelerate), is measured
  most steps (box around the true gap), not measured in some.
* The ego moves with random jerks through ``shield.step_ego`` (the contract makes it the
  world's dynamics); its displacement is the float ``advance_ego`` returns.

:func:`judge` checks the tracker's promise on a history: every vehicle not surely past its
zone lies in a returned box of its lane or at or beyond the returned ``visible_until``; every
returned box of a measured track lies inside the measured box; every returned speed lies in
the lane's ``[0, v_max]``; the front vehicle lies in the returned front box; no inconsistency
is reported (the world obeys H).
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass, field
from fractions import Fraction as Q

import shield
from shield import Config, Ego, FrontVehicle, Lane, Scene, Track, Zone

ENTRY = 120.0  # [m] lane entry before the zone: visibility never reports more
ZONE_LENGTH = 6.0  # [m] extent of each zone along its lane
LENGTH = 4.5  # [m] vehicle length
HARD_BRAKE = 50.0  # [m/s^2] the hardest braking of cross traffic in these histories


def q(x: float) -> Q:
    return Q(x)


def down(x: Q) -> float:
    """The largest float <= x."""
    f = float(x)
    return f if Q(f) <= x else math.nextafter(f, -math.inf)


def up(x: Q) -> float:
    """The smallest float >= x."""
    f = float(x)
    return f if Q(f) >= x else math.nextafter(f, math.inf)


def drive(x: Q, v: Q, a: Q, dt: Q, v_cap: Q) -> tuple[Q, Q]:
    """Exact distance covered and end speed in ``dt`` at acceleration ``a``, the speed
    saturated in ``[0, v_cap]`` (the saturation instant solved exactly)."""
    if a > 0 and v < v_cap:
        t_sat = (v_cap - v) / a
        if t_sat < dt:
            return v * t_sat + a * t_sat * t_sat / 2 + v_cap * (dt - t_sat), v_cap
        return v * dt + a * dt * dt / 2, v + a * dt
    if a < 0 and v > 0:
        t_sat = v / -a
        if t_sat < dt:
            return v * t_sat / 2, Q(0)
        return v * dt + a * dt * dt / 2, v + a * dt
    return v * dt, v


@dataclass
class Vehicle:
    lane: int
    d: Q  # front distance to the zone entry [m]
    v: Q
    vid: int | None
    seen: bool = False  # reported at the previous step
    ever: bool = False


@dataclass
class StepObs:
    scene: Scene  # the measurement handed to the tracker
    jerk: float | None  # executed before it
    truth: list[tuple[int, Q, Q]]  # (lane, d, v) of every vehicle not surely gone
    front: tuple[Q, Q] | None  # true (gap, speed)
    boxes: dict[tuple[int, int | str], tuple[float, float, float, float]] = field(default_factory=dict)


@dataclass
class Knobs:
    """How a history is drawn (the Hypothesis tests draw these)."""

    n_lanes: int = 2
    steps: int = 25
    spawn: float = 0.25  # per lane and step
    occlude: float = 0.15  # per lane and step: an occlusion hides a seen vehicle
    switch: float = 0.3  # a vehicle seen again after hiding gets a new id
    wide: float = 0.2  # chance a box side is wide (up to 15 m / 5 m/s)
    front: bool = True
    dropout: float = 0.15  # the front vehicle not measured


def history(seed: int, config: Config, knobs: Knobs) -> list[StepObs]:
    rng = random.Random(seed)
    dt = q(config.dt)
    A = q(config.other_a_max)
    B = q(config.front_b_max)
    lanes_vmax = [float(rng.choice([8.0, 12.5, 14.0, rng.uniform(5.0, 17.0)])) for _ in range(knobs.n_lanes)]
    base_vis = [ENTRY if rng.random() < 0.3 else rng.uniform(5.0, ENTRY) for _ in range(knobs.n_lanes)]
    occl: dict[int, tuple[Q, int]] = {}
    next_id = [1000]
    vehicles: list[Vehicle] = []
    for li in range(knobs.n_lanes):
        for _ in range(rng.randint(0, 3)):
            vm = q(lanes_vmax[li])
            vehicles.append(
                Vehicle(li, q(rng.uniform(-3.0, ENTRY)), vm * q(rng.random()), rng.randint(0, 99))
            )
    # unique ids per lane at the start
    used: set[tuple[int, int | None]] = set()
    for vh in vehicles:
        while (vh.lane, vh.vid) in used:
            vh.vid = rng.randint(0, 10**6)
        used.add((vh.lane, vh.vid))
    front: tuple[Q, Q] | None = None
    if knobs.front:
        front = (q(rng.uniform(3.0, 60.0)), q(rng.uniform(0.0, 14.0)))
    front_id: int | str = "F"
    ego = Ego(rng.uniform(0.0, config.v_max), rng.uniform(config.a_min, config.a_max))
    S = 0.0
    enters = [rng.uniform(5.0, 40.0) + 3.0 * li for li in range(knobs.n_lanes)]
    out: list[StepObs] = []
    jerk: float | None = None
    for k in range(knobs.steps):
        zones = tuple(
            Zone(enters[li] - S, enters[li] + 8.0 - S, li, ZONE_LENGTH) for li in range(knobs.n_lanes)
        )
        lanes = []
        boxes: dict[tuple[int, int | str], tuple[float, float, float, float]] = {}
        for li in range(knobs.n_lanes):
            vm = lanes_vmax[li]
            if rng.random() < 0.1:
                r = rng.random()
                base_vis[li] = (
                    ENTRY if r < 0.3 else (rng.uniform(-2.0, 1.0) if r < 0.4 else rng.uniform(5.0, ENTRY))
                )
            if li in occl and k > occl[li][1]:
                del occl[li]
            here = [vh for vh in vehicles if vh.lane == li]
            if li not in occl and rng.random() < knobs.occlude:
                seen = [vh for vh in here if vh.seen and 0.1 < vh.d <= q(base_vis[li])]
                if seen:
                    vh = rng.choice(seen)
                    occl[li] = (vh.d - q(rng.uniform(0.05, 8.0)), k + rng.randint(1, 8))
            vis = q(base_vis[li])
            if li in occl and occl[li][0] < vis:
                vis = occl[li][0]
            vis_f = down(vis)  # reported rounded down: a vehicle at vis_f < d is hidden
            tracks = []
            ids_here: set[int | None] = set()
            for vh in here:
                if vh.d > q(vis_f):
                    vh.seen = False
                    continue
                if vh.ever and not vh.seen and rng.random() < knobs.switch or rng.random() < 0.02:
                    next_id[0] += 1
                    vh.vid = next_id[0]  # a fresh id (never used by another vehicle)
                vh.seen = vh.ever = True
                vid = None if rng.random() < 0.05 else vh.vid
                while vid is not None and vid in ids_here:  # never two on a lane
                    next_id[0] += 1
                    vh.vid = vid = next_id[0]
                ids_here.add(vid)
                lo, hi, vlo, vhi = _box(rng, vh.d, vh.v, knobs.wide)
                tracks.append(Track.from_bounds(lo, hi, vlo, vhi, LENGTH, vid))
                if vid is not None:
                    boxes[(li, vid)] = (lo, hi, vlo, vhi)
            lanes.append(Lane(li, vm, vis_f, tuple(tracks)))
        fv = None
        if front is not None and rng.random() >= knobs.dropout:
            if rng.random() < 0.03:
                front_id = f"F{k}"  # another vehicle now, as far as the ids say
            lo, hi, vlo, vhi = _box(rng, front[0], front[1], knobs.wide)
            fv = FrontVehicle.from_bounds(lo, hi, vlo, vhi, front_id)
            boxes[(-1, front_id)] = (lo, hi, vlo, vhi)
        scene = Scene(ego, zones, tuple(lanes), fv)
        truth = [(vh.lane, vh.d, vh.v) for vh in vehicles]
        out.append(StepObs(scene, jerk, truth, front, boxes))
        # ---- the world moves ----
        jerk = float(rng.choice([-5.0, -1.5, 0.0, 1.5, 5.0, rng.uniform(-5.0, 5.0)]))
        dist, ego = shield.advance_ego(ego, jerk, config.dt, config)
        for vh in vehicles:
            r = rng.random()
            a = (
                A
                if r < 0.4
                else (
                    q(-HARD_BRAKE)
                    if r < 0.5
                    else (Q(0) if r < 0.6 else q(rng.uniform(-8.0, config.other_a_max)))
                )
            )
            s, vh.v = drive(vh.d, vh.v, a, dt, q(lanes_vmax[vh.lane]))
            vh.d -= s
        vehicles = [vh for vh in vehicles if vh.d >= -q(ZONE_LENGTH + LENGTH) - 1]
        for li in range(knobs.n_lanes):
            if rng.random() < knobs.spawn:
                next_id[0] += 1
                vehicles.append(Vehicle(li, q(ENTRY), q(lanes_vmax[li]) * q(rng.random()), next_id[0]))
        if front is not None:
            r = rng.random()
            a = -B if r < 0.3 else (q(2.0) if r < 0.4 else q(rng.uniform(-config.front_b_max, 1.0)))
            s, u = drive(Q(0), front[1], a, dt, Q(10**6))
            front = (front[0] + s - q(dist), u)
        S += dist
    return out


def _box(rng: random.Random, d: Q, v: Q, wide: float) -> tuple[float, float, float, float]:
    """A random float box containing ``(d, v)`` exactly."""

    def w(scale: float) -> Q:
        r = rng.random()
        if r < 0.3:
            return Q(0)
        if r < 0.3 + wide:
            return q(rng.uniform(0.0, 5.0 * scale))
        return q(rng.uniform(0.0, scale))

    lo, hi = down(d - w(3.0)), up(d + w(3.0))
    vlo, vhi = down(max(Q(0), v - w(1.0))), up(v + w(1.0))
    return lo, hi, max(vlo, 0.0), vhi


def judge(tracker_cls: type, seed: int, config: Config, knobs: Knobs) -> int:
    """Run a history through ``tracker_cls(config)`` and assert the promise (module
    docstring). Returns the number of hidden tracks it saw (the tests want some)."""
    steps = history(seed, config, knobs)
    tracker = tracker_cls(config)
    hidden = 0
    front_seen = False  # the tracker can know of the front vehicle once it was measured
    for k, obs in enumerate(steps):
        front_seen = front_seen or obs.scene.front is not None
        out = tracker.update(obs.scene, obs.jerk)
        hidden += len(tracker.hidden)
        where = f"seed {seed}, step {k}"
        assert tracker.inconsistencies == 0, f"{where}: {tracker.last_inconsistencies}"
        by_lane = {ln.id: ln for ln in out.lanes}
        for li, d, v in obs.truth:
            lane = by_lane[li]
            if d < -q(ZONE_LENGTH + LENGTH):
                continue  # surely gone: the tracker may forget it
            if d >= q(lane.visible_until):
                continue  # at or beyond the returned visibility: the ghost covers it
            held = [
                t for t in lane.tracks
                if q(t.bounds[0]) <= d <= q(t.bounds[1]) and q(t.bounds[2]) <= v <= q(t.bounds[3])
            ]  # fmt: skip
            assert held, (
                f"{where}: vehicle at d={float(d)!r}, v={float(v)!r} on lane {li} is in no returned box "
                f"and before visible_until={lane.visible_until!r}: {[t.bounds for t in lane.tracks]}"
            )
        for lane in out.lanes:
            for t in lane.tracks:
                assert t.bounds is not None
                assert 0.0 <= t.bounds[2] <= t.bounds[3] <= lane.v_max, f"{where}: speed outside H: {t}"
                m = obs.boxes.get((lane.id, t.id)) if t.id is not None else None
                if m is not None:
                    b = t.bounds
                    assert m[0] <= b[0] <= b[1] <= m[1] and m[2] <= b[2] <= b[3] <= m[3], (
                        f"{where}: returned {b} of track {t.id!r} is not inside the measured {m}"
                    )
        if obs.front is not None and front_seen:
            assert out.front is not None, f"{where}: the front vehicle was forgotten"
            g, u = obs.front
            b = out.front.bounds
            assert b is not None
            assert q(b[0]) <= g <= q(b[1]) and q(b[2]) <= u <= q(b[3]), (
                f"{where}: true front ({float(g)!r}, {float(u)!r}) outside the returned {b}"
            )
            m = obs.boxes.get((-1, out.front.id))
            if m is not None and obs.scene.front is not None:
                assert m[0] <= b[0] <= b[1] <= m[1] and m[2] <= b[2] <= b[3] <= m[3], (
                    f"{where}: returned front {b} is not inside the measured {m}"
                )
    return hidden
