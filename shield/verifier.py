"""Proactive safety verification (paper IV-B, IV-C; DESIGN.md "Maneuvers, PSS, PSA").

``PSS(s)``: the emergency stop or the emergency leave is feasible against every worst case
of H, and the front gap stays above ``sg_d`` at every instant of that maneuver.
``PSA(s, j)``: the step with jerk ``j`` is itself safe (every zone the ego leaves during the
step is clear of worst-case vehicles until it is out; the front gap holds during the step)
and the predicted state is PSS.

Soundness notes (the contract's item 4):

* Every comparison that decides "safe" is made on outward-rounded bounds: arrival times of
  others are lower bounds, stopping distances and clearing times upper bounds, the front
  vehicle's position a lower bound (:mod:`shield.kinematics`).
* The ego's state after a step is ``step_ego``'s result: the world runs the same function.
  Ego positions *along* a maneuver are evaluated on the exact piecewise-polynomial segments
  of :mod:`shield.dynamics`; their floating-point error is below 1e-12 m for positions under
  1 km, and the verifier adds ``POSITION_SLACK = 1e-9`` m to them.
* Roots that decide safety (the time the ego rear leaves a zone) are certified: the returned
  time ``t`` satisfies ``position(t) - POSITION_SLACK >= target`` when evaluated.
* The front gap is bounded below over the whole maneuver by branch and bound: on an interval
  ``[ta, tb]`` the gap ``g = x_front - x_ego`` has ``g'' <= -a_min`` (the front vehicle never
  accelerates, the ego never brakes harder than ``a_min``), so
  ``g >= min(g(ta), g(tb)) - (-a_min) (tb - ta)^2 / 8``; intervals are split until that
  bound exceeds ``sg_d`` or a node violates it. After the ego stands the gap cannot shrink.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import NamedTuple

from .dynamics import Segment, run
from .errors import ShieldInputError
from .kinematics import (
    dn,
    earliest_arrival,
    front_position,
    ghost_arrival,
    has_left_zone,
    perception_box,
    stopping_distance,
    up,
)
from .types import (
    DEFAULT_CONFIG,
    Config,
    Ego,
    LaneId,
    Scene,
    VehicleId,
    json_number,
    read_jerk,
    validate_scene,
)

INF = math.inf
POSITION_SLACK = 1e-9  # [m] allowance for float error of ego positions along a maneuver
_MAX_FRONT_NODES = 2000  # branch-and-bound budget; exhausting it fails closed
_MIN_FRONT_WIDTH = 1e-7  # [s] narrowest interval the branch and bound splits
FRONT_TOLERANCE = 1e-2  # [m] how close to the true minimum gap ``check`` reports it
EMERGENCY_GRID = 0.01  # [m/s^3] resolution of the emergency jerk search
DRIFT_STEP = 1e-12  # a continued step may lose this much of any margin, per m or s of its scale ...
DRIFT_FLOOR = 1e-9  # ... and no margin may fall more than this below its threshold


@dataclass(frozen=True)
class Witness:
    """Why a maneuver (or the step) fails: the worst case that defeats it.

    ``maneuver``: ``"step"``, ``"stop"`` or ``"leave"``. ``cause``: ``"zone_ahead"`` (the stop
    ends too close to a zone), ``"inside_zone"`` (the ego is in a zone, it cannot stop there),
    ``"headway"`` (a worst-case vehicle reaches a zone too soon after the ego clears it, or
    before), ``"front"`` (the gap to the worst-case front vehicle falls too low).
    ``time`` [s from now]: when the conflict happens. ``value`` is what the maneuver achieves
    (a sound bound), ``required`` what it must exceed; ``margin = value - required``.
    ``vehicle``: which worst case (``"ghost"``, ``"track 2"`` = index on its lane,
    ``"front vehicle"``); ``vehicle_id``: the caller's ``id`` of that track or front vehicle;
    ``note``: what the reader must know about it (a track counted as inside its zone because
    no length is known).
    """

    maneuver: str
    cause: str
    time: float
    value: float
    required: float
    zone: int | None = None
    lane: LaneId | None = None
    vehicle: str | None = None
    vehicle_id: VehicleId | None = None
    note: str = ""

    @property
    def margin(self) -> float:
        return self.value - self.required

    def reason(self) -> str:
        """A human-readable sentence built from the witness. The value and the requirement are
        printed with as many digits as it takes to tell them apart (a margin of -6e-17 m never
        reads "0.500 m, needs more than 0.500 m")."""
        name = self.vehicle or "vehicle"
        if self.vehicle_id is not None:
            name = f"{name} (id {self.vehicle_id!r})"
        who = f"{name} on lane {self.lane!r}" if self.lane is not None else name
        note = f" ({self.note})" if self.note else ""
        value, required = _distinct(self.value, self.required)
        if self.cause == "inside_zone":
            return (
                f"{self.maneuver}: the ego is inside zone {self.zone} at {_fmt(self.time)} s "
                "and cannot stop there"
            )
        if self.cause == "zone_ahead":
            past = self.value < 0
            magnitude = _distinct(-self.value, self.required)[0] if past else value
            where = f"{magnitude} m {'past' if past else 'before'} the entry of zone {self.zone}"
            return f"{self.maneuver}: the emergency stop ends {where} (needs more than {required} m before)"
        if self.cause == "headway":
            when = f"only {value} s after" if self.value >= 0 else f"{_fmt(-self.value)} s before"
            return (
                f"{self.maneuver}: the {who}{note} can reach zone {self.zone} {when} the ego rear leaves it "
                f"at {_fmt(self.time)} s (needs more than {required} s after)"
            )
        if self.cause == "front":
            return (
                f"{self.maneuver}: the gap to the worst-case {who} falls to {value} m "
                f"at {_fmt(self.time)} s (needs more than {required} m)"
            )
        return f"{self.maneuver}: {self.cause}"


def _fmt(x: float, digits: int = 3) -> str:
    """``x`` with ``digits`` decimals; a tiny nonzero value in scientific notation instead of a
    misleading 0.000."""
    if x != 0.0 and abs(x) < 10.0**-digits and math.isfinite(x):
        return f"{x:.{max(1, digits - 2)}e}"
    return f"{x:.{digits}f}"


def _distinct(value: float, required: float) -> tuple[str, str]:
    """``value`` and ``required`` formatted with the fewest decimals (3 at least, 17 at most)
    at which two different numbers print differently."""
    digits = 3
    while value != required and _fmt(value, digits) == _fmt(required, digits) and digits < 17:
        digits += 1
    return _fmt(value, digits), _fmt(required, digits)


@dataclass(frozen=True)
class ManeuverCheck:
    """The outcome of one emergency maneuver from the (predicted) state.

    ``zone_margin``: for the stop, the distance [m] between the stopping point and the next
    zone (``inf`` without one); for the leave, the smallest headway [s] over the zones not yet
    cleared (``inf`` without one). ``headways``: ``(zone index, headway [s])`` per zone not yet
    cleared (leave only). ``front_gap`` [m] (``None`` without a front vehicle, or when not
    computed): a certified lower bound on the smallest gap over the maneuver; from ``check``
    within ``FRONT_TOLERANCE`` of the true minimum. Bounds, not estimates.
    """

    feasible: bool
    zone_margin: float
    headways: tuple[tuple[int, float], ...] = ()
    front_gap: float | None = None
    witnesses: tuple[Witness, ...] = ()


@dataclass(frozen=True)
class Verdict:
    """The verdict on one jerk: ``safe`` is PSA (or PSS for ``is_safe_state``).

    ``maneuver``: the maneuver that held after the step (``"stop"`` first), else ``None``.
    ``step_witnesses``: what makes the step itself unsafe. ``stop`` / ``leave``: both
    maneuvers' outcomes from the predicted state.
    """

    safe: bool
    jerk: float | None
    maneuver: str | None
    stop: ManeuverCheck
    leave: ManeuverCheck
    step_witnesses: tuple[Witness, ...] = ()

    @property
    def witnesses(self) -> tuple[Witness, ...]:
        return self.step_witnesses + self.stop.witnesses + self.leave.witnesses

    @property
    def reasons(self) -> tuple[str, ...]:
        """Why the action is blocked (empty when safe)."""
        return () if self.safe else tuple(w.reason() for w in self.witnesses)

    @property
    def stop_margin(self) -> float:
        return self.stop.zone_margin

    @property
    def headways(self) -> tuple[tuple[int, float], ...]:
        return self.leave.headways

    @property
    def front_gap(self) -> float | None:
        held = self.stop if self.maneuver == "stop" else self.leave
        return held.front_gap

    def to_dict(self) -> dict[str, object]:
        def mc(m: ManeuverCheck) -> dict[str, object]:
            return {
                "feasible": m.feasible,
                "zone_margin": _json_num(m.zone_margin),
                "headways": [[z, _json_num(h)] for z, h in m.headways],
                "front_gap": None if m.front_gap is None else _json_num(m.front_gap),
            }

        return {
            "jerk": self.jerk,
            "safe": self.safe,
            "maneuver": self.maneuver,
            "stop": mc(self.stop),
            "leave": mc(self.leave),
            "reasons": list(self.reasons),
            "witnesses": [
                {
                    "maneuver": w.maneuver,
                    "cause": w.cause,
                    "time": _json_num(w.time),
                    "value": _json_num(w.value),
                    "required": _json_num(w.required),
                    "margin": _json_num(w.margin),
                    "zone": w.zone,
                    "lane": w.lane,
                    "vehicle": w.vehicle,
                    **({} if w.vehicle_id is None else {"vehicle_id": w.vehicle_id}),
                    **({"note": w.note} if w.note else {}),
                }
                for w in self.witnesses
            ],
        }


_json_num = json_number  # the package's one JSON convention for infinities


@dataclass(frozen=True)
class EmergencyAction:
    """The emergency jerk [m/s^3]; ``verified`` is whether it is PSA."""

    jerk: float
    verified: bool
    reason: str = ""


# ----------------------------------------------------------------------------------------
# Scene preparation: everything that does not depend on the jerk, computed once.


class _ZoneBound(NamedTuple):
    zone: int  # index in scene.zones
    enter: float
    exit: float
    t_arr: float  # lower bound [s] on the earliest worst-case arrival at the zone entry
    lane: LaneId
    vehicle: str  # which worst case arrives first: "ghost" or "track i"
    vehicle_id: VehicleId | None = None  # the caller's id of that track
    note: str = ""  # e.g. a track counted as inside the zone for lack of a length


@dataclass(frozen=True)
class _Prepared:
    config: Config
    ego: Ego
    zones: tuple[_ZoneBound, ...]  # zones not yet cleared (exit > 0), in scene order
    front: tuple[float, float] | None  # (gap_lo [m], v_lo [m/s]) of the worst-case front vehicle
    front_id: VehicleId | None = None
    stop_segments: list[Segment] = field(default_factory=list)


def zone_arrival(scene: Scene, zone_index: int, config: Config) -> tuple[float, str]:
    """Lower bound [s] on the earliest worst-case arrival at a zone's entry, and its source
    (``"ghost"`` or ``"track i"``, the index on the lane)."""
    bound = _zone_bound(scene, zone_index, config)
    return bound.t_arr, bound.vehicle


def _zone_bound(scene: Scene, zone_index: int, config: Config) -> _ZoneBound:
    """The zone with its earliest worst-case arrival (H1, H2), its source and the source's id.

    A NaN anywhere in a bound (an object whose validation was bypassed) raises
    ``ShieldInputError`` naming the field: it never drops a worst case."""
    zone = scene.zones[zone_index]
    lane = scene.lane_of(zone_index)
    best, who, vid = ghost_arrival(lane.visible_until, lane.v_max), "ghost", None
    if best != best:
        raise ShieldInputError(f"lanes[{_lane_index(scene, lane.id)}]", "NaN in v_max or visible_until")
    for m, t in enumerate(lane.tracks):
        if t.bounds is not None:
            d_lo, d_hi, _, v_hi = t.bounds
        else:
            d_lo, d_hi, _, v_hi = perception_box(t.d, t.v, t.sigma_d, t.sigma_v, config.k)
        if has_left_zone(d_hi, zone.length_on_lane, t.length):
            continue
        v_cap = lane.v_max if lane.v_max > v_hi else v_hi
        if d_lo > 0.0 and dn(d_lo / v_cap) >= best:
            continue  # even at its top speed all the way it comes no sooner than ``best``
        arr = earliest_arrival(d_lo, v_hi, v_cap, config.other_a_max)
        if arr < best:
            best, who, vid = arr, f"track {m}", t.id
        elif arr != arr:  # NaN: d_lo > 0.0 failed above, so it reaches here
            raise ShieldInputError(
                f"lanes[{_lane_index(scene, lane.id)}].tracks[{m}]", "NaN in the track or in config.k"
            )
    note = ""
    if best == 0.0 and who != "ghost":
        blocking = lane.tracks[int(who.split()[1])]
        if zone.length_on_lane is None or blocking.length is None:
            note = "counted as inside the zone until removed: no length known to tell it has left"
    return _ZoneBound(zone_index, zone.enter, zone.exit, best, lane.id, who, vid, note)


def _lane_index(scene: Scene, lane_id: LaneId) -> int:
    return next(i for i, ln in enumerate(scene.lanes) if ln.id == lane_id)


def _config_has_nan(config: Config) -> bool:
    """Whether a NaN was written into a validated config (its validation bypassed)."""
    total = (
        config.dt + config.j_emg + config.sg_d + config.sg_t + config.k + config.v_max
        + config.a_max + config.a_min + config.other_a_max + config.front_b_max
    )  # fmt: skip
    return total != total


def _prepare(scene: Scene, config: Config) -> _Prepared:
    validate_scene(scene, config)
    if _config_has_nan(config):
        raise ShieldInputError("config", "a field is NaN (validation bypassed)")
    zones = []
    for i, z in enumerate(scene.zones):
        if not z.enter < z.exit:  # also false for NaN: validation was bypassed
            raise ShieldInputError(f"zones[{i}]", f"needs enter < exit, got {z.enter!r}, {z.exit!r}")
        if z.exit <= 0.0:
            continue  # behind the ego: no longer counts
        zones.append(_zone_bound(scene, i, config))
    front = None
    front_id = None
    f = scene.front
    if f is not None:
        if f.bounds is not None:
            gap_lo, _, v_lo, _ = f.bounds
            v_lo = v_lo if v_lo > 0.0 else 0.0
        else:
            gap_lo, _, v_lo, _ = perception_box(f.gap, f.v, f.sigma_d, f.sigma_v, config.k)
        if gap_lo != gap_lo:
            raise ShieldInputError("front", "NaN in the gap, its sigma or config.k")
        front, front_id = (gap_lo, v_lo), f.id
    return _Prepared(config, scene.ego, tuple(zones), front, front_id)


# ----------------------------------------------------------------------------------------
# Ego maneuvers on exact segments.


def _maneuver(
    v: float, a: float, plan: tuple[tuple[float, float], ...], config: Config, t0: float, s0: float
) -> list[Segment]:
    """Segments of the jerk plan ``((jerk, duration), ...)`` from ``(v, a)`` at time ``t0``."""
    segs: list[Segment] = []
    t, s = t0, s0
    for jerk, duration in plan:
        s, v, a = run(v, a, jerk, duration, config, segs, t_start=t, s_start=s)
        t += duration
    return segs


def _time_to_reach(segments: list[Segment], target: float) -> float:
    """Certified upper bound [s] on the first time the ego front reaches ``target`` [m]:
    the returned ``t`` satisfies ``position(t) - POSITION_SLACK >= target``; ``inf`` if never."""
    goal = target + POSITION_SLACK
    for seg in segments:
        end = seg.position(seg.t1) if seg.t1 < INF else (INF if seg.v0 > 0.0 else seg.s0)
        if end < goal:
            continue
        if seg.t1 == INF:  # cruising at constant speed
            t = seg.t0 + (goal - seg.s0) / seg.v0
        else:
            t = _solve_monotone(seg, goal)
        # Certify: step up from the float root by a few ulps, doubling, until the evaluated
        # position reaches the goal (the segment's end is certified already). Starting at the
        # ulp keeps the certified time within ~1e-15 s of the float root, so recomputing it
        # from a stepped state drifts by no more than that (the float-drift continuation).
        step = math.ulp(t) if t > 0.0 else math.ulp(1.0)
        while t < seg.t1:
            if seg.position(t) >= goal:
                return t
            t += step
            step *= 2.0
        return seg.t1 if seg.t1 < INF else INF
    return INF


def _solve_monotone(seg: Segment, goal: float) -> float:
    """Float root of ``seg.position(t) = goal`` in ``[t0, t1]`` (position is nondecreasing):
    safeguarded Newton on the bracket, started from the tangent at ``t0`` (which also serves
    absurdly long segments, such as the 1e251 s ramp of a 1e-250 m/s^2 acceleration, where
    bisection alone would not reach the tolerance)."""
    lo, hi = seg.t0, seg.t1
    if seg.position(lo) >= goal:
        return lo
    v_lo = seg.speed(lo)
    t = lo + (goal - seg.position(lo)) / v_lo if v_lo > 0.0 else 0.5 * (lo + hi)
    if not lo < t < hi:
        t = 0.5 * (lo + hi)
    for _ in range(200):
        f = seg.position(t) - goal
        if f >= 0.0:
            hi = t
        else:
            lo = t
        if hi - lo <= 1e-13 * (1.0 + hi):
            break
        v = seg.speed(t)
        nt = t - f / v if v > 0.0 else 0.5 * (lo + hi)
        if abs(nt - t) <= 1e-14 * (1.0 + t):
            return hi if f >= 0.0 else nt  # converged; the caller certifies the bound
        t = nt if lo < nt < hi else 0.5 * (lo + hi)
    return hi


def _front_gap(
    segments: list[Segment],
    front: tuple[float, float],
    config: Config,
    required: float,
    thorough: bool,
    tolerance: float = FRONT_TOLERANCE,
) -> tuple[float, float]:
    """Lower bound [m] on the smallest gap to the worst-case front vehicle over the whole
    trajectory ``segments`` (which ends standing), and the time [s] where it is smallest.

    Fast mode (``thorough=False``) stops as soon as the verdict ``gap > required`` is
    decided: it returns a certified lower bound above ``required``, or a gap the worst case
    actually reaches at or below it. Thorough mode refines every interval until its bound is
    within ``FRONT_TOLERANCE`` of its nodes, so it returns a certified lower bound within that
    tolerance of the true minimum (exhausting the budget only makes the bound lower)."""
    gap_lo, v_lo = front
    b = config.front_b_max
    curvature = -config.a_min / 8.0  # g'' <= -a_min: interpolation error per width^2

    def gap(seg: Segment, t: float) -> float:
        return dn(front_position(gap_lo, v_lo, b, t) - up(seg.position(t) + POSITION_SLACK))

    moving = [s for s in segments if s.t1 > s.t0 and not (s.v0 == 0.0 and s.a0 == 0.0 and s.j == 0.0)]
    if not moving:  # the ego stands throughout: the gap can only grow
        seg0 = segments[0]
        return gap(seg0, seg0.t0), seg0.t0
    last = moving[-1]
    t_end = last.t1
    if t_end == INF:
        return -INF, INF  # a maneuver that never stops cannot be checked: fail closed
    # Quick bound: the front vehicle never goes back, the ego never beyond its final position.
    quick = dn(gap_lo - up(last.position(t_end) + POSITION_SLACK))
    if not thorough and quick > required:
        return quick, t_end
    t_f = v_lo / b
    # The start is a node too: an ego that stands first (a standing step, then the leave)
    # has its smallest gap of that stretch there, before any moving segment begins.
    first = segments[0]
    lowest, lowest_t = gap(first, first.t0), first.t0  # the certified bound and where it is attained
    if not thorough and not lowest > required:
        return lowest, lowest_t
    budget = _MAX_FRONT_NODES
    for seg in moving:
        cuts = [seg.t0, seg.t1]
        if seg.t0 < t_f < seg.t1:
            cuts.insert(1, t_f)  # the front vehicle's stop: g'' jumps there
        for ta, tb in zip(cuts, cuts[1:], strict=False):
            stack = [(ta, tb, gap(seg, ta), gap(seg, tb))]
            while stack:
                ta_, tb_, ga, gb = stack.pop()
                node, node_t = (ga, ta_) if ga < gb else (gb, tb_)
                if not node > required and not thorough:  # a gap actually reached (or NaN): decided
                    return node, node_t
                width = tb_ - ta_
                bound = dn(node - up(curvature * up(width * width)))
                budget -= 1
                if thorough:  # refine until the bound is within tolerance of the nodes
                    decided = bound >= node - tolerance
                else:
                    decided = bound > required
                if decided or width < _MIN_FRONT_WIDTH or budget <= 0:
                    if bound < lowest or bound != bound:  # an exhausted interval keeps its bound;
                        lowest, lowest_t = bound, node_t  # a NaN sticks (nothing compares below it)
                    continue
                mid = 0.5 * (ta_ + tb_)
                gm = gap(seg, mid)
                stack.append((ta_, mid, ga, gm))
                stack.append((mid, tb_, gm, gb))
    return lowest, lowest_t


# ----------------------------------------------------------------------------------------
# PSS and PSA.


def _front_verdict(
    segments: list[Segment], front: tuple[float, float], config: Config, explain: bool
) -> tuple[bool, float, float]:
    """Whether the front gap stays above ``sg_d`` over ``segments``, a certified bound on it
    and the time of the smallest gap. The verdict always comes from the fast search (so
    ``check`` and ``safe_actions`` agree); ``explain`` adds the tight bound of the thorough
    one, and of two certified lower bounds the larger is reported when the gap holds."""
    gap, t_min = _front_gap(segments, front, config, config.sg_d, False)
    ok = gap > config.sg_d
    if explain:
        tight, t_tight = _front_gap(segments, front, config, config.sg_d, True)
        if (tight > gap) == ok:
            gap, t_min = tight, t_tight
    return ok, gap, t_min


def _headway_witness(maneuver: str, t: float, headway: float, cfg: Config, z: _ZoneBound) -> Witness:
    """The worst case of zone ``z`` reaches it only ``headway`` [s] after the ego rear leaves
    it at ``t`` [s]."""
    return Witness(maneuver, "headway", t, headway, cfg.sg_t, z.zone, z.lane, z.vehicle, z.vehicle_id, z.note)


def _front_witness(maneuver: str, t: float, gap: float, prep: _Prepared) -> Witness:
    """The gap to the worst-case front vehicle falls to ``gap`` [m] at ``t`` [s]."""
    return Witness(
        maneuver, "front", t, gap, prep.config.sg_d, vehicle="front vehicle", vehicle_id=prep.front_id
    )


def _clearing_time_lower(distance: float, v: float, config: Config) -> float:
    """Lower bound [s] on the time any admissible ego history from speed ``v`` [m/s] needs to
    cover ``distance`` [m] (>= 0): speed never exceeds ``v_max`` and acceleration never
    exceeds ``a_max``, so ``s(T) <= min(v_max T, v T + a_max T^2 / 2)``."""
    if distance <= 0.0:
        return 0.0
    at_v_max = dn(distance / config.v_max)
    # (sqrt(v^2 + 2 a d) - v) / a = 2 d / (v + sqrt(v^2 + 2 a d)), a form without cancellation
    a2 = 2.0 * config.a_max
    accelerating = dn(2.0 * distance / up(v + up(math.sqrt(up(up(v * v) + up(a2 * distance))))))
    return at_v_max if at_v_max > accelerating else accelerating


def _stop_check(
    prep: _Prepared,
    s1: float,
    v1: float,
    a1: float,
    t1: float,
    prefix: Callable[[], list[Segment]],
    explain: bool,
) -> ManeuverCheck:
    cfg = prep.config
    witnesses: list[Witness] = []
    margin = INF
    nearest: _ZoneBound | None = None
    feasible = True
    for z in prep.zones:
        if z.exit <= s1:
            continue
        if z.enter <= s1:
            feasible = False
            witnesses.append(Witness("stop", "inside_zone", t1, -INF, cfg.sg_d, z.zone, z.lane, None))
            margin = -INF
        elif nearest is None or z.enter < nearest.enter:
            nearest = z
    d_stop = stopping_distance(v1, a1, cfg)
    if feasible and nearest is not None:
        margin = dn(dn(nearest.enter - s1) - d_stop)
        if not margin > cfg.sg_d:
            feasible = False
            witnesses.append(Witness("stop", "zone_ahead", t1, margin, cfg.sg_d, nearest.zone, nearest.lane))
    if not feasible and not explain:
        return _FAST_FAIL
    front_gap = None
    if prep.front is not None:
        # The front vehicle never goes back and the ego never passes its stopping point: when
        # that bound already holds, the gap holds at every instant.
        quick = dn(prep.front[0] - up(up(s1 + d_stop) + POSITION_SLACK))
        if not explain and quick > cfg.sg_d:
            return _FAST_PASS  # feasible: an infeasible fast check has returned above
        segs = prefix() + _maneuver(v1, a1, ((-cfg.j_emg, INF),), cfg, t1, s1)
        front_ok, front_gap, t_min = _front_verdict(segs, prep.front, cfg, explain)
        if not front_ok:
            feasible = False
            witnesses.append(_front_witness("stop", t_min, front_gap, prep))
    return ManeuverCheck(feasible, margin, (), front_gap, tuple(witnesses))


def _leave_then_brake(t_last: float, t_start: float, config: Config) -> tuple[tuple[float, float], ...]:
    """The leave maneuver from time ``t_start`` [s] as one constant jerk per decision step
    (DESIGN.md): +j_emg for ``ceil((t_last - t_start) / dt)`` whole steps, where ``t_last``
    [s] is when the last zone is cleared, then -j_emg to standstill. The step count is
    rounded up, so the brake never starts before the last zone is cleared."""
    n_steps = math.ceil(up(up(t_last - t_start) / config.dt)) if t_last > t_start else 0
    if n_steps == 0:
        return ((-config.j_emg, INF),)
    return ((config.j_emg, n_steps * config.dt), (-config.j_emg, INF))


def _leave_check(
    prep: _Prepared,
    s1: float,
    v1: float,
    a1: float,
    t1: float,
    prefix: Callable[[], list[Segment]],
    explain: bool,
) -> ManeuverCheck:
    cfg = prep.config
    witnesses: list[Witness] = []
    headways: list[tuple[int, float]] = []
    feasible = True
    margin = INF
    t_last = t1
    remaining = [z for z in prep.zones if z.exit > s1]
    if not explain:
        for z in remaining:
            # No history covers the distance sooner than at v_max, or than from v1 at a_max:
            # when even that is too late, the certified clearing time is too (same verdict).
            if not up(z.t_arr - dn(t1 + _clearing_time_lower(dn(z.exit - s1), v1, cfg))) > cfg.sg_t:
                return _FAST_FAIL
    if remaining:
        leave = _maneuver(v1, a1, ((cfg.j_emg, INF),), cfg, t1, s1)
        for z in remaining:
            t_clear = _time_to_reach(leave, z.exit)
            headway = dn(z.t_arr - t_clear)
            headways.append((z.zone, headway))
            margin = min(margin, headway)
            if t_clear > t_last:
                t_last = t_clear
            if not headway > cfg.sg_t:
                feasible = False
                witnesses.append(_headway_witness("leave", t_clear, headway, cfg, z))
                if not explain:
                    return _FAST_FAIL
    front_gap = None
    if prep.front is not None:
        if t_last == INF:
            feasible = False  # the leave never clears the last zone
        else:
            segs = prefix() + _maneuver(v1, a1, _leave_then_brake(t_last, t1, cfg), cfg, t1, s1)
            front_ok, front_gap, t_min = _front_verdict(segs, prep.front, cfg, explain)
            if not front_ok:
                feasible = False
                witnesses.append(_front_witness("leave", t_min, front_gap, prep))
    return ManeuverCheck(feasible, margin, tuple(headways), front_gap, tuple(witnesses))


# What the fast path (``explain=False``) returns: only ``.feasible`` / ``.safe`` is read from
# these (by ``safe_actions``, ``is_safe_state``, ``emergency_action``); they never leave the
# module, and sharing them spares building results nobody reads.
_FAST_PASS = ManeuverCheck(True, INF)
_FAST_FAIL = ManeuverCheck(False, -INF)
_FAST_SAFE = Verdict(True, None, "stop", _FAST_PASS, _FAST_FAIL, ())
_FAST_UNSAFE = Verdict(False, None, None, _FAST_FAIL, _FAST_FAIL, ())


def _evaluate(prep: _Prepared, jerk: float | None, explain: bool) -> Verdict:
    """PSA of ``jerk`` (``None``: PSS of the current state). With ``explain=False`` only
    ``.safe`` of the result means anything (see ``_FAST_SAFE``)."""
    cfg = prep.config
    ego = prep.ego
    step_witnesses: list[Witness] = []
    step_segments: list[Segment] = []

    def prefix() -> list[Segment]:
        """The step's own segments, computed only when a check needs them (most don't)."""
        if jerk is not None and not step_segments:
            run(ego.v, ego.a, jerk, cfg.dt, cfg, step_segments)
        return step_segments

    if jerk is None:
        s1, v1, a1, t1 = 0.0, ego.v, ego.a, 0.0
    else:
        s1, v1, a1 = run(ego.v, ego.a, jerk, cfg.dt, cfg)
        t1 = cfg.dt
        # Zones the ego leaves during the step: PSS at dt no longer sees them.
        for z in prep.zones:
            if z.exit <= s1:
                t_out = min(_time_to_reach(prefix(), z.exit), cfg.dt)
                headway = dn(z.t_arr - t_out)
                if not headway > cfg.sg_t:
                    step_witnesses.append(_headway_witness("step", t_out, headway, cfg, z))
        if step_witnesses and not explain:
            return _FAST_UNSAFE
    stop = _stop_check(prep, s1, v1, a1, t1, prefix, explain)
    if stop.feasible and not explain and not step_witnesses:
        return _FAST_SAFE
    leave = _leave_check(prep, s1, v1, a1, t1, prefix, explain)
    held = "stop" if stop.feasible else ("leave" if leave.feasible else None)
    safe = held is not None and not step_witnesses
    return Verdict(safe, jerk, held if safe else None, stop, leave, tuple(step_witnesses))


# ----------------------------------------------------------------------------------------
# Public API.


def check(scene: Scene, jerk: float, config: Config | None = None) -> Verdict:
    """The full verdict on one jerk [m/s^3]: PSA, the maneuver that held, margins, witnesses."""
    cfg = DEFAULT_CONFIG if config is None else config
    j = read_jerk(jerk)
    return _evaluate(_prepare(scene, cfg), j, explain=True)


def explain_state(scene: Scene, config: Config | None = None) -> Verdict:
    """The full PSS verdict of the current state (``jerk`` is ``None``)."""
    cfg = DEFAULT_CONFIG if config is None else config
    return _evaluate(_prepare(scene, cfg), None, explain=True)


def is_safe_state(scene: Scene, config: Config | None = None) -> bool:
    """PSS: the emergency stop or leave is feasible (front-safe) from the current state."""
    cfg = DEFAULT_CONFIG if config is None else config
    return _evaluate(_prepare(scene, cfg), None, explain=False).safe


def safe_actions(scene: Scene, config: Config | None = None) -> tuple[float, ...]:
    """The proactively safe actions (PSA) among ``config.actions``, in order."""
    cfg = DEFAULT_CONFIG if config is None else config
    prep = _prepare(scene, cfg)
    return tuple(j for j in cfg.actions if _evaluate(prep, j, explain=False).safe)


def safe_action_mask(scene: Scene, config: Config | None = None) -> tuple[bool, ...]:
    """PSA of each of ``config.actions``, in order."""
    cfg = DEFAULT_CONFIG if config is None else config
    prep = _prepare(scene, cfg)
    return tuple(_evaluate(prep, j, explain=False).safe for j in cfg.actions)


@functools.lru_cache(maxsize=16)
def emergency_candidates(config: Config) -> tuple[float, ...]:
    """The emergency jerks in search order: multiples of 0.01 m/s^3 in ``[-j_emg, j_emg]`` by
    increasing magnitude (the negative first on ties), then ``-j_emg`` and ``+j_emg``."""
    n = int(math.floor(config.j_emg / EMERGENCY_GRID + 1e-9))
    out: list[float] = [0.0]
    for i in range(1, n + 1):
        x = round(i * EMERGENCY_GRID, 10)
        if x > config.j_emg:
            break
        out.extend((-x, x))
    if out[-1] != config.j_emg:
        out.extend((-config.j_emg, config.j_emg))
    return tuple(out)


def emergency_action(scene: Scene, config: Config | None = None) -> EmergencyAction:
    """The PSA jerk of smallest magnitude on the 0.01 m/s^3 grid of ``[-j_emg, j_emg]``
    (ties: the negative), ``verified=True``. The PSA set need not be an interval, so every
    candidate is checked in order of magnitude.

    When none is PSA: brake at ``-j_emg`` (``verified=False``), except when the emergency stop
    can no longer end short of the next zone not yet cleared (ignoring ``sg_d``), no
    worst-case vehicle is in that zone (nor in any further zone not yet cleared) now, and the
    front gap under the leave maneuver stays positive: then commit to leaving at ``+j_emg``
    (still ``verified=False``).
    """
    cfg = DEFAULT_CONFIG if config is None else config
    prep = _prepare(scene, cfg)
    for j in emergency_candidates(cfg):
        if _evaluate(prep, j, explain=False).safe:
            return EmergencyAction(j, True, "PSA")
    continued = _continue_within_drift(prep)
    if continued is not None:
        return continued
    return _fallback(prep)


# ----------------------------------------------------------------------------------------
# Float drift (DESIGN.md, Maneuvers, "Float drift"): along the maneuver that held the exact
# margins do not change, but margins recomputed from the float-stepped state err by ~1e-15,
# so a state within that of a threshold can be PSS with no PSA jerk. emergency_action then
# takes the gentlest jerk whose successor keeps every margin of a maneuver that held (within
# DRIFT_FLOOR of its threshold) no more than DRIFT_STEP (1 + scale) below this state's own and
# no more than DRIFT_FLOOR below its threshold. In exact arithmetic the maneuver's own first
# jerk qualifies. The scale is the margin's own magnitude: the zone's distance [m] for the stop,
# its worst-case arrival time [s] for a headway, the gap [m] for the front; recomputed margins
# err in proportion to it (measured: up to 1e-13 (1 + T) s for a headway, proofs' bound E5), so
# an absolute 1e-12 would refuse the leave's own first jerk once clearing times exceed ~10 s.


class _Margins(NamedTuple):
    """The margins of one emergency maneuver from one state: ``zones`` maps a zone index to
    its margin (stop: the nearest zone's distance [m] beyond the stopping point; leave: each
    zone's headway [s]); ``front`` a certified lower bound [m] on the smallest front gap
    (``None`` without a front vehicle)."""

    zones: dict[int, float]
    front: float | None


def _drift_front(
    segs: list[Segment], prep: _Prepared, own: float | None
) -> float | None:
    """The front margin of ``segs``: a tight certified bound (``own is None``: this state's
    own), or, for a successor, a bound that exceeds the continuation's requirement exactly
    when the gap keeps it (``-inf`` when it does not)."""
    if prep.front is None:
        return None
    cfg = prep.config
    if own is None:
        return _front_gap(segs, prep.front, cfg, cfg.sg_d - DRIFT_FLOOR, True, DRIFT_STEP)[0]
    need = max(own - _allowance(own), cfg.sg_d - DRIFT_FLOOR)
    gap = _front_gap(segs, prep.front, cfg, need, False)[0]
    return gap if gap > need else -INF


def _stop_margins(
    prep: _Prepared, state: tuple[float, float, float, float], prefix: list[Segment], own: _Margins | None
) -> _Margins | None:
    """The emergency stop's margins from ``state = (s1, v1, a1, t1)`` (``None`` when the ego is
    inside a zone there: no stop)."""
    s1, v1, a1, t1 = state
    cfg = prep.config
    ahead = [z for z in prep.zones if z.exit > s1]
    if any(z.enter <= s1 for z in ahead):
        return None
    d_stop = stopping_distance(v1, a1, cfg)
    zones = {}
    if ahead:
        nearest = min(ahead, key=lambda z: z.enter)
        zones[nearest.zone] = dn(dn(nearest.enter - s1) - d_stop)
    segs = prefix + _maneuver(v1, a1, ((-cfg.j_emg, INF),), cfg, t1, s1)
    return _Margins(zones, _drift_front(segs, prep, None if own is None else own.front))


def _leave_margins(
    prep: _Prepared, state: tuple[float, float, float, float], prefix: list[Segment], own: _Margins | None
) -> _Margins | None:
    """The emergency leave's margins from ``state`` (``None`` when it never clears a zone)."""
    s1, v1, a1, t1 = state
    cfg = prep.config
    remaining = [z for z in prep.zones if z.exit > s1]
    zones = {}
    t_last = t1
    if remaining:
        leave = _maneuver(v1, a1, ((cfg.j_emg, INF),), cfg, t1, s1)
        for z in remaining:
            t_clear = _time_to_reach(leave, z.exit)
            if t_clear == INF:
                return None
            zones[z.zone] = dn(z.t_arr - t_clear)
            t_last = max(t_last, t_clear)
    front = None
    if prep.front is not None:
        segs = prefix + _maneuver(v1, a1, _leave_then_brake(t_last, t1, cfg), cfg, t1, s1)
        front = _drift_front(segs, prep, None if own is None else own.front)
    return _Margins(zones, front)


