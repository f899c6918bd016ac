"""Other vehicles: the Intelligent Driver Model, spawning and cooperative yielding.

Every vehicle drives along its lane (coordinate ``u`` of its front, increasing in its travel
direction) by IDM (Treiber et al. 2000) with the paper's parameters. IDM keeps distance to the
vehicle ahead on its lane but *not* to the ego (the ego is a leader only for target-lane vehicles
behind it after it has merged). Within a decision step the IDM acceleration is held constant and
the motion is integrated exactly ("ballistic" update): the front is a quadratic in time until the
vehicle stops, then it stands. So the world's other vehicles are piecewise quadratics, which the
continuous-time collision checks use exactly.

Guarantees the shield relies on (tested in ``tests/test_env_assumptions.py``):

* acceleration <= ``idm_a_max`` (= the shield's ``other_a_max``): IDM never exceeds ``a_max``;
* speed in ``[0, lane_v_max]``: the desired speed is clipped to the limit, and the step's
  acceleration is reduced so that the speed cannot overshoot it;
* deceleration <= ``idm_b_max`` (= the shield's ``front_b_max``): IDM is clipped there.

Cooperative vehicles (probability ``p_coop``) yield while the ego is within ``yield_trigger`` of
its stop line and has not cleared their zone: IDM then also follows a virtual standing obstacle
``yield_distance`` before the zone entry (the paper's "desired speed 0", in a form that keeps IDM
defined and stops the car short of the zone: a car standing closer would arrive too soon for the
shield ever to let the ego pass). A driver decides once, when it reaches its comfortable braking
point (``s0 + v^2 / (2 b_comf)`` before the obstacle, plus ``yield_notice``), and yields only if it
can still stop comfortably there; it drives on once the ego has cleared its zone or
``yield_timeout`` seconds after it began to yield, and never yields again.
"""

from __future__ import annotations

import math
import random
from collections.abc import Sequence
from dataclasses import dataclass

from .config import WorldParams

INF = math.inf

UNDECIDED, YIELDING, DONE = 0, 1, 2


@dataclass(frozen=True)
class IdmParams:
    """IDM parameters [SI]: maximum acceleration ``a``, comfortable deceleration ``b``, maximum
    deceleration ``b_max`` (clip), jam distance ``s0`` [m], time headway ``T`` [s], exponent."""

    a: float = 1.0
    b: float = 1.6
    b_max: float = 10.0
    s0: float = 2.0
    T: float = 1.6
    delta: float = 4.0

    @classmethod
    def from_world(cls, p: WorldParams) -> IdmParams:
        return cls(p.idm_a_max, p.idm_b_comf, p.idm_b_max, p.idm_s0, p.idm_T, p.idm_delta)


def idm_acceleration(v: float, v0: float, gap: float, v_lead: float, p: IdmParams) -> float:
    """IDM acceleration [m/s^2] of a car at speed ``v`` [m/s] with desired speed ``v0`` [m/s],
    bumper-to-bumper ``gap`` [m] to a leader at speed ``v_lead`` (``gap = inf``: free road):

    ``a (1 - (v/v0)^delta - (s*/gap)^2)``, ``s* = s0 + max(0, v T + v (v - v_lead) / (2 sqrt(a b)))``.

    Unclipped (see :func:`clip_acceleration`); a gap <= 0 is read as 1 mm (full braking).
    """
    free: float = 1.0 - (v / v0) ** p.delta
    if gap == INF:
        return p.a * free
    if gap < 1e-3:
        gap = 1e-3
    s_star = p.s0 + max(0.0, v * p.T + v * (v - v_lead) / (2.0 * math.sqrt(p.a * p.b)))
    return p.a * (free - (s_star / gap) * (s_star / gap))


def clip_acceleration(acc: float, v: float, v_max: float, dt: float, p: IdmParams) -> float:
    """The acceleration actually held for a step [m/s^2]: IDM clipped to ``[-b_max, a]`` and
    reduced so that the speed cannot pass ``v_max`` within ``dt`` (IDM can overshoot its desired
    speed slightly over a finite step; ``v0 <= v_max`` otherwise keeps ``v <= v_max``)."""
    if acc < -p.b_max:
        acc = -p.b_max
    elif acc > p.a:
        acc = p.a
    if v + acc * dt > v_max:
        acc = (v_max - v) / dt
    return acc


