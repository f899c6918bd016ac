"""Trajectory-optimisation oracles (cvxpy), pointed where soundness is decided.

Other vehicles (soundness). For a track's box the shield computes an earliest arrival
``T_arr``. Two programs over the admissible set (|a| <= other_a_max, speed in
``[0, max(lane v_max, v_hi)]``, initial speed in the box) bound the distance any such vehicle
covers by ``T_arr``:

* an *inner* LP over piecewise-linear speeds on N steps: every solution is an admissible
  trajectory, so ``inner > d_lo`` would be a genuine counterexample (tolerance: solver, 1e-7 m);
* an *outer* QP: on each step the area under a speed with slope in ``[-A, A]`` and the given
  end speeds is at most ``h (v_k + v_k1) / 2 + (A^2 h^2 - (v_k1 - v_k)^2) / (4 A)`` and at most
  ``h v_cap``; its optimum bounds every admissible trajectory from above. Stated tolerance:
  it overestimates only on the step in which the cap is reached, by at most ``A h^2 / 4``,
  so we require ``outer <= d_lo + A h^2 / 4 + 1e-7``.

Front vehicle (soundness). Over trajectories braking no harder than ``front_b_max`` (any
acceleration, speed >= 0) from the box: the *inner* LP (piecewise-linear speeds) must not end
behind ``front_position``; the *outer* convex program (area of a step >= the area of braking
at ``b`` from its start speed, a Huber function) is an exact lower bound with no
discretisation error, so ``front_position <= outer + 1e-7``.

Ego (usefulness, with the discretisation tolerance stated). Piecewise-constant jerks on a grid
of N steps, exact integration inside a step, bounds on a and v at the nodes. Every LP solution
is an admissible history up to the speed bulge between nodes (at most ``J h^2 / 8`` m/s, so at
most ``J h^2 T / 8`` m over the horizon); grid profiles approximate any profile within
``J h^2 T`` m (switching times rounded to the grid). Checked: no grid profile stops shorter than
the closed-form stop, none stops by ``T_stop - 1 ms``, none covers more than ``D`` by the leave
maneuver's clearing time (non-standing histories), and the LP gets within tolerance of the
closed forms (they are not beaten only because the grid is coarse). The limiter is modelled
by a slack ``w >= 0`` (``v' = a - w``), exact for maximising distance; for stopping, a small
MILP allows pinned steps (v = v_max, a >= 0 free to follow the jerk).
"""

from __future__ import annotations

import math

import cvxpy as cp
import mpmath
import numpy as np
import oracles as O  # noqa: E402
import pytest

from shield import Config, Ego, Lane, Scene, Track, Zone  # noqa: E402
from shield.kinematics import front_position, perception_box, stopping_distance  # noqa: E402
from shield.verifier import _maneuver, _time_to_reach, zone_arrival  # noqa: E402

CFG = Config()
LIM = O.Limits.of(CFG)
SOLVER_TOL = 1e-7
N = 60


def _solve(problem: cp.Problem, solver: str) -> None:
    problem.solve(solver=solver)
    assert problem.status in ("optimal", "infeasible"), problem.status


# ------------------------------------------------------------------------------------------
# other vehicles


def other_max_cover(T: float, v_lo: float, v_hi: float, v_cap: float, acc: float, n: int = N):
    """(inner, outer, h): distance covered by time T, inner LP and outer QP bounds."""
    h = T / n
    v = cp.Variable(n + 1)
    dv = cp.diff(v)
    cons = [v >= 0, v <= v_cap, v[0] >= v_lo, v[0] <= v_hi, cp.abs(dv) <= acc * h]
    inner = cp.Problem(cp.Maximize(h * (cp.sum(v) - 0.5 * v[0] - 0.5 * v[n])), cons)
    _solve(inner, cp.HIGHS)
    z = cp.Variable(n)
    tent = h * (v[:-1] + v[1:]) / 2 + (acc * acc * h * h - cp.square(dv)) / (4 * acc)
    outer = cp.Problem(cp.Maximize(cp.sum(z)), [*cons, z <= tent, z <= h * v_cap])
    _solve(outer, cp.CLARABEL)
    return inner.value, outer.value, h


TRACK_CASES = [
    # (lane v_max, visible_until, track d, v, sigma_d, sigma_v)
    (14.0, math.inf, 30.0, 5.0, 0.5, 0.3),
    (14.0, math.inf, 120.0, 0.0, 1.0, 0.0),
    (14.0, math.inf, 6.0, 13.0, 0.2, 0.2),
    (10.0, math.inf, 50.0, 12.0, 0.5, 0.5),  # faster than the lane limit: the cap is v_hi
    (14.0, math.inf, 40.0, -0.4, 0.3, 0.2),  # noisy negative measurement, valid box
    (8.0, math.inf, 250.0, 3.0, 2.0, 1.0),
    (14.0, 60.0, 80.0, 2.0, 0.5, 0.5),  # the ghost arrives first
]


