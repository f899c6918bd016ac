"""shield.Tracker, rule by rule (DESIGN.md "Tracking across steps"), on hand-built steps whose
expected boxes are computed here in exact rational arithmetic (``fractions``), and its input
checks. The random histories are in ``test_tracker_props.py``."""

from __future__ import annotations

import math
from dataclasses import replace
from fractions import Fraction as Q

import pytest
from hypothesis import given
from hypothesis import strategies as st

import shield
from shield import Config, Ego, FrontVehicle, Lane, Scene, ShieldInputError, Track, Tracker, Zone
from shield.kinematics import perception_box
from shield.tracker import _emit_front, _emit_lane, _emit_track

CFG = Config()  # dt 0.3, other_a_max 1, front_b_max 10, k 3
DT, A, B = Q(CFG.dt), Q(CFG.other_a_max), Q(CFG.front_b_max)
VMAX = 12.0
EGO = Ego(8.0, 0.0)


def lane(vis: float, *tracks: Track, lane_id: str = "a", v_max: float = VMAX) -> Lane:
    return Lane(lane_id, v_max, vis, tuple(tracks))


def scene(ego: Ego, moved: float, *lanes: Lane, front: FrontVehicle | None = None) -> Scene:
    zones = tuple(Zone(30.0 + 5 * i - moved, 40.0 + 5 * i - moved, ln.id, 5.0) for i, ln in enumerate(lanes))
    return Scene(ego, zones, lanes, front)


def box(lo: float, hi: float, v_lo: float, v_hi: float, vid: object = None) -> Track:
    return Track.from_bounds(lo, hi, v_lo, v_hi, 4.5, vid)  # type: ignore[arg-type]


def two_steps(first: Scene, second_lanes: tuple[Lane, ...], jerk: float = 0.0, front=None, tracker=None):
    """Update with ``first``, then with ``second_lanes`` after the ego executed ``jerk``."""
    tr = tracker or Tracker(CFG)
    t0 = tr.update(first, None)
    moved, ego1 = shield.advance_ego(first.ego, jerk, CFG.dt, CFG)
    t1 = tr.update(scene(ego1, moved, *second_lanes, front=front), jerk)
    return tr, t0, t1, moved


def reach(v: Q, cap: Q) -> Q:
    """Exact distance of the worst case (accelerate at A up to cap) over dt."""
    t_cap = (cap - v) / A
    if t_cap >= DT:
        return v * DT + A * DT * DT / 2
    return v * t_cap + A * t_cap * t_cap / 2 + cap * (DT - t_cap)


def close_below(x: float, exact: Q, tol: float = 1e-12) -> bool:
    """``x`` is a lower bound of ``exact`` and within ``tol`` of it."""
    return Q(x) <= exact and float(exact - Q(x)) <= tol


def close_above(x: float, exact: Q, tol: float = 1e-12) -> bool:
    return Q(x) >= exact and float(Q(x) - exact) <= tol


def track_of(sc: Scene, vid: object, lane_id: str = "a") -> Track:
    ln = next(ln for ln in sc.lanes if ln.id == lane_id)
    return next(t for t in ln.tracks if t.id == vid)


# ---- the rules --------------------------------------------------------------------------


def test_first_update_returns_the_measured_boxes_cut_to_the_lane_speed_limit():
    t = Track(40.0, 11.5, 0.5, 0.4, 4.5, id="car")
    tr = Tracker(CFG)
    out = tr.update(scene(EGO, 0.0, lane(60.0, t)), None)
    got = track_of(out, "car")
    d_lo, d_hi, v_lo, _ = perception_box(40.0, 11.5, 0.5, 0.4, 3.0)
    assert got.bounds == (d_lo, d_hi, v_lo, VMAX)  # v_hi = 12.7 cut to v_max (H)
    assert (
        out.lanes[0].visible_until == 60.0
        and out.ego == EGO
        and out.zones == scene(EGO, 0.0, lane(60.0)).zones
    )
    assert tr.inconsistencies == 0 and tr.hidden == () and tr.scene is out


