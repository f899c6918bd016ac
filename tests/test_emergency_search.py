"""The emergency search against the brute-force grid (DESIGN.md, "Maneuvers, PSS, PSA").

``emergency_action`` must give the answer of scanning ``emergency_candidates`` in order: the
first PSA jerk (``verified``, reason "PSA"); when there is none, the first jerk the float-drift
continuation accepts (the scan of ``_continued_by``); when there is none either, the fallback.
The search skips most candidates by certificates over intervals of jerks (``verifier._GridSearch``,
``proofs/monotone.py``); here it meets the scan on 10,000 scenes built on and near the decision
boundaries: a margin of the step, the stop (zone and front), the leave (headway and front) or of
the current state (the drift continuation's) put within 0 to 1e-3 of its threshold at a random
grid jerk, with ego states that stand during the step, dip to a standstill in the leave, start at
rest or at the speed limit, grids of 31 to 1,001 jerks and other step lengths. A deliberately
broken search (a certificate that takes the leave to be an up-set in the jerk) is caught.

The scenes come from a seeded generator (``random.Random``), not Hypothesis: 10,000 scenes with a
brute-force scan each, in the gate's budget (measured: README, "Measured figures").
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import pytest
from emergency_oracle import boundary_scenes, brute_force

from shield import Config, FrontVehicle, Scene, verifier

CHUNKS = 20
PER_CHUNK = 500  # 20 x 500 = 10,000 scenes


@pytest.mark.parametrize("chunk", range(CHUNKS))
def test_emergency_action_is_the_scan_of_the_grid(chunk: int) -> None:
    kinds: dict[str, int] = {}
    for scene, cfg in boundary_scenes(1000 + chunk, PER_CHUNK):
        want_j, want_verified, how = brute_force(scene, cfg)
        ea = verifier.emergency_action(scene, cfg)
        assert (ea.jerk, ea.verified) == (want_j, want_verified), (scene, cfg, how)
        assert (ea.reason == "PSA") == (how == "PSA")
        kinds[how] = kinds.get(how, 0) + 1
    # the chunk reaches every way an emergency call can end, but the rare continuation
    assert kinds.get("PSA", 0) > 50 and kinds.get("fallback", 0) > 50, kinds


WORST = json.loads((Path(__file__).parent / "emergency_worst_scenes.json").read_text())


@pytest.mark.parametrize("case", WORST["scenes"], ids=lambda c: f"bench{c['index']}")
def test_the_benchmarks_costliest_scenes_are_the_scan_of_the_grid(case: dict[str, object]) -> None:
    """The scenes of ``benchmarks/bench_emergency.py`` that cost the most before and after the
    search split at the margins' crossings (where the search is deepest) against the grid."""
    cfg = Config.from_dict(WORST["config"])
    scene = Scene.from_dict(case["scene"])
    want_j, want_verified, how = brute_force(scene, cfg)
    ea = verifier.emergency_action(scene, cfg)
    assert (ea.jerk, ea.verified) == (want_j, want_verified), how
    assert (ea.reason == "PSA") == (how == "PSA")


def test_the_scenes_reach_the_continuation_and_both_sides() -> None:
    """The generator's boundary scenes include continued drift states and answers on both
    sides of 0, deep in the grid (so the search is tested where it skips most)."""
    found = {"drift": 0, "neg": 0, "pos": 0, "deep": 0}
    for scene, cfg in boundary_scenes(7, 1000):
        j, verified, how = brute_force(scene, cfg)
        found["drift"] += how in ("stop", "leave")
        if how == "PSA":
            found["neg" if j <= 0 else "pos"] += 1
            found["deep"] += abs(j) >= 0.5 * cfg.j_emg
    assert all(n >= 3 for n in found.values()), found


def test_a_search_that_takes_the_leave_for_an_up_set_is_caught(monkeypatch: pytest.MonkeyPatch) -> None:
    """Broken: the leave certified to fail on a whole interval when it fails at the interval's
    top jerk (what holds for the leave's headways alone, not with a front vehicle, whose check
    flips along the grid as the number of whole +j_emg steps changes)."""
    original = verifier._GridSearch._leave_fails

    def up_set(self, A, B, s_hi, v_hi, never, alt):  # type: ignore[no-untyped-def]
        return not verifier._evaluate(self.prep, B.j, explain=True).leave.feasible or original(
            self, A, B, s_hi, v_hi, never, alt
        )

    monkeypatch.setattr(verifier._GridSearch, "_leave_fails", up_set)
    wrong = 0
    for scene, cfg in boundary_scenes(11, 3000):
        if scene.front is None:
            continue
        want = brute_force(scene, cfg)[:2]
        ea = verifier.emergency_action(scene, cfg)
        wrong += (ea.jerk, ea.verified) != want
        if wrong:
            break
    assert wrong > 0


