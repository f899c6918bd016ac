"""Ego dynamics (DESIGN.md "Ego dynamics") against independent oracles.

``step_ego`` / ``advance_ego`` / ``ego_trajectory`` are compared with

* ``oracles.mp_run``: an event-driven integrator of the DESIGN.md rules in 50-digit mpmath
  (tolerance 1e-9, relative for positions);
* ``oracles.fine_run``: a naive fine-step integrator (h = 1e-4 s, tolerance 1e-6), which
  locates no event at all.

Every phase order the rules allow is enumerated explicitly (and the oracle is asked to confirm
that the phase actually occurs), then Hypothesis draws states, limits and jerk sequences.
The two speed-bound traps of DESIGN.md are regression tests against broken copies of the
dynamics written here.
"""

from __future__ import annotations

import math

import mpmath
import oracles as O  # noqa: E402
import pytest
from hypothesis import HealthCheck, assume, example, given, settings
from hypothesis import strategies as st

import shield  # noqa: E402
from shield import Config, Ego  # noqa: E402
from shield.dynamics import first_positive_root  # noqa: E402

CFG = Config()
LIM = O.Limits.of(CFG)
TOL_MP = 1e-9
TOL_FINE = 1e-6


def _close(x: float, y: float, tol: float) -> bool:
    return abs(x - y) <= tol * (1.0 + abs(y))


def _modes(tr: O.MpTrajectory) -> list[str]:
    """The oracle's phase sequence, with the hold at a bound made explicit."""
    out: list[str] = []
    for p in tr.pieces:
        if p.t1 == p.t0:
            continue
        m = p.mode
        if m == "free" and p.j == 0 and p.a0 != 0:
            m = "hold"
        if m == "free" and p.j == 0 and p.a0 == 0:
            m = "cruise"
        out.append(m)
    return out


# ------------------------------------------------------------------------------------------
# The catalogue of phase orders: (name, v, a, jerks, dt, config kwargs, phases that must occur)

CATALOGUE = [
    ("ramp_up", 5.0, 0.0, [1.5], 0.3, {}, ["free"]),
    ("ramp_down", 5.0, 1.0, [-1.5], 0.3, {}, ["free"]),
    ("ramp_to_a_max_then_hold", 5.0, 0.0, [5.0], 1.0, {}, ["free", "hold"]),
    ("ramp_to_a_min_then_hold", 14.0, 0.0, [-5.0], 2.0, {}, ["free", "hold"]),
    ("hold_a_min_to_standstill", 3.0, -8.0, [-5.0], 1.0, {}, ["hold", "stand"]),
    ("stop_during_ramp", 1.0, 0.0, [-5.0], 1.0, {}, ["free", "stand"]),
    ("stand_negative_jerk", 0.0, 0.0, [-1.5], 0.3, {}, ["stand"]),
    ("stand_zero_jerk", 0.0, 0.0, [0.0], 0.3, {}, ["stand"]),
    ("input_v0_a_neg_reads_00_moves", 0.0, -8.0, [1.5], 0.3, {}, ["free"]),
    ("input_v0_a_neg_reads_00_stands", 0.0, -8.0, [-5.0], 0.3, {}, ["stand"]),
    ("stops_hard_under_positive_jerk_then_moves", 0.5, -8.0, [1.5], 1.0, {}, ["free", "free"]),
    ("positive_jerk_rescues_before_standstill", 8.0, -8.0, [5.0], 3.0, {}, ["free", "hold"]),
    ("tangent_standstill_6p4_m8", 6.4, -8.0, [5.0], 3.0, {}, ["free"]),
    ("moves_off_from_rest", 0.0, 0.0, [5.0], 1.0, {}, ["free", "hold"]),
    ("accel_positive_at_rest_then_brakes", 0.0, 1.0, [-5.0], 2.0, {}, ["free", "stand"]),
    ("into_limiter_holding_a_max", 13.9, 2.0, [0.0], 1.0, {}, ["hold", "pinned"]),
    ("pinned_then_braking", 14.0, 2.0, [-5.0], 2.5, {}, ["pinned", "free", "hold"]),
    ("pinned_jerk_up_to_a_max", 14.0, 0.5, [5.0], 1.0, {}, ["pinned"]),
    ("pinned_zero_jerk", 14.0, 1.0, [0.0], 0.5, {}, ["pinned"]),
    ("reach_vmax_while_a_rising", 13.0, 0.0, [5.0], 2.0, {}, ["free", "pinned"]),
    ("cruise_at_vmax", 14.0, 0.0, [0.0], 1.0, {}, ["cruise"]),
    ("vmax_a0_negative_jerk_brakes_at_once", 14.0, 0.0, [-1.5], 1.0, {}, ["free"]),
    ("dip_below_vmax_and_back_into_limiter", 14.0, -1.0, [5.0], 1.0, {}, ["free", "pinned"]),
    ("leave_from_hard_braking_full", 1.0, -8.0, [5.0], 8.0, {}, ["free", "free", "hold", "pinned"]),
    ("stop_from_pinned_full", 14.0, 2.0, [-5.0], 5.0, {}, ["pinned", "free", "hold", "stand"]),
    ("rl_sequence", 10.0, 0.0, [1.5, 1.5, 1.5, 0.0, -1.5, -1.5, 0.0, 1.5], 0.3, {}, ["free"]),
    (
        "sequence_stop_then_move",
        2.0,
        -6.0,
        [-5.0, -5.0, 0.0, 1.5, 1.5, 5.0, 5.0, -1.5],
        0.3,
        {},
        ["stand", "free"],
    ),
    (
        "sequence_limiter_in_and_out",
        13.5,
        1.5,
        [1.5, 1.5, 0.0, -1.5, -5.0, -5.0, 5.0, 5.0, 5.0, 5.0],
        0.3,
        {},
        ["pinned", "free"],
    ),
    (
        "other_limits",
        3.0,
        -1.0,
        [-3.0, 7.0, 7.0, 7.0, 7.0, -9.0],
        0.5,
        {"v_max": 3.0, "a_max": 1.0, "a_min": -3.0},
        ["pinned", "free"],
    ),
    ("large_jerk_many_events", 13.2, -4.0, [40.0, -40.0, 40.0], 0.7, {}, ["pinned", "hold"]),
]