def test_same_id_is_the_measurement_intersected_with_the_propagated_box():
    first = scene(EGO, 0.0, lane(80.0, box(50.0, 52.0, 5.0, 8.0, 1)))
    _, _, out, _ = two_steps(first, (lane(80.0, box(47.0, 51.0, 6.0, 9.0, 1)),))
    b = track_of(out, 1).bounds
    assert close_below(b[0], Q(50) - reach(Q(8), Q(VMAX)))  # d_lo closer by the reach
    assert b[1] == 51.0  # d_hi: the measurement's (the previous 52 never grows)
    assert b[2] == 6.0  # v_lo: the measurement's (cross traffic brakes without bound)
    assert close_above(b[3], Q(8) + A * DT)  # v_hi grew by A dt


def test_the_reach_caps_at_the_lane_speed_limit():
    first = scene(EGO, 0.0, lane(80.0, box(50.0, 52.0, 5.0, 11.9, 1)))
    _, _, out, _ = two_steps(first, (lane(80.0, box(40.0, 60.0, 0.0, 13.0, 1)),))
    b = track_of(out, 1).bounds
    assert close_below(b[0], Q(50) - reach(Q("11.9"), Q(VMAX)))  # 3.595 m, not 3.615 m
    assert b[1] == 52.0 and b[3] == VMAX


def test_a_vanished_track_stays_hidden_beyond_the_measured_visibility():
    first = scene(EGO, 0.0, lane(80.0, box(30.0, 31.0, 2.0, 3.0, 7)))
    tr, _, out, _ = two_steps(first, (lane(30.5),))
    b = track_of(out, 7).bounds
    assert b[0] == 30.5 and b[1] == 31.0 and b[2] == 0.0  # cut to d >= 30.5; it may have stopped
    assert close_above(b[3], Q(3) + A * DT)
    assert tr.hidden == (("a", 7),)
    # the occlusion memory keeps the ghost where last step's could have come: 80 - 12 * 0.3
    assert close_below(out.lanes[0].visible_until, Q(80) - Q(VMAX) * DT)


def test_a_vanished_track_that_would_be_seen_is_dropped():
    first = scene(EGO, 0.0, lane(80.0, box(30.0, 31.0, 2.0, 3.0, 7)))
    tr, _, out, _ = two_steps(first, (lane(40.0),))
    assert out.lanes[0].tracks == () and tr.hidden == ()


def test_a_vanished_track_that_has_surely_left_is_dropped():
    gone = -(5.0 + 4.5) - 0.01  # d_hi past the zone's far end by its own length
    first = scene(EGO, 0.0, lane(-20.0, box(gone - 1.0, gone, 2.0, 3.0, 7)))
    tr, _, out, _ = two_steps(first, (lane(-20.0),))
    assert out.lanes[0].tracks == ()


def test_occlusion_memory_per_lane():
    first = scene(EGO, 0.0, lane(60.0), lane(math.inf, lane_id="b"))
    _, _, out, _ = two_steps(first, (lane(10.0), lane(5.0, lane_id="b")))
    assert close_below(out.lanes[0].visible_until, Q(60) - Q(VMAX) * DT)
    assert out.lanes[1].visible_until == math.inf  # no vehicle was hidden on a lane seen whole
    _, _, out, _ = two_steps(first, (lane(70.0), lane(5.0, lane_id="b")))
    assert out.lanes[0].visible_until == 70.0  # the measurement, when it says more


def test_a_new_id_comes_from_beyond_the_last_visibility():
    first = scene(EGO, 0.0, lane(60.0))
    _, _, out, _ = two_steps(first, (lane(60.0, box(50.0, 58.0, 3.0, 9.0, "new")),))
    b = track_of(out, "new").bounds
    assert close_below(b[0], Q(60) - Q(VMAX) * DT) and b[1] == 58.0


