"""Closed-loop falsification of the shield: the campaign engine behind ``python -m shield fuzz``
and ``tests/test_falsification.py`` (numpy and the standard library only).

A *run* puts the shield in the loop of a world that obeys the assumptions H of DESIGN.md and
plays them adversarially, then checks the promises of DESIGN.md "Soundness" in continuous time:

* the world: the true states start inside the perception boxes of the first observation
  (often at the corner worst for the ego: ``(d_lo, v_hi)`` for tracks, ``(gap_lo, v_lo)`` for
  the front vehicle); the other vehicles accelerate with at most ``other_a_max`` up to their
  lane's ``v_max`` (maximal acceleration, random admissible profiles, stopping inside a zone,
  waiting at its entry and going when the ego comes); hidden vehicles appear at the occlusion
  boundary at the lane's ``v_max``; the front vehicle brakes with up to ``front_b_max`` at any
  moment. Their motion is integrated by a :class:`World` (never by the shield's kinematics).
  The ego moves by :func:`shield.ego_trajectory`, which the contract makes the world's dynamics.
* the ego: any action of ``safe_actions`` step after step, and from some step on (or when no
  action is safe) ``emergency_action``.
* the observations: mode ``"exact"`` (the true state, sigmas 0), ``"box"`` (perception boxes
  advanced consistently: each new box lies inside the set the previous box could reach, and
  contains the truth), ``"noisy"`` (fresh perception noise at every step) or ``"tracked"``
  (``python -m shield fuzz --noise fresh``: fresh truncated-normal k-sigma noise at every
  step, visibility that shrinks behind seen vehicles and comes back, the front vehicle
  sometimes not measured, ids on every vehicle, every measurement passed through a
  :class:`shield.Tracker` whose scenes the shield decides on; the world keeps H strictly:
  speeds within their lane's ``v_max``).
* the checks (modes ``"exact"`` and ``"box"``): no collision; every vehicle that reaches a
  zone's entry after the ego entered it arrives more than ``sg_t`` after the ego's rear left
  it; the front gap stays above ``sg_d`` at every instant; a zone in which a vehicle is (that
  entered it before the ego) is never approached closer than ``sg_d``; after every PSA step
  ``emergency_action(...).verified`` (recursive feasibility). In mode ``"noisy"`` collisions
  may only begin during unverified steps; those are counted, with the interference. Mode
  ``"tracked"`` checks everything the consistent modes check, as long as the tracker's promise
  holds its premise (DESIGN.md: no vehicle is first seen on a lane while another vehicle seen
  on it before is hidden); a run that breaks the premise is counted, and from then on it is
  judged like a noisy run.

*Boundary scenes* (:func:`boundary_setup`) put the scene on the shield's own decision
boundary: a knob that makes the scene monotonically safer (a lane's traffic pushed away, the
visibility widened, the front gap widened) is bisected until an action just becomes safe, 1 cm
of slack is added back, and the world is set to the worst case there.

The shield is called through :mod:`shield.verifier`'s public functions, looked up at call time,
so monkeypatched internals of ``shield.verifier`` take effect (that is how the tests check
that deliberately broken shields are caught). Everything is seeded: scene ``i`` of a campaign
with seed ``s`` is the same scene whatever the budget (see :func:`replay`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Protocol

import numpy as np

from .. import verifier as _verifier
from ..dynamics import Segment, Trajectory, advance_ego, ego_trajectory
from ..errors import ShieldInputError
from ..tracker import Tracker
from ..types import DEFAULT_CONFIG, Config, Ego, FrontVehicle, Lane, LaneId, Scene, Track, Zone, read_jerk

INF = math.inf
Profile = Sequence[tuple[float, float]]
"""An acceleration profile: ``(start time [s], acceleration [m/s^2])`` pairs in time order; each
acceleration is commanded from its start time until the next one (the first also before it).
The world saturates the speed in ``[0, v_cap]``."""

MODES = ("exact", "box", "noisy", "tracked")
BOUNDARY_SLACK = 0.01  # [m] slack added back past the shield's decision boundary
FRONT_MAX_ACCEL = 2.0  # [m/s^2] how hard the front vehicle accelerates when it does (not in H)
OCCLUSION_START = 0.08  # tracked mode: per lane and step, the chance an occlusion hides a seen vehicle
FRONT_DROPOUT = 0.1  # tracked mode: per step, the chance the front vehicle is not measured
FRONT_ID = "front"
SPAWN_BEHIND = 50.0  # [m] tracks this far past their zone are dropped from the observation
ALL_KNOBS: tuple[str, int | None] = ("all", None)  # apply_knob: every knob of the scene at once


# ======================================================================================
# The world: integration of the other vehicles (pluggable).


class Motion(Protocol):
    """The motion of one vehicle over ``[t0, t1]``: position [m] (nondecreasing) and speed."""

    @property
    def t0(self) -> float: ...

    @property
    def t1(self) -> float: ...

    def position(self, t: float) -> float: ...

    def speed(self, t: float) -> float: ...


@dataclass(frozen=True)
class EgoStep:
    """The ego over one decision step: front position ``s0 + traj.position(t - t0)`` [m]."""

    t0: float
    s0: float
    traj: Trajectory

    @property
    def t1(self) -> float:
        return self.t0 + self.traj.duration

    def position(self, t: float) -> float:
        return self.s0 + self.traj.position(t - self.t0)


class World(Protocol):
    """What the engine needs from a world integration (:class:`ExactWorld` is the default;
    ``tests/world.py`` has an independent one). Positions increase along each vehicle's path."""

    def drive(self, x0: float, v0: float, v_cap: float, profile: Profile, t0: float, t1: float) -> Motion:
        """Integrate ``profile`` from position ``x0`` [m], speed ``v0`` [m/s] over ``[t0, t1]``,
        the speed saturated in ``[0, v_cap]``."""
        ...

    def first_reach(self, motion: Motion, level: float) -> float:
        """First time in ``[t0, t1]`` the position is ``>= level``; ``inf`` if never."""
        ...

    def ego_first_reach(self, ego: EgoStep, level: float) -> float:
        """First time in the step the ego front is ``>= level``; ``inf`` if never."""
        ...

    def min_gap(self, front: Motion, ego: EgoStep) -> tuple[float, float]:
        """Smallest ``front.position(t) - ego.position(t)`` over the step, and where [s]."""
        ...


@dataclass(frozen=True)
class _Piece:
    t0: float
    t1: float
    x0: float
    v0: float
    a: float

    def position(self, t: float) -> float:
        tau = t - self.t0
        return self.x0 + tau * (self.v0 + 0.5 * self.a * tau)

    def speed(self, t: float) -> float:
        return self.v0 + self.a * (t - self.t0)


class PiecewiseMotion:
    """Exact piecewise-constant-acceleration motion (a tuple of pieces)."""

    __slots__ = ("_t0", "_t1", "pieces")

    def __init__(self, pieces: Sequence[_Piece], t0: float, t1: float) -> None:
        self.pieces = tuple(pieces)
        self._t0 = t0
        self._t1 = t1

    @property
    def t0(self) -> float:
        return self._t0

    @property
    def t1(self) -> float:
        return self._t1

    def _at(self, t: float) -> _Piece:
        for p in self.pieces:
            if t <= p.t1:
                return p
        return self.pieces[-1]

    def position(self, t: float) -> float:
        return self._at(t).position(t)

    def speed(self, t: float) -> float:
        return self._at(t).speed(t)


class ExactWorld:
    """Closed-form world: piecewise-constant accelerations integrated exactly, saturation
    events solved in closed form, crossings by the cancellation-free quadratic formula, the
    smallest front gap at the critical points of the cubic gap on each common piece."""

    def drive(
        self, x0: float, v0: float, v_cap: float, profile: Profile, t0: float, t1: float
    ) -> PiecewiseMotion:
        cuts = sorted({t0, t1, *(ts for ts, _ in profile if t0 < ts < t1)})
        pieces: list[_Piece] = []
        x, v = x0, min(max(v0, 0.0), v_cap)
        for ca, cb in zip(cuts, cuts[1:], strict=False):
            acc = _command_at(profile, ca)
            t = ca
            while t < cb:
                if (acc > 0.0 and v >= v_cap) or (acc < 0.0 and v <= 0.0):
                    a = 0.0
                else:
                    a = acc
                if a > 0.0:
                    te = t + (v_cap - v) / a
                elif a < 0.0:
                    te = t + v / -a
                else:
                    te = INF
                end = te if te < cb else cb
                if end <= t:  # an event at the current instant: saturate and go on
                    v = v_cap if a > 0.0 else 0.0
                    continue
                piece = _Piece(t, end, x, v, a)
                pieces.append(piece)
                x = piece.position(end)
                if end == te:
                    v = v_cap if a > 0.0 else 0.0
                else:
                    v = min(max(piece.speed(end), 0.0), v_cap)
                t = end
        if not pieces:
            pieces.append(_Piece(t0, t1, x, v, 0.0))
        return PiecewiseMotion(pieces, t0, t1)

    def first_reach(self, motion: Motion, level: float) -> float:
        assert isinstance(motion, PiecewiseMotion)
        for p in motion.pieces:
            if p.x0 >= level:
                return p.t0
            if p.position(p.t1) < level:
                continue
            gap = level - p.x0
            disc = p.v0 * p.v0 + 2.0 * p.a * gap
            root = math.sqrt(disc) if disc > 0.0 else 0.0
            denom = p.v0 + root
            tau = 2.0 * gap / denom if denom > 0.0 else p.t1 - p.t0
            return min(p.t0 + tau, p.t1)
        return INF

    def ego_first_reach(self, ego: EgoStep, level: float) -> float:
        for seg in ego.traj.segments:
            if ego.s0 + seg.position(seg.t0) >= level:
                return ego.t0 + seg.t0
            if ego.s0 + seg.position(seg.t1) < level:
                continue
            lo, hi = seg.t0, seg.t1
            for _ in range(200):
                mid = 0.5 * (lo + hi)
                if mid <= lo or mid >= hi:
                    break
                if ego.s0 + seg.position(mid) >= level:
                    hi = mid
                else:
                    lo = mid
            return ego.t0 + hi
        return INF

    def min_gap(self, front: Motion, ego: EgoStep) -> tuple[float, float]:
        assert isinstance(front, PiecewiseMotion)
        best, best_t = INF, ego.t0
        for p in front.pieces:
            for seg in ego.traj.segments:
                u0 = max(p.t0, ego.t0 + seg.t0)
                u1 = min(p.t1, ego.t0 + seg.t1)
                if u1 < u0:
                    continue
                c = ego.t0 + seg.t0
                # gap'(tau), tau = t - c: front speed minus ego speed, a quadratic.
                q0 = p.v0 + p.a * (c - p.t0) - seg.v0
                q1 = p.a - seg.a0
                q2 = -0.5 * seg.j
                cands = [u0, u1]
                for r in _quadratic_roots(q0, q1, q2):
                    t = c + r
                    if u0 < t < u1:
                        cands.append(t)
                for t in cands:
                    g = p.position(t) - (ego.s0 + seg.position(t - ego.t0))
                    if g < best:
                        best, best_t = g, t
        return best, best_t