def _held_within_drift(margins: _Margins | None, threshold: float, cfg: Config) -> bool:
    """Whether every margin is within ``DRIFT_FLOOR`` of its threshold or above it."""
    if margins is None:
        return False
    if any(not m >= threshold - DRIFT_FLOOR for m in margins.zones.values()):
        return False
    return margins.front is None or margins.front >= cfg.sg_d - DRIFT_FLOOR


def _allowance(scale: float) -> float:
    """How much of a margin of magnitude ``scale`` (m or s) a continued step may lose."""
    return DRIFT_STEP * (1.0 + abs(scale))


def _kept(margin: float, own: float | None, threshold: float, scale: float) -> bool:
    """A successor's margin no more than ``DRIFT_STEP (1 + scale)`` below this state's own
    (when it has one for the same zone) and no more than DRIFT_FLOOR below the threshold
    (NaN: not kept)."""
    need = threshold - DRIFT_FLOOR
    if own is not None and own - _allowance(scale) > need:
        need = own - _allowance(scale)
    return margin >= need


def _keeps(succ: _Margins | None, own: _Margins, threshold: float, scales: dict[int, float]) -> bool:
    """Whether the successor keeps every margin of ``own`` (see :func:`_kept`; ``scales``: each
    zone's); a zone the successor no longer sees was checked during the step."""
    if succ is None:
        return False
    if not all(_kept(m, own.zones.get(zone), threshold, scales[zone]) for zone, m in succ.zones.items()):
        return False
    return succ.front is None or succ.front > -INF


