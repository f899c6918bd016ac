"""Float drift (DESIGN.md, Maneuvers, "Float drift"): a state within ~1e-15 of a threshold can
be PSS with no PSA jerk, because margins recomputed from the float-stepped state err by that
much. ``safe_actions`` stays PSA as defined; ``emergency_action`` continues with the gentlest
jerk whose successor keeps every margin within ``DRIFT_STEP`` (1e-12) of this state's own and
``DRIFT_FLOOR`` (1e-9) of its threshold, reports it verified and says so.

The states here are built on the headway, stop and front thresholds with margins from 1e-16
to 1e-12; the closed loops follow ``emergency_action``'s own choices for 1,000 steps through
the worst cases of H advanced exactly (``predicted_scene(..., pad=0)``), and every step must
keep a verified emergency action. A broken shield without the continuation fails them.
"""

from __future__ import annotations

import math

import oracles as O
import pytest
from emergency_oracle import drift_scenes, front_scene, leave_scene, on_threshold, stop_scene
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from psa_oracle import oracle_psa, predicted_scene

import shield
from shield import Config, Ego, FrontVehicle, Lane, Scene, Zone, verifier

CFG = Config()
J = CFG.j_emg
INF = math.inf
STEPS = 1000


DRIFT = drift_scenes(6, seed=5)


def follow(scene: Scene, steps: int = STEPS, cfg: Config = CFG) -> tuple[int, list[str]]:
    """Follow ``emergency_action``'s own choices through the exactly advanced worst cases;
    return the first step without a verified action (``-1``: none) and the reasons seen."""
    reasons = []
    for k in range(steps):
        ea = shield.emergency_action(scene, cfg)
        reasons.append(ea.reason)
        if not ea.verified:
            return k, reasons
        scene = predicted_scene(scene, ea.jerk, cfg, pad=0.0)
        ahead = [z for z in scene.zones if z.exit > 0.0]
        if scene.front is None and (
            not ahead or (scene.ego.v == 0.0 and all(z.enter > cfg.sg_d for z in ahead))
        ):
            break  # every zone behind, or standing short of all: PSS for ever, nothing to check
    return -1, reasons


def test_the_1e12_s_headway_margin_now_has_a_psa_first_step():
    """The former strict xfail: PSS via the leave with 1e-12 s to spare. The certified clearing
    time is now within ulps of the float root, so +j_emg is PSA by itself."""
    sc = Scene(
        Ego(7.057645336297728, -6.5900442057198765),
        (Zone(-1.0, 23.023890792708404, 0),),
        (Lane(0, 10.0, 49.99286679467141, ()),),
    )
    assert shield.is_safe_state(sc, CFG)
    assert shield.check(sc, J, CFG).safe
    assert shield.emergency_action(sc, CFG).verified


@pytest.mark.parametrize("scene", DRIFT, ids=range(len(DRIFT)))
def test_a_drift_state_continues_verified(scene):
    """PSS, no PSA jerk on the grid (safe_actions unchanged), yet a verified continuation
    that says so; the jerk it takes is the leave's own +j_emg and the oracle agrees the
    successor is safe within the floor."""
    assert shield.is_safe_state(scene)
    assert not any(
        verifier._evaluate(verifier._prepare(scene, CFG), j, False).safe
        for j in shield.emergency_candidates(CFG)
    )
    ea = shield.emergency_action(scene)
    assert ea.verified and "float drift" in ea.reason and ea.jerk == J
    safe, slacks = oracle_psa(scene, ea.jerk, CFG)
    assert min(slacks) > -verifier.DRIFT_FLOOR, slacks


@pytest.mark.parametrize("scene", DRIFT[:3], ids=range(3))
def test_drift_states_keep_a_verified_action_for_1000_steps(scene):
    k, reasons = follow(scene)
    assert k == -1, (k, reasons[-3:])


