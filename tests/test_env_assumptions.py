"""The world never breaks what it hands the shield (DESIGN.md's assumptions H), over many episodes.

Checked at every step against the ground truth:
* other vehicles: speed in ``[0, lane v_max]``, acceleration <= ``other_a_max``, braking <= IDM's
  ``b_max`` (= the shield's ``front_b_max``; the front vehicle in particular);
* every track's (and the front vehicle's) true state lies in its k-sigma box;
* nothing hidden is closer than ``visible_until``: every vehicle that has not left its zone and is
  closer is a track; the reported front vehicle is the true closest one ahead, and an unreported
  one is out of sensor range;
* vehicles appear only at their lane's spawn point, unseen;
* the scene's geometry is the world's (zones, lengths);
* the tracked scene the shield checks (``shield.Tracker``) keeps the tracker's promise: every
  vehicle that has not surely left lies in the box of its id or beyond the returned
  ``visible_until``, the front vehicle in its box, the returned ``visible_until`` is at least the
  measured one, and no box ever needed the hull (the world obeys H, so no measurement falls
  outside what the last box could reach);
* a collision with a modelled vehicle never follows a verified step (any noise level).
"""

from __future__ import annotations

import random

import pytest

import shield
from examples.sim import OccludedIntersectionEnv
from examples.sim.visibility import is_seen


def _policy(rng: random.Random, info: dict, n: int) -> int | float:
    ok = [i for i, m in enumerate(info["safe_actions"]) if m]
    if ok and rng.random() < 0.97:
        return rng.choice(ok)
    if ok and rng.random() < 0.5:
        return rng.randrange(n)  # sometimes unsafe on purpose: more varied states
    # a cheap fallback (the emergency search is not what is tested here): leave when inside a
    # zone, else brake
    inside = any(z.enter <= 0.0 < z.exit for z in info["scene"].zones)
    return 5.0 if inside else -5.0


def _check_step(env: OccludedIntersectionEnv, info: dict, known: set[int]) -> None:
    p, geo, cfg = env.params, env.geo, env.shield_config
    k = cfg.k
    scene = info["measured_scene"]
    s, v, a = env.ego_state()
    assert 0.0 <= v <= cfg.v_max and cfg.a_min <= a <= cfg.a_max
    assert (scene.ego.v, scene.ego.a) == (v, a)
    # other vehicles' physics
    for lane, vehicles in zip(geo.lanes, env.vehicles(), strict=True):
        for veh in vehicles:
            assert 0.0 <= veh.v <= p.lane_v_max + 1e-9
            assert veh.acc <= cfg.other_a_max
            assert veh.acc >= -cfg.front_b_max
            if veh.vid not in known:  # appears only at the spawn point, unseen
                known.add(veh.vid)
                assert veh.u == lane.u_spawn
                rng_iv, shadows = env._views[geo.lanes.index(lane)]
                assert not is_seen(veh.u, rng_iv, shadows)
    # lanes handed to the shield
    truth, front_truth = env.scene_truth()
    by_id = {lane.id: (i, lane) for i, lane in enumerate(geo.lanes)}
    assert len(scene.lanes) == len(scene.zones) == len(truth)
    for zone, lane, tvs in zip(scene.zones, scene.lanes, truth, strict=True):
        assert zone.lane == lane.id
        i, gl = by_id[lane.id]
        assert zone.enter == pytest.approx(gl.s_enter - s) and zone.exit == pytest.approx(gl.s_exit - s)
        assert zone.length_on_lane == gl.zone_len and lane.v_max == p.lane_v_max
        # vehicles enter at the spawn point: the ghost is never farther (DESIGN.md, Scene)
        assert lane.visible_until <= gl.u_in - gl.u_spawn
        tracked = set()
        for track, veh in zip(lane.tracks, tvs, strict=True):
            d_true = gl.u_in - veh.u
            if track.bounds is not None:  # speed box cut to [0, lane v_max] (speed_box_clip)
                d_lo, d_hi, v_lo, v_hi = track.bounds
                assert v_hi <= p.lane_v_max
            else:
                d_lo, d_hi = track.d - k * track.sigma_d, track.d + k * track.sigma_d
                v_lo, v_hi = max(0.0, track.v - k * track.sigma_v), track.v + k * track.sigma_v
            assert d_lo <= d_true <= d_hi
            assert v_lo <= veh.v <= v_hi
            assert track.length == veh.length
            tracked.add(veh.vid)
        for veh in env.vehicles()[i]:
            d_true = gl.u_in - veh.u
            if veh.vid in tracked or d_true < -(gl.zone_len + veh.length):
                continue  # tracked, or it has left the zone
            assert d_true >= lane.visible_until, f"hidden vehicle at {d_true} < {lane.visible_until}"
    # the front vehicle
    true_front = env._front_vehicle(s)
    if scene.front is None:
        if true_front is not None:
            gl = geo.lanes[env._merge_lane]
            sx, sy = geo.path.point(s)
            x = gl.u_to_x(true_front.u - true_front.length)
            assert ((x - sx) ** 2 + (gl.y - sy) ** 2) ** 0.5 > p.sensor_range
    else:
        assert front_truth is true_front and true_front is not None
        f = scene.front
        gap = (true_front.u - true_front.length) - geo.ego_u(s)
        assert f.gap - k * f.sigma_d <= gap <= f.gap + k * f.sigma_d
        assert max(0.0, f.v - k * f.sigma_v) <= true_front.v <= f.v + k * f.sigma_v
        assert true_front.acc >= -cfg.front_b_max