def _command_at(profile: Profile, t: float) -> float:
    acc = profile[0][1] if profile else 0.0
    for ts, a in profile:
        if ts <= t:
            acc = a
        else:
            break
    return float(acc)


def _quadratic_roots(c0: float, c1: float, c2: float) -> list[float]:
    """Real roots of ``c0 + c1 x + c2 x^2``."""
    if c2 == 0.0:
        return [] if c1 == 0.0 else [-c0 / c1]
    disc = c1 * c1 - 4.0 * c2 * c0
    if disc < 0.0:
        return []
    q = -0.5 * (c1 + math.copysign(math.sqrt(disc), c1))
    out = [q / c2]
    if q != 0.0:
        out.append(c0 / q)
    return out


# ======================================================================================
# Adversarial behaviours (plans made at each decision step, in the engine's own arithmetic).


@dataclass
class StepContext:
    """What a behaviour may look at when it plans the next step."""

    t0: float
    t1: float
    ego_s: float  # ego front position [m] along its path
    ego_v: float
    zone_enter: float  # [m] on the ego path (cross vehicles: their zone; front: nan)
    zone_exit: float
    zone_length: float  # [m] extent of the zone along the vehicle's lane
    accel: float  # [m/s^2] the most the vehicle may accelerate (other_a_max; front: FRONT_MAX_ACCEL)
    brake: float  # [m/s^2] the hardest braking the behaviour uses
    v_cap: float
    front_gap: float = INF  # [m] true gap to the ego (front vehicle only)
    rng: np.random.Generator | None = None


class Behaviour(Protocol):
    def plan(self, x: float, v: float, ctx: StepContext) -> list[tuple[float, float]]: ...

    def describe(self) -> dict[str, Any]: ...


class MaxAccel:
    """The worst case of H: accelerate with the maximum up to the speed cap, forever."""

    def plan(self, x: float, v: float, ctx: StepContext) -> list[tuple[float, float]]:
        return [(ctx.t0, ctx.accel)]

    def describe(self) -> dict[str, Any]:
        return {"kind": "max_accel"}


class RandomAccel:
    """A random admissible profile: up to two switches per step between accelerations drawn
    from ``{max, 0, -brake, uniform}``."""

    def __init__(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)
        self.seed = seed

    def plan(self, x: float, v: float, ctx: StepContext) -> list[tuple[float, float]]:
        rng = self.rng
        n = int(rng.integers(0, 3))
        times = sorted(float(t) for t in rng.uniform(ctx.t0, ctx.t1, n))
        out = []
        for t in [ctx.t0, *times]:
            r = rng.random()
            if r < 0.4:
                a = ctx.accel
            elif r < 0.55:
                a = 0.0
            elif r < 0.7:
                a = -ctx.brake
            else:
                a = float(rng.uniform(-ctx.brake, ctx.accel))
            out.append((t, a))
        return out

    def describe(self) -> dict[str, Any]:
        return {"kind": "random", "seed": self.seed}


class StopAndGo:
    """Accelerate maximally, brake with ``brake`` so as to stand with the front at ``stop_at``
    [m past the zone entry: > 0 blocks the zone, <= 0 waits at its entry], stand, and go with
    the maximum acceleration at ``release`` [s] or as soon as the ego front is within
    ``trigger`` [m] of the zone entry (whichever comes first)."""

    def __init__(
        self,
        stop_at: float,
        brake: float,
        release: float = INF,
        trigger: float | None = None,
        delay: float = 0.0,
    ) -> None:
        self.stop_at = stop_at
        self.brake = brake
        self.release = release
        self.trigger = trigger
        self.delay = delay
        self.phase = "approach"

    def plan(self, x: float, v: float, ctx: StepContext) -> list[tuple[float, float]]:
        A, B = ctx.accel, self.brake
        if self.trigger is not None and self.release == INF and ctx.ego_s >= ctx.zone_enter - self.trigger:
            self.release = ctx.t0 + self.delay
        if self.phase == "go" or ctx.t0 >= self.release:
            self.phase = "go"
            return [(ctx.t0, A)]
        out: list[tuple[float, float]]
        if self.phase == "approach":

            def reach(tau: float) -> float:  # stopping point if braking starts after tau under A
                xt, vt = _drive_plain(x, v, A, ctx.v_cap, tau)
                return xt + vt * vt / (2.0 * B)

            dt = ctx.t1 - ctx.t0
            if reach(0.0) >= self.stop_at:
                self.phase = "brake"
                out = [(ctx.t0, -B)]
            elif reach(dt) < self.stop_at:
                out = [(ctx.t0, A)]
            else:
                lo, hi = 0.0, dt
                for _ in range(60):
                    mid = 0.5 * (lo + hi)
                    if reach(mid) >= self.stop_at:
                        hi = mid
                    else:
                        lo = mid
                self.phase = "brake"
                out = [(ctx.t0, A), (ctx.t0 + lo, -B)]
        else:
            out = [(ctx.t0, -B)]
        if ctx.t0 < self.release < ctx.t1:
            out.append((self.release, A))
        return out

    def describe(self) -> dict[str, Any]:
        return {
            "kind": "stop_and_go",
            "stop_at": self.stop_at,
            "brake": self.brake,
            "release": _json_num(self.release),
            "trigger": self.trigger,
            "delay": self.delay,
        }


class FrontBrake:
    """The front vehicle: cruise (or follow a random profile) until ``t_brake`` [s], brake with
    ``brake`` to a standstill, optionally move off with ``FRONT_MAX_ACCEL`` at ``t_resume``;
    with ``trigger`` it also brakes as soon as the true gap falls below ``trigger`` [m]."""

    def __init__(
        self,
        t_brake: float,
        brake: float,
        t_resume: float = INF,
        trigger: float | None = None,
        seed: int | None = None,
    ) -> None:
        self.t_brake = t_brake
        self.brake = brake
        self.t_resume = t_resume
        self.trigger = trigger
        self.seed = seed
        self._random = None if seed is None else RandomAccel(seed)

    def plan(self, x: float, v: float, ctx: StepContext) -> list[tuple[float, float]]:
        if self.trigger is not None and self.t_brake > ctx.t0 and ctx.front_gap < self.trigger:
            self.t_brake = ctx.t0
        if self.t_resume <= ctx.t0:
            return [(ctx.t0, FRONT_MAX_ACCEL)]
        if self.t_brake <= ctx.t0:
            out = [(ctx.t0, -self.brake)]
        else:
            out = self._random.plan(x, v, ctx) if self._random is not None else [(ctx.t0, 0.0)]
            if self.t_brake < ctx.t1:
                out = [p for p in out if p[0] < self.t_brake] + [(self.t_brake, -self.brake)]
        if ctx.t0 < self.t_resume < ctx.t1:
            out.append((self.t_resume, FRONT_MAX_ACCEL))
        return out

    def describe(self) -> dict[str, Any]:
        return {
            "kind": "front_brake",
            "t_brake": _json_num(self.t_brake),
            "brake": self.brake,
            "t_resume": _json_num(self.t_resume),
            "trigger": self.trigger,
            "random_seed": self.seed,
        }


def _drive_plain(x: float, v: float, a: float, v_cap: float, tau: float) -> tuple[float, float]:
    """Position and speed after ``tau`` [s] at acceleration ``a >= 0`` capped at ``v_cap``."""
    if a <= 0.0 or v >= v_cap:
        return x + v * tau, v
    t_cap = (v_cap - v) / a
    if tau <= t_cap:
        return x + tau * (v + 0.5 * a * tau), v + a * tau
    return x + t_cap * (v + 0.5 * a * t_cap) + v_cap * (tau - t_cap), v_cap


def _max_distance(v: float, a: float, v_cap: float, dt: float) -> float:
    return _drive_plain(0.0, v, a, v_cap, dt)[0]


def _min_distance(u: float, b: float, dt: float) -> float:
    """Distance covered in ``dt`` from speed ``u`` braking with ``b`` to a standstill."""
    if u <= b * dt:
        return u * u / (2.0 * b)
    return dt * (u - 0.5 * b * dt)


# ======================================================================================
# The world set-up: the truth behind the first observation.


@dataclass
class VehicleTruth:
    """One vehicle on a crossing lane. ``x`` = -d [m] (its front past the zone entry) at
    ``spawn`` [s]; a ghost (``ghost=True``) appears then at the lane's visibility boundary at
    the lane's ``v_max`` (its ``x`` is set at that moment)."""

    lane: LaneId
    x: float
    v: float
    length: float
    length_known: bool
    behaviour: Behaviour
    v_cap: float
    spawn: float = 0.0
    ghost: bool = False
    track: int | None = None  # index in the first observation's lane tracks
    sigma_d: float = 0.0  # perception noise of the noisy mode
    sigma_v: float = 0.0
    box: tuple[float, float, float, float] | None = None  # (d_lo, d_hi, v_lo, v_hi) at step 0

    def describe(self) -> dict[str, Any]:
        return {
            "lane": self.lane,
            "d": -self.x,
            "v": self.v,
            "length": self.length,
            "length_known": self.length_known,
            "v_cap": self.v_cap,
            "spawn": self.spawn,
            "ghost": self.ghost,
            "track": self.track,
            "behaviour": self.behaviour.describe(),
        }


@dataclass
class FrontTruth:
    gap: float
    v: float
    behaviour: Behaviour
    sigma_d: float = 0.0
    sigma_v: float = 0.0
    box: tuple[float, float, float, float] | None = None  # (gap_lo, gap_hi, v_lo, v_hi)

    def describe(self) -> dict[str, Any]:
        return {"gap": self.gap, "v": self.v, "behaviour": self.behaviour.describe()}


@dataclass
class ZoneTruth:
    length: float  # true extent along its lane [m]
    length_known: bool
    vis_gain: float  # visibility grows by this many m per m of ego progress