@pytest.mark.parametrize("case", CATALOGUE, ids=[c[0] for c in CATALOGUE])
def test_phase_catalogue_against_oracles(case):
    _, v, a, jerks, dt, kw, phases = case
    cfg = Config(**kw)
    lim = O.Limits.of(cfg)
    plan = [(j, dt) for j in jerks]
    mp = O.mp_run(v, a, plan, lim)
    modes = _modes(mp)
    it = iter(modes)
    assert all(p in it for p in phases), f"oracle phases {modes} lack {phases}: catalogue entry is wrong"

    tr = shield.ego_trajectory(Ego(v, a), jerks, dt, cfg)
    fs, fv, fa, samples = O.fine_run(v, a, plan, lim, h=1e-4, sample_every=100)
    events = [float(p.t1) for p in mp.pieces]
    for t, s_f, v_f, a_f in samples:
        s_m, v_m, a_m = mp.state(t)
        # the fine-step oracle locates no event: its acceleration lags by up to one sub-step
        near_event = any(abs(t - te) < 3e-4 for te in events)
        assert _close(s_f, s_m, TOL_FINE) and abs(v_f - v_m) < TOL_FINE, "oracles disagree (oracle bug)"
        assert near_event or abs(a_f - a_m) < 1e-6, "oracles disagree (oracle bug)"
        s, vv, aa = tr.position(t), tr.speed(t), tr.acceleration(t)
        assert _close(s, s_m, TOL_MP), (t, s, s_m)
        assert abs(vv - v_m) <= TOL_MP, (t, vv, v_m)
        assert abs(aa - a_m) <= TOL_MP, (t, aa, a_m)
        assert _close(s, s_f, TOL_FINE) and abs(vv - v_f) <= TOL_FINE
    # advance_ego / step_ego over the whole plan
    e = Ego(v, a)
    dist = 0.0
    for j in jerks:
        d, e = shield.advance_ego(e, j, dt, cfg)
        dist += d
    assert _close(dist, float(mp.s), TOL_MP)
    assert abs(e.v - float(mp.v)) <= TOL_MP and abs(e.a - float(mp.a)) <= TOL_MP
    assert _close(dist, fs, TOL_FINE) and abs(e.v - fv) <= TOL_FINE


# ------------------------------------------------------------------------------------------
# Random states, limits and jerk sequences


@st.composite
def limits(draw):
    if draw(st.booleans()):
        return Config()
    return Config(
        v_max=draw(st.floats(1.0, 40.0)),
        a_max=draw(st.floats(0.2, 6.0)),
        a_min=draw(st.floats(-12.0, -0.2)),
    )


def _no_denormal(x: float) -> float:
    # identity since the subnormal fix (2f6b1b6): subnormals stay in the properties
    return x


