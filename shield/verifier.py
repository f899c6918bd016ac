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
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import NamedTuple

from .dynamics import Segment, run, stands_under_braking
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
    LIMITS,
    MAX_ACCEL,
    MAX_DISTANCE,
    MAX_SPEED,
    MIN_RATE,
    Config,
    Ego,
    Lane,
    LaneId,
    Scene,
    VehicleId,
    json_number,
    read_jerk,
    validate_scene,
)

INF = math.inf
_nx = math.nextafter  # called directly on the hot paths (a wrapper call costs as much as it)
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
    no length is known); ``box``: the track's box ``(d_lo, d_hi, v_lo, v_hi)`` [m, m, m/s, m/s]
    the worst case was taken from (its k-sigma box, or the tracker's bounds of a tracked scene),
    so that a reader can see which of the tracked boxes blocks.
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
    box: tuple[float, float, float, float] | None = None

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
        if self.box is not None:
            d_lo, d_hi, v_lo, v_hi = (_fmt(x) for x in self.box)
            name = f"{name} with box d in [{d_lo}, {d_hi}] m, v in [{v_lo}, {v_hi}] m/s"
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
                    **({} if w.box is None else {"box": [_json_num(x) for x in w.box]}),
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


class _ZoneBound:
    """A zone not yet cleared and its earliest worst-case arrival (H1, H2).

    ``zone``: index in scene.zones; ``enter``, ``exit`` [m]; ``lane``: its lane's id;
    ``t_arr``: lower bound [s] on the earliest worst-case arrival at the zone entry;
    ``vehicle``: which worst case arrives first (``"ghost"`` or ``"track i"``); ``vehicle_id``:
    the caller's id of that track; ``note``: e.g. a track counted as inside the zone for lack of
    a length.

    ``_prepare(..., defer=True)`` (the fast verdicts) defers the arrival (:meth:`deferred`) when
    every number of the lane and its tracks lies in its validated range: no formula can then
    produce a NaN, nothing can raise, and the arrival is computed by :func:`_zone_bound` itself
    when :meth:`resolved` is first called (most fast verdicts never need it: a stop that holds
    does not). A lane with a number outside its range (a NaN or an infinity written into a
    validated object) is computed at once, so its error is raised where it always was (the NaN
    detection of issue 10). Until resolved, a deferred bound has no ``t_arr``, ``vehicle``,
    ``vehicle_id``, ``note`` or ``box``: reading one raises ``AttributeError`` (fails closed), so
    every reader of those in the fast path resolves first (``_leave_check``, ``_evaluate``'s
    zones left during the step); the other paths prepare without deferring. (Resolved on an
    explicit call rather than by ``__getattr__``: a class with ``__getattr__`` sends every
    attribute read through the interpreter's generic path, ``enter`` and ``exit`` included,
    which the checks read most.)"""

    __slots__ = ("_pending", "box", "enter", "exit", "lane", "note", "t_arr", "vehicle", "vehicle_id", "zone")

    def __init__(
        self,
        zone: int,
        enter: float,
        exit: float,
        t_arr: float,
        lane: LaneId,
        vehicle: str,
        vehicle_id: VehicleId | None = None,
        note: str = "",
        box: tuple[float, float, float, float] | None = None,
    ) -> None:
        self.zone, self.enter, self.exit, self.lane = zone, enter, exit, lane
        self.t_arr, self.vehicle, self.vehicle_id, self.note = t_arr, vehicle, vehicle_id, note
        self.box = box
        self._pending: tuple[Scene, Config] | None = None

    @classmethod
    def deferred(cls, scene: Scene, zone_index: int, config: Config) -> _ZoneBound:
        """The zone with its arrival left for :func:`_zone_bound` to compute when
        :meth:`resolved` is first called (until then it has no arrival fields)."""
        out = cls.__new__(cls)
        zone = scene.zones[zone_index]
        out.zone, out.enter, out.exit, out.lane = zone_index, zone.enter, zone.exit, zone.lane
        out._pending = (scene, config)
        return out

    def resolved(self) -> _ZoneBound:
        """This bound with its arrival computed (a deferred one computes it now, once)."""
        pending = self._pending
        if pending is not None:
            b = _zone_bound(pending[0], self.zone, pending[1])
            self.t_arr, self.vehicle, self.vehicle_id, self.note = b.t_arr, b.vehicle, b.vehicle_id, b.note
            self.box = b.box
            self._pending = None
        return self

    def __repr__(self) -> str:
        self.resolved()
        fields = ("zone", "enter", "exit", "t_arr", "lane", "vehicle", "vehicle_id", "note", "box")
        return "_ZoneBound(" + ", ".join(f"{f}={getattr(self, f)!r}" for f in fields) + ")"


_K_RANGE = LIMITS["config.k"][:2]


def _in_range(lane: Lane, config: Config) -> bool:
    """Whether every number :func:`_zone_bound` reads for this lane lies in its validated range
    (``shield.types.LIMITS``): then its formulas stay finite and cannot raise."""
    if not (MIN_RATE <= lane.v_max <= MAX_SPEED) or not (
        lane.visible_until == INF or -MAX_DISTANCE <= lane.visible_until <= MAX_DISTANCE
    ):
        return False
    if not (_K_RANGE[0] <= config.k <= _K_RANGE[1] and MIN_RATE <= config.other_a_max <= MAX_ACCEL):
        return False
    for t in lane.tracks:
        b = t.bounds
        if b is not None:
            if not (
                -MAX_DISTANCE <= b[0] <= MAX_DISTANCE
                and -MAX_DISTANCE <= b[1] <= MAX_DISTANCE
                and -MAX_SPEED <= b[3] <= MAX_SPEED
            ):
                return False
        elif not (
            -MAX_DISTANCE <= t.d <= MAX_DISTANCE
            and -MAX_SPEED <= t.v <= MAX_SPEED
            and 0.0 <= t.sigma_d <= MAX_DISTANCE
            and 0.0 <= t.sigma_v <= MAX_SPEED
        ):
            return False
        if t.length is not None and not 0.0 < t.length <= MAX_DISTANCE:
            return False
    return True


class _Prepared:
    """What every check of one scene reads, computed once (built on every call: a frozen
    dataclass costs a microsecond more to build, and a NamedTuple's fields read at half the
    speed of slots, which the checks read dozens of times per jerk)."""

    __slots__ = ("config", "ego", "front", "front_id", "zones")

    def __init__(
        self,
        config: Config,
        ego: Ego,
        zones: tuple[_ZoneBound, ...],  # zones not yet cleared (exit > 0), in scene order
        front: tuple[float, float] | None,  # (gap_lo [m], v_lo [m/s]) of the worst-case front vehicle
        front_id: VehicleId | None = None,
    ) -> None:
        self.config, self.ego, self.zones, self.front, self.front_id = config, ego, zones, front, front_id

    def under(self, config: Config) -> _Prepared:
        """The same scene's preparation read under another config (safe_actions_under shares it
        between configs that agree on what it was computed from)."""
        return _Prepared(config, self.ego, self.zones, self.front, self.front_id)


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
    lane_v_max = lane.v_max
    best, source = ghost_arrival(lane.visible_until, lane_v_max), -1  # source: track index, -1 the ghost
    if best != best:
        raise ShieldInputError(f"lanes[{_lane_index(scene, lane.id)}]", "NaN in v_max or visible_until")
    k, a_other, length_on_lane = config.k, config.other_a_max, zone.length_on_lane
    for m, t in enumerate(lane.tracks):
        if t.bounds is not None:
            d_lo, d_hi, v_lo, v_hi = t.bounds
        else:
            if _surely_later(t.d, t.v, t.sigma_d, t.sigma_v, k, lane_v_max, best):
                continue  # the pruning below holds for its box: skip the box itself
            d_lo, d_hi, v_lo, v_hi = perception_box(t.d, t.v, t.sigma_d, t.sigma_v, k)
        if has_left_zone(d_hi, length_on_lane, t.length):
            continue
        v_cap = lane_v_max if lane_v_max > v_hi else v_hi
        if d_lo > 0.0 and _nx(d_lo / v_cap, -INF) >= best:
            continue  # even at its top speed all the way it comes no sooner than ``best``
        arr = earliest_arrival(d_lo, v_hi, v_cap, a_other)
        if arr < best:
            best, source, box = arr, m, (d_lo, d_hi, v_lo, v_hi)
        elif arr != arr:  # NaN: d_lo > 0.0 failed above, so it reaches here
            raise ShieldInputError(
                f"lanes[{_lane_index(scene, lane.id)}].tracks[{m}]", "NaN in the track or in config.k"
            )
    if source < 0:
        return _ZoneBound(zone_index, zone.enter, zone.exit, best, lane.id, "ghost")
    note = ""
    blocking = lane.tracks[source]
    if best == 0.0 and (length_on_lane is None or blocking.length is None):
        note = "counted as inside the zone until removed: no length known to tell it has left"
    return _ZoneBound(
        zone_index, zone.enter, zone.exit, best, lane.id, f"track {source}", blocking.id, note, box
    )


def _surely_later(
    d: float, v: float, sigma_d: float, sigma_v: float, k: float, lane_v_max: float, best: float
) -> bool:
    """Whether the pruning of :func:`_zone_bound` (``d_lo > 0`` and ``dn(d_lo / v_cap) >= best``)
    certainly holds for the measurement's k-sigma box, decided without the box's outward
    rounding: ``d - k sigma_d`` less ``1e-12 (1 + |d| + k sigma_d)`` is below the box's
    ``d_lo`` (which errs by a few ulps) and ``v + k sigma_v`` plus ``1e-12 (1 + |v| + k
    sigma_v)`` above its ``v_hi``, and a quotient ``1e-12`` relative above ``best`` stays above
    it after the division's and ``dn``'s rounding. NaN anywhere: False (the full path decides
    and raises). tests/test_verifier_unit.py checks the implication."""
    kd = k * sigma_d
    x = d - kd
    if not x > 0.0:
        return False
    kv = k * sigma_v
    vc = v + kv
    if vc != vc:
        return False
    if lane_v_max > vc:  # v_cap as _zone_bound takes it (a NaN lane v_max: the box's v_hi)
        vc = lane_v_max
    x_lo = x - 1e-12 * (1.0 + (d if d > 0.0 else -d) + kd)
    vc_hi = vc + 1e-12 * (1.0 + (v if v > 0.0 else -v) + kv)
    return x_lo > 0.0 and x_lo / vc_hi >= best * (1.0 + 1e-12)


def _lane_index(scene: Scene, lane_id: LaneId) -> int:
    return next(i for i, ln in enumerate(scene.lanes) if ln.id == lane_id)


def _config_has_nan(config: Config) -> bool:
    """Whether a NaN was written into a validated config (its validation bypassed)."""
    total = (
        config.dt + config.j_emg + config.sg_d + config.sg_t + config.k + config.v_max
        + config.a_max + config.a_min + config.other_a_max + config.front_b_max
    )  # fmt: skip
    return total != total


def _validate(scene: Scene, config: Config, passed: Config | None = None) -> None:
    """What every check requires of the scene against the config, and of the config itself.
    ``passed``: a config the scene has passed already. ``validate_scene`` reads only ``v_max``,
    ``a_min``, ``a_max`` and ``k`` of a config, so where those equal ``passed``'s it would pass
    again, and is skipped (NaN is never equal)."""
    if passed is None or not (
        config.v_max == passed.v_max and config.a_min == passed.a_min and config.a_max == passed.a_max
        and config.k == passed.k
    ):
        validate_scene(scene, config)
    if _config_has_nan(config):
        raise ShieldInputError("config", "a field is NaN (validation bypassed)")


def _prepare(scene: Scene, config: Config, defer: bool = False) -> _Prepared:
    """What every check of ``scene`` reads. ``defer``: leave the arrivals of lanes in range
    for :meth:`_ZoneBound.resolved` (the fast verdicts, which resolve what they read)."""
    _validate(scene, config)
    zones = []
    for i, z in enumerate(scene.zones):
        if not z.enter < z.exit:  # also false for NaN: validation was bypassed
            raise ShieldInputError(f"zones[{i}]", f"needs enter < exit, got {z.enter!r}, {z.exit!r}")
        if z.exit <= 0.0:
            continue  # behind the ego: no longer counts
        if defer and _in_range(scene.lane_of(i), config):
            zones.append(_ZoneBound.deferred(scene, i, config))
        else:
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
        t0, t1, s0, v0, a0, j = seg[:6]
        # seg.position(t1), spelled out (here and below: the same operations, so the same
        # floats, without a method call per evaluation; this is the leave check's inner loop)
        if t1 < INF:
            tau = t1 - t0
            end = s0 + tau * (v0 + tau * (0.5 * a0 + tau * j / 6.0))
        else:
            end = INF if v0 > 0.0 else s0
        if end < goal:
            continue
        if t1 == INF:  # cruising at constant speed
            t = t0 + (goal - s0) / v0
        else:
            t = _solve_monotone(seg, goal)
        # Certify: step up from the float root by a few ulps, doubling, until the evaluated
        # position reaches the goal (the segment's end is certified already). Starting at the
        # ulp keeps the certified time within ~1e-15 s of the float root, so recomputing it
        # from a stepped state drifts by no more than that (the float-drift continuation).
        step = math.ulp(t) if t > 0.0 else math.ulp(1.0)
        while t < t1:
            tau = t - t0
            if s0 + tau * (v0 + tau * (0.5 * a0 + tau * j / 6.0)) >= goal:
                return t
            t += step
            step *= 2.0
        return t1 if t1 < INF else INF
    return INF


def _solve_monotone(seg: Segment, goal: float) -> float:
    """Float root of ``seg.position(t) = goal`` in ``[t0, t1]`` (position is nondecreasing):
    safeguarded Newton on the bracket, started from the quadratic's root on a segment of
    constant positive acceleration (most of a leave: ``a_max`` held) and from the tangent at
    ``t0`` otherwise (which also serves absurdly long segments, such as the 1e251 s ramp of a
    1e-250 m/s^2 acceleration, where bisection alone would not reach the tolerance). The start
    only changes how soon Newton stops: the caller certifies whatever it returns. Positions and
    speeds are ``Segment.position`` / ``Segment.speed`` spelled out (the same floats)."""
    t0, hi, s0, v0, a0, j = seg[:6]
    lo = t0
    half_a0 = 0.5 * a0
    half_j = 0.5 * j
    tau = lo - t0
    p_lo = s0 + tau * (v0 + tau * (half_a0 + tau * j / 6.0))
    if p_lo >= goal:
        return lo
    v_lo = v0 + tau * (a0 + half_j * tau)
    if j == 0.0 and a0 > 0.0:
        # constant acceleration: the quadratic's root in its cancellation-free form, a start
        # within a few ulps of the float root (Newton then stops at once)
        d = goal - p_lo
        t = lo + 2.0 * d / (v_lo + math.sqrt(v_lo * v_lo + 2.0 * a0 * d))
    else:
        t = lo + (goal - p_lo) / v_lo if v_lo > 0.0 else 0.5 * (lo + hi)
    if not lo < t < hi:
        t = 0.5 * (lo + hi)
    for _ in range(200):
        tau = t - t0
        f = s0 + tau * (v0 + tau * (half_a0 + tau * j / 6.0)) - goal
        if f >= 0.0:
            hi = t
        else:
            lo = t
        if hi - lo <= 1e-13 * (1.0 + hi):
            break
        v = v0 + tau * (a0 + half_j * tau)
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
    verdict_only: bool = False,
) -> tuple[float, float]:
    """Lower bound [m] on the smallest gap to the worst-case front vehicle over the whole
    trajectory ``segments`` (which ends standing), and the time [s] where it is smallest.

    Fast mode (``thorough=False``) stops as soon as the verdict ``gap > required`` is
    decided: it returns a certified lower bound above ``required``, or a gap the worst case
    actually reaches at or below it. Thorough mode refines every interval until its bound is
    within ``FRONT_TOLERANCE`` of its nodes, so it returns a certified lower bound within that
    tolerance of the true minimum (exhausting the budget only makes the bound lower).

    ``verdict_only`` (fast mode, for callers that read only whether ``gap > required``): the
    node at the end of the last moving segment is checked before the others. The branch and
    bound checks that node in any case unless it has found another at or below ``required``
    (every segment's ends are nodes, checked even with the budget spent), so the verdict is the
    same; only the gap and time returned for a failure may be another node's."""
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
    if verdict_only:  # the ego's standstill: where a failing gap is most often found
        at_end = gap(last, t_end)
        if not at_end > required:
            return at_end, t_end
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
    gap, t_min = _front_gap(segments, front, config, config.sg_d, False, verdict_only=not explain)
    ok = gap > config.sg_d
    if explain:
        tight, t_tight = _front_gap(segments, front, config, config.sg_d, True)
        if (tight > gap) == ok:
            gap, t_min = tight, t_tight
    return ok, gap, t_min


