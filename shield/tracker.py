"""The stateful shield (DESIGN.md, "Tracking across steps"): :class:`Tracker`.

A memoryless shield loses its promise under fresh perception noise: each step's new k-sigma box
can reach outside the set that last step's box could reach, and then no jerk is PSA. A
``Tracker`` keeps what the shield knew and lets every new observation only narrow it::

    tracker = shield.Tracker(config)          # one per ego and episode
    tracked = tracker.update(scene, None)     # first step (or to start afresh)
    ...                                       # the ego executes jerk j for config.dt
    tracked = tracker.update(next_scene, j)   # every later step
    shield.safe_actions(tracked, config)      # check the tracked scene with any function

Every returned track and front vehicle is an exact box (``Track.from_bounds``,
``FrontVehicle.from_bounds``) carrying the caller's ``id``, so witnesses and reasons
(``explain_state``, ``check``) name the tracked boxes.

The rules, with ``A = other_a_max``, ``b = front_b_max``, ``dt = config.dt`` and every bound
rounded outward (``math.nextafter``):

* **Propagation under H** of a box ``(d_lo, d_hi, v_lo, v_hi)`` over ``dt``
  (:func:`propagate_box`): ``d_lo`` moves closer by :func:`reach_distance`, the distance
  covered from ``v_hi`` accelerating at ``A`` up to ``v_cap = max(lane v_max, v_hi)``;
  ``d_hi`` never grows (no vehicle reverses); ``v_lo`` falls to 0 (cross traffic may brake
  without bound); ``v_hi`` grows by at most ``A dt``, capped at ``v_cap``.
* **Same id** on the same lane: the measured box intersected with the propagated one, the
  speed cut to the lane's ``[0, v_max]`` (H).
* **Hidden tracks**: a track of the last returned scene whose id is not measured now stays,
  propagated and cut to ``d >=`` this step's *measured* ``visible_until``; dropped when the cut
  is empty (it is then among this step's tracks under another id) or when it has surely left
  (``kinematics.has_left_zone`` on its propagated ``d_hi``). It never becomes a ghost at
  ``v_max`` (that would arrive sooner than its own prediction).
* **Occlusion memory** per lane (:func:`carried_visibility`): the returned ``visible_until`` is
  ``max(measured, last returned - v_max dt)``.
* **New ids**: a track whose id was not in the last returned scene has
  ``d_lo >= min(last returned visible_until - v_max dt, propagated d_lo of every last-step track
  of the lane not measured now under its own id)`` (:meth:`Tracker.new_id_bound`).
* **Front vehicle**, same id: ``gap_lo`` and ``v_lo`` from last step's box braking at ``b``
  (``kinematics.front_position`` at ``dt``, less the ego's displacement from
  ``advance_ego(previous ego, executed_jerk)``, which is the world's), intersected with the
  measurement. Not measured now: kept, propagated. A different id: the measurement alone.
* **Inconsistency**: an intersection empty by more than float error (``TOLERANCE`` relative)
  means the world broke H (or a box missed the truth): the hull of the measured and the
  propagated box is returned (fail closed) and counted in :attr:`Tracker.inconsistencies`.
  An intersection empty by less (the two boxes touch, up to the caller's own rounding) is the
  sliver between them, not counted.
* **Input checks** (``ShieldInputError``, the tracker's state unchanged): the scene is valid
  for the config; its ego equals ``step_ego(previous ego, executed_jerk)`` within
  ``EGO_TOLERANCE`` (m/s, m/s^2); ids are unique on a lane; every zone whose lane was in the
  last scene moved by the ego's displacement (``enter`` and ``exit`` within
  ``ZONE_TOLERANCE`` m). ``executed_jerk=None`` starts afresh.

Where DESIGN.md is silent or needed a sound reading (each also in the report):

* A lane whose last returned ``visible_until`` is ``inf`` gives new ids **no** bound, even when
  tracks vanished: ``inf`` says vehicles enter it seen, anywhere (its entry is unknown).
* Ids are matched per lane; a track whose id was anywhere in the last returned scene (another
  lane, the front vehicle) but not on this lane gets the measurement alone (the new-id bound's
  premise, "it was hidden on this lane or one of its tracks", does not hold). Vehicles enter a
  lane only from its far end (beyond ``visible_until``) or under an id the tracker knows.
* **A hidden track that a track not matched by id could have been** (a measured track with a
  new id, or none, whose box meets the hidden track's propagated box) may not be hidden at
  all: its returned box (cut to the visibility) covers only "it is hidden", so the tracker
  keeps the set it can reach apart (uncut, propagated each step: ``_Remembered``). When its id
  is seen again, the measurement is intersected with that set, and the new-id bound uses it.
  The contract's cut alone loses such a vehicle (reported once without its id while the
  visibility ended inside its box, then seen again under its id below the cut: found by the
  exact-rational history oracle of ``tests/tracker_world.py``). While ids are stable and no
  vehicle is first seen on a lane while another is hidden (the promise's premise), no track is
  ambiguous and the rule is the contract's.
* The front box subtracts ``advance_ego``'s displacement as it is (it is the world's); the
  verifier's ``POSITION_SLACK`` subtracted again would put the tracked successor 1e-9 m per step
  behind PSA's prediction (found by ``fuzz --noise fresh``).
* A track without an id is new at every step, and the box it had is a vanished track
  (kept hidden while its cut is non-empty): its vehicle may be hidden now.
* A merge-zone track that becomes the front vehicle (the front's id was a lane track's id last
  step and not the last front's) is no hidden track of its lane; its front box is the measured
  one with the speed cut to the track's propagated ``[0, v_hi]``. Its distance cannot be
  carried: lane distances and front gaps differ by the ego's length, which the scene does not
  hold. From the next step on it is propagated under the front's H.
* A kept (unmeasured) front vehicle's upper bounds are ``MAX_DISTANCE`` / ``MAX_SPEED`` (H
  bounds no front acceleration); it is kept until a front vehicle with another id is measured
  or the tracker is reset.
* The hull of a measured box with a half-line (the new-id bound, a front box propagated
  without upper ends) is the measured box.
* Lower distance bounds are clamped at ``-MAX_DISTANCE`` (a track at or past its zone entry
  arrives at 0 whatever its ``d_lo``; no verdict changes).
* A lane whose ``v_max`` changed between steps propagates with the larger of the two; the
  speed cut uses the current one. A lane (or zone) not reported is forgotten; reported again
  it starts afresh.

Cost: ``update`` is measured per track in ``benchmarks/bench_shield.py``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from .dynamics import advance_ego_state
from .errors import ShieldInputError
from .kinematics import front_position, has_left_zone, perception_box
from .types import (
    DEFAULT_CONFIG,
    MAX_DISTANCE,
    MAX_SPEED,
    Config,
    FrontVehicle,
    Lane,
    LaneId,
    Scene,
    Track,
    VehicleId,
    Zone,
    field_ok,
    read_jerk,
    validate_scene,
)

INF = math.inf
_nx = math.nextafter
EGO_TOLERANCE = 1e-6  # [m/s, m/s^2] how far the scene's ego may be from step_ego's
ZONE_TOLERANCE = 1e-6  # [m] how far a zone may be from where the ego's displacement puts it
TOLERANCE = 1e-9  # relative float error under which an empty intersection is a touch

Box = tuple[float, float, float, float]  # (lo, hi, v_lo, v_hi) [m, m, m/s, m/s]


# ---- the formulas (each a proof obligation in proofs/tracker.py) ------------------------


def reach_distance(v_hi: float, v_cap: float, a_other: float, dt: float) -> float:
    """Upper bound [m] on the distance any vehicle covers in ``dt`` [s] from a speed
    ``<= v_hi`` [m/s] accelerating with at most ``a_other`` [m/s^2], its speed at most
    ``v_cap >= v_hi``: the worst case accelerates until ``v_cap``.

    Below the cap all step (``a_other dt <= v_cap - v_hi``): ``v_hi dt + a_other dt^2 / 2``;
    else ``v_cap dt - (v_cap - v_hi)^2 / (2 a_other)``. The first form bounds the second, so it
    is used whenever the branch is uncertain."""
    if v_hi >= v_cap:
        return _nx(v_cap * dt, INF)
    adt_hi = _nx(a_other * dt, INF)
    if not _nx(a_other * dt, -INF) > _nx(v_cap - v_hi, INF):
        # below the cap all step, or uncertain: the uncapped parabola (0.5 * x is exact)
        return _nx(_nx(v_hi * dt, INF) + 0.5 * _nx(adt_hi * dt, INF), INF)
    dv_lo = _nx(v_cap - v_hi, -INF)
    shortfall = _nx(_nx(dv_lo * dv_lo, -INF) / _nx(2.0 * a_other, INF), -INF)
    return _nx(_nx(v_cap * dt, INF) - shortfall, INF)


def propagate_box(box: Box, lane_v_max: float, a_other: float, dt: float) -> Box:
    """The box ``(d_lo, d_hi, v_lo, v_hi)`` [m, m, m/s, m/s] of a crossing vehicle after
    ``dt`` [s] under H: every state a vehicle from the box can reach, rounded outward
    (``v_cap = max(lane_v_max, v_hi)``; ``v_lo`` falls to 0: cross traffic may brake without
    bound; ``d_hi`` stays: no vehicle reverses)."""
    d_lo, d_hi, _, v_hi = box
    v_cap = lane_v_max if lane_v_max > v_hi else v_hi
    lo = _nx(d_lo - reach_distance(v_hi, v_cap, a_other, dt), -INF)
    v_up = _nx(v_hi + _nx(a_other * dt, INF), INF)
    return (lo if lo > -MAX_DISTANCE else -MAX_DISTANCE, d_hi, 0.0, v_up if v_up < v_cap else v_cap)


def carried_visibility(visible_until: float, lane_v_max: float, dt: float) -> float:
    """Lower bound [m] on where a vehicle hidden beyond ``visible_until`` [m] can be after
    ``dt`` [s] at speeds up to ``lane_v_max`` [m/s]: ``visible_until - v_max dt`` (``inf``
    stays ``inf``: no vehicle was hidden)."""
    if visible_until == INF:
        return INF
    return _nx(visible_until - _nx(lane_v_max * dt, INF), -INF)


def front_box_after(box: Box, b_max: float, dt: float, ego_distance: float) -> Box:
    """The front vehicle's box ``(gap_lo, gap_hi, v_lo, v_hi)`` [m, m, m/s, m/s] after ``dt``
    [s] in which the ego covered ``ego_distance`` [m]: the rear no closer than the worst case
    braking with ``b_max`` [m/s^2] from ``(gap_lo, v_lo)`` (``kinematics.front_position``),
    the speed no lower than ``max(0, v_lo - b_max dt)``; the upper ends unbounded (H bounds no
    front acceleration: ``MAX_DISTANCE``, ``MAX_SPEED``).

    ``ego_distance`` is ``advance_ego``'s float, which *is* the world's ego displacement (the
    world runs the same function), so no allowance is subtracted for it: the verifier's own
    ``POSITION_SLACK`` on the ego's positions, subtracted again here, would put the tracked
    successor 1e-9 m behind the state PSA predicted at every step (found by ``fuzz --noise
    fresh``: an ego waiting behind a stopped car at the margin lost its PSA jerk). Exact where
    nothing moves: a standing front vehicle stays where it is, a standing ego subtracts 0."""
    gap_lo, _, v_lo, _ = box
    v_lo = v_lo if v_lo > 0.0 else 0.0
    rear = gap_lo if v_lo == 0.0 else front_position(gap_lo, v_lo, b_max, dt)
    lo = rear if ego_distance == 0.0 else _nx(rear - ego_distance, -INF)
    u = _nx(v_lo - _nx(b_max * dt, INF), -INF)
    return (lo if lo > -MAX_DISTANCE else -MAX_DISTANCE, MAX_DISTANCE, u if u > 0.0 else 0.0, MAX_SPEED)


# ---- the tracker -----------------------------------------------------------------------


_Remembered = tuple[VehicleId | None, Box, float | None, Box | None]
"""A returned track as the tracker remembers it: ``(id, box, length, reach)``. ``reach`` is
``None`` while the box is the set the vehicle can be in; for a hidden track that a track not
matched by id could have been (a new id, none), the box covers only "it was hidden", and
``reach`` the set it can be in either way (uncut by visibility): the id, seen again, is
intersected with the reach, and the new-id bound uses it."""


class _LaneMemory:
    """What the tracker keeps of one returned lane."""

    __slots__ = ("enter", "exit", "tracks", "v_max", "visible_until")

    def __init__(
        self,
        v_max: float,
        visible_until: float,
        tracks: list[_Remembered],
        enter: float,
        exit: float,
    ) -> None:
        self.v_max = v_max
        self.visible_until = visible_until
        self.tracks = tracks  # every returned track, in order
        self.enter = enter
        self.exit = exit


class Tracker:
    """The stateful shield's memory: one per ego and episode (module docstring).

    ``update(scene, executed_jerk)`` returns the tracked scene; ``reset()`` forgets
    everything; ``inconsistencies`` counts the boxes returned as a hull since construction or
    the last reset (``last_inconsistencies`` names those of the last update); ``hidden`` lists
    the ``(lane id, vehicle id)`` of the hidden tracks in the last returned scene; ``scene`` is
    the last returned scene (``None`` before the first update)."""

    def __init__(self, config: Config = DEFAULT_CONFIG) -> None:
        if not isinstance(config, Config):
            raise ShieldInputError("config", f"expected Config, got {type(config).__name__}")
        self.config = config
        self.reset()

    def reset(self) -> None:
        """Forget everything (the next update starts afresh) and zero the counters."""
        self._scene: Scene | None = None
        self._lanes: dict[LaneId, _LaneMemory] = {}
        self._front: tuple[Box, VehicleId | None] | None = None
        self.inconsistencies = 0
        self.last_inconsistencies: tuple[str, ...] = ()
        self.hidden: tuple[tuple[LaneId, VehicleId | None], ...] = ()

    @property
    def scene(self) -> Scene | None:
        return self._scene

    # -- the rules as methods (a subclass can change one; the tests keep broken ones) --

    def propagate(self, box: Box, lane_v_max: float) -> Box:
        """:func:`propagate_box` with the tracker's config."""
        return propagate_box(box, lane_v_max, self.config.other_a_max, self.config.dt)

    def occlusion_memory(self, measured: float, last_returned: float, lane_v_max: float) -> float:
        """The returned ``visible_until`` [m]: ``max(measured, last returned - v_max dt)``."""
        carried = carried_visibility(last_returned, lane_v_max, self.config.dt)
        return carried if carried > measured else measured

    def hidden_box(self, propagated: Box, measured_visible_until: float) -> Box | None:
        """A vanished track's box: the propagated one cut to ``d >=`` the measured
        ``visible_until`` (it is hidden now); ``None`` when the cut is empty."""
        d_lo, d_hi, v_lo, v_hi = propagated
        if measured_visible_until > d_lo:
            d_lo = measured_visible_until
        if d_lo > d_hi:
            return None
        return (d_lo, d_hi, v_lo, v_hi)

    def new_id_bound(self, last_visible_until: float, lane_v_max: float, vanished: Sequence[Box]) -> float:
        """Lower bound [m] on ``d`` of a track with a new id: it was hidden a step ago (beyond
        the last returned ``visible_until``, so now beyond ``carried``) or it is one of the
        ``vanished`` tracks (propagated boxes of the last-step tracks not measured now under
        their own id). ``-inf`` says nothing (the last ``visible_until`` was ``inf``:
        vehicles enter that lane seen, anywhere)."""
        if last_visible_until == INF:
            return -INF
        bound = carried_visibility(last_visible_until, lane_v_max, self.config.dt)
        for box in vanished:
            if box[0] < bound:
                bound = box[0]
        return bound

    def intersect(self, measured: Box, propagated: Box) -> Box | None:
        """The intersection of two boxes, ``None`` when it is empty by more than
        ``TOLERANCE`` (relative); a touch within it is the sliver between the two."""
        lo = measured[0] if measured[0] > propagated[0] else propagated[0]
        hi = measured[1] if measured[1] < propagated[1] else propagated[1]
        v_lo = measured[2] if measured[2] > propagated[2] else propagated[2]
        v_hi = measured[3] if measured[3] < propagated[3] else propagated[3]
        if not lo <= hi:
            if not lo - hi <= TOLERANCE * (1.0 + abs(lo)):
                return None
            lo, hi = hi, lo
        if not v_lo <= v_hi:
            if not v_lo - v_hi <= TOLERANCE * (1.0 + abs(v_lo)):
                return None
            v_lo, v_hi = v_hi, v_lo
        return (lo, hi, v_lo, v_hi)

    def front_after(self, box: Box, ego_distance: float) -> Box:
        """:func:`front_box_after` with the tracker's config."""
        return front_box_after(box, self.config.front_b_max, self.config.dt, ego_distance)

    # -- update --

    def update(self, scene: Scene, executed_jerk: float | None) -> Scene:
        """The tracked scene for this step's measurements ``scene`` (fresh boxes, ids on
        tracks and on the front vehicle); ``executed_jerk`` [m/s^3] is the jerk the ego
        executed for ``config.dt`` since the previous call (``None``: start afresh). Raises
        ``ShieldInputError`` (state unchanged) on input it cannot track (module docstring)."""
        cfg = self.config
        validate_scene(scene, cfg)
        last = self._scene
        moved = 0.0
        if executed_jerk is None or last is None:
            prev_lanes: dict[LaneId, _LaneMemory] = {}
            prev_front = None
        else:
            prev_lanes, prev_front = self._lanes, self._front
            jerk = read_jerk(executed_jerk, "executed_jerk")
            moved, exp_v, exp_a = advance_ego_state(last.ego, jerk, cfg.dt, cfg)
            ego = scene.ego
            if not (abs(ego.v - exp_v) <= EGO_TOLERANCE and abs(ego.a - exp_a) <= EGO_TOLERANCE):
                raise ShieldInputError(
                    "ego",
                    f"({ego.v!r}, {ego.a!r}) is not step_ego(previous ego, executed_jerk={jerk!r}) = "
                    f"({exp_v!r}, {exp_a!r}): a skipped reset or the wrong jerk",
                )
        notes: list[str] = []
        front = scene.front
        # Ids anywhere in the last returned scene: a track new on its lane under one of them
        # did not come from beyond that lane's visibility (no new-id bound).
        known: set[VehicleId] = set()
        if prev_front is not None and prev_front[1] is not None:
            known.add(prev_front[1])
        for remembered in prev_lanes.values():
            for entry in remembered.tracks:
                if entry[0] is not None:
                    known.add(entry[0])
        # A lane track of last step that is this step's front vehicle (a merge): not hidden.
        to_front: VehicleId | None = None
        if (
            front is not None
            and front.id is not None
            and front.id in known
            and (prev_front is None or prev_front[1] != front.id)
        ):
            to_front = front.id
        merged_speed: float | None = None  # the merge-zone track's propagated v_hi

        out_lanes: dict[LaneId, Lane] = {}
        new_mem: dict[LaneId, _LaneMemory] = {}
        hidden: list[tuple[LaneId, VehicleId | None]] = []
        first_index: dict[LaneId, int] = {}  # lane id -> index of the first lane with that id
        for i, ln in enumerate(scene.lanes):
            first_index.setdefault(ln.id, i)
        for zi, zone in enumerate(scene.zones):
            li = first_index.get(zone.lane, -1)  # as Scene.lane_of(zi), _lane_index
            if li < 0:
                raise AssertionError("validated on construction")
            lane = scene.lanes[li]
            where = f"lanes[{li}]"
            mem = prev_lanes.get(lane.id)
            v_max = lane.v_max
            measured_ids: set[VehicleId] = set()
            for m, t in enumerate(lane.tracks):
                if t.id is not None:
                    if t.id in measured_ids:
                        raise ShieldInputError(f"{where}.tracks[{m}].id", f"duplicate id {t.id!r}")
                    measured_ids.add(t.id)
            same: dict[VehicleId, tuple[Box, float | None]] = {}  # reach by id
            vanished: list[tuple[VehicleId | None, Box, float | None, bool]] = []
            if mem is None:
                v_reach = v_max
                vis = lane.visible_until
            else:
                self._check_zone(zone, mem, moved, zi)
                v_reach = v_max if mem.v_max <= v_max else mem.v_max
                for vid, box, length, reach in mem.tracks:
                    # the set the vehicle can be in now: from its box, or from its reach while it
                    # may have been reported under another id (``_Remembered``)
                    pbox = self.propagate(box if reach is None else reach, v_reach)
                    if vid is not None and vid in measured_ids:
                        same[vid] = (pbox, length)
                    elif vid is not None and vid == to_front:
                        merged_speed = pbox[3] if merged_speed is None else min(merged_speed, pbox[3])
                    else:
                        vanished.append((vid, pbox, length, reach is None))
                vis = self.occlusion_memory(lane.visible_until, mem.visible_until, v_reach)
            bound: float | None = None
            tracks: list[Track] = []
            kept: list[_Remembered] = []
            unmatched: list[Box] = []  # measured boxes of tracks not matched by id: new, no id
            for m, t in enumerate(lane.tracks):
                mbox = _track_box(t, cfg.k)
                length = t.length
                prev = same.get(t.id) if t.id is not None else None
                if prev is not None:  # the same vehicle: measured and propagated
                    if length is None:
                        length = prev[1]
                    narrowed = self._narrowed(mbox, prev[0], v_max)
                    if narrowed is None:
                        narrowed = _hull(mbox, prev[0])
                        notes.append(f"{where} track {t.id!r}: measured {mbox} outside {prev[0]}")
                else:
                    unmatched.append(mbox)
                    half_line = (-INF, INF, 0.0, INF)
                    if mem is not None and not (t.id is not None and t.id in known):
                        if bound is None:
                            bound = self.new_id_bound(mem.visible_until, v_reach, [v[1] for v in vanished])
                        half_line = (bound, INF, 0.0, INF)
                    narrowed = self._narrowed(mbox, half_line, v_max)
                    if narrowed is None:
                        narrowed = mbox  # the hull with a half-line is the measured box
                        notes.append(f"{where} track {t.id!r}: new, measured {mbox}, bound {half_line[0]!r}")
                kept.append((t.id, narrowed, length, None))
                tracks.append(_emit_track(narrowed, length, t.id, where, m))
            for vid, pbox, length, certain in vanished:
                if has_left_zone(pbox[1], zone.length_on_lane, length):
                    continue  # surely gone
                hbox = self.hidden_box(pbox, lane.visible_until)
                if hbox is None:
                    continue  # it would be seen: it is among this step's tracks under another id
                cut = self._cut_speed(hbox, v_max)
                hbox = hbox if cut is None else cut
                # If a track not matched by id could be this vehicle, it may not be hidden: its
                # box then covers only the hidden case, and what it can be in is kept apart.
                reach = None if certain and not any(_meet(pbox, u) for u in unmatched) else pbox
                kept.append((vid, hbox, length, reach))
                tracks.append(_emit_track(hbox, length, vid, where, len(tracks)))
                hidden.append((lane.id, vid))
            out_lanes[lane.id] = _emit_lane(lane.id, v_max, vis, tuple(tracks))
            new_mem[lane.id] = _LaneMemory(v_max, vis, kept, zone.enter, zone.exit)

        out_front, front_mem = self._track_front(front, prev_front, moved, merged_speed, notes)
        lanes_out = tuple(out_lanes[ln.id] for ln in scene.lanes)  # the input's ids, in its order
        result = _emit_scene(scene, lanes_out, out_front, len(first_index) == len(scene.lanes))
        # commit: nothing above changed the tracker's state
        self._scene = result
        self._lanes = new_mem
        self._front = front_mem
        self.inconsistencies += len(notes)
        self.last_inconsistencies = tuple(notes)
        self.hidden = tuple(hidden)
        return result

    def _narrowed(self, measured: Box, reach: Box, v_max: float | None) -> Box | None:
        """``measured`` intersected with ``reach`` (the set the vehicle can be in) and the
        speed cut to ``[0, v_max]``; ``None`` when that is empty (the caller takes the hull)."""
        box = self.intersect(measured, reach)
        if box is not None and v_max is not None:
            box = self._cut_speed(box, v_max)
        return box

    def _cut_speed(self, box: Box, v_max: float) -> Box | None:
        """``box`` with its speed cut to the lane's ``[0, v_max]`` (H); ``None`` if empty."""
        lo, hi, v_lo, v_hi = box
        if v_hi > v_max:
            v_hi = v_max
        if v_lo < 0.0:
            v_lo = 0.0
        if v_lo > v_hi:
            return None
        return (lo, hi, v_lo, v_hi)

    def _check_zone(self, zone: Zone, mem: _LaneMemory, moved: float, zi: int) -> None:
        if (
            abs(zone.enter - (mem.enter - moved)) <= ZONE_TOLERANCE
            and abs(zone.exit - (mem.exit - moved)) <= ZONE_TOLERANCE
        ):
            return  # (the common case; the loop below finds the field that moved)
        for name, now, before in (("enter", zone.enter, mem.enter), ("exit", zone.exit, mem.exit)):
            want = before - moved
            if not abs(now - want) <= ZONE_TOLERANCE:
                raise ShieldInputError(
                    f"zones[{zi}].{name}",
                    f"{now!r} is not the last step's {before!r} less the ego's displacement "
                    f"{moved!r} (= {want!r}): the zone of lane {zone.lane!r} moved",
                )

    def _track_front(
        self,
        front: FrontVehicle | None,
        prev: tuple[Box, VehicleId | None] | None,
        moved: float,
        merged_speed: float | None,
        notes: list[str],
    ) -> tuple[FrontVehicle | None, tuple[Box, VehicleId | None] | None]:
        if front is None:
            if prev is None:
                return None, None
            box = self.front_after(prev[0], moved)  # not measured now: still there
            return _emit_front(box, prev[1]), (box, prev[1])
        mbox = _front_box(front, self.config.k)
        box = mbox
        if prev is not None and front.id is not None and prev[1] == front.id:
            p = self.front_after(prev[0], moved)
            # the hull's lower ends are the measured ones (p has no upper ends)
            narrowed = self._narrowed(mbox, p, None)
            if narrowed is None:
                notes.append(f"front {front.id!r}: measured {mbox} outside {p}")
            box = mbox if narrowed is None else narrowed
        elif merged_speed is not None:  # a merge-zone track became the front vehicle
            narrowed = self._narrowed(mbox, (-INF, INF, 0.0, merged_speed), None)
            if narrowed is None:
                notes.append(f"front {front.id!r}: speed {mbox[2:]} above the track's {merged_speed!r}")
            box = mbox if narrowed is None else narrowed
        return _emit_front(box, front.id), (box, front.id)


