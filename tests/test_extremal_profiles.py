"""The emergency maneuvers are extremal (DESIGN.md "Ego dynamics", usefulness):

* the emergency stop (-j_emg until a_min, hold) is the admissible history that stops soonest
  and shortest: no random admissible jerk history (piecewise-constant jerks in
  ``[-j_emg, j_emg]`` with random switching times, the limiter and the standstill rule
  included) reaches v = 0 sooner or at a shorter distance;
* the emergency leave (+j_emg) covers any distance soonest among histories that do not
  stand still on the way;
* from a hard-braking state at low speed, braking on to a stop and then leaving is sooner
  (DESIGN.md: from v = 6.4, a = -8, 0.7 s over 40 m): measured here.

Histories are integrated by the independent 50-digit oracle (``oracles.mp_run``) and, as a
cross-check, by chaining ``shield.advance_ego`` over the same pieces.
"""

from __future__ import annotations

import math

import mpmath
import oracles as O  # noqa: E402
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import shield  # noqa: E402
from shield import Config, Ego  # noqa: E402
from shield.kinematics import stopping_distance  # noqa: E402
from shield.verifier import _maneuver, _time_to_reach  # noqa: E402

CFG = Config()
LIM = O.Limits.of(CFG)
J = CFG.j_emg


def _nz(x: float) -> float:
    return 0.0 if abs(x) < 1e-300 else x  # denormals: see test_dynamics.test_denormal_*


STATE = st.tuples(
    st.one_of(st.floats(0.01, CFG.v_max), st.just(CFG.v_max), st.floats(0.01, 2.0)),
    st.one_of(st.floats(CFG.a_min, CFG.a_max).map(_nz), st.sampled_from([CFG.a_min, 0.0, CFG.a_max])),
)
PIECES = st.lists(
    st.tuples(
        st.one_of(st.floats(-J, J).map(_nz), st.sampled_from([-J, J, 0.0, 1.5, -1.5])),
        st.floats(0.01, 1.5),
    ),
    min_size=1,
    max_size=6,
)


def _shield_stop(v: float, a: float) -> tuple[float, float]:
    """(time, distance) of shield's emergency stop, from its own exact segments."""
    segs = _maneuver(v, a, ((-J, math.inf),), CFG, 0.0, 0.0)
    for seg in segs:
        if seg.v0 == 0.0 and seg.a0 == 0.0 and seg.j == 0.0 and seg.t1 > seg.t0:
            return seg.t0, seg.s0
    raise AssertionError("the emergency stop must end standing")


def _chain_shield(v: float, a: float, plan: list[tuple[float, float]]) -> tuple[float, Ego]:
    e, s = Ego(v, a), 0.0
    for j, d in plan:
        ds, e = shield.advance_ego(e, j, d, CFG)
        s += ds
    return s, e