def test_the_new_id_bound_counts_the_vanished_tracks():
    first = scene(EGO, 0.0, lane(60.0, box(20.0, 21.0, 2.0, 3.0, "old")))
    _, _, out, _ = two_steps(first, (lane(30.0, box(10.0, 58.0, 0.0, 9.0, "new")),))
    b = track_of(out, "new").bounds
    assert close_below(b[0], Q(20) - reach(Q(3), Q(VMAX)))  # "old" may be "new" now
    assert ("a", "old") not in {(ln.id, t.id) for ln in out.lanes for t in ln.tracks}  # cut empty: seen


def test_no_new_id_bound_after_a_lane_seen_whole():
    first = scene(EGO, 0.0, lane(math.inf))
    _, _, out, _ = two_steps(first, (lane(math.inf, box(10.0, 58.0, 0.0, 9.0, "new")),))
    assert track_of(out, "new").bounds[0] == 10.0  # vehicles enter it seen, anywhere


def test_an_id_known_on_another_lane_is_measured_alone():
    first = scene(EGO, 0.0, lane(60.0), lane(60.0, box(5.0, 6.0, 1.0, 2.0, "x"), lane_id="b"))
    _, _, out, _ = two_steps(first, (lane(60.0, box(10.0, 58.0, 0.0, 9.0, "x")), lane(60.0, lane_id="b")))
    assert track_of(out, "x").bounds[0] == 10.0  # not from beyond lane a's visibility


def test_a_new_id_below_its_bound_is_the_measurement_counted_as_inconsistent():
    first = scene(EGO, 0.0, lane(60.0))
    tr, _, out, _ = two_steps(first, (lane(60.0, box(10.0, 20.0, 0.0, 9.0, "new")),))
    assert track_of(out, "new").bounds == (10.0, 20.0, 0.0, 9.0)
    assert tr.inconsistencies == 1 and "new" in tr.last_inconsistencies[0]


def test_an_empty_intersection_is_the_hull_counted_as_inconsistent():
    first = scene(EGO, 0.0, lane(80.0, box(50.0, 52.0, 5.0, 8.0, 1)))
    tr, _, out, _ = two_steps(first, (lane(80.0, box(30.0, 31.0, 6.0, 9.0, 1)),))
    b = track_of(out, 1).bounds
    assert b[0] == 30.0 and b[1] == 52.0 and b[2] == 0.0 and b[3] == 9.0
    assert tr.inconsistencies == 1
    tr.reset()
    assert tr.inconsistencies == 0 and tr.scene is None


def test_boxes_that_touch_within_float_error_are_not_inconsistent():
    first = scene(EGO, 0.0, lane(80.0, box(50.0, 52.0, 5.0, 8.0, 1)))
    lo = float(Q(50) - reach(Q(8), Q(VMAX)))
    tr, _, out, _ = two_steps(first, (lane(80.0, box(lo - 1e-7, lo - 1e-12, 6.0, 9.0, 1)),))
    assert tr.inconsistencies == 0
    b = track_of(out, 1).bounds
    assert lo - 1e-9 <= b[0] <= b[1] <= lo + 1e-9


def test_the_front_vehicle_brakes_at_most_front_b_max():
    f0 = FrontVehicle.from_bounds(20.0, 22.0, 10.0, 11.0, "f")
    first = scene(EGO, 0.0, front=f0)
    f1 = FrontVehicle.from_bounds(15.0, 30.0, 5.0, 12.0, "f")
    _, _, out, moved = two_steps(first, (), front=f1)
    b = out.front.bounds
    # braking from 10 m/s at 10 m/s^2 for 0.3 s covers 3 - 0.45 = 2.55 m; the ego covered `moved`
    exact_gap = Q(20) + Q(10) * DT - B * DT * DT / 2 - Q(moved)
    assert close_below(b[0], exact_gap)
    assert close_below(b[2], Q(10) - B * DT) and b[1] == 30.0 and b[3] == 12.0
    assert out.front.id == "f"


