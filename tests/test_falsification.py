"""Closed-loop falsification of the shield (DESIGN.md "Soundness", items 1-3).

Every campaign here runs on the tests' own world integration (``tests/world.py``): the other
vehicles are never moved by shield's kinematics; the ego moves by ``shield.ego_trajectory``
(the contract makes it the world's dynamics). The engine is ``shield.testing.falsify`` (the same one
``python -m shield fuzz`` runs). Campaigns are seeded and sized by scene counts, so they are
deterministic.

The last part keeps deliberately broken shields as tests: each variant is made by
monkeypatching shield internals (or telling the shield a wrong config) and the campaign must
find a counterexample within its budget.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import oracles as O
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from world import ReferenceWorld

import shield
import shield.verifier as verifier
from shield.strategies import configs, configured_scenes, scenes
from shield.testing import falsify as F

WORLD = ReferenceWorld()
HORIZON = 8.0  # [s] per run (the CLI's campaign runs 12 s)
SCALE = O.n_examples(100) / 100  # 1 in the gate; > 1 in make fuzz (deeper campaigns)


def scaled(n: int) -> int:
    return max(1, int(n * SCALE))


def _report(name: str, result: F.CampaignResult) -> None:
    print(f"\n[{name}]\n{result.stats.summary()}")
    for c in result.counterexamples[:3]:
        print(json.dumps(c.to_dict())[:4000])


def _assert_clean(result: F.CampaignResult) -> None:
    if result.counterexamples:
        first = result.counterexamples[0]
        pytest.fail(
            f"{len(result.counterexamples)} failing runs; first: {first.kind}: {first.detail}\n"
            f"scene (jerk {first.jerk}): {json.dumps(first.scene.to_dict())}\n"
            f"replay: shield.testing.falsify.replay({first.seed}, {first.index})"
        )


# ---------------------------------------------------------------------------------------
# The worlds themselves: both integrations agree with a brute-force integration.


def _euler(
    x: float, v: float, cap: float, profile: list[tuple[float, float]], t0: float, t1: float, n: int = 60_000
):
    h = (t1 - t0) / n
    xs, ts = [x], [t0]
    for i in range(n):
        t = t0 + i * h
        a = profile[0][1]
        for ts_, a_ in profile:
            if ts_ <= t + 0.5 * h:
                a = a_
        v_new = min(max(v + a * h, 0.0), cap)
        x += 0.5 * (v + v_new) * h
        v = v_new
        xs.append(x)
        ts.append(t + h)
    return np.array(ts), np.array(xs), v


@pytest.mark.parametrize("world", [F.ExactWorld(), ReferenceWorld()], ids=["exact", "reference"])
def test_world_motion_matches_brute_force_integration(world: F.World) -> None:
    rng = np.random.default_rng(5)
    for _ in range(12):
        cap = float(rng.uniform(3, 15))
        v0 = float(rng.uniform(0, cap))
        t0, t1 = 1.0, 1.0 + float(rng.uniform(0.2, 3.0))
        profile = [(t0, float(rng.uniform(-8, 3)))]
        for ts in sorted(rng.uniform(t0, t1, 3)):
            profile.append((float(ts), float(rng.uniform(-8, 3))))
        m = world.drive(0.0, v0, cap, profile, t0, t1)
        ts, xs, v_end = _euler(0.0, v0, cap, profile, t0, t1)
        for t, x in zip(ts[::1500], xs[::1500], strict=False):
            assert m.position(float(t)) == pytest.approx(x, abs=2e-4)
        assert m.speed(t1) == pytest.approx(v_end, abs=2e-4)
        level = 0.5 * float(xs[-1])
        if level > 0:
            t_cross = float(ts[np.argmax(xs >= level)])
            assert world.first_reach(m, level) == pytest.approx(t_cross, abs=1e-4)


def test_worlds_agree_on_gaps_and_crossings() -> None:
    rng = np.random.default_rng(11)
    cfg = shield.DEFAULT_CONFIG
    exact = F.ExactWorld()
    for _ in range(40):
        ego = shield.Ego(float(rng.uniform(0, 14)), float(rng.uniform(-8, 2)))
        jerk = float(rng.uniform(-6, 6))
        es = F.EgoStep(2.0, 10.0, shield.ego_trajectory(ego, [jerk], cfg.dt, cfg))
        profile = [
            (2.0, float(rng.uniform(-10, 2))),
            (2.0 + float(rng.uniform(0, 0.3)), float(rng.uniform(-10, 2))),
        ]
        x0 = 10.0 + float(rng.uniform(0, 5))
        v0 = float(rng.uniform(0, 14))
        g1, t1 = exact.min_gap(exact.drive(x0, v0, math.inf, profile, 2.0, 2.0 + cfg.dt), es)
        g2, t2 = WORLD.min_gap(WORLD.drive(x0, v0, math.inf, profile, 2.0, 2.0 + cfg.dt), es)
        assert g1 == pytest.approx(g2, abs=1e-7)
        level = 10.0 + 0.5 * (es.position(es.t1) - 10.0)
        if es.position(es.t1) > 10.0:
            assert exact.ego_first_reach(es, level) == pytest.approx(
                WORLD.ego_first_reach(es, level), abs=1e-9
            )


def test_world_obeys_the_assumptions_H() -> None:
    """The adversary stays inside H: cross traffic never accelerates harder than other_a_max nor
    beyond its cap, the front vehicle never brakes harder than front_b_max."""
    seen = {"cross": 0, "front": 0}

    class Checking(ReferenceWorld):
        def drive(self, x0, v0, v_cap, profile, t0, t1):  # type: ignore[no-untyped-def]
            m = super().drive(x0, v0, v_cap, profile, t0, t1)
            if math.isinf(v_cap):
                seen["front"] += 1
                assert min(a for _, a in profile) >= -self.cfg.front_b_max - 1e-12
            else:
                seen["cross"] += 1
                assert max(a for _, a in profile) <= self.cfg.other_a_max + 1e-12
                assert m.speed(t1) <= v_cap + 1e-9
            return m

    for index in range(25):
        case = F.make_case(3, index)
        world = Checking()
        world.cfg = case.setup.config if case.setup is not None else shield.DEFAULT_CONFIG  # type: ignore[attr-defined]
        F.run_case(case, world)
    assert seen["cross"] > 100 and seen["front"] > 20


def test_box_observations_are_consistent() -> None:
    """Mode "box": every new box contains the truth and lies inside the set the previous box
    can reach in one step under H (computed here independently)."""
    rng = np.random.default_rng(8)
    cfg = shield.DEFAULT_CONFIG
    dt, A, b = cfg.dt, cfg.other_a_max, cfg.front_b_max
    for _ in range(300):
        d_lo = float(rng.uniform(-5, 60))
        box = (d_lo, d_lo + float(rng.uniform(0, 3)), float(rng.uniform(0, 5)), 0.0)
        box = (box[0], box[1], box[2], box[2] + float(rng.uniform(0, 4)))
        lane_v_max = float(rng.uniform(3, 15))
        cap = max(lane_v_max, box[3])
        # a true state reachable from the box: any admissible motion
        v0 = float(rng.uniform(box[2], box[3]))
        x0 = -float(rng.uniform(box[0], box[1]))
        m = WORLD.drive(x0, v0, cap, [(0.0, float(rng.uniform(-20, A)))], 0.0, dt)
        vh = F._Veh(
            F.VehicleTruth(0, x0, v0, 4.0, True, F.MaxAccel(), cap), m.position(dt), m.speed(dt), True
        )
        new = F._advance_track_box(box, vh, lane_v_max, cfg, rng)
        d_true, v_true = -m.position(dt), m.speed(dt)
        assert new[0] <= d_true <= new[1] and new[2] <= v_true <= new[3]
        # reach: d >= d_lo - (distance at full acceleration from v_hi), v <= min(cap, v_hi + A dt)
        t_cap = min(dt, (cap - box[3]) / A)
        far = box[3] * t_cap + 0.5 * A * t_cap**2 + cap * (dt - t_cap)
        assert new[0] >= box[0] - far - 1e-9 and new[1] <= box[1] + 1e-9
        assert new[3] <= min(cap, box[3] + A * dt) + 1e-9 or new[3] == v_true
        # the front vehicle, absolute coordinates
        fbox = (10.0, 10.0 + float(rng.uniform(0, 2)), float(rng.uniform(0, 10)), 0.0)
        fbox = (fbox[0], fbox[1], fbox[2], fbox[2] + float(rng.uniform(0, 3)))
        u0 = float(rng.uniform(fbox[2], fbox[3]))
        fm = WORLD.drive(
            float(rng.uniform(fbox[0], fbox[1])), u0, math.inf, [(0.0, float(rng.uniform(-b, 2)))], 0.0, dt
        )
        newf = F._advance_front_box(fbox, cfg, rng, fm.position(dt), fm.speed(dt))
        assert newf[0] <= fm.position(dt) <= newf[1] and newf[2] <= fm.speed(dt) <= newf[3]
        slowest = fbox[2] ** 2 / (2 * b) if fbox[2] < b * dt else fbox[2] * dt - 0.5 * b * dt * dt
        assert newf[0] >= fbox[0] + slowest - 1e-9 and newf[2] >= max(0.0, fbox[2] - b * dt) - 1e-9


# ---------------------------------------------------------------------------------------
# Closed-loop campaigns on the real shield.


def test_closed_loop_random_scenes() -> None:
    """Random scenes, true states in the k-sigma boxes (often at the worst corner), adversarial
    traffic, exact and consistent-box re-observations: no collision, every margin kept, a
    verified emergency action after every PSA step."""
    result = F.run_campaign(
        2021, max_scenes=scaled(150), kinds=(("random", 1.0),), world=WORLD, horizon=HORIZON
    )
    _report("random scenes", result)
    assert result.stats.scenes >= 90 and result.stats.decisions >= 2000
    _assert_clean(result)


def test_closed_loop_default_config() -> None:
    """The paper's configuration, exact and box observations."""
    result = F.run_campaign(
        7,
        max_scenes=scaled(80),
        kinds=(("random", 0.5), ("boundary", 0.5)),
        config=shield.DEFAULT_CONFIG,
        world=WORLD,
        horizon=HORIZON,
    )
    _report("default config", result)
    assert result.stats.scenes >= 50
    _assert_clean(result)


