"""Closed-form worst cases (shield.kinematics) against mpmath and fine-step integration.

Each function must be a sound bound in the direction that decides safety (stopping distance:
upper bound; arrival times and the front vehicle's position: lower bounds) *and* tight: within
1e-9 relative of the 50-digit value. The oracles integrate the physics directly (event-driven
ego, bisection on the other vehicle's covered distance), they do not reuse the closed forms.
"""

from __future__ import annotations

import math

import mpmath
import oracles as O  # noqa: E402
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

import shield  # noqa: E402
from shield import Config, Ego, Lane, Scene, Track, Zone  # noqa: E402
from shield.kinematics import (  # noqa: E402
    earliest_arrival,
    front_position,
    ghost_arrival,
    has_left_zone,
    perception_box,
    stopping_distance,
)
from shield.verifier import zone_arrival  # noqa: E402

REL = 1e-9
# absolute floor of "tight": 1e-12 (m or s). Below it the closed forms lose relative accuracy
# to cancellation (e.g. stopping_distance(1e-9, -4.0) = 1.25004e-19 m vs exact 1.25e-19 m),
# which is irrelevant for safety and still a sound bound.
ABS = 1e-12
CFG = Config()


def _nz(x: float) -> float:
    return 0.0 if abs(x) < 1e-300 else x  # denormals: see test_dynamics.test_denormal_*


@st.composite
def ego_config(draw):
    if draw(st.booleans()):
        return Config()
    return Config(
        j_emg=draw(st.floats(0.5, 20.0)),
        v_max=draw(st.floats(1.0, 40.0)),
        a_max=draw(st.floats(0.2, 6.0)),
        a_min=draw(st.floats(-12.0, -0.5)),
    )


@st.composite
def ego_in_limits(draw, cfg):
    v = draw(
        st.one_of(
            st.just(0.0),
            st.just(cfg.v_max),
            st.floats(0.0, cfg.v_max),
            st.floats(max(0.0, cfg.v_max - 1.0), cfg.v_max),
            st.floats(0.0, 1.0),
            st.floats(0.0, 1e-300),
        )
    )
    a = draw(st.one_of(st.just(cfg.a_min), st.just(cfg.a_max), st.just(0.0), st.floats(cfg.a_min, cfg.a_max)))
    return v, a


def _assert_upper_tight(bound: float, exact, what: str) -> None:
    with mpmath.workdps(50):
        b = mpmath.mpf(bound)
        assert b >= exact, f"{what}: {bound!r} is below the exact value {exact}"
        assert b - exact <= REL * abs(exact) + ABS, f"{what}: {bound!r} not tight vs {exact}"


def _assert_lower_tight(bound: float, exact, what: str, scale=None) -> None:
    with mpmath.workdps(50):
        b = mpmath.mpf(bound)
        assert b <= exact, f"{what}: {bound!r} is above the exact value {exact}"
        sc = abs(exact) if scale is None else mpmath.mpf(scale)
        assert exact - b <= REL * sc + ABS, f"{what}: {bound!r} not tight vs {exact}"


# ------------------------------------------------------------------------------------------
# stopping distance


@settings(max_examples=O.n_examples(400), deadline=None)
@given(st.data(), ego_config())
def test_stopping_distance_upper_bound_and_tight(data, cfg):
    v, a = data.draw(ego_in_limits(cfg))
    exact, _ = O.mp_stop(v, a, cfg.j_emg, O.Limits.of(cfg))
    _assert_upper_tight(stopping_distance(v, a, cfg), exact, f"stopping_distance({v}, {a})")


def _branch_states(cfg: Config) -> list[tuple[float, float]]:
    """States on and around every branch boundary of the closed form."""
    J, A, vm = cfg.j_emg, cfg.a_min, cfg.v_max
    out = []
    for a in (cfg.a_max, 0.5 * cfg.a_max, 1e-6, 0.0, -1e-6, 0.5 * A, A):
        if a > 0:
            v_peak = vm - a * a / (2 * J)  # the stop's speed peak is exactly v_max
            for v in (
                v_peak,
                math.nextafter(v_peak, 0),
                math.nextafter(v_peak, 99),
                v_peak - 1e-7,
                v_peak + 1e-7,
            ):
                if 0 <= v <= vm:
                    out.append((v, a))
        else:
            v_ramp = (a - A) * (-(a + A)) / (2 * J)  # stops exactly when a reaches a_min
            for v in (
                v_ramp,
                math.nextafter(v_ramp, 0),
                math.nextafter(v_ramp, 99),
                v_ramp * (1 - 1e-7),
                v_ramp * (1 + 1e-7),
            ):
                if 0 <= v <= vm:
                    out.append((v, a))
        out += [(0.0, a), (vm, a), (1e-9, a)]
    return out