@st.composite
def ego_state(draw, cfg):
    v = draw(
        st.one_of(
            st.just(0.0),
            st.just(cfg.v_max),
            st.floats(0.0, cfg.v_max).map(_no_denormal),
            st.floats(max(0.0, cfg.v_max - 0.5), cfg.v_max),
            st.floats(0.0, 0.5).map(_no_denormal),
            st.floats(1e-300, 1e-12),
            st.floats(0.0, 1e-300),
        )
    )
    a = draw(
        st.one_of(
            st.just(cfg.a_min),
            st.just(cfg.a_max),
            st.just(0.0),
            st.floats(cfg.a_min, cfg.a_max),
            st.floats(-1e-300, 1e-300),
        )
    )
    return v, a


JERK = st.one_of(
    st.sampled_from([0.0, 1.5, -1.5, 5.0, -5.0]),
    st.floats(-30.0, 30.0, allow_nan=False, allow_infinity=False),
)


@st.composite
def scenario(draw):
    cfg = draw(limits())
    v, a = draw(ego_state(cfg))
    jerks = draw(st.lists(JERK, min_size=1, max_size=8))
    dt = draw(st.one_of(st.just(0.3), st.floats(0.01, 2.0)))
    return cfg, v, a, jerks, dt


@settings(max_examples=O.n_examples(150), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenario(), st.lists(st.floats(0.0, 1.0), min_size=3, max_size=8))
def test_trajectory_matches_mpmath(sc, fractions):
    cfg, v, a, jerks, dt = sc
    lim = O.Limits.of(cfg)
    plan = [(j, dt) for j in jerks]
    mp = O.mp_run(v, a, plan, lim)
    tr = shield.ego_trajectory(Ego(v, a), jerks, dt, cfg)
    T = dt * len(jerks)
    assert abs(tr.duration - T) <= 1e-12 * (1 + T)
    events = [float(p.t1) for p in mp.pieces]
    for f in [*fractions, 1.0]:
        t = f * T
        s_m, v_m, a_m = mp.state(t)
        assert _close(tr.position(t), s_m, TOL_MP), (t, tr.position(t), s_m)
        assert abs(tr.speed(t) - v_m) <= TOL_MP, (t, tr.speed(t), v_m)
        # the acceleration jumps at a standstill reset: within 1e-9 s of an event either side
        # is right (a subnormal speed at t = 0 reads as standstill, 2f6b1b6)
        if not any(abs(t - te) < 1e-9 for te in events):
            assert abs(tr.acceleration(t) - a_m) <= TOL_MP, (t, tr.acceleration(t), a_m)


@settings(max_examples=O.n_examples(25), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenario())
def test_step_matches_fine_step_integration(sc):
    cfg, v, a, jerks, dt = sc
    jerks = jerks[:3]
    lim = O.Limits.of(cfg)
    plan = [(j, dt) for j in jerks]
    fs, fv, fa, _ = O.fine_run(v, a, plan, lim, h=1e-4)
    e = Ego(v, a)
    dist = 0.0
    for j in jerks:
        d, e = shield.advance_ego(e, j, dt, cfg)
        dist += d
    # sub-step clamping at events costs O(h^2 |jerk|) per event
    scale = 1.0 + max(abs(j) for j in jerks) / 5.0
    assert abs(dist - fs) <= TOL_FINE * scale * (1 + abs(fs)), (dist, fs)
    assert abs(e.v - fv) <= TOL_FINE * scale * 10, (e.v, fv)
    assert abs(e.a - fa) <= 1e-9 + 1e-4 * scale, (e.a, fa)


@settings(max_examples=O.n_examples(150), deadline=None)
@given(scenario())
def test_trajectory_chains_step_ego_bit_for_bit(sc):
    cfg, v, a, jerks, dt = sc
    tr = shield.ego_trajectory(Ego(v, a), jerks, dt, cfg)
    e = Ego(v, a)
    s = 0.0
    for i, j in enumerate(jerks):
        d, e2 = shield.advance_ego(e, j, dt, cfg)
        assert shield.step_ego(e, j, dt, cfg) == e2
        s += d
        e = e2
        t = (i + 1) * dt
        # the trajectory evaluated at a step boundary equals the chained states
        assert abs(tr.speed(t) - e.v) <= 1e-12 * (1 + e.v)
        assert abs(tr.acceleration(t) - e.a) <= 1e-12 * (1 + abs(e.a))
    assert abs(tr.position(len(jerks) * dt) - s) <= 1e-12 * (1 + s)