def _front_reached(
    segments: list[Segment], front: tuple[float, float], config: Config, below: float
) -> float | None:
    """A gap [m] to the worst-case front vehicle at or below ``below`` that the ego along
    ``segments`` actually reaches (a node of the fast branch and bound, re-evaluated at its
    time), or ``None`` when the search finds none (the gap then exceeds ``below`` everywhere,
    or an interval was left undecided)."""
    gap, t = _front_gap(segments, front, config, below, False)
    if not gap <= below or not t < INF:
        return None
    gap_lo, v_lo = front
    for sg in segments:
        if sg.t0 <= t <= sg.t1:
            at = dn(front_position(gap_lo, v_lo, config.front_b_max, t) - up(sg.position(t) + POSITION_SLACK))
            return at if at <= below else None
    return None


def _headway_witness(maneuver: str, t: float, headway: float, cfg: Config, z: _ZoneBound) -> Witness:
    """The worst case of zone ``z`` reaches it only ``headway`` [s] after the ego rear leaves
    it at ``t`` [s]."""
    return Witness(
        maneuver, "headway", t, headway, cfg.sg_t, z.zone, z.lane, z.vehicle, z.vehicle_id, z.note, z.box
    )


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
    at_v_max = _nx(distance / config.v_max, -INF)
    # (sqrt(v^2 + 2 a d) - v) / a = 2 d / (v + sqrt(v^2 + 2 a d)), a form without cancellation
    a2 = 2.0 * config.a_max
    root = _nx(math.sqrt(_nx(_nx(v * v, INF) + _nx(a2 * distance, INF), INF)), INF)
    accelerating = _nx(2.0 * distance / _nx(v + root, INF), -INF)
    return at_v_max if at_v_max > accelerating else accelerating