def _track_box(t: Track, k: float) -> Box:
    """The measured box of a track, ``v_lo`` clipped at 0 (as the verifier reads it)."""
    if t.bounds is not None:
        d_lo, d_hi, v_lo, v_hi = t.bounds
        return (d_lo, d_hi, v_lo if v_lo > 0.0 else 0.0, v_hi)
    return perception_box(t.d, t.v, t.sigma_d, t.sigma_v, k)


def _front_box(f: FrontVehicle, k: float) -> Box:
    if f.bounds is not None:
        g_lo, g_hi, v_lo, v_hi = f.bounds
        return (g_lo, g_hi, v_lo if v_lo > 0.0 else 0.0, v_hi)
    return perception_box(f.gap, f.v, f.sigma_d, f.sigma_v, k)


# ``_emit_track`` and ``_emit_front`` build ``from_bounds``'s objects without its validation,
# which would cost most of an update (12 us of 20 per track, measured): the tracker's boxes are
# ordered floats within the scene's ranges by construction. The fields are exactly
# ``from_bounds``'s, in the dataclass's field order (its centre, sigmas 0, the box);
# ``tests/test_tracker_unit.py`` checks equality with ``from_bounds`` on random boxes, so the
# two cannot drift apart.
_new = object.__new__


def _emit_track(box: Box, length: float | None, vid: VehicleId | None, where: str, index: int) -> Track:
    """``Track.from_bounds`` of ``box``, its distances clamped to the scene's magnitude range
    (no verdict depends on a distance beyond 1e6 m: a track that far past its entry arrives at
    0 anyway, one that far before it is no sooner for it). A speed beyond ``MAX_SPEED`` (only
    in the hull of a world that broke H) cannot be represented: refused."""
    d_lo, d_hi, v_lo, v_hi = box
    if not v_hi <= MAX_SPEED:
        raise ShieldInputError(
            f"{where}.tracks[{index}]", f"the tracked speed bound {v_hi!r} exceeds {MAX_SPEED:g} m/s"
        )
    d_lo = d_lo if d_lo > -MAX_DISTANCE else -MAX_DISTANCE
    d_hi = d_hi if d_hi < MAX_DISTANCE else MAX_DISTANCE
    d_lo = d_lo if d_lo < d_hi else d_hi
    t = _new(Track)  # Track.from_bounds without its validation (see _new)
    t.__dict__.update(
        d=0.5 * (d_lo + d_hi),
        v=0.5 * (v_lo + v_hi),
        sigma_d=0.0,
        sigma_v=0.0,
        length=length,
        id=vid,
        bounds=(d_lo, d_hi, v_lo, v_hi),
    )
    return t