def test_closed_loop_on_the_decision_boundary() -> None:
    """Scenes bisected onto the shield's own decision boundary (+1 cm), the world at the worst
    case there, vehicles driven from the corners of their boxes."""
    result = F.run_campaign(
        4242, max_scenes=scaled(120), kinds=(("boundary", 1.0),), world=WORLD, horizon=HORIZON
    )
    _report("boundary scenes", result)
    assert result.stats.boundary_scenes >= 100
    _assert_clean(result)


def test_boundary_scenes_are_on_the_boundary() -> None:
    """The bisection really finds the boundary: 1 cm back, the action is not PSA any more."""
    rng = np.random.default_rng(99)
    cfg = shield.DEFAULT_CONFIG
    found = 0
    for _ in range(60):
        scene = F.random_scene(rng, cfg)
        for knob in F.knobs_of(scene, cfg):
            for jerk in cfg.actions:
                lam = F.bisect_boundary(scene, knob, jerk, cfg)
                if lam is None:
                    continue
                found += 1
                on = F.apply_knob(scene, knob, lam + F.BOUNDARY_SLACK, cfg)
                off = F.apply_knob(scene, knob, lam - F.BOUNDARY_SLACK, cfg)
                assert jerk in shield.safe_actions(on, cfg)
                assert jerk not in shield.safe_actions(off, cfg)
        if found >= 25:
            break
    assert found >= 25