def _stop_check(
    prep: _Prepared,
    s1: float,
    v1: float,
    a1: float,
    t1: float,
    jerk: float | None,
    explain: bool,
) -> ManeuverCheck:
    """The emergency stop from the state ``(s1, v1, a1)`` at ``t1`` after the step of ``jerk``
    (``None``: the current state)."""
    cfg = prep.config
    witnesses: list[Witness] = []
    margin = INF
    nearest: _ZoneBound | None = None
    feasible = True
    for z in prep.zones:
        if z.exit <= s1:
            continue
        if z.enter <= s1:
            if not explain:
                return _FAST_FAIL
            feasible = False
            witnesses.append(Witness("stop", "inside_zone", t1, -INF, cfg.sg_d, z.zone, z.lane, None))
            margin = -INF
        elif nearest is None or z.enter < nearest.enter:
            nearest = z
    d_stop = stopping_distance(v1, a1, cfg)
    if feasible and nearest is not None:
        margin = _nx(_nx(nearest.enter - s1, -INF) - d_stop, -INF)
        if not margin > cfg.sg_d:
            if not explain:
                return _FAST_FAIL
            feasible = False
            witnesses.append(Witness("stop", "zone_ahead", t1, margin, cfg.sg_d, nearest.zone, nearest.lane))
    front_gap = None
    front = prep.front
    if front is not None:
        # The front vehicle never goes back and the ego never passes its stopping point: when
        # that bound already holds, the gap holds at every instant.
        quick = _nx(front[0] - _nx(_nx(s1 + d_stop, INF) + POSITION_SLACK, INF), -INF)
        if not explain and quick > cfg.sg_d:
            return _FAST_PASS  # feasible: an infeasible fast check has returned above
        segs = _step_segments(prep, jerk) + _maneuver(v1, a1, ((-cfg.j_emg, INF),), cfg, t1, s1)
        front_ok, front_gap, t_min = _front_verdict(segs, front, cfg, explain)
        if not front_ok:
            feasible = False
            witnesses.append(_front_witness("stop", t_min, front_gap, prep))
    return ManeuverCheck(feasible, margin, (), front_gap, tuple(witnesses))


def _leave_steps(t_last: float, t_start: float, config: Config) -> int:
    """The whole decision steps of +j_emg the leave takes from ``t_start`` [s] before its brake:
    ``ceil((t_last - t_start) / dt)`` with ``t_last`` [s] when the last zone is cleared,
    rounded up, so the brake never starts before the last zone is cleared."""
    return math.ceil(up(up(t_last - t_start) / config.dt)) if t_last > t_start else 0


def _brake_clear_of_front(prep: _Prepared, s: float, v: float, a: float) -> bool:
    """Whether the front gap holds along a brake at -j_emg from ``(s, v, a)`` [m, m/s, m/s^2]
    to standstill by :func:`_front_gap`'s quick bound with the brake's final position bounded
    above by ``s + stopping_distance(v, a) + 4 POSITION_SLACK`` (proofs: ``front.brake_end``):
    where it does, the quick bound on the brake's own segments holds too (their evaluated end
    is within ``POSITION_SLACK`` of the exact one, and as ``gap_lo <= 1e6`` m, the validated
    limit, every value is then below 2^20 m, where each rounding errs by under 2^-32 m, far
    below the 2 POSITION_SLACK to spare), and so does the first node, which decides when no
    segment moves, so the verdict is the same without them."""
    assert prep.front is not None
    cfg = prep.config
    end = _nx(_nx(s + stopping_distance(v, a, cfg), INF) + 4.0 * POSITION_SLACK, INF)
    return _nx(prep.front[0] - end, -INF) > cfg.sg_d


def _leave_then_brake(t_last: float, t_start: float, config: Config) -> tuple[tuple[float, float], ...]:
    """The leave maneuver from time ``t_start`` [s] as one constant jerk per decision step
    (DESIGN.md): +j_emg for :func:`_leave_steps` whole steps, then -j_emg to standstill."""
    n_steps = _leave_steps(t_last, t_start, config)
    if n_steps == 0:
        return ((-config.j_emg, INF),)
    return ((config.j_emg, n_steps * config.dt), (-config.j_emg, INF))


def _leave_check(
    prep: _Prepared,
    s1: float,
    v1: float,
    a1: float,
    t1: float,
    jerk: float | None,
    explain: bool,
) -> ManeuverCheck:
    """The emergency leave from the state after the step (as :func:`_stop_check`)."""
    cfg = prep.config
    witnesses: list[Witness] = []
    headways: list[tuple[int, float]] = []
    feasible = True
    margin = INF
    t_last = t1
    remaining = [z.resolved() for z in prep.zones if z.exit > s1]
    if not explain:
        for z in remaining:
            # No history covers the distance sooner than at v_max, or than from v1 at a_max:
            # when even that is too late, the certified clearing time is too (same verdict).
            lower = _clearing_time_lower(_nx(z.exit - s1, -INF), v1, cfg)
            if not _nx(z.t_arr - _nx(t1 + lower, -INF), INF) > cfg.sg_t:
                return _FAST_FAIL
    if remaining:
        leave: list[Segment] = []
        run(v1, a1, cfg.j_emg, INF, cfg, leave, t1, s1)  # = _maneuver(v1, a1, ((j_emg, inf),), ...)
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
            # The plan of _leave_then_brake, built phase by phase (as _maneuver does) so that
            # its brake is built only where the quick bound with the brake's end bounded
            # (_brake_clear_of_front) does not decide the gap already.
            plan_segs: list[Segment] = []
            s, v, a, t = s1, v1, a1, t1
            n_steps = _leave_steps(t_last, t1, cfg)
            if n_steps:
                s, v, a = run(v1, a1, cfg.j_emg, n_steps * cfg.dt, cfg, plan_segs, t1, s1)
                t += n_steps * cfg.dt
            if explain or not _brake_clear_of_front(prep, s, v, a):
                run(v, a, -cfg.j_emg, INF, cfg, plan_segs, t, s)
                segs = _step_segments(prep, jerk) + plan_segs
                front_ok, front_gap, t_min = _front_verdict(segs, prep.front, cfg, explain)
                if not front_ok:
                    feasible = False
                    witnesses.append(_front_witness("leave", t_min, front_gap, prep))
    if not explain:
        return _FAST_PASS if feasible else _FAST_FAIL
    return ManeuverCheck(feasible, margin, tuple(headways), front_gap, tuple(witnesses))


# What the fast path (``explain=False``) returns: only ``.feasible`` / ``.safe`` is read from
# these (by ``safe_actions``, ``is_safe_state``, ``emergency_action``); they never leave the
# module, and sharing them spares building results nobody reads.
_FAST_PASS = ManeuverCheck(True, INF)
_FAST_FAIL = ManeuverCheck(False, -INF)
_FAST_SAFE = Verdict(True, None, "stop", _FAST_PASS, _FAST_FAIL, ())
_FAST_UNSAFE = Verdict(False, None, None, _FAST_FAIL, _FAST_FAIL, ())