def test_a_front_vehicle_not_measured_is_kept():
    first = scene(EGO, 0.0, front=FrontVehicle.from_bounds(20.0, 22.0, 2.0, 3.0, "f"))
    _, _, out, moved = two_steps(first, (), front=None)
    b = out.front.bounds
    exact = Q(20) + Q(2) ** 2 / (2 * B) - Q(moved)  # it stops within the step
    assert close_below(b[0], exact) and b[2] == 0.0
    assert out.front.id == "f"


def test_a_front_vehicle_with_another_id_is_measured_alone():
    first = scene(EGO, 0.0, front=FrontVehicle.from_bounds(20.0, 22.0, 10.0, 11.0, "f"))
    f1 = FrontVehicle.from_bounds(5.0, 30.0, 0.0, 12.0, "g")
    _, _, out, _ = two_steps(first, (), front=f1)
    assert out.front.bounds == (5.0, 30.0, 0.0, 12.0) and out.front.id == "g"


def test_a_merge_zone_track_that_becomes_the_front_vehicle_is_not_hidden():
    first = scene(EGO, 0.0, lane(80.0, box(-12.0, -11.0, 4.0, 5.0, "m")))
    f1 = FrontVehicle.from_bounds(3.0, 4.0, 3.0, 9.0, "m")
    tr, _, out, _ = two_steps(first, (lane(-20.0),), front=f1)
    assert tr.hidden == () and out.lanes[0].tracks == ()
    b = out.front.bounds
    assert b[:3] == (3.0, 4.0, 3.0) and close_above(b[3], Q(5) + A * DT)  # the track's speed bound


def test_a_merged_front_vehicle_keeps_its_measured_lower_speed():
    # a slow merge-zone track becomes the front vehicle while nearly standing: the track's
    # speed bound cuts only the box's top, never raises its bottom (mutation survivor: the
    # narrowing box's lower speed 0 -> 1 m/s would claim the car moves at >= 1 m/s)
    first = scene(EGO, 0.0, lane(80.0, box(-12.0, -11.0, 0.0, 0.5, "m")))
    f1 = FrontVehicle.from_bounds(3.0, 4.0, 0.0, 9.0, "m")
    _, _, out, _ = two_steps(first, (lane(-20.0),), front=f1)
    b = out.front.bounds
    assert b[:3] == (3.0, 4.0, 0.0) and close_above(b[3], Q(1, 2) + A * DT)


def test_a_merged_front_vehicle_seen_on_two_lanes_takes_the_lower_speed_bound():
    # ids are unique per lane only: the vehicle "m" was a track on both lanes (5 m/s at most on
    # a, 2 m/s at most on b); as the front vehicle its speed is bounded by both propagated
    # bounds, so by the lower, 2 + A dt = 2.3 m/s (mutation survivor: only the first lane's)
    first = scene(
        EGO, 0.0,
        lane(80.0, box(-12.0, -11.0, 4.0, 5.0, "m")),
        lane(80.0, box(-12.5, -11.5, 1.0, 2.0, "m"), lane_id="b"),
    )  # fmt: skip
    f1 = FrontVehicle.from_bounds(3.0, 4.0, 0.0, 9.0, "m")
    tr, _, out, _ = two_steps(first, (lane(-20.0), lane(-20.0, lane_id="b")), front=f1)
    b = out.front.bounds
    assert b[:3] == (3.0, 4.0, 0.0) and close_above(b[3], Q(2) + A * DT)
    assert tr.hidden == () and tr.inconsistencies == 0


def test_a_merged_front_vehicle_faster_than_its_track_is_counted_and_named():
    # measured at 9-10 m/s, above the track's bound 5 + A dt: the world broke H; the measured
    # box is returned (fail closed) and the note names the vehicle and the bound
    first = scene(EGO, 0.0, lane(80.0, box(-12.0, -11.0, 4.0, 5.0, "m")))
    f1 = FrontVehicle.from_bounds(3.0, 4.0, 9.0, 10.0, "m")
    tr, _, out, _ = two_steps(first, (lane(-20.0),), front=f1)
    assert out.front.bounds == (3.0, 4.0, 9.0, 10.0)
    assert tr.inconsistencies == 1 and len(tr.last_inconsistencies) == 1
    note = tr.last_inconsistencies[0]
    assert isinstance(note, str) and "'m'" in note and "above" in note