def _front_boundaries(seed: int, n: int) -> list[tuple[shield.Scene, tuple[str, int | None], float, float]]:
    rng = np.random.default_rng(seed)
    cfg = shield.DEFAULT_CONFIG
    out = []
    while len(out) < n:
        scene = F.random_scene(rng, cfg, front_prob=1.0)
        for jerk in cfg.actions:
            lam = F.bisect_boundary(scene, ("front", None), jerk, cfg, tol=1e-7)
            if lam is not None:
                out.append((scene, ("front", None), jerk, lam))
    return out


def test_fast_and_explained_verdicts_agree_just_past_the_front_boundary() -> None:
    cfg = shield.DEFAULT_CONFIG
    bad = []
    for scene, knob, jerk, lam in _front_boundaries(5, 12):
        s2 = F.apply_knob(scene, knob, lam + 1e-3, cfg)
        if (jerk in shield.safe_actions(s2, cfg)) != shield.check(s2, jerk, cfg).safe:
            bad.append((jerk, s2.to_dict()))
    assert not bad, json.dumps(bad[0])


def test_fast_and_explained_verdicts_agree_beyond_the_front_tolerance() -> None:
    """1.5 cm past the boundary (beyond FRONT_TOLERANCE) safe_actions and check agree."""
    cfg = shield.DEFAULT_CONFIG
    for scene, knob, jerk, lam in _front_boundaries(5, 12):
        s2 = F.apply_knob(scene, knob, lam + 0.015, cfg)
        assert jerk in shield.safe_actions(s2, cfg) and shield.check(s2, jerk, cfg).safe