def _emit_front(box: Box, vid: VehicleId | None) -> FrontVehicle:
    """``FrontVehicle.from_bounds`` of ``box``; the gap's lower end no higher than
    ``MAX_DISTANCE`` (lowering a lower bound is sound), the upper ends (which no verdict reads)
    within the scene's magnitude range."""
    g_lo, g_hi, v_lo, v_hi = box
    g_lo = g_lo if g_lo > -MAX_DISTANCE else -MAX_DISTANCE
    g_lo = g_lo if g_lo < MAX_DISTANCE else MAX_DISTANCE
    g_hi = g_hi if g_hi < MAX_DISTANCE else MAX_DISTANCE
    v_hi = v_hi if v_hi < MAX_SPEED else MAX_SPEED
    g_hi = g_hi if g_hi > g_lo else g_lo
    v_hi = v_hi if v_hi > v_lo else v_lo
    f = _new(FrontVehicle)  # FrontVehicle.from_bounds without its validation (see _new)
    f.__dict__.update(
        gap=0.5 * (g_lo + g_hi),
        v=0.5 * (v_lo + v_hi),
        sigma_d=0.0,
        sigma_v=0.0,
        id=vid,
        bounds=(g_lo, g_hi, v_lo, v_hi),
    )
    return f


def _emit_lane(lane_id: LaneId, v_max: float, visible_until: float, tracks: tuple[Track, ...]) -> Lane:
    """``Lane(lane_id, v_max, visible_until, tracks)`` without its validation where the fields
    are what that validation would return: ``tracks`` are ``_emit_track``'s, the id and
    ``v_max`` the input lane's, ``visible_until`` is checked by its field rule here. Anything
    else (a value of another type, outside its rule) goes through the validated constructor,
    which converts it or raises naming the field. (The constructor costs 4-6 us, a third of an
    update; ``tests/test_tracker_unit.py`` checks equality with it.)"""
    if (
        type(visible_until) is float
        and type(v_max) is float
        and (type(lane_id) is str or type(lane_id) is int)
        and field_ok(visible_until, "lane.visible_until")
        and field_ok(v_max, "lane.v_max")
    ):
        ln = _new(Lane)
        ln.__dict__.update(id=lane_id, v_max=v_max, visible_until=visible_until, tracks=tracks)
        return ln
    return Lane(lane_id, v_max, visible_until, tracks)