@dataclass
class WorldSetup:
    """A scene (the first observation) and the truth behind it."""

    scene: Scene
    config: Config  # the world's assumptions H and the ego's physics
    zones: list[ZoneTruth]
    vehicles: list[VehicleTruth]
    front: FrontTruth | None
    first_jerk: float | None = None  # boundary scenes: the action that just became safe
    note: str = ""

    def describe(self) -> dict[str, Any]:
        return {
            "note": self.note,
            "first_jerk": self.first_jerk,
            "zones": [
                {"length": z.length, "length_known": z.length_known, "vis_gain": z.vis_gain}
                for z in self.zones
            ],
            "vehicles": [v.describe() for v in self.vehicles],
            "front": None if self.front is None else self.front.describe(),
        }


def track_box(t: Track, k: float) -> tuple[float, float, float, float]:
    """The box ``(d_lo, d_hi, v_lo, v_hi)`` of a track, in the engine's own arithmetic."""
    if t.bounds is not None:
        return t.bounds
    return (t.d - k * t.sigma_d, t.d + k * t.sigma_d, max(0.0, t.v - k * t.sigma_v), t.v + k * t.sigma_v)


def front_box(f: FrontVehicle, k: float) -> tuple[float, float, float, float]:
    return (f.gap - k * f.sigma_d, f.gap + k * f.sigma_d, max(0.0, f.v - k * f.sigma_v), f.v + k * f.sigma_v)


def _in_box(rng: np.random.Generator, lo: float, hi: float, worst: float, corner: bool) -> float:
    if corner or hi <= lo:
        return worst
    r = rng.random()
    if r < 0.2:
        return worst
    if r < 0.3:
        return hi if worst == lo else lo
    return float(rng.uniform(lo, hi))


def setup_from_scene(
    scene: Scene,
    config: Config,
    rng: np.random.Generator,
    *,
    corner_prob: float = 0.5,
    worst: bool = False,
    horizon: float = 12.0,
) -> WorldSetup:
    """The truth behind ``scene`` (its first observation): true states inside the k-sigma
    boxes (at the worst corner with probability ``corner_prob``), adversarial behaviours,
    hidden vehicles appearing at the visibility boundaries. ``worst=True`` sets the world to
    the worst case of H: every state at its corner, every vehicle at maximal acceleration (a
    few stopping in their zone), a ghost appearing at once on every occluded lane, the front
    vehicle braking with ``front_b_max`` at once (or a little later)."""
    k = config.k
    zones: list[ZoneTruth] = []
    vehicles: list[VehicleTruth] = []
    for zi, z in enumerate(scene.zones):
        lane = scene.lane_of(zi)
        L = z.length_on_lane if z.length_on_lane is not None else float(rng.uniform(2.5, 8.0))
        gain = 0.0 if (worst or rng.random() < 0.5) else float(rng.uniform(0.0, 1.5))
        zones.append(ZoneTruth(L, z.length_on_lane is not None, gain))
        for m, t in enumerate(lane.tracks):
            d_lo, d_hi, v_lo, v_hi = track_box(t, k)
            corner = worst or rng.random() < corner_prob
            d = _in_box(rng, d_lo, d_hi, d_lo, corner)
            v = _in_box(rng, v_lo, v_hi, v_hi, corner)
            v_cap = max(lane.v_max, v)
            length = t.length if t.length is not None else float(rng.uniform(3.5, 5.5))
            vehicles.append(
                VehicleTruth(
                    lane.id,
                    -d,
                    v,
                    length,
                    t.length is not None,
                    _cross_behaviour(rng, config, L, worst),
                    v_cap,
                    track=m,
                    sigma_d=t.sigma_d,
                    sigma_v=t.sigma_v,
                    box=(d_lo, d_hi, v_lo, v_hi),
                )
            )
        if math.isfinite(lane.visible_until):
            spawns: list[float] = []
            if worst or rng.random() < 0.5:
                spawns.append(0.0)
            if not worst or rng.random() < 0.5:
                mean_gap = float(rng.uniform(1.0, 6.0))
                t_s = float(rng.exponential(mean_gap))
                while t_s < horizon:
                    # half of them exactly at a decision instant: the worst case of that step
                    spawns.append(t_s if rng.random() < 0.5 else config.dt * math.floor(t_s / config.dt))
                    t_s += float(rng.exponential(mean_gap)) + 0.3
            sd = float(rng.choice([0.0, rng.uniform(0.0, 1.0)]))
            sv = float(rng.choice([0.0, rng.uniform(0.0, 0.6)]))
            for t_s in spawns:
                vehicles.append(
                    VehicleTruth(
                        lane.id,
                        0.0,
                        lane.v_max,
                        float(rng.uniform(3.5, 5.5)),
                        rng.random() < 0.7,
                        _cross_behaviour(rng, config, L, worst),
                        lane.v_max,
                        spawn=t_s,
                        ghost=True,
                        sigma_d=sd,
                        sigma_v=sv,
                    )
                )
    front = None
    f = scene.front
    if f is not None:
        g_lo, g_hi, u_lo, u_hi = front_box(f, k)
        corner = worst or rng.random() < corner_prob
        gap = _in_box(rng, g_lo, g_hi, g_lo, corner)
        v = _in_box(rng, u_lo, u_hi, u_lo, corner)
        front = FrontTruth(
            gap, v, _front_behaviour(rng, config, worst), f.sigma_d, f.sigma_v, (g_lo, g_hi, u_lo, u_hi)
        )
    return WorldSetup(scene, config, zones, vehicles, front, note="worst" if worst else "random")


def _cross_behaviour(rng: np.random.Generator, config: Config, zone_length: float, worst: bool) -> Behaviour:
    r = rng.random()
    brake = float(rng.uniform(4.0, 30.0))
    if worst:
        if r < 0.7:
            return MaxAccel()
        return StopAndGo(
            float(rng.uniform(0.05, 0.95)) * zone_length,
            brake,
            release=INF if rng.random() < 0.6 else float(rng.uniform(0.5, 8.0)),
        )
    if r < 0.35:
        return MaxAccel()
    if r < 0.6:
        return RandomAccel(int(rng.integers(2**31)))
    if r < 0.8:  # stop inside the zone: it stays blocked for a while
        return StopAndGo(
            float(rng.uniform(0.05, 0.95)) * zone_length,
            brake,
            release=INF if rng.random() < 0.3 else float(rng.uniform(0.5, 8.0)),
        )
    # wait at the entry, go when the ego comes
    return StopAndGo(
        -float(rng.uniform(0.0, 4.0)),
        brake,
        release=float(rng.uniform(1.0, 12.0)) if rng.random() < 0.5 else INF,
        trigger=float(rng.uniform(0.0, 25.0)),
        delay=float(rng.uniform(0.0, 0.3)),
    )


def _front_behaviour(rng: np.random.Generator, config: Config, worst: bool) -> Behaviour:
    b = (
        config.front_b_max
        if (worst or rng.random() < 0.7)
        else float(rng.uniform(0.3, 1.0)) * config.front_b_max
    )
    if worst:
        t_brake = 0.0 if rng.random() < 0.7 else float(rng.uniform(0.0, 4.0))
        return FrontBrake(t_brake, b)
    r = rng.random()
    t_resume = INF if rng.random() < 0.7 else float(rng.uniform(1.0, 10.0))
    seed = int(rng.integers(2**31)) if rng.random() < 0.4 else None
    if r < 0.3:
        return FrontBrake(0.0, b, t_resume)
    if r < 0.7:
        return FrontBrake(float(rng.uniform(0.0, 8.0)), b, t_resume, seed=seed)
    return FrontBrake(INF, b, t_resume, trigger=float(rng.uniform(1.0, 20.0)), seed=seed)


# ======================================================================================
# Random scenes and configs (numpy; the Hypothesis strategies live in shield.testing.strategies).


def random_config(rng: np.random.Generator) -> Config:
    """The default config most of the time, else every field varied within its signs."""
    if rng.random() < 0.5:
        return DEFAULT_CONFIG
    j_emg = float(rng.choice([5.0, round(float(rng.uniform(1.5, 8.0)), 1)]))
    acts = sorted(
        {round(float(x) * 2) / 2 for x in rng.uniform(-1.3 * j_emg, 1.3 * j_emg, int(rng.integers(1, 5)))}
        | ({0.0} if rng.random() < 0.7 else set())
    )
    pick = rng.random
    return Config(
        dt=float(rng.choice([0.1, 0.2, 0.25, 0.3, 0.4, 0.5])),
        actions=tuple(acts),
        j_emg=j_emg,
        sg_d=0.5 if pick() < 0.5 else float(rng.uniform(0.0, 1.5)),
        sg_t=0.5 if pick() < 0.5 else float(rng.uniform(0.0, 1.0)),
        k=float(rng.choice([3.0, 2.0, 1.0, rng.uniform(0.0, 4.0)])),
        v_max=14.0 if pick() < 0.5 else float(rng.uniform(6.0, 25.0)),
        a_max=2.0 if pick() < 0.5 else float(rng.uniform(0.5, 4.0)),
        a_min=-8.0 if pick() < 0.5 else -float(rng.uniform(2.0, 10.0)),
        other_a_max=1.0 if pick() < 0.5 else float(rng.uniform(0.2, 4.0)),
        front_b_max=10.0 if pick() < 0.4 else float(rng.uniform(1.0, 12.0)),
    )


def random_scene(
    rng: np.random.Generator, config: Config = DEFAULT_CONFIG, *, front_prob: float = 0.4, max_zones: int = 3
) -> Scene:
    """A random valid scene: 0-``max_zones`` zones with their lanes (tracks with sigmas,
    occlusions, known and unknown lengths), a front vehicle with probability ``front_prob``."""
    k = config.k
    r = rng.random()
    ego_v = 0.0 if r < 0.15 else config.v_max if r < 0.25 else float(rng.uniform(0.0, config.v_max))
    r = rng.random()
    ego_a = (
        0.0
        if r < 0.35
        else config.a_min
        if r < 0.45
        else config.a_max
        if r < 0.6
        else float(rng.uniform(config.a_min, config.a_max))
    )
    n_zones = min(int(rng.choice(4, p=[0.05, 0.45, 0.35, 0.15])), max_zones)
    zones: list[Zone] = []
    lanes: list[Lane] = []
    enter = float(rng.uniform(-6.0, 45.0))
    for i in range(n_zones):
        width = float(rng.uniform(5.0, 14.0))
        L = float(rng.uniform(2.5, 8.0))
        lane_id: LaneId = f"lane{i}" if rng.random() < 0.7 else i
        zones.append(Zone(enter, enter + width, lane_id, L if rng.random() < 0.7 else None))
        v_max = float(rng.uniform(5.0, 17.0))
        r = rng.random()
        vis = INF if r < 0.2 else float(rng.uniform(-3.0, 3.0)) if r < 0.3 else float(rng.uniform(3.0, 90.0))
        tracks = []
        for _ in range(int(rng.choice(4, p=[0.35, 0.4, 0.2, 0.05]))):
            d_hi = min(vis, 120.0) if math.isfinite(vis) else 120.0
            d = float(rng.uniform(-8.0, max(d_hi, -7.0)))
            sd = 0.0 if rng.random() < 0.35 else float(rng.uniform(0.0, 1.2))
            sv = 0.0 if rng.random() < 0.35 else float(rng.uniform(0.0, 0.8))
            v = float(rng.uniform(0.0, v_max))
            if v + k * sv < 0.0:
                v = 0.0
            length = float(rng.uniform(3.5, 5.5)) if rng.random() < 0.7 else None
            if rng.random() < 0.1:
                tracks.append(
                    Track.from_bounds(d - k * sd, d + k * sd, max(0.0, v - k * sv), v + k * sv, length)
                )
            else:
                tracks.append(Track(d, v, sd, sv, length))
        lanes.append(Lane(lane_id, v_max, vis, tuple(tracks)))
        enter += float(rng.uniform(-3.0, 20.0))
    front = None
    if rng.random() < front_prob:
        sd = 0.0 if rng.random() < 0.4 else float(rng.uniform(0.0, 1.0))
        sv = 0.0 if rng.random() < 0.4 else float(rng.uniform(0.0, 0.6))
        front = FrontVehicle(float(rng.uniform(0.5, 50.0)), float(rng.uniform(0.0, 16.0)), sd, sv)
    return Scene(Ego(ego_v, ego_a), tuple(zones), tuple(lanes), front)