@pytest.mark.parametrize(
    "cfg",
    [Config(), Config(j_emg=1.0), Config(j_emg=20.0, a_min=-3.0), Config(v_max=5.0, a_max=4.0, j_emg=2.0)],
    ids=["default", "soft_jerk", "hard_jerk_weak_brake", "low_vmax"],
)
def test_stopping_distance_on_branch_boundaries(cfg):
    lim = O.Limits.of(cfg)
    for v, a in _branch_states(cfg):
        if not (cfg.a_min <= a <= cfg.a_max and 0 <= v <= cfg.v_max):
            continue
        exact, _ = O.mp_stop(v, a, cfg.j_emg, lim)
        _assert_upper_tight(stopping_distance(v, a, cfg), exact, f"stopping_distance({v!r}, {a!r})")


def test_stopping_distance_known_values():
    # from (14, 0): ramp 1.6 s (22.4 - 3.4133 m) at 7.6 m/s, then 7.6^2 / 16 m
    assert abs(stopping_distance(14.0, 0.0, CFG) - (22.4 - 5 * 1.6**3 / 6 + 7.6**2 / 16)) < 1e-12
    assert stopping_distance(0.0, 0.0, CFG) == 0.0
    assert stopping_distance(0.0, -8.0, CFG) == 0.0  # (0, a < 0) reads as (0, 0)
    # pinned at v_max with a = 2: 0.4 s at 14 m/s before the stop from (14, 0)
    assert abs(stopping_distance(14.0, 2.0, CFG) - (5.6 + stopping_distance(14.0, 0.0, CFG))) < 1e-9


@settings(max_examples=O.n_examples(15), deadline=None)
@given(st.data())
def test_stopping_distance_vs_fine_step(data):
    v, a = data.draw(ego_in_limits(CFG))
    fs, fv, _, _ = O.fine_run(v, a, [(-CFG.j_emg, 6.0)], O.Limits.of(CFG), h=1e-4)
    assert fv == 0.0
    assert abs(stopping_distance(v, a, CFG) - fs) < 1e-6


def test_stopping_distance_is_what_step_ego_does():
    """The world, stepping -j_emg with step_ego, ends exactly where the closed form says."""
    for v, a in [(14.0, 2.0), (13.7, 2.0), (10.0, -3.0), (0.3, -8.0), (5.0, 1.0), (2.0, 0.0)]:
        e = Ego(v, a)
        s = 0.0
        for _ in range(60):
            d, e = shield.advance_ego(e, -CFG.j_emg, CFG.dt, CFG)
            s += d
        assert e == Ego(0.0, 0.0)
        sd = stopping_distance(v, a, CFG)
        assert sd >= s - 1e-12 and sd - s < 1e-9 * (1 + s)


# ------------------------------------------------------------------------------------------
# other vehicles: earliest arrival, ghost, box, "surely left"


@settings(max_examples=O.n_examples(250), deadline=None)
@given(
    st.floats(-5.0, 500.0).map(_nz),
    st.floats(0.0, 40.0).map(_nz),
    st.floats(0.0, 20.0),
    st.floats(0.05, 6.0),
)
def test_earliest_arrival_lower_bound_and_tight(d, v, extra, acc):
    cap = v + extra
    assume(cap > 1e-6)  # beyond that the exact arrival is not a float (1.8e308 is still sound)
    got = earliest_arrival(d, v, cap, acc)
    exact = O.mp_arrival(d, v, cap, acc)
    _assert_lower_tight(got, exact, f"earliest_arrival({d}, {v}, {cap}, {acc})")


def test_earliest_arrival_around_the_cap_branch():
    for v, cap, acc in [(0.0, 14.0, 1.0), (5.0, 14.0, 1.0), (13.9, 14.0, 2.5), (0.0, 0.5, 0.1)]:
        d_cap = (cap * cap - v * v) / (2 * acc)  # distance at which the cap is reached
        for d in (
            d_cap,
            math.nextafter(d_cap, 0),
            math.nextafter(d_cap, 1e9),
            d_cap * (1 - 1e-9),
            d_cap * (1 + 1e-9),
            2 * d_cap,
            0.5 * d_cap,
        ):
            _assert_lower_tight(
                earliest_arrival(d, v, cap, acc), O.mp_arrival(d, v, cap, acc), f"ea({d}, {v}, {cap})"
            )
    assert earliest_arrival(0.0, 5.0, 10.0, 1.0) == 0.0
    assert earliest_arrival(-3.0, 5.0, 10.0, 1.0) == 0.0
    # already at the cap: constant speed
    _assert_lower_tight(earliest_arrival(30.0, 10.0, 10.0, 1.0), mpmath.mpf(3), "ea at cap")


