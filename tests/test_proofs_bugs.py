"""Regression tests: the counterexamples found while proving shield/ (proofs/README.md,
"Findings"), each fixed in shield 2f6b1b6. Each test states the contract it broke."""

from __future__ import annotations

import math

from proofs import model as M
from shield import check, emergency_action, safe_actions, verifier
from shield.dynamics import run
from shield.types import Config, Ego, FrontVehicle, Lane, Scene, Track, Zone

INF = math.inf


def test_subnormal_speed_never_moves_backwards():
    """run(5e-324, -8, -5, 0.3): first_positive_root's p0/q underflows to 0, the standstill
    event is missed and the free phase integrates a negative speed: s = -0.36 m."""
    cfg = Config()
    for v, a, j in ((5e-324, -8.0, -5.0), (5e-324, -2.0, -1.5), (1.5e-323, -8.0, -5.0), (0.0, 5e-324, -4.0)):
        s, _, _ = run(v, a, j, cfg.dt, cfg)
        assert s >= 0.0, (v, a, j, s)
    s, _, _ = run(5e-324, -8.0, -5.0, INF, cfg)
    assert s == s, "NaN distance for an infinite-duration stop"


def test_subnormal_speed_psa_matches_standstill():
    """A car at v = 5e-324 is standing; the verdicts must be those of v = 0. With the zone
    0.3 m ahead (< sg_d) and a vehicle arriving before the ego could clear it, v = 0 has no
    PSA jerk, but v = 5e-324 gets all three actions PSA (predicted s(dt) = -0.36 m)."""
    cfg = Config()

    def scene(v: float, front: bool) -> Scene:
        if front:
            return Scene(Ego(v, -8.0), (), (), FrontVehicle(0.3, 0.0, 0.0, 0.0))
        return Scene(
            Ego(v, -8.0), (Zone(0.3, 5.0, "L"),), (Lane("L", 10.0, INF, (Track(10.0, 5.0, 0.0, 0.0),)),)
        )

    for front in (False, True):
        assert safe_actions(scene(5e-324, front), cfg) == safe_actions(scene(0.0, front), cfg)


def test_fallback_never_commits_into_the_front_vehicle():
    """emergency_action commits to +j_emg (no PSA jerk) because the leave's front gap is
    reported as 0.058 m > 0, but the true minimum gap to the worst-case front vehicle under
    that leave maneuver is -0.686 m at t = 1.09 s."""
    cfg = Config(front_b_max=1.0)
    scene = Scene(
        Ego(9.59, -2.26),
        (Zone(-1.0, 1.73, "L"),),
        (Lane("L", 10.0, INF, (Track(5.67, 8.0, 0.0, 0.0),)),),
        FrontVehicle(0.48, 8.07, 0.0, 0.0),
    )
    ea = emergency_action(scene, cfg)
    assert not ea.verified
    if ea.jerk != cfg.j_emg:
        return  # braking: the contract holds
    prep = verifier._prepare(scene, cfg)
    leave = verifier._maneuver(9.59, -2.26, ((cfg.j_emg, INF),), cfg, 0.0, 0.0)
    n = math.ceil(verifier.up(verifier._time_to_reach(leave, 1.73) / cfg.dt))
    segs = verifier._maneuver(9.59, -2.26, ((cfg.j_emg, n * cfg.dt), (-cfg.j_emg, INF)), cfg, 0.0, 0.0)
    gap_lo, v_lo = prep.front
    true_min = min(
        float(M.front_position(gap_lo, v_lo, cfg.front_b_max, t)) - seg.position(t)
        for seg in segs
        if seg.t1 < INF
        for t in (seg.t0 + (seg.t1 - seg.t0) * i / 400 for i in range(401))
    )
    assert true_min > 0.0, f"committed to leaving, true minimum gap {true_min:.3f} m"


def test_reported_front_gap_is_a_lower_bound():
    """check(...).stop.front_gap is documented as a lower bound on the smallest gap; once a
    node falls to sg_d the branch and bound stops refining and reports a node value instead."""
    cfg = Config(dt=1.0, j_emg=2.0, a_min=-4.0, a_max=1.0, v_max=11.0, front_b_max=3.0)
    v = check(Scene(Ego(11.0, 0.0), (), (), FrontVehicle(0.0, 12.0, 0.0, 0.0)), -2.0, cfg)
    # true minimum of the gap over the stop (computed densely): about -1.83 m near t = 3 s
    assert v.stop.front_gap is not None and v.stop.front_gap <= -1.8