@pytest.mark.parametrize("axis", [0, 2])
def test_the_touch_rule_at_exactly_its_tolerance(axis):
    # TOLERANCE is relative: an intersection empty by at most TOLERANCE * (1 + |lo|) is a touch.
    # With lo = 0 the allowance is exactly 1e-9, and 0 - (-1e-9) = 1e-9 in floats (exact): a
    # touch, returned as the sliver (hi, lo); one ulp further it is empty (None).
    tr = Tracker(CFG)
    measured = [0.0, 1.0, 0.0, 1.0]
    far = [-5.0, 1.0, -5.0, 1.0]
    for hi, want in ((-1e-9, True), (math.nextafter(-1e-9, -math.inf), False)):
        prop = list(far)
        prop[axis + 1] = hi
        got = tr.intersect(tuple(measured), tuple(prop))
        if want:
            sliver = list(measured)
            sliver[axis], sliver[axis + 1] = hi, 0.0
            assert got == tuple(sliver)
        else:
            assert got is None
    assert shield.tracker.TOLERANCE == 1e-9


def test_explain_state_names_the_tracked_boxes():
    # the ego cannot stop before the zone; a slow car just before it hides behind an occlusion:
    # the leave's worst case is that hidden track, named by its id
    ego = Ego(14.0, 0.0)
    cfg = CFG

    def at(moved: float, ego_now: Ego, ln: Lane) -> Scene:
        return Scene(ego_now, (Zone(3.0 - moved, 14.0 - moved, "a", 5.0),), (ln,))

    tr = Tracker(cfg)
    tr.update(at(0.0, ego, lane(80.0, box(1.2, 1.5, 0.0, 0.5, "slow"))), None)
    moved, ego1 = shield.advance_ego(ego, 0.0, cfg.dt, cfg)
    out = tr.update(at(moved, ego1, lane(1.0)), 0.0)
    assert tr.hidden == (("a", "slow"),)
    state = shield.explain_state(out, cfg)
    assert not state.safe
    assert "slow" in {w.vehicle_id for w in state.witnesses if w.maneuver == "leave"}
    assert any("(id 'slow')" in r for r in state.reasons), state.reasons


def test_an_id_seen_again_after_a_lapse_is_intersected_with_all_it_could_reach():
    # "v" is seen, then reported without an id while the visibility ends inside its box (its
    # box, kept hidden, covers only "it is hidden"), then seen again as "v" far below that box
    first = scene(EGO, 0.0, lane(120.0, box(100.0, 104.0, 8.0, 9.0, "v")))
    tr = Tracker(CFG)
    tr.update(first, None)
    moved, ego1 = shield.advance_ego(EGO, 0.0, CFG.dt, CFG)
    out1 = tr.update(scene(ego1, moved, lane(102.0, box(98.0, 100.0, 8.0, 9.0))), 0.0)
    assert tr.hidden == (("a", "v"),) and track_of(out1, "v").bounds[0] == 102.0
    moved2, ego2 = shield.advance_ego(ego1, 0.0, CFG.dt, CFG)
    out2 = tr.update(scene(ego2, moved + moved2, lane(102.0, box(95.0, 97.5, 8.0, 9.0, "v"))), 0.0)
    assert tr.inconsistencies == 0
    assert track_of(out2, "v").bounds[:2] == (95.0, 97.5)  # not the hidden box's 102


def test_a_track_without_an_id_is_new_at_every_step():
    first = scene(EGO, 0.0, lane(60.0, box(50.0, 52.0, 5.0, 8.0)))
    tr, _, out, _ = two_steps(first, (lane(51.0, box(49.0, 50.0, 5.0, 8.0)),))
    # the measured one got the new-id bound; the last one is kept hidden beyond 51 (it may be gone)
    assert len(out.lanes[0].tracks) == 2 and tr.hidden == (("a", None),)