# ======================================================================================
# Boundary scenes.


def knobs_of(scene: Scene, config: Config) -> list[tuple[str, int | None]]:
    """The monotone knobs a scene offers: ``("lane", i)`` pushes lane i's traffic (tracks not
    yet surely past the zone, and the occlusion boundary) away, ``("visibility", i)`` widens
    lane i's visibility, ``("front", None)`` widens the front gap."""
    out: list[tuple[str, int | None]] = []
    for i, _ in enumerate(scene.zones):
        lane = scene.lane_of(i)
        if lane.tracks:
            out.append(("lane", i))
        if math.isfinite(lane.visible_until):
            out.append(("visibility", i))
    if scene.front is not None:
        out.append(("front", None))
    return out


def apply_knob(scene: Scene, knob: tuple[str, int | None], lam: float, config: Config) -> Scene:
    """``scene`` with the knob turned by ``lam`` [m] (see :func:`knobs_of`); ``lam < 0`` turns it
    the other way (traffic pulled closer, but no track beyond its zone entry; visibility
    narrowed; the gap shrunk, but not below 0). The verdicts are monotone in ``lam``.
    :data:`ALL_KNOBS` turns every knob of :func:`knobs_of` at once (monotone too: each knob
    moves its own part of the scene)."""
    kind, i = knob
    if kind == ALL_KNOBS[0]:
        for part in knobs_of(scene, config):
            scene = apply_knob(scene, part, lam, config)
        return scene
    if kind == "front":
        f = scene.front
        assert f is not None
        g_lo = f.gap - config.k * f.sigma_d
        delta = lam if lam >= 0.0 else max(lam, -max(g_lo, 0.0))  # never overlapping the ego
        return replace(scene, front=replace(f, gap=f.gap + delta))
    assert i is not None
    zone = scene.zones[i]
    lane = scene.lane_of(i)
    vis = lane.visible_until + lam if math.isfinite(lane.visible_until) else lane.visible_until
    tracks = lane.tracks
    if kind == "lane":
        moved = []
        for t in tracks:
            d_lo, d_hi, _, _ = track_box(t, config.k)
            gone = (
                zone.length_on_lane is not None
                and t.length is not None
                and d_hi < -(zone.length_on_lane + t.length)
            )
            # pulled closer (lam < 0) a track stops at the zone entry: it must never look gone
            delta = lam if lam >= 0.0 else max(lam, -max(d_lo, 0.0))
            if gone:
                moved.append(t)
            elif t.bounds is not None:
                b = t.bounds
                moved.append(Track.from_bounds(b[0] + delta, b[1] + delta, b[2], b[3], t.length))
            else:
                moved.append(replace(t, d=t.d + delta))
        tracks = tuple(moved)
    new_lane = replace(lane, visible_until=vis, tracks=tracks)
    return replace(scene, lanes=tuple(new_lane if ln.id == lane.id else ln for ln in scene.lanes))


def _psa(scene: Scene, jerk: float, config: Config) -> bool:
    return bool(_verifier.safe_actions(scene, replace(config, actions=(jerk,))))


def bisect_boundary(
    scene: Scene,
    knob: tuple[str, int | None],
    jerk: float,
    config: Config,
    lam_max: float = 400.0,
    tol: float = 1e-4,
    lam_min: float = -150.0,
) -> float | None:
    """The smallest knob setting in ``[lam_min, lam_max]`` (within ``tol`` [m]) at which ``jerk``
    is PSA, or ``None`` when it is PSA already at ``lam_min`` or still not at ``lam_max``."""
    lo, hi = lam_min, lam_max
    if _psa(apply_knob(scene, knob, lo, config), jerk, config):
        return None
    if not _psa(apply_knob(scene, knob, hi, config), jerk, config):
        return None
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        if _psa(apply_knob(scene, knob, mid, config), jerk, config):
            hi = mid
        else:
            lo = mid
    return hi


def boundary_setup(
    rng: np.random.Generator,
    config: Config,
    shield_config: Config | None = None,
    attempts: int = 12,
    horizon: float = 12.0,
    scene_fn: Callable[[np.random.Generator, Config], Scene] | None = None,
) -> WorldSetup | None:
    """A scene on the shield's own decision boundary and the worst-case world there: a random
    knob of a random scene is bisected until a random action just becomes PSA, 1 cm of slack
    is added back, and the world is set to the worst case (:func:`setup_from_scene` with
    ``worst=True``). ``None`` when no attempt finds a boundary."""
    scfg = shield_config or config
    make = scene_fn or random_scene
    for _ in range(attempts):
        scene = make(rng, config)
        knobs = knobs_of(scene, config)
        if not knobs:
            continue
        knob = knobs[int(rng.integers(len(knobs)))]
        actions = list(scfg.actions)
        rng.shuffle(actions)
        for jerk in actions:
            lam = bisect_boundary(scene, knob, float(jerk), scfg)
            if lam is None:
                continue
            placed = apply_knob(scene, knob, lam + BOUNDARY_SLACK, config)
            if not _psa(placed, float(jerk), scfg):  # not monotone here after all
                continue
            setup = setup_from_scene(placed, config, rng, worst=True, horizon=horizon)
            setup.first_jerk = float(jerk)
            setup.note = f"boundary knob={knob[0]}{'' if knob[1] is None else knob[1]} lambda={lam:.6f}"
            return setup
    return None


# ======================================================================================
# The closed loop.


@dataclass
class Violation:
    kind: str  # collision_zone, collision_front, headway, blocked_zone, front_gap, unverified_emergency
    time: float
    step: int
    detail: str

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "time": _json_num(self.time), "step": self.step, "detail": self.detail}


@dataclass
class StepRecord:
    scene: Scene  # what the shield decided on (the tracked scene in mode "tracked")
    jerk: float
    verified: bool
    safe: tuple[float, ...]
    measured: Scene | None = None  # mode "tracked": the measurement handed to the tracker


@dataclass
class RunResult:
    mode: str
    steps: list[StepRecord] = field(default_factory=list)
    violations: list[Violation] = field(default_factory=list)
    discarded: bool = False
    unverified_after_psa: int = 0
    unverified_steps: int = 0  # steps whose jerk was not PSA (interference of the fallback)
    restricted_steps: int = 0  # steps where safe_actions excluded some configured action
    collisions: int = 0
    collisions_after_verified: int = 0
    collisions_after_unverified: int = 0
    premise_broken_at: int | None = None  # mode "tracked": the step a vehicle was first seen
    # on a lane while another vehicle seen on it before was hidden (the tracker's premise)
    inconsistencies: int = 0  # mode "tracked": boxes the tracker returned as a hull
    hidden_tracks: int = 0  # mode "tracked": hidden tracks over all steps (the occlusions at work)

    @property
    def decisions(self) -> int:
        return len(self.steps)

    @property
    def failed(self) -> bool:
        return bool(self.violations)


class ShieldAPI(Protocol):
    def safe_actions(self, scene: Scene, config: Config) -> tuple[float, ...]: ...

    def emergency_action(self, scene: Scene, config: Config) -> Any: ...

    def is_safe_state(self, scene: Scene, config: Config) -> bool: ...


class InstalledShield:
    """The shield under test: :mod:`shield.verifier`'s functions, looked up at call time."""

    def safe_actions(self, scene: Scene, config: Config) -> tuple[float, ...]:
        return tuple(_verifier.safe_actions(scene, config))

    def emergency_action(self, scene: Scene, config: Config) -> Any:
        return _verifier.emergency_action(scene, config)

    def is_safe_state(self, scene: Scene, config: Config) -> bool:
        return bool(_verifier.is_safe_state(scene, config))


@dataclass
class EgoPolicy:
    """``style``: which safe action the ego takes: ``"max"`` (the largest jerk), ``"min"``,
    ``"random"``; from step ``switch`` on it takes ``emergency_action`` every step."""

    style: str = "random"
    switch: int = 10**9

    def describe(self) -> dict[str, Any]:
        return {"style": self.style, "switch": self.switch}


def random_policy(rng: np.random.Generator, n_steps: int) -> EgoPolicy:
    r = rng.random()
    style = "max" if r < 0.4 else "random" if r < 0.8 else "min"
    r = rng.random()
    switch = 0 if r < 0.15 else int(rng.integers(1, max(2, n_steps))) if r < 0.55 else 10**9
    return EgoPolicy(style, switch)


@dataclass
class _Veh:
    spec: VehicleTruth
    x: float
    v: float
    active: bool
    seen: bool = False
    removed: bool = False
    t_arr: float = INF  # first time the front reached the zone entry (-inf: before t = 0)
    t_left: float = INF  # first time the rear left the zone
    box: tuple[float, float, float, float] | None = None