@settings(max_examples=O.n_examples(200), deadline=None)
@given(scenario())
def test_outputs_respect_limits_and_positions_never_decrease(sc):
    cfg, v, a, jerks, dt = sc
    tr = shield.ego_trajectory(Ego(v, a), jerks, dt, cfg)
    e = Ego(v, a)
    for j in jerks:
        d, e = shield.advance_ego(e, j, dt, cfg)
        assert d >= 0.0  # (was -2.9e-274: test_underflowing_discriminant_reverses_by_a_hair)
        assert 0.0 <= e.v <= cfg.v_max
        assert cfg.a_min <= e.a <= cfg.a_max
        assert not (e.v == 0.0 and e.a < 0.0), "a standing car carries no negative acceleration"
    T = dt * len(jerks)
    prev = -1.0
    for i in range(41):
        t = T * i / 40
        s = tr.position(t)
        assert s >= prev - 1e-9 and s >= 0.0
        prev = s
        assert -1e-9 <= tr.speed(t) <= cfg.v_max + 1e-9


@settings(max_examples=O.n_examples(200), deadline=None)
@given(
    limits(),
    st.data(),
    JERK,
    st.floats(0.0, 3.0),
    st.floats(0.0, 3.0),
)
def test_flow_property(cfg, data, jerk, t1, t2):
    """Advancing t1 then t2 equals advancing t1 + t2 with the same jerk (to rounding)."""
    v, a = data.draw(ego_state(cfg))
    d1, e1 = shield.advance_ego(Ego(v, a), jerk, t1, cfg)
    d2, e2 = shield.advance_ego(e1, jerk, t2, cfg)
    d, e = shield.advance_ego(Ego(v, a), jerk, t1 + t2, cfg)
    assert abs((d1 + d2) - d) <= 1e-9 * (1 + d)
    assert abs(e2.v - e.v) <= 1e-9 * (1 + e.v)
    assert abs(e2.a - e.a) <= 1e-9 * (1 + abs(e.a))


def test_flow_property_through_every_event():
    """The flow property, split exactly at and around the oracle's event times."""
    for _, v, a, jerks, _, kw, _ in CATALOGUE:
        cfg = Config(**kw)
        j = jerks[0]
        mp = O.mp_run(v, a, [(j, 6.0)], O.Limits.of(cfg))
        for p in mp.pieces:
            te = float(p.t1)
            if not math.isfinite(te) or te >= 6.0:
                continue
            for t1 in (te, math.nextafter(te, 0.0), math.nextafter(te, 7.0), te - 1e-7, te + 1e-7):
                if t1 < 0:
                    continue
                d1, e1 = shield.advance_ego(Ego(v, a), j, t1, cfg)
                d2, e2 = shield.advance_ego(e1, j, 6.0 - t1, cfg)
                d, e = shield.advance_ego(Ego(v, a), j, 6.0, cfg)
                assert abs(d1 + d2 - d) <= 1e-9 * (1 + d), (v, a, j, t1)
                assert abs(e2.v - e.v) <= 1e-9 and abs(e2.a - e.a) <= 1e-9, (v, a, j, t1)


def test_zero_duration_is_identity():
    for v, a in [(0.0, 0.0), (14.0, 2.0), (3.0, -8.0), (5.0, 1.0)]:
        d, e = shield.advance_ego(Ego(v, a), 5.0, 0.0, CFG)
        assert d == 0.0 and e == Ego(v, a)


# ------------------------------------------------------------------------------------------
# The speed-bound traps (DESIGN.md): two broken copies of the dynamics.


def broken_keep_negative_a_at_standstill(v, a, plan, lim, h=1e-4):
    """BROKEN copy: at standstill ``a`` keeps following the jerk (stays negative); the car
    only moves off once ``a`` has climbed above 0. Returns samples (t, s, v, a)."""
    s = t = 0.0
    out = [(t, s, v, a)]
    for jerk, dur in plan:
        n = max(1, round(dur / h))
        hh = dur / n
        for _ in range(n):
            a_new = min(max(a + jerk * hh, lim.a_min), lim.a_max)
            if v <= 0.0 and a_new <= 0.0:
                v, a = 0.0, a_new  # stands, but remembers the negative acceleration
            else:
                v_new = v + 0.5 * (a + a_new) * hh
                ds = v * hh + hh * hh * (2 * a + a_new) / 6
                if v_new < 0.0:
                    f = v / (v - v_new)
                    ds, v_new = 0.5 * v * f * hh, 0.0
                s += max(ds, 0.0)
                v, a = min(v_new, lim.v_max), a_new
            t += hh
            out.append((t, s, v, a))
    return out