def _check_tracked(env: OccludedIntersectionEnv, info: dict) -> None:
    """The tracker's promise (DESIGN.md, "Tracking across steps") against the ground truth."""
    geo = env.geo
    tracked, measured = info["scene"], info["measured_scene"]
    assert info["tracker_inconsistencies"] == 0
    assert tracked.zones == measured.zones and tracked.ego == measured.ego
    s = env.ego_state()[0]
    by_id = {lane.id: (i, lane) for i, lane in enumerate(geo.lanes)}
    for lane, m_lane in zip(tracked.lanes, measured.lanes, strict=True):
        assert lane.id == m_lane.id and lane.visible_until >= m_lane.visible_until
        i, gl = by_id[lane.id]
        boxes = {t.id: t.bounds for t in lane.tracks}
        assert None not in boxes and all(b is not None for b in boxes.values())
        for veh in env.vehicles()[i]:
            d = gl.u_in - veh.u
            if d < -(gl.zone_len + veh.length):
                continue  # surely left its zone
            box = boxes.get(veh.vid)
            if box is not None and box[0] <= d <= box[1] and box[2] <= veh.v <= box[3]:
                continue
            assert d >= lane.visible_until, (
                f"vehicle {veh.vid} at d={d}, v={veh.v} in no box ({box}) and before "
                f"visible_until {lane.visible_until}")
    f = tracked.front
    if f is not None:
        mi = env._merge_lane
        veh = next((v for v in env.vehicles()[mi] if v.vid == f.id), None)
        if veh is not None:  # (a front vehicle far out of range may have left the world)
            gap = (veh.u - veh.length) - geo.ego_u(s)
            gap_lo, gap_hi, v_lo, v_hi = f.bounds
            assert gap_lo <= gap <= gap_hi and v_lo <= veh.v <= v_hi


@pytest.mark.parametrize("chunk", range(4))
def test_world_respects_the_shield_assumptions(chunk: int) -> None:
    env = OccludedIntersectionEnv()  # every episode-level parameter drawn, noise included
    rng = random.Random(chunk)
    steps = collisions = 0
    scenarios = set()
    for seed in range(chunk * 14, chunk * 14 + 14):  # 14 seeds: episodes are shorter since the calibration
        obs, info = env.reset(seed=seed)
        scenarios.add(info["scenario"])
        known = {veh.vid for lane in env.vehicles() for veh in lane}
        _check_step(env, info, known)
        _check_tracked(env, info)
        for _ in range(200):
            obs, _, term, trunc, info = env.step(_policy(rng, info, len(env.actions)))
            steps += 1
            _check_step(env, info, known)
            _check_tracked(env, info)
            if info["collision"]:
                collisions += 1
                assert not info["verified"], "collision after a verified step"
            if term or trunc:
                break
    assert steps > 500 and scenarios == {"crossing", "merging"}


def test_noise_boxes_are_tight_not_just_wide() -> None:
    """The measurement noise is really there (sigma_eff = sigma r / r_ref) and uses its range."""
    env = OccludedIntersectionEnv(sigma_d=2.0, sigma_v=4.0, scenario="crossing", p_new=0.7,
                                  speed_box_clip=False)
    r_ref = env.params.noise_ref_distance
    z_d: list[float] = []
    for seed in range(10):  # traffic is sparser since the calibration (docs/calibration.md)
        env.reset(seed=seed)
        for _ in range(60):
            *_, term, trunc, info = env.step(0)
            truth, _ = env.scene_truth()
            sx, sy = env.geo.path.point(env.ego_state()[0])
            for lane, tvs in zip(info["measured_scene"].lanes, truth, strict=True):
                gl = next(g for g in env.geo.lanes if g.id == lane.id)
                for track, veh in zip(lane.tracks, tvs, strict=True):
                    r = ((gl.u_to_x(veh.u) - sx) ** 2 + (gl.y - sy) ** 2) ** 0.5
                    assert track.sigma_d == pytest.approx(2.0 * r / r_ref)
                    assert track.sigma_v == pytest.approx(4.0 * r / r_ref)
                    z_d.append((track.d - (gl.u_in - veh.u)) / track.sigma_d)
            if term or trunc:
                break
    assert len(z_d) > 300
    assert max(abs(z) for z in z_d) > 2.0  # the tails are used
    assert 0.6 < (sum(z * z for z in z_d) / len(z_d)) ** 0.5 < 1.3  # ~ unit variance


def test_shield_rejects_nothing_the_world_builds() -> None:
    """Every scene validates (the validated constructors accept the fast-built objects)."""
    env = OccludedIntersectionEnv(sigma_d=1.0, sigma_v=2.0)
    for seed in range(3):
        _, info = env.reset(seed=seed)
        for _ in range(40):
            shield.Scene.from_dict(info["scene"].to_dict())
            *_, term, trunc, info = env.step(1)
            if term or trunc:
                break