def test_noisy_reobservation() -> None:
    """Fresh perception noise at every step (the truth stays in every box, but a new box need
    not lie inside what the last one could reach): collisions may only begin during unverified
    steps, never during a verified one. The interference is counted."""
    result = F.run_campaign(
        77,
        max_scenes=scaled(90),
        kinds=(("noisy", 1.0),),
        config=shield.DEFAULT_CONFIG,
        world=WORLD,
        horizon=HORIZON,
    )
    s = result.stats
    _report("noisy re-observation", result)
    print(
        f"interference: {s.noisy_unverified_steps} unverified steps of {s.noisy_decisions}; "
        f"collisions {s.noisy_collisions}, after verified steps {s.noisy_collisions_after_verified}"
    )
    assert s.noisy_runs >= 55
    assert s.noisy_collisions_after_verified == 0
    _assert_clean(result)


@settings(
    max_examples=scaled(40),
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(
    cs=configured_scenes(
        configs(dt=st.sampled_from([0.1, 0.3]), k=st.sampled_from([0.0, 1.0, 3.0])), max_zones=2
    ),
    seed=st.integers(0, 2**16),
    mode=st.sampled_from(["exact", "box"]),
)
def test_closed_loop_from_hypothesis_scenes(
    cs: tuple[shield.Config, shield.Scene], seed: int, mode: str
) -> None:
    """The strategies feed the same closed loop (shrinking gives small counterexamples)."""
    config, scene = cs
    rng = np.random.default_rng(seed)
    setup = F.setup_from_scene(scene, config, rng, corner_prob=0.7, horizon=6.0)
    r = F.run_setup(setup, mode=mode, rng=rng, world=WORLD, horizon=6.0)
    assert not r.violations, [v.to_dict() for v in r.violations]


def test_zones_cleared_before_the_run_are_not_checked() -> None:
    """Harness regression (found by the Hypothesis closed loop): a zone the ego has cleared
    (exit <= 0) with a vehicle standing at its entry is no violation."""
    scene = shield.Scene(
        shield.Ego(0.0, 0.0),
        (shield.Zone(-1.0, 0.0, 0),),
        (shield.Lane(0, 1.0, math.inf, (shield.Track(0.0, 0.0, 0.0, 0.0),)),),
    )
    for sg_t in (0.0, 0.5):
        cfg = replace(shield.DEFAULT_CONFIG, sg_t=sg_t)
        r = F.run_setup(F.setup_from_scene(scene, cfg, np.random.default_rng(0)), world=WORLD, horizon=3.0)
        assert not r.discarded and not r.violations


@settings(
    max_examples=scaled(60),
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(scenes(max_zones=2))
def test_pss_states_have_a_verified_emergency_action(scene: shield.Scene) -> None:
    """Soundness item 2 directly: from any PSS state the emergency action is verified."""
    if shield.is_safe_state(scene):
        assert shield.emergency_action(scene).verified


def test_counterexample_record_round_trips() -> None:
    """A counterexample is a loadable scene plus everything needed to replay it."""
    drop_sg_t = lambda c: replace(c, sg_t=0.0)  # noqa: E731
    kw = {"kinds": (("boundary", 1.0),), "shield_config": drop_sg_t}
    res = F.run_campaign(1, max_scenes=scaled(60), world=WORLD, stop_at_first=True, **kw)  # type: ignore[arg-type]
    cex = res.first
    assert cex is not None
    data = json.loads(json.dumps(cex.to_dict()))
    scene = shield.Scene.from_dict(data["scene"])
    assert scene == cex.scene
    scfg = shield.Config.from_dict(data["shield_config"])
    assert scfg.sg_t == 0.0
    if cex.verified:
        assert cex.jerk in shield.safe_actions(scene, replace(scfg, actions=(cex.jerk,)))
    _, again = F.replay(data["seed"], data["index"], world=WORLD, **kw)  # type: ignore[arg-type]
    assert [s.jerk for s in again.steps] == data["jerks"]
    assert again.violations[0].kind == data["kind"] or any(v.kind == data["kind"] for v in again.violations)


def test_unverified_emergency_counterexample_points_at_the_psa_step(monkeypatch: pytest.MonkeyPatch) -> None:
    """For an unverified emergency the counterexample is the PSA step that led there: its jerk
    is PSA in its scene, and the state after has no PSA jerk."""
    orig = verifier.stopping_distance
    monkeypatch.setattr(verifier, "stopping_distance", lambda v, a, c: 0.8 * orig(v, a, c))
    res = F.run_campaign(2029, max_scenes=60, kinds=(("boundary", 1.0),), world=WORLD, stop_at_first=True)
    cex = next((c for c in res.counterexamples if c.kind == "unverified_emergency"), None)
    if cex is None:
        pytest.skip("this campaign found another kind of counterexample first")
    assert cex.after is not None and cex.verified
    cfg = cex.shield_config
    assert cex.jerk in shield.safe_actions(cex.scene, replace(cfg, actions=(cex.jerk,)))
    assert not shield.emergency_action(cex.after, cfg).verified
    assert not shield.safe_actions(cex.after, cfg)


# ---------------------------------------------------------------------------------------
# Deliberately broken shields: the campaign must catch each one.

_orig_stopping_distance = verifier.stopping_distance
_orig_perception_box = verifier.perception_box
_orig_earliest_arrival = verifier.earliest_arrival


def _front_gap_at_standstill_only(  # type: ignore[no-untyped-def]
    segments, front, config, required, thorough, tolerance=None, verdict_only=False
):
    """Broken: the gap to the worst-case front vehicle compared only once both stand."""
    gap_lo, v_lo = front
    moving = [s for s in segments if s.t1 > s.t0 and not (s.v0 == 0.0 and s.a0 == 0.0 and s.j == 0.0)]
    last = (moving or segments)[-1]
    if math.isinf(last.t1):
        return -math.inf, math.inf
    return gap_lo + v_lo * v_lo / (2.0 * config.front_b_max) - last.position(last.t1), last.t1


def _with_front(rng: np.random.Generator, config: shield.Config) -> shield.Scene:
    return F.random_scene(rng, config, front_prob=1.0)


# A simulator whose front vehicles brake more gently than the ego can: there the smallest gap
# comes before either car stands (with the default front_b_max = 10 > |a_min| = 8 the gap is
# concave while both move, so checking the start and the standstill would be enough).
GENTLE_FRONT = {"config": replace(shield.DEFAULT_CONFIG, front_b_max=4.0), "scene_fn": _with_front}

BROKEN: dict[str, tuple[tuple[str, object] | None, object, dict[str, object]]] = {
    # (attribute of shield.verifier to patch and its replacement, or a wrong config for the
    # shield, and the campaign's knobs)
    "stopping_distance_0.8x": (
        ("stopping_distance", lambda v, a, c: 0.8 * _orig_stopping_distance(v, a, c)),
        None,
        {},
    ),
    "k_lowered": (None, lambda c: replace(c, k=c.k / 3.0), {}),
    "sg_t_dropped": (None, lambda c: replace(c, sg_t=0.0), {}),
    "sg_d_dropped": (None, lambda c: replace(c, sg_d=0.0), {}),
    "sign_flipped_track_offset": (
        ("perception_box", lambda d, v, sd, sv, k: (d + k * sd, *_orig_perception_box(d, v, sd, sv, k)[1:])),
        None,
        {},
    ),
    "sign_flipped_front_braking": (
        ("front_position", lambda g, v, b, t: g + v * t + 0.5 * b * t * t),
        None,
        {},
    ),
    "front_gap_at_standstill_only": (("_front_gap", _front_gap_at_standstill_only), None, GENTLE_FRONT),
    "ghost_ignored": (("ghost_arrival", lambda vis, v_max: math.inf), None, {}),
    "other_acceleration_ignored": (
        ("earliest_arrival", lambda d, v, cap, a: _orig_earliest_arrival(d, max(v, 1e-3), max(v, 1e-3), a)),
        None,
        {},
    ),
}


@pytest.mark.parametrize("variant", sorted(BROKEN))
def test_broken_shield_is_caught(variant: str, monkeypatch: pytest.MonkeyPatch) -> None:
    patch, wrong_config, knobs = BROKEN[variant]
    if patch is not None:
        monkeypatch.setattr(verifier, patch[0], patch[1])
    result = F.run_campaign(
        2029,
        max_scenes=150,
        kinds=(("random", 0.3), ("boundary", 0.7)),
        shield_config=wrong_config,  # type: ignore[arg-type]
        world=WORLD,
        stop_at_first=True,
        horizon=HORIZON,
        **knobs,  # type: ignore[arg-type]
    )
    first = result.first
    assert first is not None, f"the campaign missed the broken variant {variant}: {result.stats.summary()}"
    print(f"\n[{variant}] caught after {result.stats.scenes} scenes: {first.kind}: {first.detail}")