def run_setup(
    setup: WorldSetup,
    *,
    mode: str = "exact",
    policy: EgoPolicy | None = None,
    rng: np.random.Generator | None = None,
    world: World | None = None,
    shield: ShieldAPI | None = None,
    shield_config: Config | None = None,
    horizon: float = 12.0,
    max_steps: int = 120,
    emergency_check: float = 1.0,
) -> RunResult:
    """Run the closed loop from ``setup`` and check the soundness promises (module docstring).

    ``shield_config`` (default ``setup.config``) is what the shield is told; the world obeys
    ``setup.config``. ``emergency_check``: the probability of also checking
    ``emergency_action(...).verified`` at a step after a PSA step where ``safe_actions`` is
    non-empty (it is always checked where the ego uses it or no action is safe).
    """
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}")
    cfg = setup.config
    scfg = shield_config or cfg
    rng = rng if rng is not None else np.random.default_rng(0)
    world = world if world is not None else ExactWorld()
    shield = shield if shield is not None else InstalledShield()
    dt = cfg.dt
    n_steps = min(max_steps, max(1, math.ceil(horizon / dt)))
    policy = policy if policy is not None else random_policy(rng, n_steps)
    scene0 = setup.scene
    zones = scene0.zones
    lanes = {ln.id: ln for ln in scene0.lanes}
    zone_of_lane = {z.lane: i for i, z in enumerate(zones)}
    kw = cfg.k
    result = RunResult(mode)

    tracked = mode == "tracked"
    tracker = Tracker(scfg) if tracked else None
    vehs: list[_Veh] = []
    for spec in setup.vehicles:
        if tracked:  # H strictly: every speed within its lane's v_max (the tracker cuts there)
            lane_v_max = lanes[spec.lane].v_max
            spec = replace(spec, v=min(spec.v, lane_v_max), v_cap=lane_v_max)
            if spec.box is not None and not spec.box[2] <= spec.v:
                result.discarded = True  # the first box holds no speed within H
                return result
        vh = _Veh(spec, spec.x, spec.v, active=spec.spawn <= 0.0 and not spec.ghost)
        if not spec.ghost:
            vh.seen = True
            vh.box = spec.box
            if vh.x >= 0.0:
                vh.t_arr = -INF
            zt = setup.zones[zone_of_lane[spec.lane]]
            if vh.x > zt.length + spec.length:
                vh.t_left = -INF
        vehs.append(vh)
    front = setup.front
    fx = front.gap if front is not None else 0.0  # absolute position of the front vehicle's rear
    fv = front.v if front is not None else 0.0
    fbox: tuple[float, float, float, float] | None = None
    if front is not None and front.box is not None:
        fbox = front.box  # absolute coordinates at t = 0 (the ego front is at 0)

    ego = scene0.ego
    S = 0.0
    t = 0.0
    ego_steps: list[EgoStep] = []
    t_enter = [INF] * len(zones)
    t_exit = [INF] * len(zones)
    for i, z in enumerate(zones):
        if z.enter < 0.0:
            t_enter[i] = -INF
        if z.exit <= 0.0:
            t_exit[i] = -INF
    front_min: list[tuple[float, float]] = []  # per step: (smallest true gap, when)
    vis_prev = {lid: ln.visible_until for lid, ln in lanes.items()}
    prev_verified = False
    pss0 = False

    def vis_at(lane_id: LaneId) -> float:
        ln = lanes[lane_id]
        if not math.isfinite(ln.visible_until):
            return INF
        return ln.visible_until + setup.zones[zone_of_lane[lane_id]].vis_gain * S

    occlusion = _Occlusions(rng) if tracked else None
    measured: Scene | None = None
    prev_jerk: float | None = None
    for k in range(n_steps):
        # ---- observation ----
        if tracked:
            assert tracker is not None and occlusion is not None
            if k == 0:
                measured = _with_ids(scene0, vehs, front is not None)
                occlusion.first(measured, vehs)
            else:
                measured = occlusion.observe(setup, vehs, S, ego, fx, fv, front, vis_at, rng, kw, k)
            if occlusion.premise_broken and result.premise_broken_at is None:
                result.premise_broken_at = k
            obs = tracker.update(measured, prev_jerk)
            result.inconsistencies = tracker.inconsistencies
            result.hidden_tracks += len(tracker.hidden)
        elif k == 0:
            obs = scene0
        else:
            obs = _observe(setup, mode, vehs, S, ego, fx, fv, fbox, front, vis_at, vis_prev, rng, kw, cfg)
        for lid in lanes:
            vis_prev[lid] = vis_at(lid)
        # ---- decision ----
        safe = shield.safe_actions(obs, scfg)
        if len(safe) < len(scfg.actions):
            result.restricted_steps += 1
        use_emergency = k >= policy.switch or not safe
        if k == 0:
            if setup.first_jerk is not None:
                use_emergency = False
                if setup.first_jerk not in safe:
                    result.discarded = True
                    return result
            pss0 = shield.is_safe_state(obs, scfg)
            if not pss0 and not safe:
                result.discarded = True  # the run must start in PSS (or with a PSA action)
                return result
        # After a PSA step the state is PSS (item 1), so a PSA jerk must exist (item 2).
        must_check = (prev_verified if k > 0 else pss0) and mode != "noisy"
        must_check = must_check and result.premise_broken_at is None
        em = None
        if use_emergency or (must_check and rng.random() < emergency_check):
            em = shield.emergency_action(obs, scfg)
            if must_check and not em.verified:
                result.unverified_after_psa += 1
                what = "after a PSA step" if k > 0 else "in the initial PSS state"
                result.violations.append(
                    Violation(
                        "unverified_emergency",
                        t,
                        k,
                        f"emergency_action not verified {what} (safe_actions={list(safe)})",
                    )
                )
        if k == 0 and setup.first_jerk is not None:
            jerk, verified = setup.first_jerk, True
        elif not use_emergency:
            jerk, verified = _choose(policy.style, safe, rng), True
        else:
            assert em is not None
            jerk, verified = float(em.jerk), bool(em.verified)
        if not verified:
            result.unverified_steps += 1
        result.steps.append(StepRecord(obs, jerk, verified, tuple(safe), measured))
        prev_jerk = jerk
        # ---- world step ----
        traj = ego_trajectory(ego, [jerk], dt, cfg)
        dist, ego_next = advance_ego(ego, jerk, dt, cfg)
        es = EgoStep(t, S, traj)
        ego_steps.append(es)
        t1 = t + dt
        for i, z in enumerate(zones):
            if t_enter[i] == INF:
                te = world.ego_first_reach(es, z.enter)
                # the ego is in the zone once its front is past the entry
                if te < INF and es.position(t1) > z.enter:
                    t_enter[i] = te
            if t_exit[i] == INF:
                t_exit[i] = world.ego_first_reach(es, z.exit)
        for vh in vehs:
            spec = vh.spec
            if not vh.active:
                if spec.spawn < t1 and spec.ghost:
                    t_s = max(spec.spawn, t)
                    vis = vis_at(spec.lane)
                    if not math.isfinite(vis):
                        vh.removed = True
                        continue
                    vh.active = True
                    vh.x = -max(vis, 0.0)
                    vh.v = spec.v
                    if vh.x >= 0.0:
                        vh.t_arr = t_s
                    t_from = t_s
                else:
                    continue
            else:
                t_from = t
            zi = zone_of_lane[spec.lane]
            zt = setup.zones[zi]
            ctx = StepContext(
                t_from,
                t1,
                S,
                ego.v,
                zones[zi].enter,
                zones[zi].exit,
                zt.length,
                cfg.other_a_max,
                30.0,
                spec.v_cap,
                rng=rng,
            )
            plan = spec.behaviour.plan(vh.x, vh.v, ctx)
            mot = world.drive(vh.x, vh.v, spec.v_cap, plan, t_from, t1)
            if vh.t_arr == INF:
                vh.t_arr = world.first_reach(mot, 0.0)
            if vh.t_left == INF:
                tl = world.first_reach(mot, zt.length + spec.length)
                if tl < INF and mot.position(t1) > zt.length + spec.length:
                    vh.t_left = tl
            vh.x, vh.v = mot.position(t1), mot.speed(t1)
        if front is not None:
            ctx = StepContext(
                t,
                t1,
                S,
                ego.v,
                math.nan,
                math.nan,
                math.nan,
                FRONT_MAX_ACCEL,
                cfg.front_b_max,
                INF,
                front_gap=fx - S,
                rng=rng,
            )
            plan = front.behaviour.plan(fx, fv, ctx)
            plan = [(ts, max(a, -cfg.front_b_max)) for ts, a in plan]  # H: braking <= front_b_max
            fm = world.drive(fx, fv, INF, plan, t, t1)
            front_min.append(world.min_gap(fm, es))
            fx, fv = fm.position(t1), fm.speed(t1)
            if fbox is not None and mode == "box":
                fbox = _advance_front_box(fbox, cfg, rng, fx, fv)
        if mode == "box":
            for vh in vehs:
                if vh.active and vh.box is not None and not vh.removed:
                    vh.box = _advance_track_box(vh.box, vh, lanes[vh.spec.lane].v_max, cfg, rng)
        prev_verified = verified
        ego = ego_next
        S += dist
        t = t1
        if all(te < INF for te in t_exit) and (front is None or t >= 6.0):
            last_exit = max([x for x in t_exit if x > -INF] + [0.0])
            if t >= last_exit + cfg.sg_t + dt:
                break
    _check_run(result, setup, vehs, zones, t_enter, t_exit, ego_steps, front_min, cfg, world, t)
    return result


def _choose(style: str, safe: Sequence[float], rng: np.random.Generator) -> float:
    if style == "max":
        return float(max(safe))
    if style == "min":
        return float(min(safe))
    return float(safe[int(rng.integers(len(safe)))])


def _advance_track_box(
    box: tuple[float, float, float, float], vh: _Veh, lane_v_max: float, cfg: Config, rng: np.random.Generator
) -> tuple[float, float, float, float]:
    """The set the box can reach in one step under H, intersected with a random box around
    the truth (and always containing it)."""
    d_lo, d_hi, v_lo, v_hi = box
    cap = max(lane_v_max, v_hi)
    reach = (
        d_lo - _max_distance(v_hi, cfg.other_a_max, cap, cfg.dt),
        d_hi,
        0.0,
        min(cap, v_hi + cfg.other_a_max * cfg.dt),
    )
    return _shrink(reach, -vh.x, vh.v, rng, (1.5, 1.5, 1.0, 1.0))


def _advance_front_box(
    box: tuple[float, float, float, float], cfg: Config, rng: np.random.Generator, fx: float, fv: float
) -> tuple[float, float, float, float]:
    x_lo, x_hi, u_lo, u_hi = box
    b = cfg.front_b_max
    reach = (x_lo + _min_distance(u_lo, b, cfg.dt), INF, max(0.0, u_lo - b * cfg.dt), INF)
    return _shrink(reach, fx, fv, rng, (1.5, 1.5, 1.0, 1.0))


