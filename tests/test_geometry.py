"""shield.geometry against independent computations: closed forms for straight crossings, and a
brute force for curved routes (points of the footprint tested against the annulus of a circular
lane analytically, no polygons, no polylines)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import shield
from shield import geometry as G

SIZES = {"ego_length": 5.0, "ego_width": 2.0, "other_length": 5.0, "other_width": 2.0}


def line(p0, p1, n=200):
    return G.Polyline(np.linspace(p0, p1, n))


def arc(center, radius, a0, a1, n=2000):
    t = np.linspace(a0, a1, n)
    return G.Polyline(np.stack([center[0] + radius * np.cos(t), center[1] + radius * np.sin(t)], axis=1))


def test_polyline_arc_length_point_and_projection():
    p = G.Polyline([[0, 0], [3, 4], [3, 10]])
    assert p.length == pytest.approx(11.0)
    assert p.point(5.0).tolist() == pytest.approx([3.0, 4.0])
    assert p.point(8.0).tolist() == pytest.approx([3.0, 7.0])
    s, lat = p.project([2.0, 7.0])
    assert (s, lat) == pytest.approx((8.0, 1.0))  # 1 m to the left of the northbound segment
    with pytest.raises(shield.ShieldInputError):
        G.Polyline([[0, 0]])
    with pytest.raises(shield.ShieldInputError):
        G.Polyline([[0, 0], [math.nan, 1]])


@pytest.mark.parametrize("margin,step", [(0.0, 0.25), (0.5, 0.25), (0.5, 0.1)])
def test_perpendicular_crossing_against_the_closed_form(margin, step):
    ego = line([0, 0], [0, 100])
    route = line([-50, 50], [50, 50])
    c = G.conflict(ego, route, "x", margin=margin, step=step, **SIZES)
    assert c is not None and not c.merge
    half = 1.0 + margin  # half width of a footprint widened by the margin
    # exact: the ego body [s - 5, s] meets the corridor y in [50 - half, 50 + half]
    lo, hi = 50.0 - half, 50.0 + half + 5.0
    assert c.s_enter <= lo and c.s_exit >= hi, "the zone must contain every contact"
    assert lo - c.s_enter <= 4 * step + 1e-9 and c.s_exit - hi <= 4 * step + 1e-9, "and not much more"
    u_lo, u_hi = 50.0 - half, 50.0 + half + 5.0  # the other's body meets the ego corridor
    assert c.u_enter <= u_lo and u_lo - c.u_enter <= 4 * step + 1e-9
    assert c.u_enter + c.length_on_lane + 5.0 >= u_hi, "a vehicle is 'surely left' only past every contact"


def test_oblique_crossing_against_the_closed_form():
    """A route at 60 degrees: a body of length L and width W crossing a strip of half width h
    at angle th overlaps it over a front-position interval of (2 h + W cos th) / sin th + L."""
    th = math.radians(60)
    ego = line([0, 0], [0, 100])
    d = np.array([math.sin(th), math.cos(th)])  # the route's direction, th from the ego path
    route = G.Polyline(np.array([[0.0, 50.0]]) + np.linspace(-60, 60, 400)[:, None] * d)
    c = G.conflict(ego, route, "x", margin=0.0, step=0.1, **SIZES)
    assert c is not None
    width = (2 * 1.0 + 2.0 * math.cos(th)) / math.sin(th) + 5.0  # corridor half width 1, W = 2
    assert c.s_exit - c.s_enter >= width and c.s_exit - c.s_enter - width <= 1.0


def brute_force_arc(ego_path_x, radius, center, a0, a1, half, length=5.0, width=2.0, ds=0.01):
    """Front positions s (ego northbound along x = ego_path_x from y = 0) whose footprint has a
    point in the annulus sector |r - radius| <= half, angle in [a0, a1] (dense points)."""
    gx = np.linspace(-width / 2, width / 2, 21)
    gy = np.linspace(-length, 0.0, 101)
    px, py = np.meshgrid(gx, gy)
    hits = []
    for s in np.arange(0.0, 100.0, ds):
        x, y = ego_path_x + px, s + py
        r = np.hypot(x - center[0], y - center[1])
        ang = np.arctan2(y - center[1], x - center[0])
        inside = (np.abs(r - radius) <= half) & (ang >= min(a0, a1)) & (ang <= max(a0, a1))
        if inside.any():
            hits.append(s)
    return (min(hits), max(hits)) if hits else None


def test_curved_route_contains_the_brute_force_contacts():
    center, radius = (-10.0, 40.0), 14.0
    ego = line([0, 0], [0, 100])
    route = arc(center, radius, -math.pi / 2, math.pi / 2)
    c = G.conflict(ego, route, "arc", margin=0.5, step=0.25, **SIZES)
    truth = brute_force_arc(0.0, radius, center, -math.pi / 2, math.pi / 2, half=1.5, ds=0.05)
    assert c is not None and truth is not None
    assert c.s_enter <= truth[0] and c.s_exit >= truth[1], (c, truth)
    assert truth[0] - c.s_enter <= 1.5 and c.s_exit - truth[1] <= 1.5


def test_a_merge_ends_at_the_merge_point_plus_the_ego_length():
    # a route arriving from the left on a quarter circle that joins the ego path at (0, 60)
    center, radius = (-12.0, 60.0), 12.0
    curve = arc(center, radius, -math.pi / 2, 0.0)  # from (-12, 48) to (0, 60), heading north at the end
    route = G.concat([line([-40, 48], [-12, 48], 100), curve, line([0, 60], [0, 100], 200)])
    ego = line([0, 0], [0, 100])
    c = G.conflict(ego, route, "m", margin=0.5, step=0.25, **SIZES)
    assert c is not None and c.merge
    # where the route comes within join_tol (5 cm) of the ego path: ~1 m before the tangent point
    assert c.s_merge is not None and 58.5 <= c.s_merge <= 60.0
    assert c.s_exit >= c.s_merge + 5.0
    assert c.u_merge is not None and c.u_enter < c.u_merge
    assert c.u_enter + c.length_on_lane >= c.u_merge, (
        "a merging car is a track until its rear is past the merge point"
    )


def test_virtual_lanes_keep_only_the_routes_that_meet_the_ego_path():
    ego = line([0, 0], [0, 100])
    routes = {
        "straight": line([-50, 50], [50, 50]),
        "away": line([-50, 50], [-50, -50]),  # turns off before the ego path
    }
    lanes = G.virtual_lanes(ego, "west", routes, margin=0.5, step=0.25, **SIZES)
    assert list(lanes) == ["west:straight"] and lanes["west:straight"].lane == "west:straight"


def test_bad_inputs_are_refused():
    ego = line([0, 0], [0, 100])
    with pytest.raises(shield.ShieldInputError, match="step"):
        G.conflict(ego, ego, "x", step=0.0, **SIZES)
    sharp = G.Polyline([[0, 0], [0, 10], [10, 10]])  # a 90 degree corner between two points
    with pytest.raises(shield.ShieldInputError, match="resample"):
        G.conflict(ego, sharp, "x", **SIZES)