def broken_reset_a_at_vmax(v, a, plan, lim, h=1e-4):
    """BROKEN copy: reaching ``v_max`` resets ``a`` to 0 (and holds it at 0 while pinned).
    Runs ``plan`` and then, if ``until_stop``, -j_emg to standstill. Returns (s, v, a)."""
    s = 0.0
    for jerk, dur in plan:
        n = max(1, round(dur / h)) if math.isfinite(dur) else 10**9
        hh = dur / n if math.isfinite(dur) else h
        for _ in range(n):
            if v <= 0.0 and a <= 0.0 and jerk <= 0.0:
                if not math.isfinite(dur):
                    return s, 0.0, 0.0
                v, a = 0.0, 0.0
                continue
            if v >= lim.v_max:
                v, a = lim.v_max, min(a, 0.0)  # the broken reset: no positive a at v_max
                if jerk >= 0:
                    s += v * hh
                    continue
            a_new = min(max(a + jerk * hh, lim.a_min), lim.a_max)
            v_new = v + 0.5 * (a + a_new) * hh
            ds = v * hh + hh * hh * (2 * a + a_new) / 6
            if v_new <= 0.0:
                f = v / (v - v_new) if v > v_new else 0.0
                ds, v_new, a_new = 0.5 * v * f * hh, 0.0, 0.0
            elif v_new > lim.v_max:
                v_new, a_new = lim.v_max, 0.0  # the broken reset
            s += ds
            v, a = v_new, a_new
    return s, v, a


def _first_move_time(samples, t_from, eps=1e-6):
    s0 = None
    for t, s, _, _ in samples:
        if t < t_from:
            continue
        if s0 is None:
            s0 = s
        elif s > s0 + eps:
            return t - t_from
    return math.inf


def test_trap_negative_acceleration_kept_at_standstill():
    """A car that stopped at -8 m/s^2 and then gets +1.5 m/s^3: the broken copy waits
    8 / 1.5 = 5.33 s before it moves; shield (and the contract) moves off at once."""
    v0, a0 = 2.0, -8.0
    brake = 0.6  # -j_emg holds a_min; the car stands at 0.25 s
    plan = [(-5.0, brake), (1.5, 8.0)]
    broken = broken_keep_negative_a_at_standstill(v0, a0, plan, LIM, h=1e-3)
    wait_broken = _first_move_time(broken, brake, eps=1e-9)

    jerks = [-5.0, -5.0] + [1.5] * 27
    tr = shield.ego_trajectory(Ego(v0, a0), jerks, 0.3, CFG)
    s_stop = tr.position(brake)
    assert tr.speed(brake) == 0.0 and tr.acceleration(brake) == 0.0
    # shield: after 1 ms of +1.5 the car is moving: s = 1.5 t^3 / 6
    t = 1e-3
    assert abs((tr.position(brake + t) - s_stop) - 1.5 * t**3 / 6) < 1e-12
    assert tr.speed(brake + 0.3) > 0.0
    mp = O.mp_run(v0, a0, plan, LIM)
    wait_oracle = float(mp.time_standing())
    assert (
        _first_move_time([(x, *mp.state(x)) for x in [brake + k * 1e-3 for k in range(50)]], brake, 1e-12)
        < 0.01
    )
    assert wait_oracle < brake
    # the broken copy waits ~5.33 s: 8 / 1.5
    assert abs(wait_broken - 8.0 / 1.5) < 0.01, wait_broken
    # and the gap between the two worlds after 5 s of +1.5 is the whole distance shield covers
    d_shield = tr.position(brake + 5.0) - s_stop
    assert d_shield > 18.0  # 0.59 m while a climbs to a_max (1.33 s), then 18.3 m at a_max
    assert abs(d_shield - float(O.mp_run(0.0, 0.0, [(1.5, 5.0)], LIM).s)) < 1e-9