def _step_segments(prep: _Prepared, jerk: float | None) -> list[Segment]:
    """The step's own segments (none for the current state), computed only where a check needs
    them (most do not)."""
    segs: list[Segment] = []
    if jerk is not None:
        run(prep.ego.v, prep.ego.a, jerk, prep.config.dt, prep.config, segs)
    return segs


def _evaluate(
    prep: _Prepared, jerk: float | None, explain: bool, after: tuple[float, float, float] | None = None
) -> Verdict:
    """PSA of ``jerk`` (``None``: PSS of the current state). With ``explain=False`` only
    ``.safe`` of the result means anything (see ``_FAST_SAFE``). ``after``: the step's
    ``run(ego.v, ego.a, jerk, dt, config)`` when the caller has it already."""
    cfg = prep.config
    ego = prep.ego
    step_witnesses: list[Witness] = []
    if jerk is None:
        s1, v1, a1, t1 = 0.0, ego.v, ego.a, 0.0
    else:
        s1, v1, a1 = run(ego.v, ego.a, jerk, cfg.dt, cfg) if after is None else after
        t1 = cfg.dt
        # Zones the ego leaves during the step: PSS at dt no longer sees them.
        step: list[Segment] | None = None
        for z in prep.zones:
            if z.exit <= s1:
                z = z.resolved()
                if step is None:
                    step = _step_segments(prep, jerk)
                t_out = min(_time_to_reach(step, z.exit), cfg.dt)
                headway = _nx(z.t_arr - t_out, -INF)
                if not headway > cfg.sg_t:
                    if not explain:
                        return _FAST_UNSAFE
                    step_witnesses.append(_headway_witness("step", t_out, headway, cfg, z))
    stop = _stop_check(prep, s1, v1, a1, t1, jerk, explain)
    if stop.feasible and not explain:
        return _FAST_SAFE  # (a failed step has returned above)
    leave = _leave_check(prep, s1, v1, a1, t1, jerk, explain)
    if not explain:  # (no step witness: a failed step has returned above)
        return _FAST_SAFE if leave.feasible else _FAST_UNSAFE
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
    return _evaluate(_prepare(scene, cfg, defer=True), None, explain=False).safe


def safe_actions(scene: Scene, config: Config | None = None) -> tuple[float, ...]:
    """The proactively safe actions (PSA) among ``config.actions``, in order."""
    cfg = DEFAULT_CONFIG if config is None else config
    prep = _prepare(scene, cfg, defer=True)
    return tuple([j for j in cfg.actions if _evaluate(prep, j, False).safe])


def is_safe_action(scene: Scene, jerk: float, config: Config | None = None) -> bool:
    """PSA of one jerk [m/s^3]: ``check(scene, jerk, config).safe`` without the margins and
    witnesses (the same fast search decides both), for jerks outside ``config.actions``."""
    cfg = DEFAULT_CONFIG if config is None else config
    j = read_jerk(jerk)
    return _evaluate(_prepare(scene, cfg, defer=True), j, explain=False).safe


def safe_actions_under(scene: Scene, configs: Sequence[Config]) -> tuple[tuple[float, ...], ...]:
    """``safe_actions(scene, c)`` for each config ``c`` of ``configs``, in order (e.g. an env's
    shield mask and a policy's own). The scene is validated against each config; the
    worst-case arrivals and the front box, which read only ``k`` and ``other_a_max`` of a
    config, are computed once for configs that agree on both."""
    if isinstance(configs, Config) or not isinstance(configs, Sequence):
        raise ShieldInputError("configs", "must be a sequence of Config")
    out: list[tuple[float, ...]] = []
    shared: list[_Prepared] = []
    # the step of each jerk, shared by configs with the same dt and ego limits (all run reads)
    steps: dict[tuple[float, float, float, float, float], tuple[float, float, float]] = {}
    for i, cfg in enumerate(configs):
        if not isinstance(cfg, Config):
            raise ShieldInputError(f"configs[{i}]", f"must be a Config, got {type(cfg).__name__}")
        # (== on the floats themselves: a tuple compare would call one NaN object equal to itself)
        prep = next((p for p in shared if p.config.k == cfg.k and p.config.other_a_max == cfg.other_a_max),
                    None)
        if prep is None:
            prep = _prepare(scene, cfg, defer=True)
            shared.append(prep)
        else:
            _validate(scene, cfg, prep.config)
            prep = prep.under(cfg)
        safe = []
        for j in cfg.actions:
            key = (j, cfg.dt, cfg.v_max, cfg.a_max, cfg.a_min)  # floats from validated configs
            after = steps.get(key)
            if after is None:
                after = steps[key] = run(prep.ego.v, prep.ego.a, j, cfg.dt, cfg)
            if _evaluate(prep, j, False, after).safe:
                safe.append(j)
        out.append(tuple(safe))
    return tuple(out)


def safe_action_mask(scene: Scene, config: Config | None = None) -> tuple[bool, ...]:
    """PSA of each of ``config.actions``, in order."""
    cfg = DEFAULT_CONFIG if config is None else config
    prep = _prepare(scene, cfg, defer=True)
    return tuple([_evaluate(prep, j, False).safe for j in cfg.actions])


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


def _front_within_sg_d(prep: _Prepared) -> bool:
    """Whether the worst-case front vehicle is no more than ``sg_d`` ahead now (``gap_lo <=
    sg_d``): then no jerk is PSA (``proofs``: ``front.within_sg_d_now``). Every check of the front
    gap starts where every trajectory does, at position 0 at time 0: its quick bounds
    (``gap_lo`` less a final position, which is ``>= -POSITION_SLACK``, less the slack) and
    its first node (the front's position at 0, ``<= gap_lo``, less the slack) are all at
    most ``gap_lo``, so neither maneuver's front check passes, at any jerk."""
    return prep.front is not None and not prep.front[0] > prep.config.sg_d


def emergency_action(scene: Scene, config: Config | None = None) -> EmergencyAction:
    """The PSA jerk of smallest magnitude on the 0.01 m/s^3 grid of ``[-j_emg, j_emg]``
    (ties: the negative), ``verified=True``: the first of :func:`emergency_candidates` that is
    PSA. The PSA set need not be an interval; the search (:class:`_GridSearch`) decides every
    candidate it skips by a certificate over an interval of jerks (``proofs/monotone.py``) and
    checks the candidate it returns, so its answer is the scan's.

    When none is PSA: the float-drift continuation (below); failing that, brake at ``-j_emg``
    (``verified=False``), except when the emergency stop can no longer end short of the next
    zone not yet cleared (ignoring ``sg_d``), no worst-case vehicle is in that zone (nor in any
    further zone not yet cleared) now, and the front gap under the leave maneuver stays
    positive: then commit to leaving at ``+j_emg`` (still ``verified=False``).
    """
    cfg = DEFAULT_CONFIG if config is None else config
    prep = _prepare(scene, cfg)
    j = None
    if not _front_within_sg_d(prep):
        j = _GridSearch(prep).first(lambda j: _evaluate(prep, j, explain=False).safe, _psa_alternatives(cfg))
    if j is not None:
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
        floor = cfg.sg_d - DRIFT_FLOOR
        # A gap the worst case reaches below the floor settles that the maneuver did not hold
        # (the tight bound is below it too); only a maneuver that may hold needs the tight one.
        reached = _front_reached(segs, prep.front, cfg, floor - _band(floor, prep.front[0]))
        if reached is not None:
            return reached
        return _front_gap(segs, prep.front, cfg, floor, True, DRIFT_STEP)[0]
    need = max(own - _allowance(own), cfg.sg_d - DRIFT_FLOOR)
    gap = _front_gap(segs, prep.front, cfg, need, False)[0]
    return gap if gap > need else -INF


def _stop_margins(
    prep: _Prepared,
    state: tuple[float, float, float, float],
    prefix: list[Segment],
    own: _Margins | None,
    threshold: float | None = None,
) -> _Margins | None:
    """The emergency stop's margins from ``state = (s1, v1, a1, t1)`` (``None`` when the ego is
    inside a zone there: no stop). With ``threshold``, the front margin is left out (``None``)
    when a zone margin is already more than DRIFT_FLOOR below it."""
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
    if threshold is not None and not _zones_held(zones, threshold):
        return _Margins(zones, None)
    segs = prefix + _maneuver(v1, a1, ((-cfg.j_emg, INF),), cfg, t1, s1)
    return _Margins(zones, _drift_front(segs, prep, None if own is None else own.front))


