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
import math
import random
from dataclasses import replace
from pathlib import Path

import pytest

from shield import Config, Ego, FrontVehicle, Lane, Scene, Track, Zone, verifier
from shield.dynamics import run

INF = math.inf
CHUNKS = 20
PER_CHUNK = 500  # 20 x 500 = 10,000 scenes
CONFIGS = (
    Config(),
    Config(j_emg=1.0),
    Config(j_emg=0.3),
    Config(j_emg=2.345, dt=0.2),
    Config(j_emg=0.5, dt=0.5, a_min=-6.0, a_max=1.5, v_max=12.0),
    Config(j_emg=1.5, actions=(-1.5, 0.0, 1.5), front_b_max=6.0),
)
WEIGHTS = (1, 4, 6, 3, 4, 3)  # most scenes on the smaller grids: the scan is the test's cost
DELTAS = (0.0, 1e-15, -1e-15, 1e-12, -1e-12, 1e-9, -1e-9, 1e-6, -1e-6, 1e-3, -1e-3)


def brute_force(scene: Scene, cfg: Config) -> tuple[float, bool, str]:
    """The definition, candidate by candidate: (jerk, verified, how it was found)."""
    prep = verifier._prepare(scene, cfg)
    cands = verifier.emergency_candidates(cfg)
    for j in cands:
        if verifier._evaluate(prep, j, explain=False).safe:
            return j, True, "PSA"
    held = verifier._held_maneuvers(prep)
    if held:
        for j in cands:
            name = verifier._continued_by(prep, held, j)
            if name is not None:
                return j, True, name
    fb = verifier._fallback(prep)
    return fb.jerk, fb.verified, "fallback"


def random_scene(rng: random.Random, cfg: Config) -> Scene:
    kind = rng.random()
    if kind < 0.3:  # hard braking at low speed: stands in the step, or the leave dips
        ego = Ego(rng.uniform(0.0, 3.0), rng.uniform(cfg.a_min, cfg.a_min / 3.0))
    elif kind < 0.4:
        ego = Ego(0.0, 0.0)
    elif kind < 0.5:
        ego = Ego(cfg.v_max, rng.uniform(0.0, cfg.a_max))
    else:
        ego = Ego(rng.uniform(0.0, cfg.v_max), rng.uniform(cfg.a_min, cfg.a_max))
    zones, lanes = [], []
    for i in range(rng.choice((0, 1, 1, 2, 2, 3))):
        enter = rng.uniform(-4.0, 40.0)
        zones.append(Zone(enter, enter + rng.uniform(1.0, 12.0), i, 4.0))
        tracks = []
        for _ in range(rng.choice((0, 0, 1, 2))):
            d = rng.uniform(-3.0, 80.0)
            v = rng.uniform(0.0, 12.0)
            if rng.random() < 0.5:
                box = (d, d + rng.uniform(0.0, 3.0), v, v + rng.uniform(0.0, 2.0))
                tracks.append(Track.from_bounds(*box, 4.5))
            else:
                tracks.append(Track(d, v, rng.uniform(0.0, 0.5), rng.uniform(0.0, 1.0), 4.5))
        vis = INF if rng.random() < 0.2 else rng.uniform(-2.0, 90.0)
        lanes.append(Lane(i, rng.uniform(5.0, 15.0), vis, tuple(tracks)))
    front = None
    if rng.random() < 0.5:
        gap, v = rng.uniform(0.0, 60.0), rng.uniform(0.0, 12.0)
        front = FrontVehicle.from_bounds(gap, gap + 1.0, v, v + 1.0)
    return Scene(ego, tuple(zones), tuple(lanes), front)


def _shift_zone(scene: Scene, index: int, by: float) -> Scene:
    zones = list(scene.zones)
    z = zones[index]
    zones[index] = replace(z, enter=z.enter + by, exit=z.exit + by)
    return replace(scene, zones=tuple(zones))


def _set_arrival(scene: Scene, index: int, t_arr: float) -> Scene:
    """The lane of zone ``index`` emptied, its ghost arriving at ``t_arr`` [s]."""
    lanes = list(scene.lanes)
    k = next(i for i, ln in enumerate(lanes) if ln.id == scene.zones[index].lane)
    lanes[k] = replace(lanes[k], visible_until=t_arr * lanes[k].v_max, tracks=())
    return replace(scene, lanes=tuple(lanes))


def _shift_front(scene: Scene, by: float) -> Scene:
    assert scene.front is not None and scene.front.bounds is not None
    g0, g1, v0, v1 = scene.front.bounds
    return replace(scene, front=FrontVehicle.from_bounds(g0 + by, g1 + by, v0, v1))


def on_boundary(rng: random.Random, scene: Scene, cfg: Config) -> Scene:
    """``scene`` moved so that one margin at one grid jerk (or of the state itself) sits
    ``delta`` from its threshold."""
    delta = rng.choice(DELTAS)
    j0 = rng.choice(verifier.emergency_candidates(cfg))
    state = rng.random() < 0.2  # the current state's margins (the drift continuation's)
    ego = scene.ego
    if state:
        s1, v1, a1, t1, step = 0.0, ego.v, ego.a, 0.0, []
    else:
        step: list = []  # type: ignore[no-redef]
        s1, v1, a1 = run(ego.v, ego.a, j0, cfg.dt, cfg, step)
        t1 = cfg.dt
    ahead = [i for i, z in enumerate(scene.zones) if z.exit > s1 and z.exit > 0.0]
    kind = rng.choice(("stop", "leave", "front", "step"))
    if kind == "stop" and ahead:
        near = min(ahead, key=lambda i: scene.zones[i].enter)
        margin = scene.zones[near].enter - s1 - verifier.stopping_distance(v1, a1, cfg)
        return _shift_zone(scene, near, cfg.sg_d + delta - margin)
    if kind == "leave" and ahead:
        i = rng.choice(ahead)
        leave = verifier._maneuver(v1, a1, ((cfg.j_emg, INF),), cfg, t1, s1)
        t_clear = verifier._time_to_reach(leave, scene.zones[i].exit)
        if t_clear < INF:
            return _set_arrival(scene, i, t_clear + cfg.sg_t + delta)
    if kind == "front" and scene.front is not None:
        prep = verifier._prepare(scene, cfg)
        segs = step + verifier._maneuver(v1, a1, ((-cfg.j_emg, INF),), cfg, t1, s1)
        assert prep.front is not None
        gap = verifier._front_gap(segs, prep.front, cfg, cfg.sg_d, True, 1e-9)[0]
        if math.isfinite(gap):
            return _shift_front(scene, cfg.sg_d + delta - gap)
    passed = [i for i, z in enumerate(scene.zones) if 0.0 < z.exit <= s1]
    if kind == "step" and passed and not state:
        i = rng.choice(passed)
        t_out = min(verifier._time_to_reach(step, scene.zones[i].exit), cfg.dt)
        return _set_arrival(scene, i, t_out + cfg.sg_t + delta)
    return scene


def boundary_scenes(seed: int, n: int) -> list[tuple[Scene, Config]]:
    rng = random.Random(seed)
    out = []
    while len(out) < n:
        cfg = rng.choices(CONFIGS, WEIGHTS)[0]
        scene = random_scene(rng, cfg)
        for _ in range(rng.choice((0, 1, 1, 2))):
            scene = on_boundary(rng, scene, cfg)
        try:
            verifier._prepare(scene, cfg)
        except Exception:  # a move that leaves the admissible ranges: draw again
            continue
        out.append((scene, cfg))
    return out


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