@settings(max_examples=O.n_examples(10), deadline=None)
@given(st.floats(1.0, 80.0), st.floats(0.0, 14.0), st.floats(0.0, 6.0))
def test_earliest_arrival_vs_fine_step(d, v, extra):
    """A second, crude oracle: 1e-4 s explicit steps of the accelerating worst case."""
    cap, acc, h = v + extra, 1.0, 1e-4
    assume(cap >= 1.0)  # (a crawling cap would take forever to integrate)
    x, vv, t = 0.0, v, 0.0
    while x < d and t < 200.0:
        vn = min(vv + acc * h, cap)
        x += 0.5 * (vv + vn) * h
        vv = vn
        t += h
    assert earliest_arrival(d, v, cap, acc) <= t + 1e-9
    assert earliest_arrival(d, v, cap, acc) >= t - 2 * h


@settings(max_examples=O.n_examples(200), deadline=None)
@given(st.floats(-10.0, 1e4), st.floats(0.1, 50.0))
def test_ghost_arrival_lower_bound_and_tight(vis, vmax):
    got = ghost_arrival(vis, vmax)
    if vis <= 0:
        assert got == 0.0
        return
    with mpmath.workdps(50):
        exact = mpmath.mpf(vis) / mpmath.mpf(vmax)
    _assert_lower_tight(got, exact, f"ghost_arrival({vis}, {vmax})")


def test_ghost_arrival_fully_visible_lane_never_arrives():
    assert ghost_arrival(math.inf, 10.0) > 1e300


@settings(max_examples=O.n_examples(200), deadline=None)
@given(
    st.floats(-50.0, 200.0),
    st.floats(-3.0, 30.0),
    st.floats(0.0, 3.0),
    st.floats(0.0, 3.0),
    st.floats(0.0, 5.0),
)
def test_perception_box_outward_and_tight(d, v, sd, sv, k):
    assume(v + k * sv >= 0)
    d_lo, d_hi, v_lo, v_hi = perception_box(d, v, sd, sv, k)
    e_dlo, e_dhi, e_vlo, e_vhi = O.mp_box(d, v, sd, sv, k)
    _assert_lower_tight(d_lo, e_dlo, "d_lo", scale=abs(e_dlo) + abs(d) + 1)
    _assert_upper_tight(d_hi, e_dhi, "d_hi") if e_dhi > 0 else _assert_lower_tight(
        -d_hi, -e_dhi, "d_hi", scale=abs(d) + 1
    )
    assert mpmath.mpf(v_lo) <= e_vlo and v_lo >= 0.0
    assert e_vlo - mpmath.mpf(v_lo) <= REL * (abs(v) + 1)
    assert mpmath.mpf(v_hi) >= e_vhi and mpmath.mpf(v_hi) - e_vhi <= REL * (abs(v) + 1)


def test_has_left_zone_is_strict_and_needs_both_lengths():
    assert has_left_zone(-10.01, 5.0, 5.0)
    assert not has_left_zone(-10.0, 5.0, 5.0)  # rear exactly at the zone's far edge: not surely left
    assert not has_left_zone(-100.0, None, 5.0)
    assert not has_left_zone(-100.0, 5.0, None)