def test_trap_acceleration_reset_at_vmax():
    """From (13.6, 2) the real emergency stop just touches v_max (peak 13.6 + 4/10 = 14).
    The broken copy that resets ``a`` to 0 at v_max lets the car stop ~2.8 m shorter by first
    accelerating into the limiter (hold a_max 0.2 s, then brake). In shield's dynamics the same
    history stops *longer* than the emergency stop: the limiter gives nothing away."""
    v0, a0 = 13.6, 2.0
    d_emergency = shield.kinematics.stopping_distance(v0, a0, CFG)
    d_mp, _ = O.mp_stop(v0, a0, 5.0, LIM)
    assert abs(d_emergency - float(d_mp)) < 1e-9
    # shield's world: the "accelerate first" history
    jerks_first = [0.0] * 1  # hold a = 2 for 0.3 s: reaches v_max at 0.2 s, pinned meanwhile
    tr = shield.ego_trajectory(Ego(v0, a0), jerks_first + [-5.0] * 20, 0.3, CFG)
    d_shield_first = tr.position(tr.duration)
    assert tr.speed(tr.duration) == 0.0
    assert d_shield_first > d_emergency + 1.0
    # the broken world, holding a only until the limiter resets it
    d_broken_first, vb, _ = broken_reset_a_at_vmax(v0, a0, [(0.0, 0.2), (-5.0, math.inf)], LIM, h=1e-4)
    assert vb == 0.0
    gain = d_emergency - d_broken_first
    # exact: emergency 28.1433 m; broken 2.76 m + stop from (14, 0) = 22.5967 m
    assert abs(gain - (28.143333 - (2.76 + 22.596667))) < 2e-3, gain
    assert 2.6 < gain < 2.9
    # shield's world with the same history as the broken one (a is not reset): no gain at all
    d_real_same = float(O.mp_run(v0, a0, [(0.0, 0.2), (-5.0, math.inf)], LIM).s)
    assert d_real_same > d_emergency
    tr2 = shield.ego_trajectory(Ego(v0, a0), [0.0], 0.2, CFG)
    e_pin = shield.step_ego(Ego(v0, a0), 0.0, 0.2, CFG)
    assert e_pin.v == CFG.v_max and abs(e_pin.a - 2.0) < 1e-12, "the limiter must keep a = 2"
    assert abs(tr2.position(0.2) - 2.76) < 1e-9


def test_trap_reset_at_vmax_from_pinned_state():
    """From a pinned state (v_max, 2) the broken copy stops 5.6 m (= 14 * 2 / 5) shorter."""
    d_real = shield.kinematics.stopping_distance(14.0, 2.0, CFG)
    d_broken, _, _ = broken_reset_a_at_vmax(14.0, 2.0, [(-5.0, math.inf)], LIM, h=1e-4)
    assert abs((d_real - d_broken) - 14.0 * 2.0 / 5.0) < 1e-3
    e = shield.step_ego(Ego(14.0, 2.0), -5.0, 0.2, CFG)
    assert e.v == 14.0 and abs(e.a - 1.0) < 1e-12, "pinned: v held, a follows the jerk"


@settings(max_examples=O.n_examples(60), deadline=None)
@given(st.floats(0.05, 6.0), st.floats(0.1, 5.0))
def test_hard_stop_then_positive_jerk_moves_at_once(v0, jp):
    """Any car that stops (under -j_emg, holding a_min) moves as soon as the jerk is positive:
    the speed after tau of positive jerk is jp tau^2 / 2, whatever the braking before."""
    mp = O.mp_run(v0, -8.0, [(-5.0, 2.0)], LIM)
    assume(mp.time_standing() < 1.9)
    e = shield.step_ego(Ego(v0, -8.0), -5.0, 2.0, CFG)
    assert e == Ego(0.0, 0.0)
    tau = 0.3
    e2 = shield.step_ego(e, jp, tau, CFG)
    a_exp = min(jp * tau, CFG.a_max)
    assert abs(e2.a - a_exp) < 1e-12
    assert e2.v > 0.0
    assert abs(e2.v - float(O.mp_run(0.0, 0.0, [(jp, tau)], LIM).v)) < 1e-12


def test_mpmath_oracle_precision_is_not_the_bottleneck():
    """Sanity of the oracle itself: 50 and 80 digits agree far below the test tolerance."""
    for _, v, a, jerks, dt, kw, _ in CATALOGUE[:12]:
        lim = O.Limits.of(Config(**kw))
        plan = [(j, dt) for j in jerks]
        a50 = O.mp_run(v, a, plan, lim, dps=50)
        a80 = O.mp_run(v, a, plan, lim, dps=80)
        with mpmath.workdps(80):
            assert abs(a50.s - a80.s) < 1e-30
            assert abs(a50.v - a80.v) < 1e-30


# ------------------------------------------------------------------------------------------
# Regression (found by test_flow_property, fixed in 2f6b1b6 "subnormal speeds read as
# standstill"): a positive speed below ~2e-323 with a < 0, or a subnormal acceleration at
# rest. ``first_positive_root(v, a, 0)`` computed ``-v / a``, which underflowed to 0 and was
# discarded as "not > 0": the standstill event was lost and the car reversed
# (advance_ego(Ego(5e-324, -8.0), 0.0, 1.0) returned (-4.0, Ego(v=0.0, a=-8.0))).


def test_denormal_speed_never_reverses():
    d, e = shield.advance_ego(Ego(5e-324, -8.0), 0.0, 1.0, CFG)
    assert d >= 0.0, d
    assert e == Ego(0.0, 0.0), e