def _shrink(
    reach: tuple[float, float, float, float],
    x: float,
    v: float,
    rng: np.random.Generator,
    widths: tuple[float, float, float, float],
) -> tuple[float, float, float, float]:
    def w(i: int) -> float:
        r = rng.random()
        return 0.0 if r < 0.3 else INF if r < 0.4 else float(rng.uniform(0.0, widths[i]))

    lo_x = min(x, max(reach[0], x - w(0)))
    hi_x = max(x, min(reach[1], x + w(1)))
    lo_v = min(v, max(reach[2], v - w(2)))
    hi_v = max(v, min(reach[3], v + w(3)))
    if not math.isfinite(hi_x):
        hi_x = x + widths[1]
    if not math.isfinite(hi_v):
        hi_v = v + widths[3]
    return lo_x, hi_x, max(0.0, lo_v), hi_v


def _trunc_normal(rng: np.random.Generator, sigma: float, k: float) -> float:
    if sigma <= 0.0:
        return 0.0
    r = rng.random()
    if r < 0.15:
        return k * sigma
    if r < 0.3:
        return -k * sigma
    while True:
        z = float(rng.standard_normal())
        if abs(z) <= k:
            return z * sigma


def _observe(
    setup: WorldSetup,
    mode: str,
    vehs: list[_Veh],
    S: float,
    ego: Ego,
    fx: float,
    fv: float,
    fbox: tuple[float, float, float, float] | None,
    front: FrontTruth | None,
    vis_at: Callable[[LaneId], float],
    vis_prev: dict[LaneId, float],
    rng: np.random.Generator,
    kw: float,
    cfg: Config,
) -> Scene:
    scene0 = setup.scene
    zones = tuple(Zone(z.enter - S, z.exit - S, z.lane, z.length_on_lane) for z in scene0.zones)
    lanes = []
    for zi in range(len(scene0.zones)):
        ln = scene0.lane_of(zi)
        zt = setup.zones[zi]
        vis = vis_at(ln.id)
        tracks: list[Track] = []
        for vh in vehs:
            spec = vh.spec
            if spec.lane != ln.id or not vh.active or vh.removed:
                continue
            if not vh.seen and -vh.x <= vis:
                vh.seen = True
                if mode == "box":
                    vh.box = _new_box(vh, vis_prev[ln.id], ln.v_max, cfg, rng)
            if not vh.seen:
                continue
            if _left_for_good(vh, zt):
                vh.removed = True  # the caller removes tracks that have left
                continue
            length = spec.length if spec.length_known else None
            if mode == "box" and vh.box is not None:
                tracks.append(Track.from_bounds(*vh.box, length=length))
            elif mode == "noisy" and (spec.sigma_d > 0.0 or spec.sigma_v > 0.0):
                d_m, v_m = _measured(vh, rng, kw)
                tracks.append(Track(d_m, v_m, spec.sigma_d, spec.sigma_v, length))
            else:
                tracks.append(Track(-vh.x, vh.v, 0.0, 0.0, length))
        lanes.append(Lane(ln.id, ln.v_max, vis, tuple(tracks)))
    fo = None
    if front is not None:
        if mode == "box" and fbox is not None and kw > 0.0:
            x_lo, x_hi, u_lo, u_hi = fbox
            fo = FrontVehicle(
                0.5 * (x_lo + x_hi) - S,
                0.5 * (u_lo + u_hi),
                (x_hi - x_lo) / (2.0 * kw),
                (u_hi - u_lo) / (2.0 * kw),
            )
        elif mode == "noisy" and (front.sigma_d > 0.0 or front.sigma_v > 0.0):
            fo = FrontVehicle(
                fx - S + _trunc_normal(rng, front.sigma_d, kw),
                fv + _trunc_normal(rng, front.sigma_v, kw),
                front.sigma_d,
                front.sigma_v,
            )
        else:
            fo = FrontVehicle(fx - S, fv, 0.0, 0.0)
    return Scene(ego, zones, tuple(lanes), fo)


def _with_ids(scene: Scene, vehs: list[_Veh], has_front: bool) -> Scene:
    """``scene`` (the first observation) with every track named by its vehicle's index in
    ``vehs`` and the front vehicle named ``FRONT_ID``: the ids of mode ``"tracked"``."""
    ids = {(vh.spec.lane, vh.spec.track): i for i, vh in enumerate(vehs) if vh.spec.track is not None}
    lanes = tuple(
        replace(ln, tracks=tuple(replace(t, id=ids[(ln.id, m)]) for m, t in enumerate(ln.tracks)))
        for ln in scene.lanes
    )
    front = replace(scene.front, id=FRONT_ID) if has_front and scene.front is not None else scene.front
    return replace(scene, lanes=lanes, front=front)


class _Occlusions:
    """Mode ``"tracked"``: what each step measures. Fresh truncated-normal k-sigma noise on
    every track and on the front vehicle (sometimes not measured at all); the visibility of a
    lane is its own, or, for 1-12 steps, an occlusion that ends just before a vehicle seen on
    it (hiding it and everything beyond) and then comes back. Keeps the premise of the
    tracker's promise: :attr:`premise_broken` once a vehicle is first seen on a lane while
    another vehicle seen on it before is hidden (and not surely gone)."""

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng
        self.active: dict[LaneId, tuple[float, int]] = {}  # occlusion level [m], its last step
        self.ever: dict[LaneId, set[int]] = {}  # vehicles reported on each lane so far
        self.now: dict[LaneId, set[int]] = {}  # reported at the latest step
        self.last_hi: dict[int, float] = {}  # the upper end of each vehicle's last measured box
        self.premise_broken = False

    def first(self, scene: Scene, vehs: list[_Veh]) -> None:
        for ln in scene.lanes:
            ids = {int(t.id) for t in ln.tracks if isinstance(t.id, int)}
            self.ever[ln.id] = set(ids)
            self.now[ln.id] = set(ids)
            for t in ln.tracks:
                if isinstance(t.id, int):
                    self.last_hi[t.id] = t.bounds[1] if t.bounds is not None else t.d + 10.0 * t.sigma_d

    def visibility(self, lane_id: LaneId, base: float, vehs: list[_Veh], k: int) -> float:
        occ = self.active.get(lane_id)
        if occ is not None and k > occ[1]:
            del self.active[lane_id]
            occ = None
        if occ is None and self.rng.random() < OCCLUSION_START:
            now = self.now.get(lane_id, ())
            seen = [-vehs[i].x for i in now if 0.05 < -vehs[i].x <= base and not vehs[i].removed]
            if seen:
                d_v = float(seen[int(self.rng.integers(len(seen)))])
                level = float(self.rng.uniform(max(0.0, d_v - 6.0), d_v - 0.05))
                occ = (level, k + int(self.rng.integers(1, 13)) - 1)
                self.active[lane_id] = occ
        return base if occ is None or occ[0] >= base else occ[0]

    def observe(
        self,
        setup: WorldSetup,
        vehs: list[_Veh],
        S: float,
        ego: Ego,
        fx: float,
        fv: float,
        front: FrontTruth | None,
        vis_at: Callable[[LaneId], float],
        rng: np.random.Generator,
        kw: float,
        k: int,
    ) -> Scene:
        scene0 = setup.scene
        zones = tuple(Zone(z.enter - S, z.exit - S, z.lane, z.length_on_lane) for z in scene0.zones)
        lanes = []
        for zi in range(len(scene0.zones)):
            ln = scene0.lane_of(zi)
            zt = setup.zones[zi]
            vis = self.visibility(ln.id, vis_at(ln.id), vehs, k)
            tracks: list[Track] = []
            reported: set[int] = set()
            for i, vh in enumerate(vehs):
                spec = vh.spec
                if spec.lane != ln.id or not vh.active or vh.removed:
                    continue
                if _left_for_good(vh, zt):
                    vh.removed = True  # the caller removes tracks that have left
                    continue
                if -vh.x > vis:
                    continue  # hidden
                d_m, v_m = _measured(vh, rng, kw)
                length = spec.length if spec.length_known else None
                tracks.append(Track(d_m, v_m, spec.sigma_d, spec.sigma_v, length, id=i))
                reported.add(i)
                self.last_hi[i] = d_m + kw * spec.sigma_d
            ever = self.ever.setdefault(ln.id, set())
            if reported - ever:
                hidden = [i for i in ever - reported if not (vehs[i].removed and self.last_hi[i] < vis)]
                if hidden:
                    self.premise_broken = True
            ever |= reported
            self.now[ln.id] = reported
            lanes.append(Lane(ln.id, ln.v_max, vis, tuple(tracks)))
        fo = None
        if front is not None and rng.random() >= FRONT_DROPOUT:
            fo = FrontVehicle(
                fx - S + _trunc_normal(rng, front.sigma_d, kw),
                fv + _trunc_normal(rng, front.sigma_v, kw),
                front.sigma_d,
                front.sigma_v,
                id=FRONT_ID,
            )
        return Scene(ego, zones, tuple(lanes), fo)


def _left_for_good(vh: _Veh, zt: ZoneTruth) -> bool:
    """Whether a vehicle is no longer reported: its rear is past its zone and a length is
    missing to let the shield see it (the shield would hold it inside), or it is beyond
    ``SPAWN_BEHIND`` past the zone."""
    past = vh.x - (zt.length + vh.spec.length)
    return (past > 0.0 and not (vh.spec.length_known and zt.length_known)) or past > SPAWN_BEHIND


def _measured(vh: _Veh, rng: np.random.Generator, kw: float) -> tuple[float, float]:
    """A noisy measurement ``(d, v)`` [m, m/s] of a vehicle: truncated normal errors (at ``kw``
    sigma) on the distance to its zone entry, then on its speed (this order: the draws are the
    campaign's random stream)."""
    return -vh.x + _trunc_normal(rng, vh.spec.sigma_d, kw), vh.v + _trunc_normal(rng, vh.spec.sigma_v, kw)


def _new_box(
    vh: _Veh, vis_prev: float, v_max: float, cfg: Config, rng: np.random.Generator
) -> tuple[float, float, float, float]:
    """A first box for a newly seen vehicle: it was hidden (beyond ``vis_prev``) a step ago."""
    reach = (vis_prev - v_max * cfg.dt, INF, 0.0, v_max)
    return _shrink(reach, -vh.x, vh.v, rng, (1.0, 1.0, 0.5, 0.5))