class Vehicle:
    """One other vehicle (mutable, ``__slots__`` for speed).

    ``u`` [m] front position along its lane, ``v`` [m/s], ``length`` [m], ``v_des`` [m/s]
    desired speed, ``coop`` cooperative flag, ``yield_state`` / ``yield_t0`` [s] yielding,
    and the current step's motion ``u0, v0, acc, t_stop`` (front ``u0 + v0 t + acc t^2 / 2``
    for ``t <= t_stop``, standing after).
    """

    __slots__ = ("vid", "u", "v", "length", "v_des", "coop", "yield_state", "yield_t0",
                 "u0", "v0", "acc", "t_stop")

    def __init__(self, vid: int, u: float, v: float, length: float, v_des: float, coop: bool) -> None:
        self.vid = vid
        self.u = u
        self.v = v
        self.length = length
        self.v_des = v_des
        self.coop = coop
        self.yield_state = UNDECIDED
        self.yield_t0 = 0.0
        self.u0 = u
        self.v0 = v
        self.acc = 0.0
        self.t_stop = INF

    def position(self, t: float) -> float:
        """Front position [m] at time ``t`` [s] into the current step."""
        if t > self.t_stop:
            t = self.t_stop
        return self.u0 + t * (self.v0 + 0.5 * self.acc * t)

    def speed(self, t: float) -> float:
        """Speed [m/s] at time ``t`` [s] into the current step."""
        if t >= self.t_stop:
            return 0.0
        return self.v0 + self.acc * t

    def __repr__(self) -> str:
        return f"Vehicle({self.vid}, u={self.u:.2f}, v={self.v:.2f}, L={self.length:.2f})"


def plan_lane(vehicles: Sequence[Vehicle], accs: Sequence[float], dt: float) -> None:
    """Fix each vehicle's motion for the coming step with its constant acceleration (exact);
    ``accs`` in the order of ``vehicles`` (a lane at a time: one call per lane, not per car)."""
    for veh, acc in zip(vehicles, accs, strict=True):
        v = veh.v
        veh.u0 = veh.u
        veh.v0 = v
        veh.acc = acc
        if acc < 0.0 and v + acc * dt < 0.0:
            veh.t_stop = -v / acc
        else:
            veh.t_stop = INF


def finish_lane(vehicles: Sequence[Vehicle], dt: float) -> None:
    """Move each vehicle to the end of its planned step."""
    for veh in vehicles:
        if veh.t_stop <= dt:
            t = veh.t_stop
            veh.u = veh.u0 + t * (veh.v0 + 0.5 * veh.acc * t)
            veh.v = 0.0
        else:
            v0, acc = veh.v0, veh.acc
            veh.u = veh.u0 + dt * (v0 + 0.5 * acc * dt)
            v = v0 + acc * dt
            veh.v = v if v > 0.0 else 0.0


def plan_step(veh: Vehicle, acc: float, dt: float) -> None:
    """:func:`plan_lane` for one vehicle."""
    plan_lane((veh,), (acc,), dt)


def finish_step(veh: Vehicle, dt: float) -> None:
    """:func:`finish_lane` for one vehicle."""
    finish_lane((veh,), dt)