# ---- input checks -----------------------------------------------------------------------


def test_the_ego_must_follow_the_executed_jerk_and_a_refused_update_changes_nothing():
    first = scene(EGO, 0.0, lane(60.0, box(50.0, 52.0, 5.0, 8.0, 1)))
    moved, ego1 = shield.advance_ego(EGO, 1.5, CFG.dt, CFG)
    good = scene(ego1, moved, lane(50.0, box(48.0, 51.0, 5.0, 8.0, 1)))
    tr = Tracker(CFG)
    tr.update(first, None)
    with pytest.raises(ShieldInputError) as exc:
        tr.update(good, 0.0)  # the wrong jerk
    assert exc.value.field == "ego"
    with pytest.raises(ShieldInputError):
        tr.update(replace(good, ego=Ego(ego1.v + 2e-6, ego1.a)), 1.5)
    fresh = Tracker(CFG)
    fresh.update(first, None)
    assert tr.update(good, 1.5) == fresh.update(good, 1.5)
    tr.update(replace(good, ego=Ego(ego1.v, ego1.a)), None)  # None: afresh, no check


def test_duplicate_ids_on_a_lane_are_refused():
    ln = lane(60.0, box(50.0, 52.0, 5.0, 8.0, 1))
    object.__setattr__(ln, "tracks", (ln.tracks[0], ln.tracks[0]))  # validation bypassed
    bad = scene(EGO, 0.0, lane(60.0))
    object.__setattr__(bad, "lanes", (ln,))
    with pytest.raises(ShieldInputError) as exc:
        Tracker(CFG).update(bad, None)
    assert exc.value.field == "lanes[0].tracks[1].id"
    with pytest.raises(ShieldInputError):  # and by the constructor
        Scene(EGO, (Zone(30, 40, "a"),), (Lane("a", 12.0, 60.0, (box(1, 2, 0, 1, 1), box(3, 4, 0, 1, 1))),))


def test_a_zone_must_move_by_the_ego_displacement():
    first = scene(EGO, 0.0, lane(60.0))
    tr = Tracker(CFG)
    tr.update(first, None)
    moved, ego1 = shield.advance_ego(EGO, 0.0, CFG.dt, CFG)
    with pytest.raises(ShieldInputError) as exc:
        tr.update(scene(ego1, moved + 0.5, lane(60.0)), 0.0)
    assert exc.value.field == "zones[0].enter"


@pytest.mark.parametrize("jerk", ["1.5", math.nan, math.inf, True])
def test_a_bad_executed_jerk_is_refused(jerk):
    tr = Tracker(CFG)
    tr.update(scene(EGO, 0.0, lane(60.0)), None)
    with pytest.raises(ShieldInputError) as exc:
        tr.update(scene(EGO, 0.0, lane(60.0)), jerk)
    assert exc.value.field == "executed_jerk"


def test_bad_config_and_bad_scene_are_refused():
    with pytest.raises(ShieldInputError):
        Tracker("config")  # type: ignore[arg-type]
    with pytest.raises(ShieldInputError):
        Tracker(CFG).update("scene", None)  # type: ignore[arg-type]
    with pytest.raises(ShieldInputError):  # ego outside the config's limits
        Tracker(Config(v_max=5.0)).update(scene(EGO, 0.0, lane(60.0)), None)


def test_a_lane_not_reported_is_forgotten():
    first = scene(EGO, 0.0, lane(60.0, box(50.0, 52.0, 5.0, 8.0, 1)))
    tr = Tracker(CFG)
    tr.update(first, None)
    moved, ego1 = shield.advance_ego(EGO, 0.0, CFG.dt, CFG)
    tr.update(Scene(ego1), 0.0)
    moved2, ego2 = shield.advance_ego(ego1, 0.0, CFG.dt, CFG)
    out = tr.update(scene(ego2, moved + moved2, lane(10.0)), 0.0)
    assert out.lanes[0].visible_until == 10.0 and out.lanes[0].tracks == ()


