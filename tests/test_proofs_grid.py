"""Deterministic grids over every branch of the proved closed forms (fast, and strong against
mutants: ``make mutation``), plus an independent oracle for the ego dynamics: the DESIGN.md
rules integrated with tiny steps."""

from __future__ import annotations

import math
from fractions import Fraction

import mpmath
import pytest

from proofs import model as M
from shield import dynamics, kinematics
from shield.dynamics import run
from shield.types import Config

INF = math.inf
CONFIGS = [
    Config(),
    Config(j_emg=2.0, a_min=-4.0, a_max=1.0, v_max=11.0, front_b_max=3.0),
    Config(j_emg=12.0, a_min=-10.0, a_max=3.0, v_max=30.0, front_b_max=6.0),
    Config(j_emg=0.7, a_min=-1.5, a_max=0.4, v_max=3.0),
]


def _states(cfg: Config) -> list[tuple[float, float]]:
    vs = [0.0, 0.05, 0.5, 3.0, 7.0, cfg.v_max - 0.3, cfg.v_max - 1e-3, cfg.v_max]
    as_ = [cfg.a_min, cfg.a_min / 2, -0.1, 0.0, 0.3 * cfg.a_max, cfg.a_max / 2, cfg.a_max]
    return [(min(v, cfg.v_max), a) for v in vs for a in as_]


def _tight_upper(got: float, exact: mpmath.mpf) -> None:
    assert mpmath.mpf(got) >= exact
    assert got <= float(exact) * (1 + 1e-12) + 1e-13


def _tight_lower(got: float, exact: mpmath.mpf) -> None:
    assert mpmath.mpf(got) <= exact
    assert got >= float(exact) * (1 - 1e-12) - 1e-13


@pytest.mark.parametrize("cfg", CONFIGS, ids=range(len(CONFIGS)))
def test_stopping_distance_grid(cfg):
    for v, a in _states(cfg):
        exact = M.stopping_distance(v, a, cfg.j_emg, cfg.a_min, cfg.v_max)
        _tight_upper(kinematics.stopping_distance(v, a, cfg), exact)
        s, v1, a1 = run(v, a, -cfg.j_emg, INF, cfg)
        assert (v1, a1) == (0.0, 0.0)
        assert abs(s - float(exact)) <= 1e-9 * (1 + float(exact)), (v, a)
        if a <= 0:
            _tight_upper(
                kinematics._ramp_stop_distance(v, a, cfg), M.ramp_stop_distance(v, a, cfg.j_emg, cfg.a_min)
            )


@pytest.mark.parametrize("Ao", [0.5, 1.0, 3.0])
def test_earliest_arrival_grid(Ao):
    for d in (-1.0, 0.0, 1e-3, 0.5, 5.0, 50.0, 300.0):
        for u in (0.0, 3.0, 10.0, 13.9, 14.0, 20.0):
            for lane in (14.0, 5.0):
                vc = max(lane, u)
                exact = M.earliest_arrival(d, u, vc, Ao)
                _tight_lower(kinematics.earliest_arrival(d, u, vc, Ao), exact)


def test_ghost_and_front_grid():
    for vis in (-1.0, 0.0, 0.3, 10.0, 200.0):
        for vl in (1.0, 13.9):
            got = kinematics.ghost_arrival(vis, vl)
            if vis <= 0:
                assert got == 0.0
            else:
                _tight_lower(got, M.ev("t_ghost", vis, vl))
    for gap in (-3.0, 0.0, 2.5, 40.0):
        for vf in (0.0, 1.0, 12.0):
            for b in (1.0, 10.0):
                tf = vf / b
                for t in (0.0, 0.5 * tf, tf * (1 - 1e-9), tf, tf * (1 + 1e-9), tf + 0.7, 30.0):
                    exact = M.front_position(gap, vf, b, t)
                    got = kinematics.front_position(gap, vf, b, t)
                    assert mpmath.mpf(got) <= exact
                    assert got >= float(exact) - 1e-12 * (1 + abs(float(exact)))