def lane_accelerations(
    vehicles: list[Vehicle],
    p: IdmParams,
    v_max: float,
    dt: float,
    u_yield: float,
    ego_leader: tuple[float, float] | None = None,
) -> list[float]:
    """Clipped step accelerations [m/s^2] of a lane's vehicles (ordered front-most first).

    Each follows the vehicle ahead on its lane; a yielding vehicle also the virtual standing
    obstacle whose rear is at ``u_yield``; with ``ego_leader = (u_rear, v)`` (the ego after a
    merge) the vehicles behind the ego's rear follow the ego instead of the car ahead of it.
    This is :func:`idm_acceleration` + :func:`clip_acceleration` inlined (it runs for every
    vehicle every step; ``tests/test_env_traffic.py`` checks that both agree).
    """
    out = []
    a_max, b_max, s0, T, delta = p.a, p.b_max, p.s0, p.T, p.delta
    inv_2sqrt_ab = 1.0 / (2.0 * math.sqrt(p.a * p.b))
    lead_rear, lead_v = INF, 0.0
    e_rear, e_v = ego_leader if ego_leader is not None else (-INF, 0.0)
    for veh in vehicles:
        u, v = veh.u, veh.v
        acc = a_max * (1.0 - (v / veh.v_des) ** delta)
        r, lv = lead_rear, lead_v
        if u < e_rear < r:
            r, lv = e_rear, e_v
        if r != INF:
            gap = r - u
            if gap < 1e-3:
                gap = 1e-3
            dyn = v * T + v * (v - lv) * inv_2sqrt_ab
            s_star = s0 + (dyn if dyn > 0.0 else 0.0)
            acc -= a_max * (s_star / gap) ** 2
        if veh.yield_state == YIELDING:
            gap = u_yield - u
            if gap < 1e-3:
                gap = 1e-3
            dyn = v * T + v * v * inv_2sqrt_ab
            s_star = s0 + (dyn if dyn > 0.0 else 0.0)
            acc_y = a_max * (1.0 - (v / veh.v_des) ** delta - (s_star / gap) ** 2)
            if acc_y < acc:
                acc = acc_y
        if acc < -b_max:
            acc = -b_max
        elif acc > a_max:
            acc = a_max
        if v + acc * dt > v_max:
            acc = (v_max - v) / dt
        out.append(acc)
        lead_rear, lead_v = u - veh.length, v
    return out


def update_yield(veh: Vehicle, active: bool, t: float, u_yield: float, p: IdmParams,
                 timeout: float, notice: float) -> None:
    """Advance ``veh``'s yielding state (see module docstring). ``active``: the ego is within the
    trigger distance of its stop line and has not cleared this vehicle's zone; ``t`` [s] now;
    ``u_yield`` [m] the rear of the virtual obstacle; ``notice`` [m] how far before its
    comfortable braking point a driver decides.

    While ``active``, an undecided cooperative driver decides once the obstacle is within its
    comfortable stopping distance ``s0 + v^2 / (2 b)`` plus ``notice``: it yields (the timeout
    clock starts) if it can still stop comfortably, else it goes first and never yields."""
    state = veh.yield_state
    if not veh.coop or state == DONE:
        return
    if state == UNDECIDED:
        if active:
            room = u_yield - veh.u
            need = p.s0 + veh.v * veh.v / (2.0 * p.b)
            if room < need:
                veh.yield_state = DONE  # too close to stop comfortably: it goes first
            elif room <= need + notice:
                veh.yield_state = YIELDING
                veh.yield_t0 = t
    elif not active or t - veh.yield_t0 >= timeout:
        veh.yield_state = DONE


def draw_desired_speed(rng: random.Random, mu: float, sigma: float, v_min: float, v_max: float,
                       redraw: bool = False) -> float:
    """Desired speed ~ N(mu, sigma^2) restricted to ``[v_min, v_max]`` [m/s].

    ``redraw=False``: clipped (a draw outside is moved to the nearer bound, which puts point masses
    at the bounds: 20 % of the cars at exactly ``v_min`` for mu = 6, sigma = 6). ``redraw=True``:
    the normal truncated to the interval (a draw outside is redrawn; after 1000 rejections, which
    needs a mean far outside the interval, the clipped value is used)."""
    v = rng.gauss(mu, sigma)
    if redraw:
        n = 1
        while (v < v_min or v > v_max) and n < 1000:
            v = rng.gauss(mu, sigma)
            n += 1
    return v_min if v < v_min else (v_max if v > v_max else v)


def spawn_speed(vehicles: list[Vehicle], u_spawn: float, v_des: float, p: IdmParams) -> float | None:
    """Speed [m/s] for a new vehicle with its front at ``u_spawn``, or ``None`` when there is no
    room: it enters no faster than the last car and needs an IDM headway ``s0 + v T`` to it."""
    if not vehicles:
        return v_des
    last = vehicles[-1]
    gap = last.u - last.length - u_spawn
    v = v_des if v_des < last.v else last.v
    if gap < p.s0 + v * p.T:
        return None
    return v
