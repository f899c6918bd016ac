"""The emergency search's oracle and scenes, shared by ``test_emergency_search.py`` (10,000
generated boundary scenes), ``test_float_drift.py`` (states on the thresholds, closed loops) and
``test_emergency_mutation.py`` (a recorded, mutation-sized set of them).

``brute_force`` is the definition of ``emergency_action`` (DESIGN.md, "Maneuvers, PSS, PSA" and
"Float drift"): the scan of ``emergency_candidates`` in order, candidate by candidate, with no
certificate and no split: the first PSA jerk; when there is none, the first jerk the float-drift
continuation accepts; when there is none either, the fallback. The scenes come from seeded
generators (``random.Random``), not Hypothesis.
"""

from __future__ import annotations

import math
import random
from dataclasses import replace

import shield
from shield import Config, Ego, FrontVehicle, Lane, Scene, Track, Zone, verifier
from shield.dynamics import run
from shield.verifier import _maneuver, _time_to_reach

INF = math.inf
CFG = Config()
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


def search_cost(scene: Scene, cfg: Config) -> tuple[int, int]:
    """What ``emergency_action(scene, cfg)`` costs its grid searches (the PSA search and the
    drift continuation's, summed): (predicate calls, i.e. PSA checks for the first; probes, the
    grid jerks whose step and maneuvers were computed). Deterministic: no timing."""
    counts: list[tuple[int, int]] = []
    first = verifier._GridSearch.first

    def counted(self: verifier._GridSearch, accept, alternatives):  # type: ignore[no-untyped-def]
        got = first(self, accept, alternatives)
        counts.append((self.evaluations, self.probes))
        return got

    verifier._GridSearch.first = counted  # type: ignore[method-assign]
    try:
        verifier.emergency_action(scene, cfg)
    finally:
        verifier._GridSearch.first = first  # type: ignore[method-assign]
    return sum(c[0] for c in counts), sum(c[1] for c in counts)


def cost_bound(recorded: int) -> int:
    """The most a recorded cost (``search_cost``'s either count, measured on the unmutated
    search) may become: a quarter's slack, room for a re-tuned split heuristic, below
    what the weakened certificates and estimates of ``emergency_cost_scenes.json`` cost."""
    return recorded + recorded // 4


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


# ---- states on the drift continuation's thresholds (test_float_drift.py)


def leave_scene(v: float, a: float, exit_: float, delta: float, cfg: Config = CFG) -> Scene:
    """The ego inside a zone whose ghost arrives ``sg_t + delta`` s after the leave clears it."""
    tc = _time_to_reach(_maneuver(v, a, ((cfg.j_emg, INF),), cfg, 0.0, 0.0), exit_)
    vis = (tc + cfg.sg_t + delta) * 10.0
    return Scene(Ego(v, a), (Zone(-1.0, exit_, 0),), (Lane(0, 10.0, vis, ()),))


def stop_scene(v: float, a: float, delta: float, cfg: Config = CFG) -> Scene:
    """A zone whose entry lies ``sg_d + delta`` m beyond the emergency stop's end."""
    d = shield.kinematics.stopping_distance(v, a, cfg)
    enter = d + cfg.sg_d + delta
    return Scene(Ego(v, a), (Zone(enter, enter + 5.0, 0),), (Lane(0, 10.0, 0.0, ()),))


def front_scene(v: float, a: float, delta: float, cfg: Config = CFG) -> Scene:
    """A standing car ahead, ``sg_d + delta`` m beyond the emergency stop's end."""
    d = shield.kinematics.stopping_distance(v, a, cfg)
    return Scene(
        Ego(v, a), (), (), FrontVehicle(d + cfg.sg_d + delta + verifier.POSITION_SLACK, 0.0, 0.0, 0.0)
    )


def drift_scenes(n: int, seed: int) -> list[Scene]:
    """States on the leave headway threshold that are PSS while +j_emg is not PSA."""
    rng = random.Random(seed)
    out: list[Scene] = []
    while len(out) < n:
        v, a, exit_ = rng.uniform(0, 14), rng.uniform(-8, 2), rng.uniform(0.5, 40)
        for delta in (1e-16, 1e-15, 1e-14):
            sc = leave_scene(v, a, exit_, delta)
            only_leave = Config(actions=(CFG.j_emg,))
            if shield.is_safe_state(sc) and CFG.j_emg not in shield.safe_actions(sc, only_leave):
                out.append(sc)
                break
    return out


def on_threshold(build) -> Scene:
    """The PSS state closest to the threshold: ``build(delta)`` for the smallest ``delta`` in
    1e-16 * 2^k that comes out PSS in floats."""
    delta = 1e-16
    while not shield.is_safe_state(build(delta)):
        delta *= 2.0
        assert delta < 1e-6, "no PSS state near the threshold"
    return build(delta)