def _continue_within_drift(prep: _Prepared) -> EmergencyAction | None:
    """The float-drift continuation (above), or ``None`` when no maneuver held within drift."""
    cfg = prep.config
    ego = prep.ego
    now = (0.0, ego.v, ego.a, 0.0)
    held: list[tuple[str, _Margins, float]] = []
    stop_own = _stop_margins(prep, now, [], None)
    if _held_within_drift(stop_own, cfg.sg_d, cfg):
        assert stop_own is not None
        held.append(("stop", stop_own, cfg.sg_d))
    leave_own = _leave_margins(prep, now, [], None)
    if _held_within_drift(leave_own, cfg.sg_t, cfg):
        assert leave_own is not None
        held.append(("leave", leave_own, cfg.sg_t))
    if not held:
        return None
    scales = {  # each margin's magnitude: the zone's distance (stop), its arrival time (leave)
        "stop": {z.zone: z.enter for z in prep.zones},
        "leave": {z.zone: z.t_arr for z in prep.zones},
    }
    for j in emergency_candidates(cfg):
        step: list[Segment] = []
        s1, v1, a1 = run(ego.v, ego.a, j, cfg.dt, cfg, step)
        state = (s1, v1, a1, cfg.dt)
        for name, own, threshold in held:
            # zones left during the step: their headway at the moment the rear is out
            left = [z for z in prep.zones if z.exit <= s1]
            refs = own.zones if name == "leave" else {}
            headways = [(z, dn(z.t_arr - min(_time_to_reach(step, z.exit), cfg.dt))) for z in left]
            if not all(_kept(h, refs.get(z.zone), cfg.sg_t, z.t_arr) for z, h in headways):
                continue
            margins = _stop_margins if name == "stop" else _leave_margins
            if _keeps(margins(prep, state, step, own), own, threshold, scales[name]):
                return EmergencyAction(
                    j,
                    True,
                    f"PSA within float drift: continued the {name} maneuver (no jerk is PSA by its "
                    f"recomputed margins; every margin stays within {DRIFT_STEP:g} (1 + its scale) of "
                    f"this state's and {DRIFT_FLOOR:g} of its threshold)",
                )
    return None