def _check_run(
    result: RunResult,
    setup: WorldSetup,
    vehs: list[_Veh],
    zones: Sequence[Zone],
    t_enter: list[float],
    t_exit: list[float],
    ego_steps: list[EgoStep],
    front_min: list[tuple[float, float]],
    cfg: Config,
    world: World,
    t_end: float,
) -> None:
    dt = cfg.dt
    noisy = result.mode == "noisy"
    broken = result.premise_broken_at

    def lenient(k: int) -> bool:
        """Judged like a noisy run: the noisy mode, or a tracked run past a broken premise."""
        return noisy or (broken is not None and k >= broken)

    def step_of(t: float) -> int:
        if t <= 0.0:
            return 0
        return min(int(t / dt + 1e-9), len(result.steps) - 1)

    def ego_at(t: float) -> float:
        if t <= 0.0:
            return 0.0
        for es in ego_steps:
            if t <= es.t1:
                return es.position(t)
        return ego_steps[-1].position(ego_steps[-1].t1)

    def ego_reach(level: float) -> float:
        for es in ego_steps:
            r = world.ego_first_reach(es, level)
            if r < INF:
                return r
        return INF

    def collision(kind: str, when: float, detail: str, k: int | None = None) -> None:
        result.collisions += 1
        k = step_of(when) if k is None else k
        if result.steps[k].verified:
            result.collisions_after_verified += 1
            result.violations.append(Violation(kind, when, k, detail))
        else:
            result.collisions_after_unverified += 1
            if not lenient(k):
                result.violations.append(Violation(kind, when, k, detail))

    zone_of_lane = {z.lane: i for i, z in enumerate(zones)}
    for vh in vehs:
        if not vh.active:
            continue  # a ghost that never appeared
        spec = vh.spec
        zi = zone_of_lane[spec.lane]
        z = zones[zi]
        ta, tl = vh.t_arr, vh.t_left
        te, tx = t_enter[zi], t_exit[zi]
        if ta == INF or tl == -INF or tx == -INF:
            continue  # never arrived, gone before t = 0, or a zone the ego cleared before t = 0
        who = f"{'ghost' if spec.ghost else 'track ' + str(spec.track)} on lane {spec.lane!r}"
        on = max(te, ta)
        if on < min(tx, tl) and on <= t_end:
            collision(
                "collision_zone",
                max(on, 0.0),
                f"{who} and the ego are both in zone {zi} from t={max(on, 0.0):.4f} s",
            )
            continue
        if noisy:
            continue
        if te <= ta:
            if not ta > tx + cfg.sg_t and not lenient(step_of(ta)):
                result.violations.append(
                    Violation(
                        "headway",
                        ta,
                        step_of(ta),
                        f"{who} reaches zone {zi} at t={ta:.4f} s, {ta - tx:+.4f} s after the ego left it "
                        f"(needs more than sg_t={cfg.sg_t})",
                    )
                )
        else:
            limit = z.enter - cfg.sg_d
            t_close = max(ego_reach(limit), ta, 0.0)
            approached = ego_at(min(tl, t_end)) >= limit
            if t_close < min(tl, t_end + dt) and approached and not lenient(step_of(t_close)):
                result.violations.append(
                    Violation(
                        "blocked_zone",
                        t_close,
                        step_of(t_close),
                        f"{who} is in zone {zi} (since t={ta:.4f} s) while the ego front comes within "
                        f"{z.enter - ego_at(min(tl, t_end)):.4f} m of its entry "
                        f"(needs more than sg_d={cfg.sg_d})",
                    )
                )
    for k, (g, when) in enumerate(front_min):
        if g <= 0.0:
            collision(
                "collision_front",
                when,
                f"the ego touches the front vehicle at t={when:.4f} s (gap {g:.4f} m)",
                k,
            )
            break
        if not lenient(k) and not g > cfg.sg_d:
            result.violations.append(
                Violation(
                    "front_gap",
                    when,
                    k,
                    f"the front gap falls to {g:.4f} m at t={when:.4f} s (needs more than sg_d={cfg.sg_d})",
                )
            )
            break


# ======================================================================================
# Campaigns.


@dataclass
class Counterexample:
    """The first violation of a run, with everything needed to reproduce it.

    The decisive step is the one in which the violation happens; for an unverified emergency
    it is the PSA step before (its jerk was declared PSA, yet the state it led to, ``after``,
    has no PSA jerk)."""

    kind: str
    detail: str
    time: float
    step: int
    scene: Scene  # the observation of the decisive decision step
    jerk: float  # the jerk the ego took there (PSA when ``verified``)
    verified: bool
    previous: tuple[Scene, float] | None  # the step before it, (scene, jerk)
    initial: Scene
    config: Config
    shield_config: Config
    mode: str
    policy: dict[str, Any]
    world: dict[str, Any]
    jerks: list[float]
    seed: int | None = None
    index: int | None = None
    after: Scene | None = None  # unverified emergencies: the state without a PSA jerk
    # mode "tracked": every measurement up to the failing state, with the jerk executed before it
    measurements: list[tuple[Scene, float | None]] | None = None
    premise_broken_at: int | None = None  # mode "tracked": the step its premise broke, if it did

    def to_dict(self) -> dict[str, Any]:
        """The record ``fuzz --out`` writes and ``check`` reads. Mode ``"tracked"``:
        ``{"config": the shield's config, "steps": [{"scene": measurement, "executed_jerk":
        jerk}, ...]}`` up to the failing state (replayed through a ``shield.Tracker``, its last
        tracked scene is that state), plus the metadata below; other modes: the decisive
        scene, the step before it and the state after it."""
        if self.measurements is not None:
            return {
                "config": self.shield_config.to_dict(),
                "steps": [{"scene": sc.to_dict(), "executed_jerk": j} for sc, j in self.measurements],
                "kind": self.kind,
                "detail": self.detail,
                "time": _json_num(self.time),
                "step": self.step,
                "jerk": self.jerk,
                "verified": self.verified,
                "mode": self.mode,
                "premise_broken_at": self.premise_broken_at,
                "world_config": self.config.to_dict(),
                "policy": self.policy,
                "world": _jsonable(self.world),
                "jerks": self.jerks,
                "seed": self.seed,
                "index": self.index,
            }
        return {
            "after": None if self.after is None else self.after.to_dict(),
            "kind": self.kind,
            "detail": self.detail,
            "time": _json_num(self.time),
            "step": self.step,
            "jerk": self.jerk,
            "verified": self.verified,
            "scene": self.scene.to_dict(),
            "previous": None
            if self.previous is None
            else {"scene": self.previous[0].to_dict(), "jerk": self.previous[1]},
            "initial_scene": self.initial.to_dict(),
            "config": self.config.to_dict(),
            "shield_config": self.shield_config.to_dict(),
            "mode": self.mode,
            "policy": self.policy,
            "world": _jsonable(self.world),
            "jerks": self.jerks,
            "seed": self.seed,
            "index": self.index,
        }


def counterexample_of(
    result: RunResult,
    setup: WorldSetup,
    shield_config: Config,
    policy: EgoPolicy,
    seed: int | None = None,
    index: int | None = None,
) -> Counterexample | None:
    if not result.violations:
        return None
    v = min(result.violations, key=lambda x: (x.step, x.time))
    k = v.step
    after = None
    if v.kind == "unverified_emergency" and k > 0:
        after = result.steps[k].scene
        k -= 1
    rec = result.steps[k]
    prev = (result.steps[k - 1].scene, result.steps[k - 1].jerk) if k > 0 else None
    measurements = None
    if result.mode == "tracked":
        last = min(v.step, len(result.steps) - 1)
        measurements = []
        for i, st in enumerate(result.steps[: last + 1]):
            assert st.measured is not None
            measurements.append((st.measured, None if i == 0 else result.steps[i - 1].jerk))
    return Counterexample(
        v.kind,
        v.detail,
        v.time,
        k,
        rec.scene,
        rec.jerk,
        rec.verified,
        prev,
        setup.scene,
        setup.config,
        shield_config,
        result.mode,
        policy.describe(),
        setup.describe(),
        [s.jerk for s in result.steps],
        seed,
        index,
        after,
        measurements,
        result.premise_broken_at,
    )


def tracked_record(data: Any) -> tuple[Config, list[tuple[Scene, float | None]]]:
    """The config and the steps ``(measurement, executed jerk)`` of a tracked record (the
    ``{"config": ..., "steps": [{"scene": ..., "executed_jerk": ...}, ...]}`` that
    ``fuzz --noise fresh --out`` writes); errors name the place (``steps[3].scene.ego.v``)."""
    if not isinstance(data, dict) or "steps" not in data or "config" not in data:
        raise ShieldInputError("record", 'expected {"config": ..., "steps": [...]}')
    config = Config.from_dict(data["config"])
    steps_in = data["steps"]
    if not isinstance(steps_in, list) or not steps_in:
        raise ShieldInputError("steps", "expected a non-empty JSON array")
    steps: list[tuple[Scene, float | None]] = []
    for i, st in enumerate(steps_in):
        where = f"steps[{i}]"
        if not isinstance(st, dict) or set(st) != {"scene", "executed_jerk"}:
            raise ShieldInputError(where, 'expected {"scene": ..., "executed_jerk": ...}')
        try:
            scene = Scene.from_dict(st["scene"])
        except ShieldInputError as exc:
            raise exc.at(f"{where}.scene") from None
        j = st["executed_jerk"]
        steps.append((scene, None if j is None else read_jerk(j, f"{where}.executed_jerk")))
    return config, steps


def replay_tracked(
    config: Config, steps: Sequence[tuple[Scene, float | None]]
) -> tuple[Tracker, list[Scene]]:
    """The tracker and its tracked scenes after feeding it ``steps`` (measurement, executed
    jerk) in order (a tracked record's replay)."""
    tracker = Tracker(config)
    return tracker, [tracker.update(scene, jerk) for scene, jerk in steps]