def test_denormal_speed_reads_as_standstill_like_zero():
    """(5e-324, -8) must behave like (0, -8), which reads as (0, 0)."""
    for j in (-5.0, 0.0, 1.5, 5.0):
        d0, e0 = shield.advance_ego(Ego(0.0, -8.0), j, 0.3, CFG)
        d1, e1 = shield.advance_ego(Ego(5e-324, -8.0), j, 0.3, CFG)
        assert abs(d1 - d0) < 1e-12 and abs(e1.v - e0.v) < 1e-12 and abs(e1.a - e0.a) < 1e-12, (j, d1, e1)


def test_denormal_acceleration_at_rest_never_reverses():
    # was (-0.8333, Ego(v=0.0, a=-5.0)): the root -a/(j/2) underflowed, the car backed up
    d, e = shield.advance_ego(Ego(0.0, 5e-324), -5.0, 1.0, CFG)
    assert d >= 0.0, d
    assert e == Ego(0.0, 0.0), e


def test_underflowing_discriminant_reverses_by_a_hair():
    """Regression (found at af7e3fd, fixed in 5a35c77): the discriminant a^2 - 2 j v
    underflowed to 0 for tiny v and j, the stop was missed and the car reversed."""
    cfg = Config(v_max=1.0, a_max=1.0, a_min=-1.0)
    d, e = shield.advance_ego(Ego(2.5079800497671827e-301, 0.0), -6.529417523540845e-272, 0.3, cfg)
    assert d >= 0.0, d  # is -2.94e-274


# ---------------------------------------------------------------- run's one-phase fast path
@st.composite
def fast_path_inputs(draw: st.DrawFn) -> tuple[float, float, float, float, Config]:
    """States at and near every edge of the fast path: speeds near 0 and v_max, accelerations
    at and near their bounds, the speed's turning point inside or just outside the duration,
    subnormal values, zero jerk; random limits."""
    fl = lambda lo, hi: st.floats(lo, hi, allow_nan=False, allow_infinity=False)  # noqa: E731
    cfg = Config(
        dt=draw(fl(0.05, 2.0)),
        j_emg=draw(fl(0.5, 20.0)),
        a_min=draw(fl(-12.0, -0.5)),
        a_max=draw(fl(0.2, 5.0)),
        v_max=draw(fl(1.0, 40.0)),
    )
    tiny = st.sampled_from([0.0, 5e-324, 1e-300, 1e-12, 1e-9, 1e-6])
    v = draw(st.one_of(fl(0.0, cfg.v_max), tiny, st.just(cfg.v_max), fl(cfg.v_max * (1 - 1e-6), cfg.v_max)))
    a = draw(st.one_of(fl(cfg.a_min, cfg.a_max), st.sampled_from([cfg.a_min, cfg.a_max, 0.0]), tiny))
    j = draw(st.one_of(fl(-20.0, 20.0), st.just(0.0), st.just(-a / cfg.dt if a else 1.0)))
    duration = draw(st.one_of(st.just(cfg.dt), fl(1e-6, 3.0), st.just(0.0)))
    return v, a, j, duration, cfg