@pytest.mark.parametrize("case", TRACK_CASES)
def test_no_admissible_vehicle_reaches_the_zone_before_T_arr(case):
    lane_vmax, vis, d, v, sd, sv = case
    track = Track(d, v, sd, sv)
    scene = Scene(Ego(5.0, 0.0), (Zone(10.0, 20.0, "L"),), (Lane("L", lane_vmax, vis, (track,)),))
    T_arr, who = zone_arrival(scene, 0, CFG)
    assert T_arr > 0
    d_lo, _, v_lo, v_hi = perception_box(d, v, sd, sv, CFG.k)
    v_cap = max(lane_vmax, v_hi)
    inner, outer, h = other_max_cover(T_arr, v_lo, v_hi, v_cap, CFG.other_a_max)
    A = CFG.other_a_max
    # an admissible trajectory covering more than d_lo by T_arr would be a counterexample
    assert inner <= d_lo + SOLVER_TOL, (inner, d_lo)
    # every admissible trajectory covers at most `outer`: sound up to one step's tent
    assert outer <= d_lo + A * h * h / 4 + SOLVER_TOL, (outer, d_lo)
    if who != "ghost":
        # and T_arr is not needlessly early: the worst case does get (almost) there
        assert inner >= d_lo - A * T_arr * h / 4 - 1e-6
    # the ghost (at visible_until, at most the lane's v_max) cannot be there sooner either
    if math.isfinite(vis):
        assert lane_vmax * T_arr <= vis + 1e-9


def test_cover_oracle_finds_the_counterexample_to_a_late_arrival():
    """The oracle can fail: 1% after the true arrival, the LP does cover more than d_lo."""
    track = Track(30.0, 5.0, 0.0, 0.0)
    scene = Scene(Ego(5.0, 0.0), (Zone(10.0, 20.0, "L"),), (Lane("L", 14.0, math.inf, (track,)),))
    T_arr, _ = zone_arrival(scene, 0, CFG)
    inner, _, _ = other_max_cover(1.01 * T_arr, 5.0, 5.0, 14.0, CFG.other_a_max)
    assert inner > 30.0 + 0.1


# ------------------------------------------------------------------------------------------
# front vehicle


def front_min_position(
    T: float, gap_lo: float, gap_hi: float, v_lo: float, v_hi: float, b: float, n: int = N
):
    h = T / n
    v = cp.Variable(n + 1)
    g0 = cp.Variable()
    cons = [v >= 0, v[0] >= v_lo, v[0] <= v_hi, cp.diff(v) >= -b * h, g0 >= gap_lo, g0 <= gap_hi]
    inner = cp.Problem(cp.Minimize(g0 + h * (cp.sum(v) - 0.5 * v[0] - 0.5 * v[n])), cons)
    _solve(inner, cp.HIGHS)
    # area of a step >= integral of max(0, v_k - b tau): huber(v_k, b h) / (2 b)
    outer = cp.Problem(cp.Minimize(g0 + cp.sum(cp.huber(v[:-1], b * h)) / (2 * b)), cons)
    _solve(outer, cp.CLARABEL)
    return inner.value, outer.value, h


@pytest.mark.parametrize(
    "gap,v,sd,sv,b",
    [
        (20.0, 14.0, 0.3, 0.3, 10.0),
        (5.0, 3.0, 0.0, 0.5, 4.0),
        (12.0, -0.5, 0.2, 0.4, 10.0),
        (30.0, 8.0, 1.0, 1.0, 6.0),
    ],
)
def test_no_admissible_front_vehicle_ends_behind_the_worst_case(gap, v, sd, sv, b):
    gap_lo, gap_hi, v_lo, v_hi = perception_box(gap, v, sd, sv, CFG.k)
    t_stop = v_lo / b
    for T in sorted({0.3, 0.5 * t_stop, t_stop, 1.5 * t_stop + 0.1, 4.0} - {0.0}):
        fp = front_position(gap_lo, v_lo, b, T)
        inner, outer, h = front_min_position(T, gap_lo, gap_hi, v_lo, v_hi, b)
        assert inner >= fp - SOLVER_TOL, (T, inner, fp)  # no admissible trajectory behind it
        assert fp <= outer + SOLVER_TOL, (T, outer, fp)  # rigorous: outer <= any trajectory
        assert abs(outer - float(O.mp_front_position(gap_lo, v_lo, b, T))) < 1e-6  # tight
        assert inner - b * T * h / 2 <= fp + SOLVER_TOL