def _leave_margins(
    prep: _Prepared,
    state: tuple[float, float, float, float],
    prefix: list[Segment],
    own: _Margins | None,
    threshold: float | None = None,
) -> _Margins | None:
    """The emergency leave's margins from ``state`` (``None`` when it never clears a zone;
    ``threshold`` as for :func:`_stop_margins`)."""
    s1, v1, a1, t1 = state
    cfg = prep.config
    remaining = [z for z in prep.zones if z.exit > s1]
    zones = {}
    t_last = t1
    if remaining:
        leave: list[Segment] = []
        run(v1, a1, cfg.j_emg, INF, cfg, leave, t1, s1)  # = _maneuver(v1, a1, ((j_emg, inf),), ...)
        for z in remaining:
            t_clear = _time_to_reach(leave, z.exit)
            if t_clear == INF:
                return None
            zones[z.zone] = dn(z.t_arr - t_clear)
            t_last = max(t_last, t_clear)
    front = None
    if prep.front is not None and (threshold is None or _zones_held(zones, threshold)):
        segs = prefix + _maneuver(v1, a1, _leave_then_brake(t_last, t1, cfg), cfg, t1, s1)
        front = _drift_front(segs, prep, None if own is None else own.front)
    return _Margins(zones, front)


def _zones_held(zones: dict[int, float], threshold: float) -> bool:
    """Whether every zone margin is within ``DRIFT_FLOOR`` of ``threshold`` or above it."""
    return all(m >= threshold - DRIFT_FLOOR for m in zones.values())


def _held_within_drift(margins: _Margins | None, threshold: float, cfg: Config) -> bool:
    """Whether every margin is within ``DRIFT_FLOOR`` of its threshold or above it."""
    if margins is None or not _zones_held(margins.zones, threshold):
        return False
    return margins.front is None or margins.front >= cfg.sg_d - DRIFT_FLOOR


def _allowance(scale: float) -> float:
    """How much of a margin of magnitude ``scale`` (m or s) a continued step may lose."""
    return DRIFT_STEP * (1.0 + abs(scale))


def _need(own: float | None, threshold: float, scale: float) -> float:
    """What a successor's margin must reach: no more than ``DRIFT_STEP (1 + scale)`` below this
    state's own (when it has one for the same zone) and no more than DRIFT_FLOOR below the
    threshold."""
    need = threshold - DRIFT_FLOOR
    if own is not None and own - _allowance(scale) > need:
        need = own - _allowance(scale)
    return need


def _kept(margin: float, own: float | None, threshold: float, scale: float) -> bool:
    """A successor's margin kept (:func:`_need`; NaN: not kept)."""
    return margin >= _need(own, threshold, scale)


def _keeps(succ: _Margins | None, own: _Margins, threshold: float, scales: dict[int, float]) -> bool:
    """Whether the successor keeps every margin of ``own`` (see :func:`_kept`; ``scales``: each
    zone's); a zone the successor no longer sees was checked during the step."""
    if succ is None:
        return False
    if not all(_kept(m, own.zones.get(zone), threshold, scales[zone]) for zone, m in succ.zones.items()):
        return False
    return succ.front is None or succ.front > -INF


class _Held(NamedTuple):
    """A maneuver that held within drift at this state: its name, its own margins, the
    threshold of its zone margins and each zone's scale (:func:`_allowance`)."""

    name: str
    own: _Margins
    threshold: float
    scales: dict[int, float]


def _held_maneuvers(prep: _Prepared) -> list[_Held]:
    """The maneuvers that held within drift at this state (stop first)."""
    cfg = prep.config
    ego = prep.ego
    now = (0.0, ego.v, ego.a, 0.0)
    held: list[_Held] = []
    stop_own = _stop_margins(prep, now, [], None, cfg.sg_d)
    if stop_own is not None and _held_within_drift(stop_own, cfg.sg_d, cfg):
        held.append(_Held("stop", stop_own, cfg.sg_d, {z.zone: z.enter for z in prep.zones}))
    leave_own = _leave_margins(prep, now, [], None, cfg.sg_t)
    if leave_own is not None and _held_within_drift(leave_own, cfg.sg_t, cfg):
        held.append(_Held("leave", leave_own, cfg.sg_t, {z.zone: z.t_arr for z in prep.zones}))
    return held


def _continued_by(prep: _Prepared, held: list[_Held], j: float) -> str | None:
    """The first held maneuver whose margins the successor of jerk ``j`` keeps (DESIGN.md,
    "Float drift"), or ``None``."""
    cfg = prep.config
    ego = prep.ego
    step: list[Segment] = []
    s1, v1, a1 = run(ego.v, ego.a, j, cfg.dt, cfg, step)
    state = (s1, v1, a1, cfg.dt)
    for h in held:
        # zones left during the step: their headway at the moment the rear is out
        left = [z for z in prep.zones if z.exit <= s1]
        refs = h.own.zones if h.name == "leave" else {}
        headways = [(z, dn(z.t_arr - min(_time_to_reach(step, z.exit), cfg.dt))) for z in left]
        if not all(_kept(hw, refs.get(z.zone), cfg.sg_t, z.t_arr) for z, hw in headways):
            continue
        margins = _stop_margins if h.name == "stop" else _leave_margins
        if _keeps(margins(prep, state, step, h.own), h.own, h.threshold, h.scales):
            return h.name
    return None


def _drift_alternatives(prep: _Prepared, held: list[_Held]) -> list[_Alternative]:
    """What each held maneuver's continuation requires, as the grid search's thresholds."""
    cfg = prep.config
    out = []
    for h in held:
        own = h.own
        refs = own.zones if h.name == "leave" else {}
        front = -INF
        if own.front is not None:
            front = max(own.front - _allowance(own.front), cfg.sg_d - DRIFT_FLOOR)
        scale = (lambda z: z.t_arr) if h.name == "leave" else (lambda z: z.enter)
        out.append(
            _Alternative(
                h.name,
                functools.partial(_step_need, refs, cfg.sg_t),
                functools.partial(_zone_need, own.zones, h.threshold, scale),
                front,
            )
        )
    return out


def _step_need(refs: dict[int, float], threshold: float, z: _ZoneBound) -> float:
    return _need(refs.get(z.zone), threshold, z.t_arr)


def _zone_need(
    own: dict[int, float], threshold: float, scale: Callable[[_ZoneBound], float], z: _ZoneBound
) -> float:
    return _need(own.get(z.zone), threshold, scale(z))


def _continue_within_drift(prep: _Prepared) -> EmergencyAction | None:
    """The float-drift continuation (above), or ``None`` when no maneuver held within drift:
    the first jerk of :func:`emergency_candidates` whose successor keeps the margins of a
    maneuver that held, found by the grid search."""
    held = _held_maneuvers(prep)
    if not held:
        return None
    alts = _drift_alternatives(prep, held)
    j = _GridSearch(prep).first(lambda j: _continued_by(prep, held, j) is not None, alts)
    if j is None:
        return None
    name = _continued_by(prep, held, j)
    return EmergencyAction(
        j,
        True,
        f"PSA within float drift: continued the {name} maneuver (no jerk is PSA by its "
        f"recomputed margins; every margin stays within {DRIFT_STEP:g} (1 + its scale) of "
        f"this state's and {DRIFT_FLOOR:g} of its threshold)",
    )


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


# ----------------------------------------------------------------------------------------
# The emergency grid search: the first candidate of emergency_candidates (in order of
# magnitude, the negative first) that a predicate accepts (PSA, or the drift continuation),
# with the same answer as scanning them all. Candidates it skips are decided by certificates
# over intervals of jerks; the candidate it returns is checked by the predicate itself.
#
# Why a certificate holds (proofs/monotone.py, the obligations monotone.*): along a jerk
# program the ego's (a, v, s) are ordered by the program (a higher jerk at every instant gives
# a higher acceleration, speed and position) until the lower trajectory first comes to a
# standstill after moving; a trajectory that then stands forever stays below. Every maneuver
# the verifier checks is such a program: the step's jerk j, then -j_emg (stop), +j_emg
# (leave), or +j_emg for whole steps then -j_emg (the leave's front check). So for grid jerks
# ja <= j <= jb of one side of 0:
#
# * lower envelope (any family): ja's trajectory, standing forever from its first standstill;
# * upper envelope: jb's trajectory when no member goes again after standing; when every
#   member does (a stop inside the step followed by j > 0, or the leave's dip to a standstill
#   from a hard-braking state), jb's trajectory until ja's standstill time, then from rest at
#   jb's standstill position under jb's program (the stand positions and times are ordered);
#   mixed intervals get no certificate (they are split).
#
# Position envelopes bound the quantities every check reads: the position after the step
# (zone classes), the time the rear leaves a zone (step and leave headways: the upper
# envelope reaches it first), the stopping point (stop margin: the lower one ends first) and
# the front gap (the lower one is behind at every instant). A check that fails on an envelope
# by more than its band fails at every jerk between: the band exceeds the float error of the
# recomputed margins. SEARCH_BAND (relative) covers trajectories that move again after a
# standstill, whose float reset time errs by up to ~1e-8 s at a tangent touch (proofs finding
# 6); SEARCH_BAND_TIGHT the stop's distances for jerks <= 0, which never move again after a
# standstill (their error is a few ulps; E9 bounds the stopping distance's by 1e-10).

