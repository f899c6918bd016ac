"""Geometry and visibility on hand-checked cases."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest

from examples.sim.config import WorldParams
from examples.sim.geometry import Box, Path, make_geometry
from examples.sim.visibility import (
    first_hidden_upstream,
    is_seen,
    lane_view,
    range_on_line,
    shadow_on_line,
    visible_until,
)

P = WorldParams()


# ---------------------------------------------------------------- visibility, by hand
def test_shadow_of_a_box_between_sensor_and_line() -> None:
    # sensor (0, 0), box [2, 4] x [2, 3], line y = 5: corners project by x * 5 / y
    lo, hi = shadow_on_line(0.0, 0.0, Box(2.0, 2.0, 4.0, 3.0), 5.0)
    assert lo == pytest.approx(2.0 * 5.0 / 3.0) and hi == pytest.approx(4.0 * 5.0 / 2.0)


def test_shadow_line_below_sensor_and_clipping() -> None:
    # sensor (0, 10), line y = 0, box [-1, 1] x [4, 20]: only the part below the sensor counts,
    # the corner at the sensor's height projects to infinity on both sides
    lo, hi = shadow_on_line(0.0, 10.0, Box(-1.0, 4.0, 1.0, 20.0), 0.0)
    assert lo == -math.inf and hi == math.inf
    # a box lower down: corners (+-1, 4) and (+-1, 6) project to +-10/6 and +-10/4
    lo, hi = shadow_on_line(0.0, 10.0, Box(-1.0, 4.0, 1.0, 6.0), 0.0)
    assert (lo, hi) == (pytest.approx(-2.5), pytest.approx(2.5))


def test_no_shadow_from_boxes_behind_or_beyond() -> None:
    assert shadow_on_line(0.0, 0.0, Box(2.0, -5.0, 4.0, -1.0), 5.0) is None  # behind the sensor
    assert shadow_on_line(0.0, 0.0, Box(2.0, 6.0, 4.0, 8.0), 5.0) is None  # beyond the line
    assert shadow_on_line(0.0, 5.0, Box(2.0, 6.0, 4.0, 8.0), 5.0) is None  # sensor on the line


def test_box_beside_the_sensor_hides_everything_on_its_side() -> None:
    # sensor (0, 0) level with a box to its right [3, 6] x [-1, 2]; line y = 5
    lo, hi = shadow_on_line(0.0, 0.0, Box(3.0, -1.0, 6.0, 2.0), 5.0)
    assert lo == pytest.approx(3.0 * 5.0 / 2.0) and hi == math.inf


def test_range_on_line() -> None:
    assert range_on_line(0.0, 0.0, 3.0, 5.0) == (pytest.approx(-4.0), pytest.approx(4.0))
    assert range_on_line(1.0, 0.0, -3.0, 5.0) == (pytest.approx(-3.0), pytest.approx(5.0))
    assert range_on_line(0.0, 0.0, 6.0, 5.0) is None


def test_lane_view_westbound_coordinates() -> None:
    # westbound lane: u = -x, so the shadow [10/3, 10] in x is [-10, -10/3] in u
    rng, shadows = lane_view(0.0, 0.0, [Box(2.0, 2.0, 4.0, 3.0)], 5.0, -1, 13.0)
    assert rng == (pytest.approx(-12.0), pytest.approx(12.0))
    assert shadows == [(pytest.approx(-10.0), pytest.approx(-10.0 / 3.0))]
    assert is_seen(0.0, rng, shadows) and not is_seen(-5.0, rng, shadows)
    assert is_seen(-10.0, rng, shadows)  # a grazing ray sees (open shadow)
    assert not is_seen(-12.5, rng, shadows)  # out of range


def test_visible_until_by_hand() -> None:
    rng = (-40.0, 40.0)
    # zone entry at u = 0, relevant stretch ends at u = 5
    assert visible_until(0.0, 5.0, rng, []) == pytest.approx(40.0)  # range-limited
    assert visible_until(0.0, 5.0, rng, [(-20.0, -10.0)]) == pytest.approx(10.0)
    assert visible_until(0.0, 5.0, rng, [(-30.0, -25.0), (-20.0, -10.0)]) == pytest.approx(10.0)
    assert visible_until(0.0, 5.0, rng, [(3.0, 8.0)]) == pytest.approx(-5.0)  # end hidden
    assert visible_until(0.0, 5.0, rng, [(-2.0, 3.0)]) == pytest.approx(-3.0)  # zone hidden
    assert visible_until(0.0, 5.0, (10.0, 40.0), []) == pytest.approx(-5.0)  # out of range
    assert first_hidden_upstream(5.0, None, []) == 5.0


# ---------------------------------------------------------------- geometry
@pytest.mark.parametrize("seed", range(5))
def test_crossing_zones_exact(seed: int) -> None:
    g = make_geometry("crossing", random.Random(seed), P)
    w, L, Wv, We = g.lane_width, g.ego_length, g.vehicle_width, g.ego_width
    y_stl = g.path.y_stl
    near, far = g.lanes
    assert near.s_enter == pytest.approx(-0.5 * w - 0.5 * Wv - y_stl)
    assert near.s_exit == pytest.approx(-0.5 * w + 0.5 * Wv + L - y_stl)
    assert far.s_enter == pytest.approx(0.5 * w - 0.5 * Wv - y_stl)
    assert near.u_in == pytest.approx(0.5 * w - 0.5 * We) and near.zone_len == pytest.approx(We)
    assert far.u_in == pytest.approx(-(0.5 * w + 0.5 * We))
    assert g.s_goal - L == pytest.approx(w - y_stl)  # rear past the far edge
    assert g.path.point(0.0) == (pytest.approx(0.5 * w), pytest.approx(y_stl))


@pytest.mark.parametrize("seed", range(5))
def test_merging_zones_contain_the_body_overlap(seed: int) -> None:
    g = make_geometry("merging", random.Random(seed), P)
    L, We, Wv = g.ego_length, g.ego_width, g.vehicle_width
    for lane in g.lanes:
        lo, hi = lane.y - 0.5 * Wv, lane.y + 0.5 * Wv
        s = np.linspace(lane.s_enter - 3.0, lane.s_exit + 3.0, 3001)
        xs, ys = g.path.body_corners(s, L, We)
        over = (ys.max(axis=1) > lo) & (ys.min(axis=1) < hi)
        inside = (s > lane.s_enter) & (s < lane.s_exit)
        assert not np.any(over & ~inside & (s < lane.s_enter)), "overlap before the zone entry"
        if not lane.merge:
            assert not np.any(over & (s >= lane.s_exit)), "overlap after the zone exit"
        # along the lane, the body stays within the zone while it overlaps the band
        u = xs[over & inside] * lane.direction
        if lane.merge:  # the zone ends at the merge point; the body beyond it is the front gap's
            assert u.min() >= lane.u_in - 1e-9
        else:
            assert u.min() >= lane.u_in - 1e-9 and u.max() <= lane.u_in + lane.zone_len + 1e-9
    far = g.lanes[1]
    assert far.merge and far.s_exit == pytest.approx(g.s_merge + L)
    assert far.u_in + far.zone_len == pytest.approx(g.u_merge)
    # after the merge point the ego drives west along the target lane
    x, y = g.path.point(g.s_merge + 7.0)
    assert y == pytest.approx(far.y) and -x == pytest.approx(g.ego_u(g.s_merge + 7.0))


def test_path_is_continuous_and_unit_speed() -> None:
    g = make_geometry("merging", random.Random(3), P)
    s = np.linspace(-10.0, g.s_goal, 4001)
    x, y = g.path.points(s)
    step = np.hypot(np.diff(x), np.diff(y))
    assert np.allclose(step, s[1] - s[0], rtol=1e-3)
    for si in (-5.0, g.path.s_arc + 1.0, g.s_merge + 2.0):
        assert g.path.point(si) == pytest.approx(tuple(a[0] for a in g.path.points(np.array([si]))))


@pytest.mark.parametrize("scenario", ["crossing", "merging"])
def test_spawn_points_are_never_seen(scenario: str) -> None:
    """Lanes extend beyond the sensor's reach from every ego position of an episode."""
    for seed in range(5):
        g = make_geometry(scenario, random.Random(seed), P)
        for s in np.linspace(-P.start_distance[1], g.s_goal, 300):
            sx, sy = g.path.point(float(s))
            for lane in g.lanes:
                rng, shadows = lane_view(sx, sy, g.occluders, lane.y, lane.direction, P.sensor_range)
                assert not is_seen(lane.u_spawn, rng, shadows)
                assert lane.u_spawn < lane.u_in - 20.0


def test_occluders_never_touch_roads() -> None:
    for seed in range(50):
        g = make_geometry("crossing", random.Random(seed), P)
        w = g.lane_width
        for b in g.occluders:
            assert b.x0 < b.x1 and b.y0 < b.y1
            assert b.x1 < -w or b.x0 > w  # off the minor road
            assert b.y1 < -w or b.y0 > w  # off the main road


def test_path_straight() -> None:
    p = Path(1.5, -5.0)
    assert p.point(3.0) == (1.5, -2.0) and p.heading(3.0) == (0.0, 1.0)
    assert p.s_arc_end == math.inf