# ---- representation ---------------------------------------------------------------------

finite = st.floats(-1e5, 1e5, allow_nan=False)
speeds = st.floats(0.0, 900.0, allow_nan=False)


@given(
    finite,
    finite,
    speeds,
    speeds,
    st.one_of(st.none(), st.floats(0.5, 20.0)),
    st.one_of(st.none(), st.integers(), st.text(max_size=3)),
)
def test_the_trusted_constructors_equal_from_bounds(a, b, u, w, length, vid):
    lo, hi = min(a, b), max(a, b)
    v_lo, v_hi = min(u, w), max(u, w)
    t = _emit_track((lo, hi, v_lo, v_hi), length, vid, "lanes[0]", 0)
    ref = Track.from_bounds(lo, hi, v_lo, v_hi, length, vid)
    assert t == ref and list(vars(t).items()) == list(vars(ref).items())
    f = _emit_front((lo, hi, v_lo, v_hi), vid)
    fref = FrontVehicle.from_bounds(lo, hi, v_lo, v_hi, vid)
    assert f == fref and list(vars(f).items()) == list(vars(fref).items())


def _validated(sc: Scene) -> Scene:
    """``sc`` rebuilt through the validated constructors."""
    lanes = tuple(Lane(ln.id, ln.v_max, ln.visible_until, ln.tracks) for ln in sc.lanes)
    return Scene(sc.ego, sc.zones, lanes, sc.front)


def test_the_trusted_lanes_and_scenes_equal_the_validated_ones():
    """The tracker builds its returned lanes and scene without re-validating them
    (``_emit_lane``, ``_emit_scene``): the same objects as the validated constructors' (equal,
    same fields in the same order), on histories with hidden tracks, id switches, fronts."""
    import tracker_world as W

    n = 0
    for seed in range(12):
        tracker = Tracker(CFG)
        for obs in W.history(seed, CFG, W.Knobs(n_lanes=1 + seed % 3)):
            out = tracker.update(obs.scene, obs.jerk)
            ref = _validated(out)
            assert out == ref and list(vars(out).items()) == list(vars(ref).items())
            for ln, ln_ref in zip(out.lanes, ref.lanes, strict=True):
                assert list(vars(ln).items()) == list(vars(ln_ref).items())
            n += len(out.lanes)
    assert n > 100


def test_the_trusted_lane_falls_back_to_the_validated_constructor():
    """A field that is not a plain float within its rule goes through ``Lane``: converted, or
    refused naming the field."""
    t = (box(1.0, 2.0, 0.0, 3.0, 7),)
    import numpy as np

    got = _emit_lane("a", 12.0, np.float64(30.0), t)  # type: ignore[arg-type]
    assert got == Lane("a", 12.0, 30.0, t) and type(got.visible_until) is float
    assert _emit_lane("a", 12.0, math.inf, t) == Lane("a", 12.0, math.inf, t)
    for vis in (math.nan, -math.inf, 2e6):
        with pytest.raises(ShieldInputError, match="lane.visible_until"):
            _emit_lane("a", 12.0, vis, t)
    with pytest.raises(ShieldInputError, match="lane.v_max"):
        _emit_lane("a", 2e3, 30.0, t)
    with pytest.raises(ShieldInputError, match="lane.id"):
        _emit_lane(True, 12.0, 30.0, t)  # type: ignore[arg-type]


def test_a_scene_that_bypassed_validation_is_refused_as_by_the_validated_constructors():
    """The tracker builds its returned scene unvalidated only where its structure holds by
    construction: an input built around ``Scene``'s checks with a lane id twice (or a zone
    that is no ``Zone``) is still refused, naming the field."""
    ln = lane(80.0, box(30.0, 31.0, 2.0, 3.0, 7))
    z = Zone(30.0, 40.0, "a", 5.0)
    bad = object.__new__(Scene)
    bad.__dict__.update(ego=EGO, zones=(z, z), lanes=(ln, ln), front=None)
    with pytest.raises(ShieldInputError, match=r"lanes\[1\]\.id"):
        Tracker(CFG).update(bad, None)
    odd = object.__new__(Scene)
    odd.__dict__.update(ego=EGO, zones=[z], lanes=(ln,), front=None)  # a list, not a tuple
    out = Tracker(CFG).update(odd, None)
    assert type(out.zones) is tuple and out.zones == (z,)