BOUNDARY = {
    "leave_tight": lambda: on_threshold(lambda d: leave_scene(6.0, -4.0, 18.0, d)),
    "leave_1e-12": lambda: leave_scene(6.0, -4.0, 18.0, 1e-12),
    "leave_from_braking": lambda: on_threshold(lambda d: leave_scene(3.0, -8.0, 9.0, d)),
    "stop_tight": lambda: on_threshold(lambda d: stop_scene(9.0, -1.0, d)),
    "stop_1e-12": lambda: stop_scene(9.0, -1.0, 1e-12),
    "stop_accelerating": lambda: on_threshold(lambda d: stop_scene(12.0, 2.0, d)),
    "front_tight": lambda: on_threshold(lambda d: front_scene(9.0, 1.0, d)),
}


@pytest.mark.parametrize("name", list(BOUNDARY))
def test_boundary_states_keep_a_verified_action_for_1000_steps(name):
    scene = BOUNDARY[name]()
    assert shield.is_safe_state(scene)
    k, reasons = follow(scene)
    assert k == -1, (k, reasons[-3:])


@st.composite
def pss_scenes(draw):
    """Random PSS scenes (zones, ghosts, noisy tracks, a front vehicle) for the closed loop."""
    ego = Ego(draw(st.floats(0.0, 14.0)), draw(st.floats(-8.0, 2.0)))
    zones, lanes = [], []
    pos = draw(st.floats(-6.0, 30.0))
    for i in range(draw(st.integers(0, 2))):
        length = draw(st.floats(2.0, 10.0))
        zones.append(Zone(pos, pos + length, i, 5.0))
        tracks = tuple(
            shield.Track(draw(st.floats(-8.0, 80.0)), draw(st.floats(0.0, 14.0)), 0.5, 0.5, 4.5, m)
            for m in range(draw(st.integers(0, 2)))
        )
        lanes.append(Lane(i, draw(st.floats(5.0, 15.0)), draw(st.just(INF) | st.floats(0.0, 120.0)), tracks))
        pos += length + draw(st.floats(0.0, 15.0))
    front = draw(
        st.none()
        | st.builds(FrontVehicle, st.floats(3.0, 60.0), st.floats(0.0, 14.0), st.just(0.2), st.just(0.2))
    )
    return Scene(ego, tuple(zones), tuple(lanes), front)


@settings(max_examples=O.n_examples(25), deadline=None, suppress_health_check=list(HealthCheck))
@given(pss_scenes())
def test_every_state_reached_through_psa_jerks_keeps_a_verified_action(scene):
    """DESIGN.md: a run that entered its states through PSA jerks keeps a verified emergency
    action for at least 1,000 steps of emergency_action's own choices, whatever the drift."""
    assume(shield.is_safe_state(scene))
    k, reasons = follow(scene)
    assert k == -1, (k, reasons[-3:])


def test_without_the_continuation_the_drift_states_fail(monkeypatch):
    """The deliberately broken shield (no continuation) loses the verified action on the drift
    states: the tests above can fail."""
    monkeypatch.setattr(verifier, "_continue_within_drift", lambda prep: None)
    assert all(not shield.emergency_action(sc).verified for sc in DRIFT)


def test_the_continuation_refuses_margins_below_the_floor():
    """A state 2e-9 s below the headway threshold is no drift: the fallback, unverified."""
    sc = leave_scene(6.0, -4.0, 18.0, -2e-9)
    assert not shield.is_safe_state(sc)
    assert not shield.emergency_action(sc).verified
    sc = stop_scene(9.0, -1.0, -2e-9)
    assert not shield.emergency_action(sc).verified


def test_a_looser_floor_would_accept_a_state_below_it(monkeypatch):
    """The floor is what refuses it (a broken floor of 1e-8 accepts the state above)."""
    monkeypatch.setattr(verifier, "DRIFT_FLOOR", 1e-8)
    sc = leave_scene(6.0, -4.0, 18.0, -2e-9)
    assert shield.emergency_action(sc).verified
