"""A witness names the box its worst case was taken from (issue 11: ``explain_state`` of a
tracked scene names the tracked boxes), in the reason and in the JSON verdict."""

from __future__ import annotations

import math

import shield
from shield.kinematics import perception_box


def _scene(track: shield.Track, visible_until: float = math.inf) -> shield.Scene:
    return shield.Scene(
        shield.Ego(v=9.0, a=0.0),
        zones=(shield.Zone(enter=12.0, exit=22.0, lane="main", length_on_lane=4.0),),
        lanes=(shield.Lane("main", v_max=14.0, visible_until=visible_until, tracks=(track,)),),
    )


def _headway_witness(verdict: shield.Verdict) -> shield.Witness:
    (w,) = [w for w in verdict.witnesses if w.cause == "headway"]
    return w


def test_a_tracked_scene_names_the_tracked_box_that_blocks() -> None:
    config = shield.Config()
    measured = _scene(shield.Track(d=10.0, v=9.0, sigma_d=1.0, sigma_v=2.0, length=4.5, id="car7"))
    tracker = shield.Tracker(config)
    tracker.update(measured, None)
    # one step later the same car measured again: the tracked box is the intersection, narrower
    # than the new measurement's own box
    moved, ego = shield.advance_ego(measured.ego, 0.0, config.dt, config)
    again = shield.Scene(
        ego,
        zones=(shield.Zone(enter=12.0 - moved, exit=22.0 - moved, lane="main", length_on_lane=4.0),),
        lanes=(shield.Lane("main", v_max=14.0, visible_until=math.inf, tracks=(
            shield.Track(d=7.5, v=9.0, sigma_d=1.0, sigma_v=2.0, length=4.5, id="car7"),)),),
    )
    tracked = tracker.update(again, 0.0)
    (track,) = tracked.lanes[0].tracks
    assert track.bounds is not None
    w = _headway_witness(shield.check(tracked, 1.5, config))
    assert w.vehicle_id == "car7"
    assert w.box == track.bounds
    reason = w.reason()
    assert "with box d in [" in reason and "m/s" in reason
    records = shield.check(tracked, 1.5, config).to_dict()["witnesses"]
    (record,) = [r for r in records if r["cause"] == "headway"]
    assert record["box"] == list(track.bounds)


def test_a_measured_track_names_its_k_sigma_box_and_the_ghost_none() -> None:
    config = shield.Config()
    t = shield.Track(d=10.0, v=9.0, sigma_d=1.0, sigma_v=2.0, length=4.5, id=3)
    w = _headway_witness(shield.check(_scene(t), 1.5, config))
    assert w.box == perception_box(t.d, t.v, t.sigma_d, t.sigma_v, config.k)
    far = shield.Track(d=400.0, v=1.0, sigma_d=0.1, sigma_v=0.1, length=4.5)
    ghost = _headway_witness(shield.check(_scene(far, visible_until=15.0), 1.5, config))
    assert ghost.vehicle == "ghost" and ghost.box is None
    assert "box" not in ghost.reason()