@settings(max_examples=O.n_examples(3000), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(fast_path_inputs())
@example((0.5, -4.0, 0.0, 0.3, Config()))  # stands inside the step (the margin's case below)
@example((14.0 - 1e-7, 1.0, 0.0, 0.3, Config()))  # reaches v_max inside the step
@example((1.0, 0.0, 0.0, 0.0, Config()))  # no time: the loop writes no segment (the fast path wrote one)
def test_the_fast_path_is_the_loop_bit_for_bit(case):
    """run's one-phase fast path (no roots computed when the speed stays clear of 0 and v_max)
    returns the loop's (s, v, a) and segments, bit for bit; a broken fast path (its margin
    dropped) is caught below."""
    v, a, j, duration, cfg = case
    segs_fast: list = []
    fast = shield.dynamics.run(v, a, j, duration, cfg, segs_fast, 0.7, 1.5)
    shield.dynamics._FAST = False
    try:
        segs_loop: list = []
        loop = shield.dynamics.run(v, a, j, duration, cfg, segs_loop, 0.7, 1.5)
    finally:
        shield.dynamics._FAST = True
    assert fast == loop and segs_fast == segs_loop


def test_the_fast_path_comparison_catches_a_missing_margin():
    """Without the speed margin (the fast path taken whenever the acceleration bound is not
    reached) a phase that meets a standstill inside the step would be integrated through it;
    the comparison above, on its first @example, would then fail."""
    cfg = Config()
    v, a, j = 0.5, -4.0, 0.0  # stands after 0.125 s, within the 0.3 s step
    shield.dynamics._FAST = False
    loop = shield.dynamics.run(v, a, j, cfg.dt, cfg)
    shield.dynamics._FAST = True
    s = v * cfg.dt + 0.5 * a * cfg.dt**2  # what a fast path without the margin would return
    assert loop[1] == 0.0 and abs(loop[0] - v * v / (2 * -a)) < 1e-12 and abs(s - loop[0]) > 0.01
    assert shield.dynamics.run(v, a, j, cfg.dt, cfg) == loop


_MAGNITUDES = st.one_of(
    st.floats(0.0, 1e300, allow_subnormal=True),
    st.sampled_from([0.0, 5e-324, 1e-310, 2.2250738585072014e-308, 1e-200, 1e-12, 1.0, 1e200]),
)


@settings(max_examples=O.n_examples(3000), deadline=None)
@given(_MAGNITUDES, _MAGNITUDES, _MAGNITUDES, st.booleans(), st.booleans(), st.booleans())
@example(1e-300, 0.0, 5e-324, True, False, False)  # the discriminant underflows: rescaled
@example(1.0, 0.0, 1.0, False, True, True)  # -0.0 as p1 and p2
def test_same_signed_coefficients_have_no_positive_root(m0, m1, m2, neg, z1, z2):
    """The sign rule run uses to skip first_positive_root (p0 > 0, p1 >= 0, p2 >= 0, or all
    three the other way, signed zeros included): the call returns inf exactly there."""
    if m0 == 0.0:
        m0 = 5e-324  # p0 nonzero: run's rule needs v > 0 (standstill) or v < v_max (limiter)
    sign = -1.0 if neg else 1.0
    p1 = -sign * 0.0 if z1 else sign * m1  # z1: a zero of the "wrong" sign (-0.0 when p0 > 0)
    p2 = -sign * 0.0 if z2 else sign * m2
    assert first_positive_root(sign * m0, p1, p2) == math.inf


def test_the_sign_rule_test_catches_a_rule_that_ignores_a_sign():
    """A rule that skipped the call on the sign of p0 alone would miss the roots of
    1 - 3 tau + tau^2 (0.38 s and 2.6 s), which first_positive_root finds."""
    assert abs(first_positive_root(1.0, -3.0, 1.0) - (3.0 - math.sqrt(5.0)) / 2.0) < 1e-15
    assert first_positive_root(-1.0, 3.0, -1.0) < math.inf


# ------------------------------------------------------- stands_under_braking (the search's shortcut)
_SUBNORMAL = 5e-324
_STANDING_STATES = [  # (v, a): at rest, subnormal readings, and a braking car at rest
    (0.0, 0.0), (0.0, -8.0), (_SUBNORMAL, -3.0), (_SUBNORMAL, 0.0), (0.0, _SUBNORMAL), (0.0, -0.0),
    (math.nextafter(shield.dynamics._TINY, 0.0), math.nextafter(shield.dynamics._TINY, 0.0)),
]


def _run_with_segments(v: float, a: float, j: float, duration: float, cfg: Config) -> tuple:
    segs: list = []
    return shield.dynamics.run(v, a, j, duration, cfg, segs, 0.7, 3.0), tuple(segs)


@settings(max_examples=O.n_examples(200), deadline=None)
@given(
    st.sampled_from(_STANDING_STATES),
    st.lists(st.floats(-20.0, 0.0), min_size=1, max_size=6),
    st.floats(0.0, 5.0),
)
def test_a_standing_ego_takes_the_same_step_at_every_braking_jerk(state, jerks, duration):
    """``stands_under_braking(v, a)`` claims that ``run`` gives one step (segments and state,
    bit for bit) to every jerk <= 0 (``-0.0`` included): the grid search decides the whole
    negative side of the emergency grid with one verdict on it."""
    v, a = state
    assert shield.dynamics.stands_under_braking(v, a)
    want = _run_with_segments(v, a, 0.0, duration, CFG)
    for j in [*jerks, -0.0, -CFG.j_emg]:
        assert _run_with_segments(v, a, j, duration, CFG) == want, (v, a, j)


def test_stands_under_braking_is_false_where_the_step_depends_on_the_jerk():
    """At the smallest normal speed or acceleration the car moves, and how far depends on the
    braking jerk: the predicate must not claim those (a ``<=`` in it would)."""
    tiny = shield.dynamics._TINY
    for v, a in ((tiny, 0.0), (0.0, tiny), (1e-3, -1.0), (2.0, 0.0)):
        assert not shield.dynamics.stands_under_braking(v, a)
        steps = {_run_with_segments(v, a, j, 1.0, CFG) for j in (-0.01, -1.0, -5.0)}
        assert len(steps) > 1, (v, a)