@settings(max_examples=O.n_examples(150), deadline=None)
@given(
    st.lists(
        st.tuples(st.floats(-20.0, 150.0), st.floats(-1.0, 25.0), st.floats(0.0, 2.0), st.floats(0.0, 1.0)),
        max_size=4,
    ),
    st.floats(1.0, 25.0),
    st.one_of(st.just(math.inf), st.floats(-5.0, 200.0)),
    st.sampled_from([None, 4.0]),
)
def test_zone_arrival_is_the_earliest_worst_case(raw_tracks, lane_vmax, vis, length_on_lane):
    """zone_arrival: lower bound on, and tight to, the minimum over the ghost and every track's
    box corner (d_lo, v_hi) accelerating to max(lane v_max, v_hi); surely-left tracks ignored."""
    tracks = []
    for d, v, sd, sv in raw_tracks:
        if v + 3 * sv < 0:
            v = -3 * sv
        tracks.append(Track(d, v, sd, sv, length=4.5))
    scene = Scene(
        Ego(5.0, 0.0), (Zone(10.0, 20.0, "L", length_on_lane),), (Lane("L", lane_vmax, vis, tuple(tracks)),)
    )
    got, who = zone_arrival(scene, 0, CFG)
    with mpmath.workdps(50):
        cands = []
        if vis <= 0:
            cands.append((mpmath.mpf(0), "ghost"))
        elif math.isfinite(vis):
            cands.append((mpmath.mpf(vis) / mpmath.mpf(lane_vmax), "ghost"))
        for m, t in enumerate(tracks):
            d_lo, d_hi, _, v_hi = O.mp_box(t.d, t.v, t.sigma_d, t.sigma_v, CFG.k)
            if length_on_lane is not None and d_hi < -(length_on_lane + 4.5):
                continue
            cap = max(mpmath.mpf(lane_vmax), v_hi)
            cands.append((O.mp_arrival(d_lo, v_hi, cap, CFG.other_a_max), f"track {m}"))
        if not cands:
            assert got > 1e300
            return
        exact, _ = min(cands, key=lambda c: c[0])
        _assert_lower_tight(got, exact, "zone_arrival", scale=abs(exact) + 1e-6)
        # the named worst case is one that attains the minimum (up to the tightness)
        named = [c for c in cands if c[1] == who]
        assert named and named[0][0] - exact <= 1e-9 * (abs(exact) + 1)


def test_zone_arrival_track_inside_zone_blocks_until_surely_left():
    lane = Lane("L", 10.0, math.inf, (Track(-6.0, 0.0, 0.1, 0.0, length=4.5),))
    sc = Scene(Ego(5.0, 0.0), (Zone(10.0, 20.0, "L", 5.0),), (lane,))
    assert zone_arrival(sc, 0, CFG) == (0.0, "track 0")  # d_hi = -5.7 > -9.5: not surely left
    gone = Lane("L", 10.0, math.inf, (Track(-9.9, 0.0, 0.1, 0.0, length=4.5),))  # d_hi = -9.6
    sc2 = Scene(Ego(5.0, 0.0), (Zone(10.0, 20.0, "L", 5.0),), (gone,))
    assert zone_arrival(sc2, 0, CFG)[0] > 1e300
    unknown = Scene(Ego(5.0, 0.0), (Zone(10.0, 20.0, "L", None),), (gone,))
    assert zone_arrival(unknown, 0, CFG) == (0.0, "track 0")  # without length_on_lane: never


def test_track_faster_than_lane_limit_keeps_its_speed():
    lane = Lane("L", 5.0, math.inf, (Track.from_bounds(30.0, 31.0, 9.0, 10.0),))
    sc = Scene(Ego(5.0, 0.0), (Zone(10.0, 20.0, "L"),), (lane,))
    got, _ = zone_arrival(sc, 0, CFG)
    _assert_lower_tight(got, mpmath.mpf(3), "track over the lane limit")


# ------------------------------------------------------------------------------------------
# front vehicle


@settings(max_examples=O.n_examples(400), deadline=None)
@given(st.floats(-5.0, 100.0), st.floats(0.0, 30.0).map(_nz), st.floats(0.5, 12.0), st.floats(0.0, 20.0))
def test_front_position_lower_bound_and_tight(gap, v, b, t):
    got = front_position(gap, v, b, t)
    exact = O.mp_front_position(gap, v, b, t)
    _assert_lower_tight(
        got, exact, f"front_position({gap}, {v}, {b}, {t})", scale=abs(gap) + v * t + b * t * t + 1e-3
    )


def test_front_position_around_the_stop():
    for gap, v, b in [(10.0, 14.0, 10.0), (0.0, 3.0, 4.0), (5.0, 0.1, 10.0)]:
        ts = v / b
        for t in (
            ts,
            math.nextafter(ts, 0),
            math.nextafter(ts, 99),
            ts * (1 - 1e-9),
            ts * (1 + 1e-9),
            0.0,
            2 * ts,
            100.0,
        ):
            exact = O.mp_front_position(gap, v, b, t)
            _assert_lower_tight(
                front_position(gap, v, b, t), exact, f"fp at {t}", scale=abs(gap) + v * v / b + 1
            )
    # it never goes back after the stop
    assert front_position(10.0, 14.0, 10.0, 1e6) == front_position(10.0, 14.0, 10.0, 1.4 + 1e-9)