@settings(max_examples=O.n_examples(120), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(STATE, PIECES)
def test_no_admissible_history_stops_sooner_or_shorter(state, pieces):
    v0, a0 = state
    plan = [*pieces, (-J, 30.0)]  # whatever it did, it brakes at the end: it stops
    tr = O.mp_run(v0, a0, plan, LIM)
    t_stop, s_stop = tr.first_stop()
    assert t_stop < math.inf
    t_cf, d_cf = _shield_stop(v0, a0)
    d_bound = stopping_distance(v0, a0, CFG)
    with mpmath.workdps(50):
        assert t_stop >= mpmath.mpf(t_cf) - 1e-9 * (1 + t_cf), (t_stop, t_cf)
        assert s_stop >= mpmath.mpf(d_cf) - 1e-9 * (1 + d_cf), (s_stop, d_cf)
        assert mpmath.mpf(d_bound) >= mpmath.mpf(d_cf)
    # the same history through shield's dynamics (cross-check of the oracle)
    s_sh, e_sh = _chain_shield(v0, a0, plan)
    assert e_sh == Ego(0.0, 0.0)
    assert abs(s_sh - float(tr.s)) <= 1e-9 * (1 + s_sh)


@settings(max_examples=O.n_examples(100), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(STATE, PIECES, st.lists(st.floats(0.05, 1.0), min_size=1, max_size=3))
def test_no_non_standing_history_covers_a_distance_sooner_than_the_leave(state, pieces, fracs):
    v0, a0 = state
    tr = O.mp_run(v0, a0, pieces, LIM)
    assume(not tr.stops)  # histories that never stand still on the way
    assume(tr.s > 0.01)
    leave = O.mp_run(v0, a0, [(J, math.inf)], LIM)
    with mpmath.workdps(50):
        for f in fracs:
            D = float(tr.s) * f
            t_hist = tr.time_to_reach(D)
            t_leave = leave.time_to_reach(D)
            assert t_hist >= t_leave - mpmath.mpf(10) ** -20, (D, t_hist, t_leave)


def test_non_standing_class_is_not_empty_for_hard_braking_at_speed():
    """The leave property is not vacuous: from (12, -8) +J never stops, the class is rich."""
    tr = O.mp_run(12.0, -8.0, [(J, 3.0)], LIM)
    assert not tr.stops
    tr2 = O.mp_run(12.0, -8.0, [(0.0, 0.5), (J, 3.0)], LIM)
    assert not tr2.stops
    D = 20.0
    assert tr.time_to_reach(D) < tr2.time_to_reach(D)


def _brake_then_leave_time(v0: float, a0: float, D: float, brake_jerk: float) -> mpmath.mpf:
    """Brake with ``brake_jerk`` until standstill, then leave with +j_emg: time to cover D."""
    tr = O.mp_run(v0, a0, [(brake_jerk, 30.0)], LIM)
    t_stop, _ = tr.first_stop()
    assert t_stop < 30
    tr2 = O.mp_run(v0, a0, [(brake_jerk, float(t_stop)), (J, math.inf)], LIM)
    return tr2.time_to_reach(D)


def test_braking_to_a_stop_then_leaving_is_0p7_s_sooner_from_6p4_m8():
    """DESIGN.md: from v = 6.4, a = -8, braking on to a stop and then leaving is 0.7 s sooner
    over 40 m than the emergency leave (whose own +j_emg ramp stands on the way)."""
    v0, a0, D = 6.4, -8.0, 40.0
    with mpmath.workdps(50):
        t_leave = O.mp_leave_time(v0, a0, J, LIM, D)
        t_stop_leave = _brake_then_leave_time(v0, a0, D, -J)
        gain = float(t_leave - t_stop_leave)
    assert 0.65 < gain < 0.75, gain
    assert abs(gain - 0.7298) < 1e-3, gain  # 7.8476 s vs 7.1177 s
    # shield's leave is the +j_emg ramp, i.e. the slower one: its check is conservative here
    t_shield = _time_to_reach(_maneuver(v0, a0, ((J, math.inf),), CFG, 0.0, 0.0), D)
    assert abs(t_shield - float(t_leave)) < 1e-9
    # holding a_min to the stop is the best way to brake first: any jerk <= 0 holds a_min
    # here, a positive one releases the brake and is slower
    with mpmath.workdps(50):
        for bj in (-2.0, 0.0):
            assert abs(_brake_then_leave_time(v0, a0, D, bj) - t_stop_leave) < 1e-12
        for bj in (1.0, 2.0):
            assert _brake_then_leave_time(v0, a0, D, bj) > t_stop_leave + 0.01


def test_how_much_sooner_stopping_first_is_from_hard_braking_states():
    """Measured over 40 m from (v, -8): gain = T_leave - T_(brake to a stop, then leave).

    It grows with v up to the tangent state v = 6.4 (0.73 s, DESIGN.md's figure), where the
    +j_emg ramp of the leave just touches v = 0. Above 6.4 the leave no longer stands (it is
    optimal among non-standing histories) but crawls through a near-standstill, so stopping
    first stays sooner up to v ~ 7.45 (0.31 s at v = 7); from v = 7.5 on the leave wins. In
    that band the shield's leave check is conservative, never unsound."""
    expected = {
        0.5: 0.00125,
        2.0: 0.0222,
        4.0: 0.1089,
        6.0: 0.3985,
        6.4: 0.7299,
        7.0: 0.3137,
        7.5: -0.0194,
        10.0: -1.4848,
    }
    gains = {}
    for v0, g in expected.items():
        with mpmath.workdps(50):
            gains[v0] = float(
                O.mp_leave_time(v0, -8.0, J, LIM, 40.0) - _brake_then_leave_time(v0, -8.0, 40.0, -J)
            )
        assert abs(gains[v0] - g) < 1e-3, (v0, gains[v0], g)
    low = [gains[v] for v in (0.5, 2.0, 4.0, 6.0, 6.4)]
    assert low == sorted(low) and max(gains.values()) == gains[6.4]
    for v0 in (7.0, 7.5, 10.0):  # these leaves never stand still
        assert not O.mp_run(v0, -8.0, [(J, 10.0)], LIM).stops
    for v0 in (0.5, 2.0, 4.0, 6.0):  # these do (and reset a at the standstill)
        assert O.mp_run(v0, -8.0, [(J, 10.0)], LIM).resets() == 1
