"""shield.Tracker against independent oracles on random admissible world histories under H
(``tests/tracker_world.py``: exact rational arithmetic, nothing of the tracker or of the
shield's kinematics): the tracker's promise (every vehicle in a returned box or beyond the
returned visible_until; every returned box of a measured track inside the measured one; speeds
within H; the front vehicle in its box; no inconsistency in a world that obeys H), and the
formulas it propagates with, each against the admissible histories it must bound."""

from __future__ import annotations

import random
from fractions import Fraction as Q

import oracles as O
import tracker_world as W
from hypothesis import given, settings
from hypothesis import strategies as st

import shield
from shield.tracker import carried_visibility, front_box_after, propagate_box, reach_distance

configs = st.builds(
    shield.Config,
    dt=st.sampled_from([0.1, 0.25, 0.3, 0.5, 1.0]),
    other_a_max=st.sampled_from([0.5, 1.0, 2.5]),
    front_b_max=st.sampled_from([3.0, 10.0]),
)
knobs = st.builds(
    W.Knobs,
    n_lanes=st.integers(1, 3),
    steps=st.integers(5, 30),
    spawn=st.sampled_from([0.1, 0.3, 0.6]),
    occlude=st.sampled_from([0.0, 0.15, 0.4]),
    switch=st.sampled_from([0.0, 0.3, 1.0]),
    wide=st.sampled_from([0.0, 0.2, 0.6]),
    front=st.booleans(),
    dropout=st.sampled_from([0.0, 0.15, 0.5]),
)


@settings(max_examples=O.n_examples(120))
@given(st.integers(0, 2**32 - 1), configs, knobs)
def test_every_vehicle_lies_in_a_returned_box_or_beyond_the_returned_visibility(seed, config, kn):
    W.judge(shield.Tracker, seed, config, kn)


def test_the_histories_exercise_hidden_tracks_and_id_switches():
    """The oracle is not vacuous: most default histories hide tracked vehicles (occlusions,
    vehicles seen again under new ids)."""
    hidden = [W.judge(shield.Tracker, seed, shield.Config(), W.Knobs()) for seed in range(20)]
    assert sum(h > 0 for h in hidden) >= 15, hidden


# ---- the formulas, against admissible histories (exact) ---------------------------------


def random_history(rng: random.Random, v0: Q, cap: Q, a_max: Q, a_min: Q, dt: Q) -> tuple[Q, Q]:
    """Exact distance and end speed of a random admissible history over dt: piecewise-constant
    accelerations in [a_min, a_max], the speed saturated in [0, cap]."""
    cuts = sorted(Q(rng.randint(1, 63), 64) * dt for _ in range(rng.randint(0, 3)))
    x, v, t = Q(0), v0, Q(0)
    for end in [*cuts, dt]:
        a = a_max if rng.random() < 0.4 else a_min + (a_max - a_min) * Q(rng.randint(0, 64), 64)
        s, v = W.drive(x, v, a, end - t, cap)
        x += s
        t = end
    return x, v


@settings(max_examples=O.n_examples(100))
@given(
    st.floats(0.0, 40.0),
    st.floats(0.0, 40.0),
    st.floats(1e-3, 5.0),
    st.sampled_from([1e-3, 0.1, 0.3, 1.0, 10.0]),
    st.integers(0, 2**32 - 1),
)
def test_the_reach_distance_is_the_maximum_over_admissible_histories(v_hi, v_cap, a, dt, seed):
    v_cap = max(v_cap, v_hi)
    bound = Q(reach_distance(v_hi, v_cap, a, dt))
    rng = random.Random(seed)
    for _ in range(8):  # no admissible history goes further
        v0 = Q(v_hi) * Q(rng.random()) if rng.random() < 0.7 else Q(v_hi)
        dist, _ = random_history(rng, v0, Q(v_cap), Q(a), Q(-30), Q(dt))
        assert dist <= bound
    worst, _ = W.drive(Q(0), Q(v_hi), Q(a), Q(dt), Q(v_cap))  # the worst case attains it
    assert worst <= bound and float(bound - worst) <= 1e-12 * (1.0 + float(worst))