def test_front_oracle_finds_a_vehicle_behind_a_wrong_worst_case():
    """The oracle can fail: a worst case that brakes with b/2 is beaten by one braking with b."""
    b = 10.0
    T = 1.0
    inner, outer, _ = front_min_position(T, 20.0, 20.0, 14.0, 14.0, b)
    too_optimistic = front_position(20.0, 14.0, b / 2, T)
    assert inner < too_optimistic - 1.0 and outer < too_optimistic - 1.0


# ------------------------------------------------------------------------------------------
# ego (usefulness)


def ego_program(v0, a0, T, *, objective, final_stop=False, limiter_slack=False, n=N, cfg=CFG):
    h = T / n
    J = cfg.j_emg
    j = cp.Variable(n)
    a = cp.Variable(n + 1)
    v = cp.Variable(n + 1)
    s = cp.Variable(n + 1)
    cons = [a[0] == a0, v[0] == v0, s[0] == 0, cp.abs(j) <= J, a >= cfg.a_min, a <= cfg.a_max]
    cons += [v >= 0, v <= cfg.v_max, a[1:] == a[:-1] + j * h]
    fv = v[:-1] + a[:-1] * h + j * h * h / 2
    fs = s[:-1] + v[:-1] * h + a[:-1] * h * h / 2 + j * h**3 / 6
    if limiter_slack:
        w = cp.Variable(n, nonneg=True)
        cons += [v[1:] == fv - w * h, s[1:] == fs - w * h * h / 2]
    else:
        cons += [v[1:] == fv, s[1:] == fs]
    if final_stop:
        cons.append(v[n] == 0)
    p = cp.Problem(objective(s), cons)
    _solve(p, cp.HIGHS)
    return p.status, p.value, h


STOP_STATES = [(10.0, 0.0), (14.0, 0.0), (5.0, -3.0), (8.0, 1.5), (3.0, -8.0), (12.0, -8.0), (1.0, 1.0)]


@pytest.mark.parametrize("v0,a0", STOP_STATES)
def test_no_grid_jerk_profile_stops_shorter_or_sooner(v0, a0):
    J = CFG.j_emg
    # the emergency stop of these states never touches v_max; a history that does must still
    # stop from (v_max, a >= 0), i.e. at least stopping_distance(v_max, 0) more: checked here
    assert v0 + max(a0, 0.0) ** 2 / (2 * J) < CFG.v_max or (v0, a0) == (14.0, 0.0)
    d_cf = stopping_distance(v0, a0, CFG)
    d_mp, t_mp = O.mp_stop(v0, a0, J, LIM)
    t_stop = float(t_mp)
    assert d_cf <= stopping_distance(CFG.v_max, 0.0, CFG)
    # sooner: no profile reaches v = 0 by T_stop - 1 ms (the speed is bounded below by the
    # emergency stop's speed until it stops, whatever the jerks)
    status, _, _ = ego_program(v0, a0, t_stop - 1e-3, objective=lambda s: cp.Minimize(s[-1]), final_stop=True)
    assert status == "infeasible"
    # shorter: histories whose stop comes at T >= T_stop
    for f in (1.0 + 1e-3, 1.05, 1.25):
        T = t_stop * f
        status, val, h = ego_program(v0, a0, T, objective=lambda s: cp.Minimize(s[-1]), final_stop=True)
        if status != "optimal":
            assert f > 1.2 and a0 == -8.0  # a history standing from early on has no smooth stop at T
            continue
        bulge = J * h * h * T / 8
        assert val >= float(d_mp) - bulge - SOLVER_TOL, (T, val, d_cf)
        if f < 1.01:
            # the LP is rich enough: it gets within the grid-rounding tolerance J h^2 T
            assert val <= d_cf + J * h * h * T, (val, d_cf)