def _emit_scene(scene: Scene, lanes: tuple[Lane, ...], front: FrontVehicle | None, unique: bool) -> Scene:
    """``Scene(scene.ego, scene.zones, lanes, front)`` without its validation where it holds by
    construction: the ego and the zones are the input scene's (validated when it was built;
    ``validate_scene`` checked the ego again), ``lanes`` are ``_emit_lane``'s with the input's
    ids in its order (each feeding the zone it fed; ``unique``: the input's lane ids are), their
    tracks' ids unique (the measured ones are checked in ``update``; a hidden track's id is one
    of the last returned lane's that is not measured now); ``front`` is ``_emit_front``'s. An
    input that bypassed ``Scene``'s validation (zones not a tuple of ``Zone``, a lane id twice)
    goes through the validated constructor, which refuses it as before, naming the field."""
    zones = scene.zones
    ok = unique and type(zones) is tuple
    if ok:
        for z in zones:
            if type(z) is not Zone:
                ok = False
                break
    if not ok:
        return Scene(scene.ego, zones, lanes, front)
    sc = _new(Scene)
    sc.__dict__.update(ego=scene.ego, zones=scene.zones, lanes=lanes, front=front)
    return sc


def _meet(a: Box, b: Box) -> bool:
    """Whether two boxes overlap (distance and speed)."""
    return a[0] <= b[1] and b[0] <= a[1] and a[2] <= b[3] and b[2] <= a[3]


def _hull(a: Box, b: Box) -> Box:
    """The smallest box holding both (fail closed: either may hold the vehicle)."""
    return (min(a[0], b[0]), max(a[1], b[1]), min(a[2], b[2]), max(a[3], b[3]))


__all__ = [
    "EGO_TOLERANCE",
    "TOLERANCE",
    "ZONE_TOLERANCE",
    "Tracker",
    "carried_visibility",
    "front_box_after",
    "propagate_box",
    "reach_distance",
]