@settings(max_examples=O.n_examples(100))
@given(
    st.floats(-100.0, 100.0),
    st.floats(0.0, 40.0),
    st.floats(0.0, 20.0),
    st.floats(0.5, 12.0),
    st.sampled_from([0.1, 0.3, 1.0]),
    st.integers(0, 2**32 - 1),
)
def test_the_front_box_after_a_step_holds_every_admissible_front_vehicle(gap, u_lo, ego_dist, b, dt, seed):
    cfg_b, cfg_dt = b, dt
    lo, _, v_lo, _ = front_box_after((gap, gap + 5.0, u_lo, u_lo + 3.0), cfg_b, cfg_dt, ego_dist)
    rng = random.Random(seed)
    for _ in range(8):  # a front vehicle that brakes no harder than b ends no closer, no slower
        u0 = Q(u_lo) + Q(rng.random()) * 3
        dist, u1 = random_history(rng, u0, Q(10**4), Q(2), -Q(b), Q(dt))
        assert Q(lo) <= Q(gap) + dist - Q(ego_dist) and Q(v_lo) <= u1
    worst, u_w = W.drive(Q(0), Q(u_lo), -Q(b), Q(dt), Q(10**4))  # braking at b attains them
    exact = Q(gap) + worst - Q(ego_dist)
    assert float(exact - Q(lo)) <= 1e-12 * (1.0 + abs(float(exact)))  # outward rounding only
    assert float(u_w - Q(v_lo)) <= 1e-12 * (1 + float(u_w))


@given(st.floats(-1e5, 1e5), st.floats(0.01, 100.0), st.floats(1e-3, 10.0))
def test_carried_visibility_bounds_every_hidden_vehicle(vis, v_max, dt):
    carried = carried_visibility(vis, v_max, dt)
    # a vehicle beyond vis at <= v_max is beyond vis - v_max dt after dt, and the bound is tight
    assert Q(carried) <= Q(vis) - Q(v_max) * Q(dt)
    assert float(Q(vis) - Q(v_max) * Q(dt) - Q(carried)) <= 1e-12 * (1.0 + abs(vis))
    assert carried_visibility(float("inf"), v_max, dt) == float("inf")


@settings(max_examples=O.n_examples(100))
@given(
    st.floats(-50.0, 150.0),
    st.floats(0.0, 30.0),
    st.floats(0.0, 20.0),
    st.floats(1.0, 20.0),
    st.sampled_from([0.1, 0.3, 1.0]),
    st.integers(0, 2**32 - 1),
)
def test_the_propagated_box_holds_every_state_reachable_from_the_box(d_lo, width, v_hi, v_max, dt, seed):
    a = 1.0
    box = (d_lo, d_lo + width, 0.0, v_hi)
    lo, hi, v_lo2, v_hi2 = propagate_box(box, v_max, a, dt)
    cap = max(v_max, v_hi)
    rng = random.Random(seed)
    for _ in range(8):
        d0 = Q(box[0]) + (Q(box[1]) - Q(box[0])) * Q(rng.random())  # in the (float) box
        v0 = Q(v_hi) * Q(rng.random()) if rng.random() < 0.7 else Q(v_hi)
        dist, v1 = random_history(rng, v0, Q(cap), Q(a), Q(-50), Q(dt))
        assert Q(lo) <= d0 - dist <= Q(hi) and Q(v_lo2) <= v1 <= Q(v_hi2)


# ---- no drift between the proved terms (proofs/tracker.py) and the code -----------------


def _term(expr, **values):
    import sympy as sp

    syms = {str(s): s for s in expr.free_symbols}
    return Q(sp.Rational(expr.subs({syms[k]: sp.Rational(Q(v)) for k, v in values.items() if k in syms})))


@settings(max_examples=O.n_examples(100))
@given(st.floats(0.0, 40.0), st.floats(0.0, 40.0), st.floats(1e-3, 5.0), st.floats(1e-3, 10.0))
def test_reach_distance_computes_the_proved_terms(v_hi, v_cap, a, dt):
    from proofs import tracker as P

    v_cap = max(v_cap, v_hi)
    below = Q(a) * Q(dt) <= Q(v_cap) - Q(v_hi)
    exact = _term(P.REACH_BELOW if below else P.REACH_CAPPED, u=v_hi, vc=v_cap, Ao=a, h=dt)
    got = Q(reach_distance(v_hi, v_cap, a, dt))
    assert got >= exact and float(got - exact) <= 1e-12 * (1.0 + float(exact))


@settings(max_examples=O.n_examples(100))
@given(st.floats(-100.0, 100.0), st.floats(0.0, 40.0), st.floats(0.5, 12.0), st.floats(1e-3, 10.0))
def test_front_box_after_computes_the_proved_terms(gap, v_lo, b, dt):
    from proofs import tracker as P

    moving = Q(v_lo) >= Q(b) * Q(dt)
    travel = _term(P.TRAVEL_BRAKING if moving else P.TRAVEL_STOPPED, vf=v_lo, b=b, h=dt)
    lo = Q(front_box_after((gap, gap, v_lo, v_lo), b, dt, 0.0)[0])
    exact = Q(gap) + travel
    assert lo <= exact and float(exact - lo) <= 1e-12 * (1.0 + abs(float(exact)))