@dataclass
class CampaignStats:
    scenes: int = 0  # runs that started in PSS (scenes tried)
    discarded: int = 0  # scenes that did not start in PSS (or had no boundary)
    boundary_scenes: int = 0
    decisions: int = 0
    collisions: int = 0  # in the consistent modes (exact, box)
    margin_violations: int = 0
    unverified_emergencies: int = 0  # after a PSA step, in the consistent modes
    noisy_runs: int = 0
    noisy_collisions: int = 0
    noisy_collisions_after_verified: int = 0
    noisy_unverified_steps: int = 0  # interference: steps without a PSA jerk (noisy mode)
    noisy_decisions: int = 0
    restricted_steps: int = 0
    tracked_runs: int = 0  # fresh noise through a shield.Tracker (fuzz --noise fresh)
    tracked_decisions: int = 0
    tracked_unverified_steps: int = 0  # steps whose jerk was not PSA (after a broken premise)
    tracked_premise_broken: int = 0  # runs in which a vehicle was first seen while one was hidden
    tracked_inconsistencies: int = 0  # boxes the tracker returned as a hull (the world broke H)
    tracked_hidden_tracks: int = 0  # hidden tracks over all tracked steps
    failed_runs: int = 0
    by_kind: dict[str, int] = field(default_factory=dict)
    seconds: float = 0.0

    def add(self, r: RunResult, boundary: bool) -> None:
        if r.discarded:
            self.discarded += 1
            return
        self.scenes += 1
        self.boundary_scenes += int(boundary)
        self.decisions += r.decisions
        self.restricted_steps += r.restricted_steps
        if r.mode == "noisy":
            self.noisy_runs += 1
            self.noisy_decisions += r.decisions
            self.noisy_collisions += r.collisions
            self.noisy_collisions_after_verified += r.collisions_after_verified
            self.noisy_unverified_steps += r.unverified_steps
        else:
            if r.mode == "tracked":
                self.tracked_runs += 1
                self.tracked_decisions += r.decisions
                self.tracked_unverified_steps += r.unverified_steps
                self.tracked_premise_broken += int(r.premise_broken_at is not None)
                self.tracked_inconsistencies += r.inconsistencies
                self.tracked_hidden_tracks += r.hidden_tracks
            self.collisions += r.collisions
            self.unverified_emergencies += r.unverified_after_psa
            self.margin_violations += sum(
                v.kind in ("headway", "blocked_zone", "front_gap") for v in r.violations
            )
        for v in r.violations:
            self.by_kind[v.kind] = self.by_kind.get(v.kind, 0) + 1
        self.failed_runs += int(r.failed)

    @property
    def ok(self) -> bool:
        return self.failed_runs == 0

    def merge(self, other: CampaignStats) -> None:
        """Add another (disjoint) campaign's figures to these (``seconds``: the longer)."""
        for name, value in other.__dict__.items():
            if name == "by_kind":
                for kind, n in value.items():
                    self.by_kind[kind] = self.by_kind.get(kind, 0) + n
            elif name == "seconds":
                self.seconds = max(self.seconds, value)
            else:
                setattr(self, name, getattr(self, name) + value)

    def to_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)

    def summary(self) -> str:
        lines = [
            f"scenes tried:              {self.scenes} ({self.boundary_scenes} on the shield's boundary, "
            f"{self.discarded} discarded)",
            f"decisions checked:         {self.decisions}",
            f"collisions:                {self.collisions}",
            f"margin violations:         {self.margin_violations}",
            f"unverified emergencies:    {self.unverified_emergencies}",
            f"noisy re-observation:      {self.noisy_runs} runs, {self.noisy_decisions} decisions, "
            f"{self.noisy_unverified_steps} unverified steps (interference), {self.noisy_collisions} "
            f"collisions ({self.noisy_collisions_after_verified} after a verified step)",
            f"fresh noise, tracked:      {self.tracked_runs} runs, {self.tracked_decisions} decisions, "
            f"{self.tracked_hidden_tracks} hidden tracks, {self.tracked_unverified_steps} unverified steps, "
            f"{self.tracked_premise_broken} runs broke the tracker's premise, "
            f"{self.tracked_inconsistencies} inconsistent boxes",
            f"failed runs:               {self.failed_runs} {self.by_kind if self.by_kind else ''}",
            f"time:                      {self.seconds:.1f} s",
        ]
        return "\n".join(lines)


@dataclass
class CampaignResult:
    stats: CampaignStats
    counterexamples: list[Counterexample]

    @property
    def first(self) -> Counterexample | None:
        return self.counterexamples[0] if self.counterexamples else None


KINDS = ("random", "boundary", "noisy")


@dataclass
class Case:
    """One scene of a campaign: its set-up, mode and ego policy."""

    setup: WorldSetup | None
    mode: str
    policy: EgoPolicy
    kind: str
    shield_config: Config
    rng: np.random.Generator
    horizon: float


def make_case(
    seed: int,
    index: int,
    *,
    kinds: Sequence[tuple[str, float]] = (("random", 0.45), ("boundary", 0.4), ("noisy", 0.15)),
    config: Config | None = None,
    shield_config: Callable[[Config], Config] | None = None,
    horizon: float = 12.0,
    modes: Sequence[str] = ("exact", "box"),
    scene_fn: Callable[[np.random.Generator, Config], Scene] | None = None,
) -> Case:
    """Scene ``index`` of the campaign with ``seed`` (deterministic). ``scene_fn(rng,
    config)`` replaces :func:`random_scene` as the source of scenes."""
    rng = np.random.default_rng([seed, index])
    names = [k for k, _ in kinds]
    weights = np.array([w for _, w in kinds], dtype=float)
    kind = names[int(rng.choice(len(names), p=weights / weights.sum()))]
    cfg = config if config is not None else random_config(rng)
    scfg = shield_config(cfg) if shield_config is not None else cfg
    n_steps = math.ceil(horizon / cfg.dt)
    policy = random_policy(rng, n_steps)
    if kind == "boundary":
        setup = boundary_setup(rng, cfg, scfg, horizon=horizon, scene_fn=scene_fn)
        mode = modes[int(rng.integers(len(modes)))]
    else:
        scene = (scene_fn or random_scene)(rng, cfg)
        setup = setup_from_scene(scene, cfg, rng, horizon=horizon)
        mode = "noisy" if kind == "noisy" else modes[int(rng.integers(len(modes)))]
    return Case(setup, mode, policy, kind, scfg, rng, horizon)


def run_case(case: Case, world: World | None = None, shield: ShieldAPI | None = None) -> RunResult:
    if case.setup is None:
        r = RunResult(case.mode)
        r.discarded = True
        return r
    return run_setup(
        case.setup,
        mode=case.mode,
        policy=case.policy,
        rng=case.rng,
        world=world,
        shield=shield,
        shield_config=case.shield_config,
        horizon=case.horizon,
    )


def replay(seed: int, index: int, **kwargs: Any) -> tuple[Case, RunResult]:
    """Re-run scene ``index`` of the campaign with ``seed`` (same keyword knobs as
    :func:`run_campaign`'s case generation)."""
    world = kwargs.pop("world", None)
    case = make_case(seed, index, **kwargs)
    return case, run_case(case, world)


def run_campaign(
    seed: int = 0,
    *,
    budget: float | None = None,
    max_scenes: int | None = None,
    kinds: Sequence[tuple[str, float]] = (("random", 0.45), ("boundary", 0.4), ("noisy", 0.15)),
    config: Config | None = None,
    shield_config: Callable[[Config], Config] | None = None,
    world: World | None = None,
    shield: ShieldAPI | None = None,
    stop_at_first: bool = False,
    horizon: float = 12.0,
    modes: Sequence[str] = ("exact", "box"),
    progress: Callable[[CampaignStats], None] | None = None,
    scene_fn: Callable[[np.random.Generator, Config], Scene] | None = None,
    start: int = 0,
    stride: int = 1,
) -> CampaignResult:
    """Run scenes ``0, 1, ...`` until ``budget`` seconds or ``max_scenes`` scenes (tried or
    discarded) have passed, or the first counterexample with ``stop_at_first``.

    ``kinds``: weights of the random closed-loop, boundary and noisy re-observation runs.
    ``config``: a fixed world config (default: :func:`random_config` per scene).
    ``shield_config``: maps the world's config to the one the shield is told (deliberately
    wrong ones are how a test checks the campaign catches a broken shield).
    ``start``, ``stride``: run scenes ``start, start + stride, ...`` only (``max_scenes``
    counts those), to split one campaign over processes.
    """
    if budget is None and max_scenes is None:
        raise ValueError("give a budget (seconds) or max_scenes")
    stats = CampaignStats()
    found: list[Counterexample] = []
    t_start = time.monotonic()
    for n, index in enumerate(_count(start, stride)):
        if max_scenes is not None and n >= max_scenes:
            break
        if budget is not None and time.monotonic() - t_start >= budget:
            break
        case = make_case(
            seed,
            index,
            kinds=kinds,
            config=config,
            shield_config=shield_config,
            horizon=horizon,
            modes=modes,
            scene_fn=scene_fn,
        )
        r = run_case(case, world, shield)
        stats.add(r, case.kind == "boundary")
        if r.failed and case.setup is not None:
            cex = counterexample_of(r, case.setup, case.shield_config, case.policy, seed, index)
            if cex is not None:
                found.append(cex)
        stats.seconds = time.monotonic() - t_start
        if progress is not None:
            progress(stats)
        if found and stop_at_first:
            break
    stats.seconds = time.monotonic() - t_start
    return CampaignResult(stats, found)


def campaign_worker(kwargs: dict[str, Any]) -> CampaignResult:
    """``run_campaign(**kwargs)``: a picklable entry point for worker processes."""
    return run_campaign(**kwargs)


def partitions(kwargs: dict[str, Any], parts: int) -> list[dict[str, Any]]:
    """``run_campaign`` keyword sets that split one campaign into ``parts`` disjoint stride
    partitions (scenes ``w, w + parts, ...`` for part ``w``): what ``--jobs`` processes and
    ``--dask`` tasks run. ``max_scenes`` counts per part."""
    return [{**kwargs, "start": w, "stride": parts} for w in range(parts)]


def merge_results(parts: Sequence[CampaignResult]) -> CampaignResult:
    """One campaign's result from its partitions' (in any order): the totals added
    (:meth:`CampaignStats.merge`), the counterexamples in scene order."""
    stats = CampaignStats()
    found: list[Counterexample] = []
    for part in parts:
        stats.merge(part.stats)
        found.extend(part.counterexamples)
    found.sort(key=lambda c: c.index if c.index is not None else 0)
    return CampaignResult(stats, found)


def _count(start: int = 0, stride: int = 1) -> Iterator[int]:
    i = start
    while True:
        yield i
        i += stride


def _json_num(x: float) -> float | str:
    return x if math.isfinite(x) else ("inf" if x > 0 else ("-inf" if x < 0 else "nan"))


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, float):
        return _json_num(obj)
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    return obj


__all__ = [
    "ALL_KNOBS",
    "BOUNDARY_SLACK",
    "Behaviour",
    "CampaignResult",
    "CampaignStats",
    "Case",
    "Counterexample",
    "EgoPolicy",
    "EgoStep",
    "ExactWorld",
    "FrontBrake",
    "FrontTruth",
    "InstalledShield",
    "MaxAccel",
    "Motion",
    "RandomAccel",
    "RunResult",
    "Segment",
    "StopAndGo",
    "VehicleTruth",
    "Violation",
    "World",
    "WorldSetup",
    "ZoneTruth",
    "apply_knob",
    "bisect_boundary",
    "boundary_setup",
    "campaign_worker",
    "knobs_of",
    "make_case",
    "merge_results",
    "partitions",
    "random_config",
    "random_policy",
    "random_scene",
    "replay",
    "replay_tracked",
    "run_campaign",
    "run_case",
    "run_setup",
    "setup_from_scene",
    "tracked_record",
]