def _fallback(prep: _Prepared) -> EmergencyAction:
    cfg = prep.config
    ego = prep.ego
    ahead = prep.zones  # the zones not yet cleared (_prepare drops the others)
    if ahead:
        nxt = min(ahead, key=lambda z: z.enter)
        cannot_stop = nxt.enter <= 0.0 or stopping_distance(ego.v, ego.a, cfg) >= nxt.enter
        # No worst-case vehicle in that zone now, nor in any further zone the leave drives
        # through (the sound reading: DESIGN.md ranks driving into an occupied zone worst).
        zone_free = all(z.t_arr > 0.0 for z in ahead)
        if cannot_stop and zone_free and _leave_front_positive(prep):
            return EmergencyAction(cfg.j_emg, False, "no PSA jerk: committed to leaving the zone")
    return EmergencyAction(-cfg.j_emg, False, "no PSA jerk: braking")


def _leave_front_positive(prep: _Prepared) -> bool:
    """Whether the gap to the worst-case front vehicle stays certainly positive under the
    leave maneuver from the current state (+j_emg for whole steps until the last zone is
    cleared, then -j_emg): the fallback's condition for committing to leave."""
    cfg = prep.config
    ego = prep.ego
    leave = _maneuver(ego.v, ego.a, ((cfg.j_emg, INF),), cfg, 0.0, 0.0)
    t_last = max((_time_to_reach(leave, z.exit) for z in prep.zones), default=0.0)
    if t_last == INF:
        return False
    if prep.front is None:
        return True
    plan = _leave_then_brake(t_last, 0.0, cfg)
    gap, _ = _front_gap(_maneuver(ego.v, ego.a, plan, cfg, 0.0, 0.0), prep.front, cfg, 0.0, False)
    return gap > 0.0