SEARCH_BAND = 1e-6
SCAN_BELOW = 2  # intervals of fewer grid jerks are scanned: a certificate costs about two checks
SEARCH_BAND_TIGHT = 1e-9


def _band(*scales: float, rel: float = SEARCH_BAND) -> float:
    """The certificates' band [m or s] for quantities of the given magnitudes."""
    return rel * (1.0 + sum(abs(x) for x in scales))


class _Alternative(NamedTuple):
    """One way a jerk is accepted: the step's zones left during it keep ``step_need`` (s) and
    the maneuver ``maneuver`` ("stop" or "leave") holds: its zone margins keep ``zone_need``
    (m for the stop's nearest zone, s for the leave's headways) and its front gap exceeds
    ``front_need`` (m)."""

    maneuver: str
    step_need: Callable[[_ZoneBound], float]
    zone_need: Callable[[_ZoneBound], float]
    front_need: float


def _psa_alternatives(cfg: Config) -> tuple[_Alternative, _Alternative]:
    """PSA: the step's headways above sg_t, then the stop or the leave."""
    t = cfg.sg_t
    return (
        _Alternative("stop", lambda z: t, lambda z: cfg.sg_d, cfg.sg_d),
        _Alternative("leave", lambda z: t, lambda z: t, cfg.sg_d),
    )


def _moving(sg: Segment) -> bool:
    """Whether the ego moves during the segment."""
    return sg.t1 > sg.t0 and (sg.v0 > 0.0 or sg.a0 > 0.0 or sg.j > 0.0)


def _first_stand(segs: list[Segment]) -> int | None:
    """Index of the first segment that starts at a standstill after the trajectory moved."""
    moved = False
    for k, sg in enumerate(segs):
        if moved and sg.v0 == 0.0 and sg.a0 == 0.0:
            return k
        if _moving(sg):
            moved = True
    return None


def _moves_from(segs: list[Segment], k: int) -> bool:
    """Whether the trajectory moves at or after segment ``k``."""
    return any(_moving(sg) for sg in segs[k:])


def _go_time(segs: list[Segment], k: int) -> float:
    """When the trajectory first moves at or after segment ``k`` [s] (``inf``: never)."""
    return next((sg.t0 for sg in segs[k:] if _moving(sg)), INF)


def _end(segs: list[Segment]) -> float:
    """The final position [m] of a trajectory that ends standing (or its last finite one)."""
    last = segs[-1]
    return last.position(last.t1) if last.t1 < INF else last.s0


def _until(segs: list[Segment], t: float) -> list[Segment]:
    """The part of ``segs`` before time ``t``."""
    return [sg if sg.t1 <= t else sg._replace(t1=t) for sg in segs if sg.t0 < t]


class _Probe:
    """One grid jerk's step and maneuvers, computed on demand (the search's view of it)."""

    __slots__ = ("_clear", "_d_stop", "_front", "_leave", "a1", "j", "prep", "s1", "step", "v1")

    def __init__(self, prep: _Prepared, j: float) -> None:
        cfg = prep.config
        self.prep = prep
        self.j = j
        self.step: list[Segment] = []
        self.s1, self.v1, self.a1 = run(prep.ego.v, prep.ego.a, j, cfg.dt, cfg, self.step)
        self._d_stop: float | None = None
        self._leave: list[Segment] | None = None
        self._clear: dict[int, float] = {}
        self._front: dict[int, list[Segment]] = {}

    def d_stop(self) -> float:
        if self._d_stop is None:
            self._d_stop = stopping_distance(self.v1, self.a1, self.prep.config)
        return self._d_stop

    def stop(self) -> list[Segment]:
        """The step, then the emergency stop."""
        return self.leave_front(0)

    def leave(self) -> list[Segment]:
        """The step, then the emergency leave (+j_emg for ever)."""
        if self._leave is None:
            cfg = self.prep.config
            self._leave = self.step + _maneuver(self.v1, self.a1, ((cfg.j_emg, INF),), cfg, cfg.dt, self.s1)
        return self._leave

    def leave_front(self, n: int) -> list[Segment]:
        """The step, then +j_emg for ``n`` whole steps, then -j_emg (n = 0: the stop)."""
        got = self._front.get(n)
        if got is None:
            cfg = self.prep.config
            plan = ((cfg.j_emg, n * cfg.dt), (-cfg.j_emg, INF)) if n else ((-cfg.j_emg, INF),)
            got = self.step + _maneuver(self.v1, self.a1, plan, cfg, cfg.dt, self.s1)
            self._front[n] = got
        return got

    def clear_estimate(self, z: _ZoneBound) -> float:
        """The float time [s] the leave reaches zone ``z``'s exit (``inf``: never), not
        certified: for choosing a split only, which decides no verdict."""
        got = self._clear.get(z.zone)
        if got is not None:
            return got
        goal = z.exit + POSITION_SLACK
        for seg in self.leave():
            if seg.t1 == INF:
                return seg.t0 + (goal - seg.s0) / seg.v0 if seg.v0 > 0.0 else INF
            if seg.position(seg.t1) >= goal:
                return _solve_monotone(seg, goal)
        return INF

    def clear(self, z: _ZoneBound) -> float:
        """The certified time [s] the leave clears zone ``z`` (as ``_leave_check`` computes it)."""
        got = self._clear.get(z.zone)
        if got is None:
            got = _time_to_reach(self.leave(), z.exit)
            self._clear[z.zone] = got
        return got


@functools.lru_cache(maxsize=16)
def _grid_sides(config: Config) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """:func:`emergency_candidates` split by sign: ``(0, -0.01, -0.02, ...)`` and
    ``(0.01, 0.02, ...)``, each in order of magnitude."""
    cands = emergency_candidates(config)
    return tuple(c for c in cands if c <= 0.0), tuple(c for c in cands if c > 0.0)