def test_perception_box_and_left_zone_grid():
    for d in (-4.0, 0.0, 17.3):
        for v in (-0.5, 0.0, 0.2, 9.0):
            for sd, sv, k in ((0.0, 0.0, 3.0), (0.4, 0.1, 3.0), (1.0, 2.0, 2.0)):
                if v + k * sv < 0:
                    continue
                d_lo, d_hi, v_lo, v_hi = kinematics.perception_box(d, v, sd, sv, k)
                D, V, KD, KV = (
                    Fraction(d),
                    Fraction(v),
                    Fraction(k) * Fraction(sd),
                    Fraction(k) * Fraction(sv),
                )
                tol = Fraction(1, 10**12)
                assert D - KD - tol <= Fraction(d_lo) <= D - KD
                assert D + KD <= Fraction(d_hi) <= D + KD + tol
                assert V + KV <= Fraction(v_hi) <= V + KV + tol
                assert max(Fraction(0), V - KV - tol) <= Fraction(v_lo) <= max(Fraction(0), V - KV)
    for L, ln in ((6.0, 4.5), (0.5, 0.5)):
        thr = -(L + ln)
        assert kinematics.has_left_zone(thr - 1e-9, L, ln)
        assert not kinematics.has_left_zone(thr, L, ln)
        assert not kinematics.has_left_zone(thr + 1e-9, L, ln)
        assert not kinematics.has_left_zone(-100.0, None, ln) and not kinematics.has_left_zone(
            -100.0, L, None
        )


def test_first_positive_root_grid():
    for p0 in (-3.0, -1e-3, 0.0, 1.0, 2.0):
        for p1 in (-4.0, 0.0, 1.5):
            for p2 in (-2.0, 0.0, 0.5):
                got = dynamics.first_positive_root(p0, p1, p2)
                # brute force over the proved root pair (or the linear root)
                roots: list[float] = []
                if p2 == 0.0:
                    if p1 != 0.0:
                        roots = [-p0 / p1]
                else:
                    disc = p1 * p1 - 4 * p2 * p0
                    if disc >= 0:
                        roots = [(-p1 + s * math.sqrt(disc)) / (2 * p2) for s in (1, -1)]
                pos = [r for r in roots if r > 1e-15]
                if pos:
                    assert got == pytest.approx(min(pos), rel=1e-12, abs=1e-15), (p0, p1, p2)
                else:
                    assert got == INF, (p0, p1, p2)


def _reference(v: float, a: float, j: float, dur: float, cfg: Config, h: float = 1e-4):
    """DESIGN.md's rules integrated with tiny steps (semi-implicit, for the oracle only)."""
    if v <= 0 and a < 0:
        a = 0.0
    s, t = 0.0, 0.0
    n = int(round(dur / h))
    for _ in range(n):
        if v <= 0 and a <= 0 and j <= 0:  # standing
            v, a = 0.0, 0.0
            continue
        a_new = min(max(a + j * h, cfg.a_min), cfg.a_max)
        pinned = v >= cfg.v_max and a > 0
        acc = 0.0 if pinned else 0.5 * (a + a_new)
        v_new = v + acc * h
        if v_new <= 0 < v or (v_new <= 0 and acc < 0):  # standstill: reset
            s += v * h / 2
            v, a = 0.0, 0.0
            t += h
            continue
        v_new = min(v_new, cfg.v_max)
        s += 0.5 * (v + v_new) * h
        v, a, t = v_new, a_new, t + h
    return s, v, a


@pytest.mark.parametrize("cfg", CONFIGS[:2], ids=range(2))
@pytest.mark.parametrize("jerk", [-5.0, -1.5, 0.0, 1.5, 5.0])
def test_run_against_tiny_step_oracle(cfg, jerk):
    for v, a in [
        (0.0, 0.0),
        (0.3, cfg.a_min),
        (5.0, -2.0),
        (cfg.v_max, 0.0),
        (cfg.v_max - 0.2, cfg.a_max),
        (2.0, 1.0),
        (cfg.v_max, 0.5 * cfg.a_max),  # pinned, the acceleration following the jerk
        (cfg.v_max, -1.0),  # dips below v_max and comes back (j > 0)
        (0.0, 0.5),  # moving off
    ]:
        dur = 2.0
        segs: list[dynamics.Segment] = []
        s, v1, a1 = run(v, a, jerk, dur, cfg, segs)
        for seg in segs:  # the acceleration state stays in its bounds inside every phase
            if seg.t1 > seg.t0:
                mid = 0.5 * (seg.t0 + seg.t1)
                assert cfg.a_min - 1e-12 <= seg.acceleration(mid) <= cfg.a_max + 1e-12, (v, a, seg)
        rs, rv, ra = _reference(v, a, jerk, dur, cfg)
        assert abs(s - rs) < 5e-3 and abs(v1 - rv) < 5e-3 and abs(a1 - ra) < 5e-3, (
            (v, a),
            (s, v1, a1),
            (rs, rv, ra),
        )