def test_a_tracked_scene_survives_json():
    first = scene(
        EGO, 0.0, lane(80.0, box(30.0, 31.0, 2.0, 3.0, 7)), front=FrontVehicle(20, 8, 0.3, 0.3, "f")
    )
    _, _, out, _ = two_steps(first, (lane(30.5),), front=None)
    assert Scene.from_dict(out.to_dict()) == out


def _wait_behind_a_stopped_car(steps: int) -> list[bool]:
    """The ego stands behind a stopped car 1e-10 m beyond what PSA needs (sg_d plus the
    verifier's POSITION_SLACK), measured with a fresh box every step (always holding the true
    gap): PSA of jerk 0 at each step (fuzz --noise fresh found this state)."""
    cfg = Config(sg_d=0.5)
    ego = Ego(0.0, 0.0)
    gap = 0.5 + 1e-9 + 1e-10
    tr = Tracker(cfg)
    out = []
    for k in range(steps):
        below = (0.0, 0.3, 2.0)[k % 3]
        f = FrontVehicle.from_bounds(gap - below, gap + 1.0, 0.0, 0.5, "car")
        tracked = tr.update(Scene(ego, (), (), f), None if k == 0 else 0.0)
        out.append(0.0 in shield.safe_actions(tracked, replace(cfg, actions=(0.0,))))
    return out


def test_a_standing_ego_behind_a_stopped_car_keeps_its_psa_jerk():
    assert all(_wait_behind_a_stopped_car(200))


def test_an_ego_allowance_subtracted_again_loses_it(monkeypatch):
    """The first tracker subtracted the verifier's POSITION_SLACK from the ego's displacement
    at every step: the tracked gap fell 1e-9 m per step below what PSA had predicted."""
    import shield.tracker as T
    from shield.kinematics import front_position
    from shield.verifier import POSITION_SLACK

    def with_slack(box, b_max, dt, ego_distance):
        gap_lo, _, v_lo, _ = box
        rear = front_position(gap_lo, max(v_lo, 0.0), b_max, dt)
        lo = math.nextafter(rear - math.nextafter(ego_distance + POSITION_SLACK, math.inf), -math.inf)
        return (lo, 1e6, max(0.0, v_lo - b_max * dt), 1e3)

    monkeypatch.setattr(T, "front_box_after", with_slack)
    assert not all(_wait_behind_a_stopped_car(200))


def test_the_last_front_vehicle_on_a_lane_gets_no_new_id_bound():
    # ids anywhere in the last returned scene are known, the front vehicle's too: the front
    # vehicle "f" turning onto lane a (visible to 20 m a step ago) did not come from beyond that
    # visibility, so its measured box is not cut by the new-id bound (about 16 m here); a tracker
    # that forgets the front vehicle's id would claim it is beyond 16 m while measured from 8 m
    # (mutation survivor: the front's id replaced by None in the known ids)
    first = scene(EGO, 0.0, lane(20.0), front=FrontVehicle.from_bounds(10.0, 11.0, 5.0, 6.0, "f"))
    tr, _, out, _ = two_steps(first, (lane(20.0, box(8.0, 25.0, 0.0, 9.0, "f")),))
    assert track_of(out, "f").bounds == (8.0, 25.0, 0.0, 9.0)
    assert tr.inconsistencies == 0
    # the same measurement under an id nobody had is cut at the bound (the rule that applies)
    tr, _, out, _ = two_steps(first, (lane(20.0, box(8.0, 25.0, 0.0, 9.0, "g")),))
    assert track_of(out, "g").bounds[0] > 8.0