class _GridSearch:
    """The first of :func:`emergency_candidates` that a predicate accepts (:meth:`first`).
    Probes are shared between searches on the same scene; ``evaluations`` counts the calls of
    the predicate and ``probes`` the jerks whose trajectories were computed."""

    def __init__(self, prep: _Prepared) -> None:
        self.prep = prep
        self.neg, self.pos = _grid_sides(prep.config)
        self._probes: dict[float, _Probe] = {}
        self.evaluations = 0
        # every jerk <= 0 gives the same step (run's standing branch): see _side
        self.stands = stands_under_braking(prep.ego.v, prep.ego.a)

    @property
    def probes(self) -> int:
        return len(self._probes)

    def probe(self, j: float) -> _Probe:
        got = self._probes.get(j)
        if got is None:
            got = self._probes[j] = _Probe(self.prep, j)
        return got

    def first(self, accept: Callable[[float], bool], alternatives: Sequence[_Alternative]) -> float | None:
        """The first candidate ``accept`` takes (None: none). ``alternatives`` state what
        ``accept`` requires (a jerk it accepts satisfies one of them), for the certificates.
        ``accept`` must read the jerk only through the step, ``run(ego.v, ego.a, jerk, dt,
        config)``'s segments and state (the PSA verdict and the drift continuation's test do)."""
        memo: dict[float, bool] = {}

        def acc(j: float) -> bool:
            got = memo.get(j)
            if got is None:
                self.evaluations += 1
                got = memo[j] = accept(j)
            return got

        n = self._side(self.neg, len(self.neg), acc, alternatives, True)
        # positive candidates of smaller magnitude than neg[n]: pos[:n - 1] (ties go negative)
        p = self._side(self.pos, len(self.pos) if n is None else n - 1, acc, alternatives, False)
        if p is not None:
            return self.pos[p]
        return None if n is None else self.neg[n]

    def _side(
        self,
        seq: Sequence[float],
        limit: int,
        acc: Callable[[float], bool],
        alts: Sequence[_Alternative],
        down: bool,
    ) -> int | None:
        """First index in ``seq[:limit]`` accepted; ``down``: jerks decrease along ``seq``.

        Any split is sound (each part is decided by its own certificate or scan); the splits
        only decide the cost. An interval is certified as a whole first; when that fails, it
        is split where a margin crosses its need (:meth:`_split`), and the part before the
        crossing is searched first. At a crossing the last jerk before it is decided on its own:
        its margin is the nearest to the need, within a certificate's band of it often enough
        that no interval ending there is certified (the chain of failed certificates that a
        split at the crossing itself gave on scenes with a flat margin: the worst cost)."""
        if limit <= 0:
            return None
        if down and self.stands:
            # The ego stands and every jerk of this side (all <= 0) gives run's standing step:
            # the same segments and state, so ``accept`` gives one answer to them all.
            return 0 if acc(seq[0]) else None

        def scan(lo: int, hi: int) -> int | None:
            return next((i for i in range(lo, hi + 1) if acc(seq[i])), None)

        def search(lo: int, hi: int, first: bool) -> int | None:
            """``first``: ``seq[lo]`` is predicted accepted, so it is checked before the
            certificate."""
            if hi - lo < SCAN_BELOW:
                return scan(lo, hi)
            if first and acc(seq[lo]):
                return lo
            if self._excluded(seq[hi] if down else seq[lo], seq[lo] if down else seq[hi], alts):
                return None
            k, crossed, peel = self._split(seq, lo, hi, alts)
            start = lo + 1 if first else lo  # seq[lo] is decided when first
            end = k - 2 if crossed else k - 1  # the jerk before a crossing: on its own
            got = search(start, end, False) if end >= start else None
            if got is None and crossed and k - 1 >= start and acc(seq[k - 1]):
                got = k - 1
            return got if got is not None else search(k, hi, peel)

        return search(0, limit - 1, False)

    # ---- certificates ---------------------------------------------------------------------
    def _prefix_bounds(self, A: _Probe, B: _Probe) -> tuple[float, float, float, list[Segment], bool] | None:
        """Bounds over the interval on the position after the step (lower, upper), the speed
        after it (upper), the step's upper envelope and whether every member stands and goes
        again inside the step; ``None`` when the members differ in that."""
        ka, kb = _first_stand(A.step), _first_stand(B.step)
        goes_a = ka is not None and _moves_from(A.step, ka)
        goes_b = kb is not None and _moves_from(B.step, kb)
        if not goes_a and not goes_b:
            return A.s1, B.s1, B.v1, B.step, False
        if not (goes_a and goes_b) or ka is None or kb is None:
            return None
        cfg = self.prep.config
        t_a = A.step[ka].t0
        upper = _until(B.step, t_a)
        s, v, _ = run(0.0, 0.0, B.j, cfg.dt - t_a, cfg, upper, t_start=t_a, s_start=B.step[kb].s0)
        lower = self._lower(A.step, B.step, A.j, ())
        return _end(lower), s, v, upper, True

    def _leave_upper(self, A: _Probe, B: _Probe) -> list[Segment] | None:
        """The leave family's upper envelope (``B.leave()`` when no member stands), or None
        when only some members stand."""
        la, lb = A.leave(), B.leave()
        ka, kb = _first_stand(la), _first_stand(lb)
        if ka is None and kb is None:
            return lb
        if ka is None or kb is None:
            return None
        cfg = self.prep.config
        t_a, p_b = la[ka].t0, lb[kb].s0
        upper = _until(lb, t_a)
        t, s = t_a, p_b
        v, a = 0.0, 0.0
        if t < cfg.dt:
            s, v, a = run(v, a, B.j, cfg.dt - t, cfg, upper, t_start=t, s_start=s)
            t = cfg.dt
        run(v, a, cfg.j_emg, INF, cfg, upper, t_start=t, s_start=s)
        return upper

    def _lower(
        self, segs: list[Segment], go_ref: list[Segment], jerk: float, tail: tuple[tuple[float, float], ...]
    ) -> list[Segment]:
        """The lower envelope of a family from its lowest member's trajectory ``segs``: that
        trajectory until its first standstill, standing until the latest time any member moves
        again (the go time of ``go_ref``, the highest member's trajectory of the same family
        with the maneuver it goes on with; go times are ordered like stand times), then from
        rest under the lowest program: ``jerk`` until dt, then ``tail`` = ((jerk, until
        [s]), ...). Without a standstill that is followed by a move: ``segs`` itself."""
        k = _first_stand(segs)
        if k is None or not _moves_from(segs, k):
            return segs
        kb = _first_stand(go_ref)
        go = _go_time(go_ref, kb) if kb is not None else INF
        t_a, p_a = segs[k].t0, segs[k].s0
        if go < t_a:
            go = t_a
        out = [*segs[:k], Segment(t_a, go, p_a, 0.0, 0.0, 0.0, 0.0, 0.0)]
        if go == INF:
            return out
        cfg = self.prep.config
        t, s, v, a = go, p_a, 0.0, 0.0
        for jk, until in ((jerk, cfg.dt), *tail):
            if until > t:
                s, v, a = run(v, a, jk, until - t, cfg, out, t_start=t, s_start=s)
                t = until
        return out

    def _front_fails(self, segs: list[Segment], need: float) -> bool:
        """Whether the worst-case front gap along ``segs`` actually falls to ``need`` less the
        band at some instant."""
        prep = self.prep
        assert prep.front is not None
        moving = [sg for sg in segs if sg.t1 < INF]
        far = moving[-1].position(moving[-1].t1) if moving else 0.0
        below = need - _band(prep.front[0], far)
        return _front_reached(segs, prep.front, prep.config, below) is not None

    def _excluded(self, ja: float, jb: float, alts: Sequence[_Alternative]) -> bool:
        """Whether no jerk of the grid in ``[ja, jb]`` (one side of 0) satisfies any of
        ``alts``: each alternative fails at every such jerk by a certificate."""
        A, B = self.probe(ja), self.probe(jb)
        bounds = self._prefix_bounds(A, B)
        if bounds is None:
            return False
        s_lo, s_hi, v_hi, step_upper, goes = bounds
        zones = self.prep.zones
        rel = SEARCH_BAND_TIGHT if jb <= 0.0 else SEARCH_BAND  # jerks <= 0: no move after a stop
        passed = [z for z in zones if s_lo >= z.exit + _band(z.exit, rel=rel)]  # left in the step, always
        never = [z for z in zones if s_hi < z.exit - _band(z.exit, rel=rel)]  # never left in the step
        step_out: dict[int, float] = {}
        for alt in alts:
            if self._step_fails(passed, step_upper, alt, step_out):
                continue
            if alt.maneuver == "stop":
                if not self._stop_fails(A, B, s_lo, goes, passed, never, alt, rel):
                    return False
            elif not self._leave_fails(A, B, s_hi, v_hi, never, alt):
                return False
        return True

    def _step_fails(
        self, passed: list[_ZoneBound], upper: list[Segment], alt: _Alternative, out: dict[int, float]
    ) -> bool:
        """A zone left during the step at every jerk, too early at every jerk (the upper
        envelope leaves it first)."""
        dt = self.prep.config.dt
        for z in passed:
            t_out = out.get(z.zone)
            if t_out is None:
                t_out = out[z.zone] = min(_time_to_reach(upper, z.exit), dt)
            if z.t_arr - t_out <= alt.step_need(z) - _band(z.t_arr):
                return True
        return False

    def _stop_fails(
        self,
        A: _Probe,
        B: _Probe,
        s_lo: float,
        goes: bool,
        passed: list[_ZoneBound],
        never: list[_ZoneBound],
        alt: _Alternative,
        rel: float,
    ) -> bool:
        """The stop fails at every jerk: the ego inside a zone after the step, a stopping point
        too close to the nearest zone not left in the step (the lower envelope stops first),
        or the front gap."""
        prep = self.prep
        stop_tail = ((-prep.config.j_emg, INF),)
        ahead = [z for z in prep.zones if z not in passed]
        if any(s_lo >= z.enter + _band(z.enter, rel=rel) for z in ahead if z in never):
            return True  # inside that zone at every jerk
        # the lower envelope's stopping point (no member stops sooner)
        end = _end(self._lower(A.stop(), B.step, A.j, stop_tail)) if goes else A.s1 + A.d_stop()
        if ahead:
            near = min(ahead, key=lambda z: z.enter)
            # at every jerk the nearest zone not yet cleared (or the ego is in it)
            if near in never and near.enter - end <= alt.zone_need(near) - _band(near.enter, end, rel=rel):
                return True
        if prep.front is None:
            return False
        # _stop_check's quick bound (gap_lo less the stopping point) must fail at every member
        # too; it does wherever the gap does (it is a lower bound of it), and reading it here
        # keeps the search the scan of the computed verdict whatever the stopping distance
        quick = prep.front[0] - end - POSITION_SLACK
        if quick > alt.front_need - _band(prep.front[0], end, rel=rel):
            return False
        return self._front_fails(self._lower(A.stop(), B.step, A.j, stop_tail), alt.front_need)

    def _leave_fails(
        self, A: _Probe, B: _Probe, s_hi: float, v_hi: float, never: list[_ZoneBound], alt: _Alternative
    ) -> bool:
        """The leave fails at every jerk: a zone never left in the step is cleared too late
        (no history from the upper envelope's state after the step clears it sooner, nor the
        upper envelope itself), or the front gap under the leave (the lower envelope, with the
        fewest whole steps of +j_emg any member takes)."""
        cfg = self.prep.config
        t_lo: dict[int, float] = {}
        for z in never:
            t = dn(cfg.dt + _clearing_time_lower(dn(z.exit - s_hi), v_hi, cfg))
            t_lo[z.zone] = t
            if z.t_arr - t <= alt.zone_need(z) - _band(z.t_arr, t):
                return True
        if never:
            upper = self._leave_upper(A, B)
            if upper is not None:
                for z in never:
                    t = B.clear(z) if upper is B.leave() else _time_to_reach(upper, z.exit)
                    t_lo[z.zone] = max(t_lo[z.zone], t)
                    if z.t_arr - t <= alt.zone_need(z) - _band(z.t_arr, t):
                        return True
        if self.prep.front is None:
            return False
        t_last = max([cfg.dt, *t_lo.values()])
        n = max(0, math.ceil((t_last - cfg.dt) / cfg.dt - 1e-6)) if t_last > cfg.dt else 0
        J = cfg.j_emg
        lower = self._lower(A.leave_front(n), B.leave(), A.j, ((J, cfg.dt + n * cfg.dt), (-J, INF)))
        return self._front_fails(lower, alt.front_need)

    def _split(
        self, seq: Sequence[float], lo: int, hi: int, alts: Sequence[_Alternative]
    ) -> tuple[int, bool, bool]:
        """Where to split ``seq[lo..hi]``: ``(k, crossed, accepted)``, the parts ``seq[lo..k - 1]``
        and ``seq[k..hi]`` with ``lo < k <= hi``. ``k`` is the first jerk past a crossing
        (``crossed``): where the step or the leave stands or not (no envelope spans both), else
        where the stop's zone margin or the leave's smallest headway crosses its need
        (``accepted``: ``k`` is predicted accepted), else where the leave's number of whole
        steps of +j_emg changes (the front check's envelope takes the fewest), found on the
        probes (:meth:`_crossing`); else the middle. A heuristic: it decides no verdict."""
        ends = (self.probe(seq[lo]), self.probe(seq[hi]))
        tests: list[tuple[Callable[[_Probe], float | None], bool]] = [
            (self._step_stand_excess, False),
            (self._leave_stand_excess, False),
        ]
        for alt in alts:
            excess = self._stop_excess if alt.maneuver == "stop" else self._leave_excess
            tests.append((functools.partial(excess, alt=alt), True))
        for test, peel in tests:
            fa, fb = (test(p) for p in ends)
            if fa is None or fb is None or (fa > 0.0) == (fb > 0.0) or fa == fb:
                continue
            k = self._crossing(seq, lo, hi, test, fa, fb)
            if k is not None:
                return k, True, peel and fb > 0.0
        if self.prep.front is not None:
            # where the leave's number of whole +j_emg steps changes: the front check's lower
            # envelope takes the fewest of the interval's
            na, nb = (self._leave_steps(p) for p in ends)
            if na is not None and nb is not None and na != nb:
                test = functools.partial(self._leave_steps_excess, steps=min(na, nb))
                fa, fb = (test(p) for p in ends)
                if fa is not None and fb is not None and (fa > 0.0) != (fb > 0.0):
                    k = self._crossing(seq, lo, hi, test, fa, fb)
                    if k is not None:
                        return k, True, False
        return (lo + hi + 1) // 2, False, False

    def _crossing(
        self,
        seq: Sequence[float],
        lo: int,
        hi: int,
        test: Callable[[_Probe], float | None],
        fa: float,
        fb: float,
    ) -> int | None:
        """The first index after ``lo`` where ``test`` has the sign of ``fb`` with the sign of
        ``fa`` just before it, or ``None`` when ``test`` is undefined on the way. The bracket
        is narrowed by the secant through the last two probes (the margins are smooth in the
        jerk but can be far from linear over the whole grid, where they saturate at ``a_max``:
        the bracket's far end would stall an interpolation between its ends), by a bisection
        after two steps in a row that did not halve it."""
        a, b = lo, hi
        p0, f0, p1, f1 = lo, fa, hi, fb
        stall = 0
        while b - a > 1:
            m = (a + b) // 2
            if stall < 2 and f1 != f0:
                x = p1 - f1 * (p1 - p0) / (f1 - f0)
                if math.isfinite(x):  # an infinite margin (never cleared) gives no secant
                    m = min(max(int(x + 0.5), a + 1), b - 1)
            else:
                stall = 0
            fm = test(self.probe(seq[m]))
            if fm is None:
                return None
            width = b - a
            if (fm > 0.0) == (fa > 0.0):
                a = m
            else:
                b = m
            stall = stall + 1 if 2 * (b - a) > width else 0
            p0, f0, p1, f1 = p1, f1, m, fm
        return b

    def _leave_last_clear(self, p: _Probe) -> float | None:
        """When the leave clears the last zone ahead at ``p`` [s] (estimated), or None."""
        ahead = [z for z in self.prep.zones if z.exit > p.s1]
        t = max((p.clear_estimate(z) for z in ahead), default=self.prep.config.dt)
        return t if t < INF else None

    def _leave_steps(self, p: _Probe) -> int | None:
        """The whole steps of +j_emg of the leave's front check at ``p`` (estimated)."""
        t = self._leave_last_clear(p)
        dt = self.prep.config.dt
        return None if t is None else max(0, math.ceil((t - dt) / dt - 1e-6))

    def _leave_steps_excess(self, p: _Probe, steps: int) -> float | None:
        """How much later than ``steps`` whole steps after the step the leave clears the last
        zone ahead at ``p`` [s] (estimated)."""
        t = self._leave_last_clear(p)
        dt = self.prep.config.dt
        return None if t is None else t - dt - steps * dt

    def _step_stand_excess(self, p: _Probe) -> float | None:
        """The smallest speed [m/s] of the step without its acceleration bounds (<= 0: it
        stands): where members change from standing to not, no envelope spans both."""
        cfg = self.prep.config
        v, a = self.prep.ego.v, self.prep.ego.a
        if v <= 0.0:
            return None
        times = [0.0, cfg.dt] + ([-a / p.j] if p.j > 0.0 and 0.0 < -a / p.j < cfg.dt else [])
        return min(v + t * (a + 0.5 * p.j * t) for t in times)

    def _leave_stand_excess(self, p: _Probe) -> float | None:
        """As :meth:`_step_stand_excess` for the leave: the step's, or when the step does not
        stand, the smallest speed of the leave's dip from the state after it."""
        low = self._step_stand_excess(p)
        if low is not None and low <= 0.0:
            return low
        return p.v1 - (p.a1 * p.a1 / (2.0 * self.prep.config.j_emg) if p.a1 < 0.0 else 0.0)

    def _stop_excess(self, p: _Probe, alt: _Alternative) -> float | None:
        """The stop's zone margin at ``p`` less its need (None without a zone ahead)."""
        ahead = [z for z in self.prep.zones if z.exit > p.s1]
        if not ahead:
            return None
        near = min(ahead, key=lambda z: z.enter)
        return near.enter - (p.s1 + p.d_stop()) - alt.zone_need(near)

    def _leave_excess(self, p: _Probe, alt: _Alternative) -> float | None:
        """The leave's smallest headway at ``p`` less its need (None without a zone ahead)."""
        ahead = [z for z in self.prep.zones if z.exit > p.s1]
        if not ahead:
            return None
        return min(z.t_arr - p.clear_estimate(z) - alt.zone_need(z) for z in ahead)