@pytest.mark.parametrize("cfg", CONFIGS[:2], ids=range(2))
def test_run_with_infinite_duration(cfg):
    """Settling motions under one jerk for ever: standing (finite distance), pinned at v_max or
    cruising with a = 0 (infinite distance, one last segment open to infinity)."""
    for v, a, j, settles_at in [
        (5.0, 0.0, -cfg.j_emg, "stand"),
        (5.0, cfg.a_min, 0.0, "stand"),
        (5.0, 0.0, 0.0, "cruise"),
        (5.0, 0.5, 0.0, "pinned"),
        (5.0, 0.0, cfg.j_emg, "pinned"),
        (0.0, 0.0, 0.0, "stand"),
    ]:
        segs: list[dynamics.Segment] = []
        s, v1, a1 = run(v, a, j, INF, cfg, segs)
        assert segs[-1].t1 == INF
        if settles_at == "stand":
            assert (v1, a1) == (0.0, 0.0) and s < INF
            assert s == pytest.approx(segs[-1].s0) and segs[-1].v0 == 0.0
        elif settles_at == "cruise":
            assert s == INF and (v1, a1) == (5.0, 0.0) and len(segs) == 1
            assert segs[0].position(10.0) == pytest.approx(50.0)
        else:
            assert s == INF and v1 == cfg.v_max and a1 >= 0.0
            assert segs[-1].v0 == cfg.v_max and segs[-1].a0 == 0.0


def test_first_positive_root_scale_invariant():
    """Multiplying all coefficients by a power of two changes no root (the rescaling path for
    discriminants that would underflow)."""
    for p in [(1.0, -3.0, 2.0), (2.0, -4.0, 1.5), (-3.0, 1.5, 0.5), (1.0, 0.5, -2.0), (4.0, -4.0, 1.0)]:
        want = dynamics.first_positive_root(*p)
        for e in (-200, -500, -900, -1000, 300):
            got = dynamics.first_positive_root(*(math.ldexp(c, e) for c in p))
            assert got == pytest.approx(want, rel=1e-12), (p, e)
    assert dynamics.first_positive_root(1.0, -3.0, 2.0) == pytest.approx(0.5)


@pytest.mark.parametrize("cfg", CONFIGS[:2], ids=range(2))
def test_trajectory_end_state_is_the_last_step(cfg):
    """ego_trajectory's end state (the reset at standstill included) is step_ego's."""
    from shield.types import Ego

    for v, a, jerks in [
        (0.3, -1.0, [0.0]),
        (2.0, cfg.a_min, [-1.0] * 3),
        (8.0, 1.0, [1.5, -5.0, 0.0]),
        (cfg.v_max, 0.5, [1.0, 1.0]),
        (1.0, -2.0, [5.0]),
    ]:
        traj = dynamics.ego_trajectory(Ego(v, a), jerks, cfg.dt, cfg)
        ego = Ego(v, a)
        for j in jerks:
            ego = dynamics.step_ego(ego, j, cfg.dt, cfg)
        assert traj.end is not None and traj.end[1:] == (ego.v, ego.a)
        assert traj.acceleration(traj.duration) == ego.a and traj.acceleration(traj.duration + 1) == ego.a
        assert traj.speed(traj.duration) == pytest.approx(ego.v, abs=1e-12)
        if len(traj.segments) > 1:
            mid = traj.segments[0].t1 * 0.5
            assert traj.acceleration(mid) == traj.segments[0].acceleration(mid)