def stop_milp(v0, a0, T, n=50, cfg=CFG):
    """Stopping histories with the limiter: pinned steps (v = v_max at both ends, a >= 0, the
    acceleration state following the jerk) or free steps; minimise the distance."""
    h = T / n
    J, vm, M = cfg.j_emg, cfg.v_max, 1e3
    j = cp.Variable(n)
    a = cp.Variable(n + 1)
    v = cp.Variable(n + 1)
    s = cp.Variable(n + 1)
    p = cp.Variable(n, boolean=True)
    fv = v[:-1] + a[:-1] * h + j * h * h / 2
    fs = v[:-1] * h + a[:-1] * h * h / 2 + j * h**3 / 6
    ds = s[1:] - s[:-1]
    cons = [a[0] == a0, v[0] == v0, s[0] == 0, cp.abs(j) <= J, a >= cfg.a_min, a <= cfg.a_max]
    cons += [v >= 0, v <= vm, a[1:] == a[:-1] + j * h, v[n] == 0]
    cons += [cp.abs(v[1:] - fv) <= M * p, cp.abs(ds - fs) <= M * p]
    cons += [cp.abs(ds - vm * h) <= M * (1 - p), v[:-1] >= vm - M * (1 - p), v[1:] >= vm - M * (1 - p)]
    cons += [a[:-1] >= -M * (1 - p), a[1:] >= -M * (1 - p)]
    prob = cp.Problem(cp.Minimize(s[n]), cons)
    _solve(prob, cp.HIGHS)
    return prob.status, prob.value, h, (None if p.value is None else int(round(float(np.sum(p.value)))))


@pytest.mark.parametrize("v0,a0", [(14.0, 2.0), (14.0, 0.5)])
def test_the_limiter_gives_nothing_away(v0, a0):
    """With pinned steps allowed (accelerate into the limiter, then brake), no grid history
    stops shorter than the closed-form emergency stop (which pins itself here)."""
    d_cf = stopping_distance(v0, a0, CFG)
    d_mp, t_mp = O.mp_stop(v0, a0, CFG.j_emg, LIM)
    T = float(t_mp) * 1.03
    status, val, h, pinned = stop_milp(v0, a0, T)
    assert status == "optimal" and pinned and pinned > 0
    assert val >= float(d_mp) - CFG.j_emg * h * h * T / 8 - SOLVER_TOL, (val, d_cf)
    assert val <= d_cf + 0.5


LEAVE_STATES = [(10.0, 0.0), (5.0, 2.0), (14.0, -4.0), (8.0, -3.0), (2.0, -1.0), (14.0, 2.0), (0.0, 0.0)]


@pytest.mark.parametrize("v0,a0", LEAVE_STATES)
def test_no_non_standing_profile_clears_sooner_than_the_leave(v0, a0):
    J = CFG.j_emg
    assert a0 >= 0 or v0 > a0 * a0 / (2 * J)  # the leave from here never stands
    leave = _maneuver(v0, a0, ((J, math.inf),), CFG, 0.0, 0.0)
    for D in (5.0, 20.0, 60.0):
        T = _time_to_reach(leave, D)
        T_mp = float(O.mp_leave_time(v0, a0, J, LIM, D))
        assert T_mp <= T and T - T_mp < 1e-9
        status, val, h = ego_program(v0, a0, T, objective=lambda s: cp.Maximize(s[-1]), limiter_slack=True)
        assert status == "optimal"
        bulge = J * h * h * T / 8
        assert val <= D + bulge + SOLVER_TOL, (D, T, val)
        assert val >= D - J * h * h * T - SOLVER_TOL, (D, T, val)  # rich enough to matter


def test_leave_oracle_detects_a_slow_leave():
    """The oracle can fail: against a leave that wastes 0.1 s the LP covers more."""
    leave = _maneuver(5.0, 0.0, ((CFG.j_emg, math.inf),), CFG, 0.0, 0.0)
    T = _time_to_reach(leave, 20.0) + 0.1
    _, val, _ = ego_program(5.0, 0.0, T, objective=lambda s: cp.Maximize(s[-1]), limiter_slack=True)
    assert val > 20.5


def test_standing_history_beats_the_leave_from_hard_braking():
    """Outside the non-standing class the leave is not optimal: from (6.4, -8) braking to a
    stop and then leaving is sooner (test_extremal_profiles measures it). The LP, which has
    no reset at standstill, cannot see that: it must not beat the leave either."""
    v0, a0, D = 6.4, -8.0, 40.0
    T_leave = float(O.mp_leave_time(v0, a0, CFG.j_emg, LIM, D))
    with mpmath.workdps(50):
        T_reset = O.mp_run(v0, a0, [(-CFG.j_emg, 0.8), (CFG.j_emg, math.inf)], LIM).time_to_reach(D)
    assert float(T_reset) < T_leave - 0.7
    status, val, h = ego_program(v0, a0, T_leave, objective=lambda s: cp.Maximize(s[-1]), limiter_slack=True)
    assert status == "optimal"
    assert val <= D + CFG.j_emg * h * h * T_leave / 8 + SOLVER_TOL
