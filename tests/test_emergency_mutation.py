"""A mutation-sized oracle for the emergency search and the float-drift continuation.

``tests/test_emergency_search.py`` meets ``emergency_action`` with the brute-force scan of the grid
(``emergency_oracle.brute_force``, DESIGN.md "Maneuvers, PSS, PSA" and "Float drift") on 10,000
generated boundary scenes, and ``tests/test_float_drift.py`` follows drift states for 1,000 steps:
3-4 minutes per mutant under mutmut, too slow for ``make mutation``. Here the same oracle runs on a
fixed, recorded set of scenes (``emergency_mutation_scenes.json``): each was picked, by running the
mutants of the search in-process (``proofs/mutation/lab.py``; proofs/README.md, "Mutation
testing"), as the first scene of the pool (the drift states below, the benchmark's costliest
scenes, then ``boundary_scenes(1000 + c, 500)``) that kills some mutant (for two survivors of that
pool, a later boundary scene), so that together they reach the search's certificates, its splits
and crossings, the fallback and both drift continuations. A second test keeps the search within
issue 13's worst-case budget of 40 PSA checks on them (the certificates do work, not only the
final check), and a third holds the continuation to its definition by construction, not through
the verifier's own ``_continued_by``: states built on a threshold (``emergency_oracle``'s
builders) that are PSS within ``DRIFT_FLOOR`` continue verified, the successor being PSA within
the floor by the 50-digit oracle (``psa_oracle.oracle_psa``), and states built 2e-9 below it do not.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import emergency_oracle as EO
import pytest
from psa_oracle import oracle_psa

import shield
from shield import Config, FrontVehicle, Scene, verifier

DATA = json.loads((Path(__file__).parent / "emergency_mutation_scenes.json").read_text())
RECORDED = [
    (case["label"], Scene.from_dict(case["scene"]), Config.from_dict(case["config"]))
    for case in DATA["scenes"]
]
INF = math.inf
BUDGET = 40  # issue 13: PSA checks of the search on its worst scene
COSTS = json.loads((Path(__file__).parent / "emergency_cost_scenes.json").read_text())


def test_emergency_action_is_the_scan_of_the_grid_on_the_recorded_scenes() -> None:
    kinds: dict[str, int] = {}
    for label, scene, cfg in RECORDED:
        want_j, want_verified, how = EO.brute_force(scene, cfg)
        ea = verifier.emergency_action(scene, cfg)
        assert (ea.jerk, ea.verified) == (want_j, want_verified), (label, how)
        assert (ea.reason == "PSA") == (how == "PSA"), (label, ea.reason, how)
        end = how if how != "fallback" else ("leave" if ea.jerk > 0.0 else "brake") + " fallback"
        kinds[end] = kinds.get(end, 0) + 1
    # the set reaches every way an emergency call can end (so that it cannot rot into one kind)
    assert set(kinds) == {"PSA", "stop", "leave", "brake fallback", "leave fallback"}, kinds


def test_the_search_stays_within_its_budget_on_the_recorded_scenes(monkeypatch: pytest.MonkeyPatch) -> None:
    """The certificates decide the skipped candidates: a certificate weakened on the safe side
    (the answers unchanged) makes the search check jerk after jerk."""
    counts: list[int] = []
    first = verifier._GridSearch.first

    def counted(self: verifier._GridSearch, accept: Callable[[float], bool], alts: object) -> float | None:
        got = first(self, accept, alts)  # type: ignore[arg-type]
        counts.append(self.evaluations)
        return got

    monkeypatch.setattr(verifier._GridSearch, "first", counted)
    for label, scene, cfg in RECORDED:
        if label not in DATA["budgeted"]:
            continue
        counts.clear()
        verifier.emergency_action(scene, cfg)
        assert sum(counts) <= BUDGET, (label, counts)


@pytest.mark.parametrize("case", COSTS["scenes"], ids=[c["label"] for c in COSTS["scenes"]])
def test_the_search_costs_no_more_than_recorded_on_the_cost_scenes(case: dict[str, object]) -> None:
    """Deterministic cost, no timing: on each scene of ``emergency_cost_scenes.json`` the grid
    searches make no more PSA checks and compute no more probes than ``cost_bound`` of the counts
    recorded there (measured on this search; the budget above bounds only the checks, and only on
    two scenes). A certificate that certifies less or a split estimate that is lost leaves the
    answers alone but costs more: the mutants recorded beside each scene (weakened leave
    certificate, a cruise's clearing estimate made ``inf``, a stand test that splits at the wrong
    place) cost 2.5 to 24 times the bound there (in checks or in probes). ``b1004:474`` costs 0
    checks and 4 probes: both sides of the grid excluded as a whole by a certificate read on
    their two ends, no jerk checked."""
    scene, cfg = Scene.from_dict(case["scene"]), Config.from_dict(case["config"])  # type: ignore[arg-type]
    evaluations, probes = EO.search_cost(scene, cfg)
    assert evaluations <= EO.cost_bound(case["evaluations"]), (case["label"], evaluations)  # type: ignore[arg-type]
    assert probes <= EO.cost_bound(case["probes"]), (case["label"], probes)  # type: ignore[arg-type]


CFG = Config()


def _within_floor(cfg: Config) -> Config:
    """``cfg`` with both thresholds lowered by the continuation's floor (and the oracle's own
    error, far below it): PSA under it is PSA within the floor."""
    return replace(
        cfg, sg_d=cfg.sg_d - 1.5 * verifier.DRIFT_FLOOR, sg_t=cfg.sg_t - 1.5 * verifier.DRIFT_FLOOR
    )


# name: (the state, whether DESIGN.md's continuation must give a verified action there)
BUILT: dict[str, tuple[Callable[[], Scene], bool]] = {
    "leave_tight": (lambda: EO.on_threshold(lambda d: EO.leave_scene(6.0, -4.0, 18.0, d)), True),
    "leave_from_braking": (lambda: EO.on_threshold(lambda d: EO.leave_scene(3.0, -8.0, 9.0, d)), True),
    "stop_tight": (lambda: EO.on_threshold(lambda d: EO.stop_scene(9.0, -1.0, d)), True),
    "stop_accelerating": (lambda: EO.on_threshold(lambda d: EO.stop_scene(12.0, 2.0, d)), True),
    "front_tight": (lambda: EO.on_threshold(lambda d: EO.front_scene(9.0, 1.0, d)), True),
    "drift0": (lambda: EO.drift_scenes(1, seed=5)[0], True),
    "drift0_with_front": (
        lambda: replace(EO.drift_scenes(1, seed=5)[0], front=FrontVehicle.from_bounds(60.0, 61.0, 8.0, 9.0)),
        True,
    ),
    "leave_below_floor": (lambda: EO.leave_scene(6.0, -4.0, 18.0, -2e-9), False),
    "stop_below_floor": (lambda: EO.stop_scene(9.0, -1.0, -2e-9), False),
}


@pytest.mark.parametrize("name", list(BUILT))
def test_states_built_on_a_threshold_continue_as_defined(name: str) -> None:
    build, verified = BUILT[name]
    scene = build()
    assert shield.is_safe_state(scene, CFG) is verified
    ea = verifier.emergency_action(scene, CFG)
    assert ea.verified is verified, ea
    if verified:
        assert ea.reason == "PSA" or "float drift: continued the" in ea.reason, ea
        assert oracle_psa(scene, ea.jerk, _within_floor(CFG))[0], ea


def _leave_margin(scene: Scene) -> float:
    """The emergency leave's headway margin [s] of ``scene``'s one zone, as the continuation
    computes it for this state."""
    prep = verifier._prepare(scene, CFG)
    margins = verifier._leave_margins(prep, (0.0, scene.ego.v, scene.ego.a, 0.0), [], None)
    assert margins is not None
    return margins.zones[0]


def test_a_margin_exactly_the_floor_below_its_threshold_has_held() -> None:
    """DESIGN.md: "no more than 1e-9 below its threshold": a headway margin of exactly
    ``sg_t - DRIFT_FLOOR`` has held (and the continuation goes on from it), one ulp less has not.
    The state: the leave clears the zone 1.5 m ahead, the ghost's visibility put (by an ulp
    search, recorded) where the recomputed margin is that float exactly."""
    at = EO.leave_scene(6.0, 0.0, 1.5, -verifier.DRIFT_FLOOR)
    at = replace(at, lanes=(replace(at.lanes[0], visible_until=7.478844868679137),))
    below = replace(at, lanes=(replace(at.lanes[0], visible_until=math.nextafter(7.478844868679137, 0.0)),))
    assert _leave_margin(at) == CFG.sg_t - verifier.DRIFT_FLOOR > _leave_margin(below)
    assert [h.name for h in verifier._held_maneuvers(verifier._prepare(at, CFG))] == ["leave"]
    assert verifier._held_maneuvers(verifier._prepare(below, CFG)) == []
    ea = verifier.emergency_action(at, CFG)
    assert ea.verified and "float drift" in ea.reason, ea
    assert oracle_psa(at, ea.jerk, _within_floor(CFG))[0]
    assert not verifier.emergency_action(below, CFG).verified


def test_the_first_leave_certificate_holds_on_its_band_edge() -> None:
    """``_GridSearch._leave_fails``'s first certificate at the edge of its band: over the jerks
    [-5, 0] (the leave from -5 dips to a standstill, the one from 0 does not, so there is no
    upper envelope: this certificate alone decides, and no front vehicle) the zone ahead is
    cleared no sooner than ``t`` (``_clearing_time_lower`` from the interval's highest state
    after the step), so every member's headway is at most ``t_arr - t``. Where that bound equals
    the need less the band exactly, the leave fails at every member (each headway is below the
    need by the band) and the certificate says so (the comparison is closed, as the check's own
    ``headway > need`` is open); one ulp of need less, it does not certify. The need is the float
    next to ``sg_t`` where the equality is exact (searched below, a few ulps)."""
    scene = Scene(shield.Ego(0.8, -1.0), (shield.Zone(5.0, 10.0, 0),), (shield.Lane(0, 10.0, 36.913, ()),))
    prep = verifier._prepare(scene, CFG)
    search = verifier._GridSearch(prep)
    A, B = search.probe(-5.0), search.probe(0.0)
    assert verifier._first_stand(A.leave()) is not None and verifier._first_stand(B.leave()) is None
    assert search._leave_upper(A, B) is None and prep.front is None
    bounds = search._prefix_bounds(A, B)
    assert bounds is not None
    _, s_hi, v_hi, _, _ = bounds
    (z,) = prep.zones
    assert s_hi < z.exit  # never left in the step
    t = verifier.dn(CFG.dt + verifier._clearing_time_lower(verifier.dn(z.exit - s_hi), v_hi, CFG))
    edge = z.t_arr - t
    assert abs(edge - CFG.sg_t) < 1e-3  # the scene puts the bound near the real need
    need = edge + verifier._band(z.t_arr, t)
    for _ in range(8):  # the float need whose band's lower edge is the bound exactly
        if need - verifier._band(z.t_arr, t) == edge:
            break
        need = math.nextafter(need, INF if need - verifier._band(z.t_arr, t) < edge else -INF)
    assert need - verifier._band(z.t_arr, t) == edge
    # sound at the edge: every member's certified clearing time leaves a headway below the need
    for j in verifier._grid_sides(CFG)[0]:
        assert z.t_arr - search.probe(j).clear(z) < need, j

    def alt(n: float) -> verifier._Alternative:
        return verifier._Alternative("leave", lambda _: n, lambda _: n, CFG.sg_d)

    assert search._leave_fails(A, B, s_hi, v_hi, [z], alt(need))
    assert not search._leave_fails(A, B, s_hi, v_hi, [z], alt(math.nextafter(need, -INF)))


def _at(segs: list[verifier.Segment], t: float) -> float:
    """Position [m] at time ``t`` [s] on a trajectory's segments (its last position once it
    ends standing)."""
    for sg in segs:
        if sg.t0 <= t <= sg.t1:
            return sg.position(t)
    return verifier._end(segs)


# ego states that brake into a standstill (the step's, or the leave's dip after it) and go again
_STAND_AND_GO = [(0.8, -1.0), (0.3, -2.0), (0.05, -0.5), (1.2, -6.0), (0.02, -1.0), (0.01, -0.2)]


def test_the_envelopes_of_a_family_that_stands_and_goes_again_bound_every_member() -> None:
    """The certificates read a family of grid jerks ``[ja, jb]`` through envelopes (proofs/
    monotone.py): ``_lower`` must lie at or below every member's trajectory at every instant
    and ``_prefix_bounds``' step envelope at or above every member's step. Checked on members
    spread over the family (every 20th grid jerk and its ends) on a 0.02 s time grid, for egos
    that stand and go again: the step family (where every member stands and goes again in the
    step) and the leave's front family (``n`` whole steps of +j_emg, then -j_emg) with the
    highest member's leave as the go reference (which may never stand)."""
    checked = {"step": 0, "leave": 0, "no go reference": 0}
    for cfg in (CFG, Config(j_emg=1.0)):
        J, dt = cfg.j_emg, cfg.dt
        ts = [k * 0.02 for k in range(int((3 * dt + 2.0) / 0.02))]
        sides = (verifier._grid_sides(cfg)[0][::-1], verifier._grid_sides(cfg)[1])  # each ascending
        for v, a in _STAND_AND_GO:
            search = verifier._GridSearch(verifier._prepare(Scene(shield.Ego(v, a), (), ()), cfg))
            for grid in sides:
                last = len(grid) - 1
                for lo, hi in ((0, last), (0, last // 2), (3 * last // 4, last)):
                    A, B = search.probe(grid[lo]), search.probe(grid[hi])
                    members = [search.probe(j) for j in (*grid[lo:hi:20], grid[hi])]
                    bounds = search._prefix_bounds(A, B)
                    if bounds is not None and bounds[4]:
                        checked["step"] += 1
                        lower = search._lower(A.step, B.step, A.j, ())
                        for t in (x for x in ts if x <= dt):
                            for m in members:
                                at = _at(m.step, t)
                                assert _at(lower, t) <= at + 1e-9 and at <= _at(bounds[3], t) + 1e-9, (
                                    v,
                                    a,
                                    m.j,
                                    t,
                                )
                    for n in (0, 2):
                        lower = search._lower(A.leave_front(n), B.leave(), A.j, ((J, dt + n * dt), (-J, INF)))
                        if lower is A.leave_front(n):
                            continue  # no standstill followed by a move: the lowest member itself
                        checked["leave"] += 1
                        checked["no go reference"] += verifier._first_stand(B.leave()) is None
                        for t in ts:
                            for m in members:
                                assert _at(lower, t) <= _at(m.leave_front(n), t) + 1e-9, (v, a, n, m.j, t)
    assert min(checked.values()) > 0, checked  # each kind of family is reached


def test_the_step_certificate_computes_each_exit_time_once_per_interval(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Deterministic cost of ``_GridSearch._step_fails``: the time the step's upper envelope
    leaves a zone is one number per interval, shared by the alternatives (``_excluded`` passes
    them one dict): every ``_time_to_reach`` made inside the certificate is stored there, none
    is made twice. The scene: the ego at 10 m/s leaves the zone it is in during the step at
    every jerk (the ghost far), and cannot stop short of the next one, so the stop alternative
    is certified failing and the leave's reads the same zone again."""
    scene = Scene(
        shield.Ego(10.0, 0.0),
        (shield.Zone(-2.0, 1.0, 0), shield.Zone(5.0, 10.0, 1)),
        (shield.Lane(0, 10.0, 400.0, ()), shield.Lane(1, 10.0, 400.0, ())),
    )
    calls = {"inside": False, "n": 0}
    dicts: list[dict[int, float]] = []
    step_fails, time_to_reach = verifier._GridSearch._step_fails, verifier._time_to_reach

    def counted_reach(segs: list[verifier.Segment], target: float) -> float:
        calls["n"] += calls["inside"]
        return time_to_reach(segs, target)

    def counted(self: verifier._GridSearch, passed, upper, alt, out):  # type: ignore[no-untyped-def]
        if all(d is not out for d in dicts):
            dicts.append(out)
        calls["inside"] = True
        try:
            return step_fails(self, passed, upper, alt, out)
        finally:
            calls["inside"] = False

    monkeypatch.setattr(verifier, "_time_to_reach", counted_reach)
    monkeypatch.setattr(verifier._GridSearch, "_step_fails", counted)
    verifier.emergency_action(scene, CFG)
    reads = sum(len(d) for d in dicts)
    assert reads > 0 and len(dicts) > 0
    assert calls["n"] == reads, (calls["n"], reads)