def _standing_scenes(seed: int, n: int) -> list[tuple[Scene, Config]]:
    """Boundary scenes whose ego stands (``stands_under_braking``): at rest at the stop line."""
    return [(s, c) for s, c in boundary_scenes(seed, n) if verifier.stands_under_braking(s.ego.v, s.ego.a)]


def test_a_standing_ego_has_its_braking_side_decided_by_one_verdict() -> None:
    """Every jerk <= 0 gives a standing ego the same step, so the search decides that side of
    the grid with one verdict (at 0), where the certificates' bands left ties to a scan of
    every candidate (236 PSA checks on a scene of 1,000 boundary scenes before). Its answer is
    the scan's on the same scenes."""
    scenes = _standing_scenes(1000, 1000)
    assert len(scenes) >= 50, len(scenes)
    for scene, cfg in scenes:
        prep = verifier._prepare(scene, cfg)
        braking: list[float] = []

        def psa(j: float, prep: verifier._Prepared = prep, seen: list[float] = braking) -> bool:
            if j <= 0.0:
                seen.append(j)
            return verifier._evaluate(prep, j, explain=False).safe

        verifier._GridSearch(prep).first(psa, verifier._psa_alternatives(cfg))
        assert braking == [0.0], (scene, cfg, len(braking))
        ea = verifier.emergency_action(scene, cfg)
        assert (ea.jerk, ea.verified) == brute_force(scene, cfg)[:2]


def test_a_search_that_takes_a_moving_ego_for_standing_is_caught(monkeypatch: pytest.MonkeyPatch) -> None:
    """Broken: the braking side decided by its first verdict for every ego (a moving ego's
    braking jerks stop it at different points): the scan of the grid tells it apart."""
    monkeypatch.setattr(verifier, "stands_under_braking", lambda v, a: True)
    wrong = 0
    for scene, cfg in boundary_scenes(1000, 1000):
        ea = verifier.emergency_action(scene, cfg)
        wrong += (ea.jerk, ea.verified) != brute_force(scene, cfg)[:2]
        if wrong:
            break
    assert wrong > 0


def _front_at(scenes: list[tuple[Scene, Config]], offsets: tuple[float, ...]) -> list[tuple[Scene, Config]]:
    """The scenes with a front vehicle, its gap lower bound put at ``sg_d + offset``."""
    out = []
    for i, (scene, cfg) in enumerate(scenes):
        if scene.front is None or scene.front.bounds is None:
            continue
        g0, g1, v0, v1 = scene.front.bounds
        lo = cfg.sg_d + offsets[i % len(offsets)]
        out.append((replace(scene, front=FrontVehicle.from_bounds(lo, lo + (g1 - g0), v0, v1)), cfg))
    return out


def test_a_front_vehicle_within_sg_d_now_leaves_no_psa_jerk_to_search() -> None:
    """``gap_lo <= sg_d`` now: no jerk is PSA (``front.within_sg_d_now``), and emergency_action
    goes to the continuation or the fallback without one PSA check; the brute-force scan of the
    grid finds no PSA jerk either, and the answer is the scan's."""
    scenes = _front_at(boundary_scenes(3000, 600), (0.0, -1e-15, -1e-9, -1e-3, -0.5, -3.0))
    assert len(scenes) >= 200, len(scenes)
    original = verifier._evaluate
    calls = [0]

    def counting(*a, **k):  # type: ignore[no-untyped-def]
        calls[0] += 1
        return original(*a, **k)

    for scene, cfg in scenes:
        calls[0] = 0
        verifier._evaluate = counting  # type: ignore[assignment]
        try:
            ea = verifier.emergency_action(scene, cfg)
        finally:
            verifier._evaluate = original  # type: ignore[assignment]
        want_j, want_verified, how = brute_force(scene, cfg)
        assert how != "PSA", (scene, cfg)
        assert calls[0] == 0 and (ea.jerk, ea.verified) == (want_j, want_verified), (scene, cfg, how)


def test_a_skip_taken_above_sg_d_is_caught(monkeypatch: pytest.MonkeyPatch) -> None:
    """Broken: the search skipped for ``gap_lo <= sg_d + 1e-6``, where a gap just above sg_d
    can still be kept (a standing ego behind a car that drives off): the scan tells it apart."""
    def loose(prep: verifier._Prepared) -> bool:
        return prep.front is not None and prep.front[0] <= prep.config.sg_d + 1e-6

    monkeypatch.setattr(verifier, "_front_within_sg_d", loose)
    wrong = 0
    for scene, cfg in _front_at(boundary_scenes(3000, 600), (1e-7, 5e-7, 1e-6)):
        ea = verifier.emergency_action(scene, cfg)
        wrong += (ea.jerk, ea.verified) != brute_force(scene, cfg)[:2]
        if wrong:
            break
    assert wrong > 0
