"""The batch API (``shield.batch``) against the scalar verifier, row by row.

``safe_action_masks(batch, config)[i]`` must equal ``safe_action_mask(batch.scene(i),
config)`` exactly, on every row. Checked on

* seeded random batches (numpy generation with holes in the zone/track masks, garbage in
  padded slots, exact boxes, lengths, fronts, states at the limits) for the default and for
  non-default configs;
* Hypothesis-drawn lists of scenes (own strategy, and ``shield.strategies`` when present);
* near-boundary scenes: a knob (zone entry, zone exit, front gap, track distance,
  visibility, ego speed or acceleration) is bisected until a verdict flips, then the rows at
  the flip (down to adjacent floats) and around it are checked: there the vectorised path
  must hand the row to the scalar path, or decide it correctly.

Also: padding and masks do not change verdicts; bad rows raise ``ShieldInputError`` naming
the row and the field; the vectorised ego dynamics are ``shield.dynamics.run`` bit for bit;
the fraction of rows that took the scalar path on random batches is printed (``-s``).
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from shield import Config, Ego, FrontVehicle, Lane, Scene, ShieldInputError, Track, Zone
from shield.batch import BatchScenes, safe_action_masks
from shield.batch.dynamics import run as batch_run
from shield.batch.dynamics import step_ego as batch_step
from shield.dynamics import run
from shield.types import validate_scene
from shield.verifier import safe_action_mask

DEFAULT = Config()
OTHER = Config(
    dt=0.2,
    actions=(-9.0, -3.0, -0.5, 0.0, 0.5, 2.0, 7.0),
    j_emg=4.0,
    sg_d=1.0,
    sg_t=0.8,
    k=2.0,
    v_max=20.0,
    a_max=3.0,
    a_min=-6.0,
    other_a_max=2.0,
    front_b_max=7.0,
)


# ----------------------------------------------------------------------------------------
# Generators


def random_batch(
    rng: np.random.Generator, n: int, cfg: Config = DEFAULT, nz: int = 3, nt: int = 3
) -> BatchScenes:
    """A valid batch with varied features; padded slots hold garbage (NaN, inf, huge)."""

    def pick(shape: Any, *choices: tuple[float, Any]) -> np.ndarray:
        """Mix of generators: ``(probability, values)``; the rest from the last entry."""
        out = np.array(choices[-1][1], dtype=float) * np.ones(shape)
        u = rng.random(shape)
        acc = 0.0
        for p, vals in choices[:-1]:
            sel = (u >= acc) & (u < acc + p)
            out = np.where(sel, vals, out)
            acc += p
        return out

    garbage = rng.choice([np.nan, np.inf, -np.inf, -1e300, 0.0, -5.0])
    ego_v = pick(n, (0.1, 0.0), (0.1, cfg.v_max), (1.0, rng.uniform(0, cfg.v_max, n)))
    ego_a = pick(
        n, (0.1, cfg.a_min), (0.1, cfg.a_max), (0.05, 0.0), (1.0, rng.uniform(cfg.a_min, cfg.a_max, n))
    )
    zmask = rng.random((n, nz)) < rng.uniform(0.2, 0.9)
    enter = rng.uniform(-12, 70, (n, nz))
    exit_ = enter + rng.uniform(1, 20, (n, nz))
    lol = pick((n, nz), (0.5, np.nan), (1.0, rng.uniform(2, 12, (n, nz))))
    vmax = rng.uniform(4, 18, (n, nz))
    vis = pick((n, nz), (0.4, np.inf), (0.1, 0.0), (1.0, rng.uniform(-5, 90, (n, nz))))
    tmask = rng.random((n, nz, nt)) < rng.uniform(0.2, 0.8)
    td = rng.uniform(-30, 110, (n, nz, nt))
    tsd = pick((n, nz, nt), (0.3, 0.0), (1.0, rng.uniform(0, 1.0, (n, nz, nt))))
    tsv = pick((n, nz, nt), (0.3, 0.0), (1.0, rng.uniform(0, 1.0, (n, nz, nt))))
    tv = np.maximum(rng.uniform(-1, 18, (n, nz, nt)), -cfg.k * tsv)
    tl = pick((n, nz, nt), (0.5, np.nan), (1.0, rng.uniform(3, 6, (n, nz, nt))))
    box = rng.random((n, nz, nt)) < 0.1
    lo_d = rng.uniform(-20, 90, (n, nz, nt))
    lo_v = rng.uniform(0, 12, (n, nz, nt))
    bounds = np.stack(
        [lo_d, lo_d + rng.uniform(0, 5, lo_d.shape), lo_v, lo_v + rng.uniform(0, 5, lo_v.shape)],
        axis=-1,
    )
    bounds = np.where(box[..., None], bounds, np.nan)
    td = np.where(box, 0.5 * (bounds[..., 0] + bounds[..., 1]), td)
    tv = np.where(box, 0.5 * (bounds[..., 2] + bounds[..., 3]), tv)
    fmask = rng.random(n) < 0.6
    fgap = rng.uniform(-3, 70, n)
    fsd = pick(n, (0.3, 0.0), (1.0, rng.uniform(0, 1, n)))
    fsv = pick(n, (0.3, 0.0), (1.0, rng.uniform(0, 1, n)))
    fv = np.maximum(rng.uniform(-1, 18, n), -cfg.k * fsv)

    def pad(x: np.ndarray, mask: np.ndarray) -> np.ndarray:
        return np.where(mask, x, garbage)

    zm3 = zmask[:, :, None] & tmask
    return BatchScenes(
        ego_v, ego_a, pad(enter, zmask), pad(exit_, zmask), pad(lol, zmask), zmask,
        pad(vmax, zmask), pad(vis, zmask),
        pad(td, zm3), pad(tv, zm3), pad(tsd, zm3), pad(tsv, zm3), pad(tl, zm3), tmask,
        np.where(zm3[..., None], bounds, garbage if not np.isnan(garbage) else np.nan),
        pad(fgap, fmask), pad(fv, fmask), pad(fsd, fmask), pad(fsv, fmask), fmask,
    )  # fmt: skip


def scalar_masks(scenes: list[Scene], cfg: Config) -> np.ndarray:
    return np.array([safe_action_mask(s, cfg) for s in scenes], dtype=bool).reshape(
        len(scenes), len(cfg.actions)
    )


def assert_same(batch: BatchScenes, cfg: Config) -> dict[str, Any]:
    stats: dict[str, Any] = {}
    got = safe_action_masks(batch, cfg, stats=stats)
    ref = scalar_masks(batch.scenes(), cfg)
    bad = np.flatnonzero((got != ref).any(axis=1))
    assert bad.size == 0, (
        f"{bad.size} rows differ, first {bad[0]}: batch {got[bad[0]]} scalar {ref[bad[0]]} "
        f"scene {batch.scene(int(bad[0]))}"
    )
    return stats


# ----------------------------------------------------------------------------------------
# Batch == scalar


@pytest.mark.parametrize("seed", range(4))
def test_random_batches_default_config(seed: int) -> None:
    b = random_batch(np.random.default_rng(seed), 2500)
    stats = assert_same(b, DEFAULT)
    print(f"\nseed {seed}: scalar path for {stats['fallback_rows']}/{stats['rows']} rows")


@pytest.mark.parametrize("seed", range(2))
def test_random_batches_other_config(seed: int) -> None:
    b = random_batch(np.random.default_rng(100 + seed), 1500, OTHER, nz=2, nt=4)
    assert_same(b, OTHER)


def test_fallback_fraction_is_small() -> None:
    """The scalar path is rare on random batches (printed with ``-s``)."""
    b = random_batch(np.random.default_rng(7), 8000)
    stats = assert_same(b, DEFAULT)
    frac = stats["fallback_rows"] / stats["rows"]
    print(
        f"\nscalar-path fraction on random batches: {frac:.5f} of rows "
        f"({stats['fallback_rows']}/{stats['rows']}), "
        f"{stats['fallback_checks']}/{stats['checks']} checks"
    )
    assert frac < 0.01


def test_edge_states() -> None:
    """Standstill, the limiter, accelerations at their bounds, the zone at the bumper,
    ghosts at the zone, vehicles inside zones, fronts at zero gap."""
    rows = []
    tracks = (Track(-1.0, 3.0, 0.1, 0.1, 4.0),)
    fronts = (
        None,
        FrontVehicle(0.0, 0.0, 0.0, 0.0),
        FrontVehicle(4.0, 2.0, 0.0, 0.0),
        FrontVehicle(20.0, 8.0, 0.3, 0.2),
    )
    for v in (0.0, 1e-9, 0.3, 5.0, 14.0 - 1e-12, 14.0):
        for a in (-8.0, -3.0, -1e-12, 0.0, 1e-12, 1.0, 2.0):
            for enter in (-3.0, 0.0, 0.4, 3.0, 12.0, 30.0):
                for front in fronts:
                    for vis in (0.0, 15.0, math.inf):
                        rows.append(
                            Scene(
                                Ego(v, a),
                                (Zone(enter, enter + 6.0, "x", 5.0),),
                                (Lane("x", 12.0, vis, tracks if vis == 15.0 else ()),),
                                front,
                            )
                        )
    assert_same(BatchScenes.from_scenes(rows), DEFAULT)


# Hypothesis: lists of scenes of one shape

_real = st.floats(allow_nan=False, allow_infinity=False, width=64)


@st.composite
def scene_st(draw: Any, cfg: Config = DEFAULT) -> Scene:
    v = draw(st.one_of(st.just(0.0), st.just(cfg.v_max), st.floats(0.0, cfg.v_max)))
    a = draw(st.one_of(st.sampled_from([cfg.a_min, 0.0, cfg.a_max]), st.floats(cfg.a_min, cfg.a_max)))
    nzones = draw(st.integers(0, 2))
    zones, lanes = [], []
    for i in range(nzones):
        enter = draw(st.floats(-10.0, 60.0))
        width = draw(st.floats(0.5, 20.0))
        lol = draw(st.one_of(st.none(), st.floats(1.0, 12.0)))
        zones.append(Zone(enter, enter + width, i, lol))
        tracks = []
        for _ in range(draw(st.integers(0, 2))):
            sv = draw(st.floats(0.0, 1.0))
            tracks.append(
                Track(
                    draw(st.floats(-30.0, 100.0)),
                    draw(st.floats(-cfg.k * sv, 18.0)),
                    draw(st.floats(0.0, 1.0)),
                    sv,
                    draw(st.one_of(st.none(), st.floats(2.0, 6.0))),
                )
            )
        vis = draw(st.one_of(st.just(math.inf), st.floats(-5.0, 90.0)))
        lanes.append(Lane(i, draw(st.floats(3.0, 18.0)), vis, tuple(tracks)))
    front = None
    if draw(st.booleans()):
        sv = draw(st.floats(0.0, 1.0))
        gap, fv = draw(st.floats(-2.0, 60.0)), draw(st.floats(-cfg.k * sv, 18.0))
        front = FrontVehicle(gap, fv, draw(st.floats(0.0, 1.0)), sv)
    return Scene(Ego(v, a), tuple(zones), tuple(lanes), front)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(scene_st(), min_size=1, max_size=12))
def test_hypothesis_scenes(scenes: list[Scene]) -> None:
    b = BatchScenes.from_scenes(scenes)
    got = safe_action_masks(b, DEFAULT)
    assert (got == scalar_masks(scenes, DEFAULT)).all()


def test_shield_strategies_if_present() -> None:
    """Scenes from ``shield.strategies`` (an independent generator), when it exists."""
    strategies = pytest.importorskip("shield.strategies")

    @settings(max_examples=30, deadline=None, suppress_health_check=list(HealthCheck))
    @given(st.lists(strategies.scenes(DEFAULT), min_size=1, max_size=8))
    def check(scenes: list[Scene]) -> None:
        b = BatchScenes.from_scenes(scenes)
        assert (safe_action_masks(b, DEFAULT) == scalar_masks(scenes, DEFAULT)).all()

    check()


# Near-boundary scenes: bisect a knob until a verdict flips, test at the flip.


def _knobs(scene: Scene) -> list[tuple[str, Any, float, float]]:
    """(name, scene(x) builder, lo, hi) for the knobs of ``scene``."""
    out: list[tuple[str, Any, float, float]] = []
    ego = scene.ego
    out.append(("ego.v", lambda x: dataclasses.replace(scene, ego=Ego(x, ego.a)), 0.0, 14.0))
    out.append(("ego.a", lambda x: dataclasses.replace(scene, ego=Ego(ego.v, x)), -8.0, 2.0))
    if scene.front is not None:
        f = scene.front
        out.append(
            ("front.gap", lambda x: dataclasses.replace(scene, front=dataclasses.replace(f, gap=x)), -2, 80)
        )
        out.append(
            ("front.v", lambda x: dataclasses.replace(scene, front=dataclasses.replace(f, v=x)), 0.0, 18.0)
        )
    for zi, z in enumerate(scene.zones):
        width = z.exit - z.enter

        def enter(x: float, zi: int = zi, width: float = width) -> Scene:
            zs = list(scene.zones)
            zs[zi] = dataclasses.replace(zs[zi], enter=x, exit=x + width)
            return dataclasses.replace(scene, zones=tuple(zs))

        def exit_(x: float, zi: int = zi, z: Zone = z) -> Scene:
            zs = list(scene.zones)
            zs[zi] = dataclasses.replace(zs[zi], exit=z.enter + x)
            return dataclasses.replace(scene, zones=tuple(zs))

        out.append((f"zones[{zi}].enter", enter, -15.0, 80.0))
        out.append((f"zones[{zi}].exit", exit_, 1e-3, 30.0))
        lane_i = next(i for i, ln in enumerate(scene.lanes) if ln.id == z.lane)
        lane = scene.lanes[lane_i]

        def vis(x: float, lane_i: int = lane_i, lane: Lane = lane) -> Scene:
            lns = list(scene.lanes)
            lns[lane_i] = dataclasses.replace(lane, visible_until=x)
            return dataclasses.replace(scene, lanes=tuple(lns))

        out.append((f"lanes[{lane_i}].visible_until", vis, -2.0, 120.0))
        for ti in range(len(lane.tracks)):

            def dist(x: float, lane_i: int = lane_i, lane: Lane = lane, ti: int = ti) -> Scene:
                lns = list(scene.lanes)
                trs = list(lane.tracks)
                trs[ti] = dataclasses.replace(trs[ti], d=x)
                lns[lane_i] = dataclasses.replace(lane, tracks=tuple(trs))
                return dataclasses.replace(scene, lanes=tuple(lns))

            out.append((f"lanes[{lane_i}].tracks[{ti}].d", dist, -40.0, 120.0))
    return out


def _flip_rows(scene: Scene, cfg: Config, rng: np.random.Generator, grid: int = 24) -> list[Scene]:
    """For each knob, rows at every verdict flip found on a coarse grid, bisected down to
    adjacent floats, plus neighbours within 1e-9 relative."""
    rows: list[Scene] = []
    for _name, build, lo, hi in _knobs(scene):
        xs = np.linspace(lo, hi, grid)
        masks = []
        for x in xs:
            try:
                masks.append(safe_action_mask(build(float(x)), cfg))
            except ShieldInputError:
                masks.append(None)
        for i in range(grid - 1):
            if masks[i] is None or masks[i + 1] is None or masks[i] == masks[i + 1]:
                continue
            a, b = float(xs[i]), float(xs[i + 1])
            ma = masks[i]
            for _ in range(80):
                mid = 0.5 * (a + b)
                if mid in (a, b):
                    break
                if safe_action_mask(build(mid), cfg) == ma:
                    a = mid
                else:
                    b = mid
            pts = [a, b, math.nextafter(a, -math.inf), math.nextafter(b, math.inf)]
            scale = 1.0 + abs(a)
            pts += list(a + scale * rng.uniform(-1e-9, 1e-9, 4))
            pts += list(a + scale * rng.uniform(-1e-6, 1e-6, 2))
            for p in pts:
                try:
                    s = build(float(p))
                    validate_scene(s, cfg)
                except ShieldInputError:
                    continue
                rows.append(s)
    return rows


def _boundary_rows(seed: int, n_base: int, cfg: Config) -> list[Scene]:
    rng = np.random.default_rng(seed)
    base = random_batch(rng, n_base, cfg, nz=2, nt=2).scenes()
    rows: list[Scene] = []
    for s in base:
        rows.extend(_flip_rows(s, cfg, rng))
    return rows


@pytest.mark.parametrize("seed", range(3))
def test_near_boundary_scenes(seed: int) -> None:
    rows = _boundary_rows(seed, 10, DEFAULT)
    assert len(rows) > 50
    stats = assert_same(BatchScenes.from_scenes(rows, max_tracks=2, max_zones=2), DEFAULT)
    print(
        f"\nnear-boundary seed {seed}: {len(rows)} rows, scalar path for "
        f"{stats['fallback_rows']} rows"
    )


def test_near_boundary_other_config() -> None:
    rows = _boundary_rows(11, 5, OTHER)
    assert rows
    assert_same(BatchScenes.from_scenes(rows), OTHER)


# ----------------------------------------------------------------------------------------
# Padding, masks, round trip


def test_padding_does_not_change_verdicts() -> None:
    rng = np.random.default_rng(3)
    b = random_batch(rng, 600, nz=2, nt=2)
    ref = safe_action_masks(b)
    scenes = b.scenes()
    wide = BatchScenes.from_scenes(scenes, max_tracks=5, max_zones=4)
    assert (safe_action_masks(wide) == ref).all()
    # permute zone slots and track slots, fill the holes with garbage
    perm_z = np.array([1, 0])
    perm_t = np.array([1, 0])
    kw: dict[str, Any] = {}
    for f in dataclasses.fields(b):
        x = getattr(b, f.name)
        if x is None:
            kw[f.name] = None
        elif f.name.startswith("track_"):
            kw[f.name] = x[:, perm_z][:, :, perm_t]
        elif f.name.startswith(("zone_", "lane_")):
            kw[f.name] = x[:, perm_z]
        else:
            kw[f.name] = x
    perm = BatchScenes(**kw)
    assert (safe_action_masks(perm) == ref).all()
    # a row's verdict does not depend on the other rows
    idx = rng.permutation(b.n)
    assert (safe_action_masks(b.take(idx)) == ref[idx]).all()


def test_round_trip() -> None:
    b = random_batch(np.random.default_rng(5), 300)
    scenes = b.scenes()
    b2 = BatchScenes.from_scenes(scenes, max_tracks=b.max_tracks, max_zones=b.max_zones)

    def content(s: Scene) -> Any:  # everything but lane ids (slot indices, holes closed)
        zones = [(z.enter, z.exit, z.length_on_lane) for z in s.zones]
        fed = (s.lane_of(i) for i in range(len(s.zones)))
        lanes = [(ln.v_max, ln.visible_until, ln.tracks) for ln in fed]
        return s.ego, zones, lanes, s.front

    for i in range(b.n):
        assert content(b2.scene(i)) == content(scenes[i])
    scenes2 = b2.scenes()
    assert BatchScenes.from_scenes(scenes2).scenes() == scenes2
    for f in dataclasses.fields(b2):
        b3 = BatchScenes.from_scenes(scenes2, b.max_tracks, b.max_zones)
        x, y = getattr(b2, f.name), getattr(b3, f.name)
        assert (x is None and y is None) or np.array_equal(x, y, equal_nan=True), f.name
    # from_scenes keeps everything a verdict reads (lanes reordered, ids replaced)
    s = Scene(
        Ego(3.0, -1.0),
        (Zone(5.0, 9.0, "b", 4.0), Zone(20.0, 30.0, "a")),
        (
            Lane("a", 10.0, math.inf, (Track(30.0, 5.0, 0.2, 0.1, 4.5),)),
            Lane("b", 12.0, 25.0, (Track.from_bounds(3.0, 4.0, 1.0, 2.0, 4.0), Track(-2.0, 1.0, 0.0, 0.0))),
        ),
        FrontVehicle(12.0, 4.0, 0.1, 0.2),
    )
    got = BatchScenes.from_scenes([s]).scene(0)
    assert got.zones[0].lane == 0 and got.zones[1].lane == 1
    assert got.lanes[0].tracks == s.lanes[1].tracks
    assert got.lanes[1].tracks == s.lanes[0].tracks
    assert got.front == s.front and got.ego == s.ego
    assert safe_action_mask(got) == safe_action_mask(s)


def test_empty_and_trivial() -> None:
    assert safe_action_masks(BatchScenes.from_scenes([])).shape == (0, 3)
    s = Scene(Ego(5.0, 0.0))
    b = BatchScenes.from_scenes([s, s])
    assert (safe_action_masks(b) == np.array([safe_action_mask(s)] * 2)).all()
    # arrays given directly, with no tracks and no front
    b = BatchScenes(
        np.array([5.0]), np.array([0.0]), np.array([[10.0]]), np.array([[15.0]]),
        np.array([[np.nan]]), np.array([[True]]), np.array([[10.0]]), np.array([[np.inf]]),
    )  # fmt: skip
    assert safe_action_masks(b).tolist() == [list(safe_action_mask(b.scene(0)))]


def test_too_many_tracks_raise() -> None:
    tracks = (Track(5, 1, 0.0, 0.0), Track(9, 1, 0.0, 0.0))
    s = Scene(Ego(1.0, 0.0), (Zone(5, 9, 0),), (Lane(0, 10.0, math.inf, tracks),))
    with pytest.raises(ShieldInputError) as e:
        BatchScenes.from_scenes([s, s], max_tracks=1)
    assert e.value.row == 0 and e.value.field == "lanes[0].tracks"


# ----------------------------------------------------------------------------------------
# Bad rows


def _arrays(b: BatchScenes) -> dict[str, Any]:
    out = {}
    for f in dataclasses.fields(b):
        x = getattr(b, f.name)
        out[f.name] = None if x is None else np.array(x)
    return out


def _base() -> dict[str, Any]:
    rows = [
        Scene(
            Ego(5.0, 0.5),
            (Zone(10.0, 16.0, 0, 5.0), Zone(30.0, 40.0, 1)),
            (
                Lane(0, 12.0, 30.0, (Track(20.0, 5.0, 0.2, 0.2, 4.5), Track(40.0, 6.0, 0.1, 0.1))),
                Lane(1, 10.0, math.inf, (Track(25.0, 4.0, 0.3, 0.3),)),
            ),
            FrontVehicle(20.0, 3.0, 0.1, 0.1),
        )
    ] * 6
    return _arrays(BatchScenes.from_scenes(rows))


@pytest.mark.parametrize(
    "name, index, value, field, needs_config",
    [
        ("track_v", (3, 1, 0), np.nan, "lanes[1].tracks[0].v", False),
        ("track_v", (4, 1, 0), -2.0, "lanes[1].tracks[0].v", True),  # v + k sigma_v < 0
        ("track_d", (2, 0, 1), np.inf, "lanes[0].tracks[1].d", False),
        ("track_sigma_d", (5, 0, 0), -0.1, "lanes[0].tracks[0].sigma_d", False),
        ("track_length", (1, 0, 0), 0.0, "lanes[0].tracks[0].length", False),
        ("ego_v", (2,), 14.5, "ego.v", True),
        ("ego_v", (2,), -1.0, "ego.v", False),
        ("ego_a", (3,), -9.0, "ego.a", True),
        ("ego_a", (3,), np.nan, "ego.a", False),
        ("zone_exit", (4, 1), 30.0, "zones[1].exit", False),
        ("zone_enter", (4, 0), np.nan, "zones[0].enter", False),
        ("zone_length_on_lane", (1, 0), -1.0, "zones[0].length_on_lane", False),
        ("lane_visible_until", (2, 1), np.nan, "lanes[1].visible_until", False),
        ("lane_visible_until", (2, 1), -np.inf, "lanes[1].visible_until", False),
        ("lane_v_max", (5, 0), 0.0, "lanes[0].v_max", False),
        ("front_v", (3,), -1.0, "front.v", True),
        ("front_gap", (3,), np.nan, "front.gap", False),
        ("front_sigma_v", (3,), np.inf, "front.sigma_v", False),
    ],
)
def test_bad_rows_raise_with_row_and_field(
    name: str, index: tuple[int, ...], value: float, field: str, needs_config: bool
) -> None:
    arrays = _base()
    arrays[name][index] = value
    # a second bad row later: the first one is reported
    later = list(index)
    later[0] = 5 if index[0] < 5 else index[0]
    if later[0] != index[0]:  # of the same kind (construction-time or config-time)
        if needs_config:
            arrays["ego_v"][later[0]] = 14.5
        else:
            arrays["ego_a"][later[0]] = np.nan
    if needs_config:
        b = BatchScenes(**arrays)
        with pytest.raises(ShieldInputError) as e:
            safe_action_masks(b, DEFAULT)
        # the scalar API names the same field on that row's scene
        with pytest.raises(ShieldInputError) as e2:
            safe_action_mask(b.scene(index[0]), DEFAULT)
        assert e2.value.field == field
    else:
        with pytest.raises(ShieldInputError) as e:
            BatchScenes(**arrays)
    assert e.value.row == index[0]
    assert e.value.field == field
    assert f"row {index[0]}" in str(e.value)


def test_masked_out_garbage_is_not_an_error() -> None:
    arrays = _base()
    arrays["zone_mask"][2, 1] = False
    arrays["zone_enter"][2, 1] = np.nan
    arrays["lane_visible_until"][2, 1] = np.nan
    arrays["track_v"][2, 1, 0] = -np.inf  # in the masked zone
    arrays["track_mask"][3, 0, 1] = False
    arrays["track_d"][3, 0, 1] = np.nan
    arrays["front_mask"][4] = False
    arrays["front_v"][4] = -100.0
    b = BatchScenes(**arrays)
    assert_same(b, DEFAULT)


def test_holes_renumber_fields() -> None:
    """Field names index the row's scene: with zone slot 0 absent, slot 1 is zones[0]."""
    arrays = _base()
    arrays["zone_mask"][1, 0] = False
    arrays["track_v"][1, 1, 0] = np.nan
    with pytest.raises(ShieldInputError) as e:
        BatchScenes(**arrays)
    assert e.value.row == 1 and e.value.field == "lanes[0].tracks[0].v"


@pytest.mark.parametrize(
    "name, value",
    [
        ("ego_v", np.array([True] * 6)),
        ("zone_mask", np.ones((6, 2))),
        ("track_d", np.zeros((6, 3, 2))),
        ("track_v", np.zeros((6, 2, 7))),
        ("ego_a", np.array(["1.0"] * 6)),
        ("lane_visible_until", np.zeros((6, 3))),
    ],
)
def test_bad_arrays_raise(name: str, value: Any) -> None:
    arrays = _base()
    arrays[name] = value
    with pytest.raises(ShieldInputError) as e:
        BatchScenes(**arrays)
    assert e.value.field == name


def test_bad_arguments() -> None:
    b = BatchScenes(**_base())
    with pytest.raises(ShieldInputError):
        safe_action_masks("not a batch")  # type: ignore[arg-type]
    with pytest.raises(ShieldInputError):
        safe_action_masks(b, "config")  # type: ignore[arg-type]


def test_random_corruption_reports_first_bad_row() -> None:
    """Corrupt random cells of random rows; the batch reports the first row the scalar API
    rejects (constructors, then ``validate_scene``), with the scalar's field name."""
    rng = np.random.default_rng(9)
    base = random_batch(rng, 40, nz=2, nt=2)
    names = [
        "ego_v", "ego_a", "zone_enter", "zone_exit", "zone_length_on_lane", "lane_v_max",
        "lane_visible_until", "track_d", "track_v", "track_sigma_d", "track_sigma_v",
        "track_length", "front_gap", "front_v", "front_sigma_d", "front_sigma_v",
    ]  # fmt: skip
    values = [np.nan, np.inf, -np.inf, -1.0, -50.0, 0.0, 100.0]
    for _ in range(60):
        arrays = _arrays(base)
        for _ in range(rng.integers(1, 4)):
            name = names[rng.integers(len(names))]
            arr = arrays[name]
            idx = tuple(rng.integers(s) for s in arr.shape)
            arr[idx] = values[rng.integers(len(values))]
        # the scalar API on the rows in order: building the scenes fails at the first row
        # a constructor rejects; checking them at the first row validate_scene rejects
        first = None
        scenes = []
        for i in range(base.n):
            try:
                one = BatchScenes(**{k: (None if v is None else v[i : i + 1]) for k, v in arrays.items()})
                scenes.append(one.scene(0))
            except ShieldInputError as exc:
                first = (i, exc.field)
                break
        if first is None:
            for i, sc in enumerate(scenes):
                try:
                    validate_scene(sc, DEFAULT)
                except ShieldInputError as exc:
                    first = (i, exc.field)
                    break
        try:
            b = BatchScenes(**arrays)
            safe_action_masks(b, DEFAULT)
            got = None
        except ShieldInputError as exc:
            got = (exc.row, exc.field)
        assert got == first


# ----------------------------------------------------------------------------------------
# Every field rule at its edges, and the container's own argument rules

_NX = math.nextafter
_INF = math.inf
# The contract's ranges (DESIGN.md / the README's "Units, signs and ranges" table), written out
# here by hand, not read from shield.types.FIELDS, so that a rule changed in either validator
# is caught: (array, scene field suffix, lo, hi, kind). "closed": lo <= x <= hi; "or inf": also
# +inf; "positive": 0 < x <= hi, NaN = None.
_RANGES = [
    ("ego_v", "ego.v", 0.0, 1e3, "closed"),
    ("ego_a", "ego.a", -1e3, 1e3, "closed"),
    ("zone_length_on_lane", "zones[0].length_on_lane", 0.0, 1e6, "positive"),
    ("lane_v_max", "lanes[0].v_max", 1e-3, 1e3, "closed"),
    ("lane_visible_until", "lanes[0].visible_until", -1e6, 1e6, "or inf"),
    ("track_d", "lanes[0].tracks[0].d", -1e6, 1e6, "closed"),
    ("track_v", "lanes[0].tracks[0].v", -1e3, 1e3, "closed"),
    ("track_sigma_d", "lanes[0].tracks[0].sigma_d", 0.0, 1e6, "closed"),
    ("track_sigma_v", "lanes[0].tracks[0].sigma_v", 0.0, 1e3, "closed"),
    ("track_length", "lanes[0].tracks[0].length", 0.0, 1e6, "positive"),
    ("front_gap", "front.gap", -1e6, 1e6, "closed"),
    ("front_v", "front.v", -1e3, 1e3, "closed"),
    ("front_sigma_d", "front.sigma_d", 0.0, 1e6, "closed"),
    ("front_sigma_v", "front.sigma_v", 0.0, 1e3, "closed"),
]


def _edge_values(lo: float, hi: float, kind: str) -> list[tuple[float, bool]]:
    """(value, accepted) at and just beyond the edges of a rule (one ulp out), NaN and infs."""
    if kind == "positive":
        return [
            (5e-324, True), (hi, True), (math.nan, True), (0.0, False), (-0.0, False),
            (-5e-324, False), (_NX(hi, _INF), False), (_INF, False), (-_INF, False),
        ]  # fmt: skip
    return [
        (lo, True), (hi, True), (_NX(lo, -_INF), False), (_NX(hi, _INF), False),
        (math.nan, False), (-_INF, False), (_INF, kind == "or inf"),
    ]  # fmt: skip


def _cell(name: str, row: int) -> tuple[int, ...]:
    """The cell of ``name`` that row ``row`` of ``_base()`` reads as the field in ``_RANGES``:
    zone slot 0, its lane's track 0, the front."""
    if name.startswith("track_"):
        return (row, 0, 0)
    if name.startswith(("zone_", "lane_")):
        return (row, 0)
    return (row,)


def _scalar_error(build: Any) -> ShieldInputError | None:
    try:
        build()
    except ShieldInputError as exc:
        return exc
    return None


_EDGE_CASES = [
    (name, field, value, ok)
    for name, field, lo, hi, kind in _RANGES
    for value, ok in _edge_values(lo, hi, kind)
]


@pytest.mark.parametrize("name, field, value, accepted", _EDGE_CASES)
def test_every_field_rule_at_its_edges(name: str, field: str, value: float, accepted: bool) -> None:
    """Each construction-time rule, one ulp inside and outside each edge: the value is
    accepted, or the row is refused naming the field, with the scalar constructor's message."""
    row = 4
    arrays = _base()
    arrays[name][_cell(name, row)] = value
    if accepted:
        b = BatchScenes(**arrays)
        got = getattr(b, name)[_cell(name, row)]
        assert got == value or (math.isnan(value) and math.isnan(got))
        return
    with pytest.raises(ShieldInputError) as e:
        BatchScenes(**arrays)
    assert (e.value.row, e.value.field) == (row, field)
    # the same value in the scalar constructor: the same message
    one = {k: (None if v is None else v[:1]) for k, v in _arrays(BatchScenes(**_base())).items()}
    one[name][_cell(name, 0)] = value
    with pytest.raises(ShieldInputError) as e1:
        BatchScenes(**one)
    assert e1.value.message == e.value.message and e1.value.row == 0


@pytest.mark.parametrize(
    "enter, exit_, accepted",
    [
        (10.0, 10.0, False),  # exit > enter, strictly
        (10.0, _NX(10.0, -_INF), False),
        (10.0, _NX(10.0, _INF), True),
        (-1e6, -1e6 + 1.0, True),  # the closed range [-1e6, 1e6] of both ends
        (_NX(-1e6, -_INF), 0.0, False),
        (0.0, 1e6, True),
        (0.0, _NX(1e6, _INF), False),
        (math.nan, 16.0, False),
        (10.0, math.nan, False),
        (-_INF, 16.0, False),
        (10.0, _INF, False),
    ],
)
def test_zone_ends_at_their_edges(enter: float, exit_: float, accepted: bool) -> None:
    arrays = _base()
    arrays["zone_enter"][3, 1] = enter
    arrays["zone_exit"][3, 1] = exit_
    want = _scalar_error(lambda: Zone(enter, exit_, 1))
    assert (want is None) == accepted  # the scalar constructor agrees with the table
    if accepted:
        BatchScenes(**arrays)
        return
    with pytest.raises(ShieldInputError) as e:
        BatchScenes(**arrays)
    assert want is not None
    field = want.field.replace("zone", "zones[1]")
    assert (e.value.row, e.value.field, e.value.message) == (3, field, want.message)


def _boxed_base() -> dict[str, Any]:
    """``_base()`` with an exact box (d_lo, d_hi, v_lo, v_hi) on track 0 of zone slot 0."""
    arrays = _base()
    bounds = np.full(arrays["track_d"].shape + (4,), math.nan)
    bounds[:, 0, 0] = (18.0, 22.0, 4.0, 6.0)
    arrays["track_bounds"] = bounds
    return arrays


@pytest.mark.parametrize(
    "box, field",
    [
        ((18.0, 18.0, 4.0, 4.0), None),  # a point box
        ((-1e6, 1e6, -1e3, 1e3), None),  # the ranges' edges
        ((-1e6, -1e6, -1e3, 0.0), None),  # v_hi = 0 is allowed (v_hi >= 0)
        ((math.nan,) * 4, None),  # no box: the k-sigma box of (d, v, sigma)
        ((18.0, _NX(18.0, -_INF), 4.0, 6.0), "bounds[1]"),  # d_hi < d_lo
        ((18.0, 22.0, 4.0, _NX(4.0, -_INF)), "bounds[3]"),  # v_hi < v_lo
        ((18.0, 22.0, -1.0, -5e-324), "bounds[3]"),  # v_hi < 0
        ((_NX(-1e6, -_INF), 22.0, 4.0, 6.0), "bounds[0]"),
        ((18.0, _NX(1e6, _INF), 4.0, 6.0), "bounds[1]"),
        ((18.0, 22.0, _NX(-1e3, -_INF), 6.0), "bounds[2]"),
        ((18.0, 22.0, 4.0, _NX(1e3, _INF)), "bounds[3]"),
        ((math.nan, 22.0, 4.0, 6.0), "bounds[0]"),  # a box with a hole is no box
        ((18.0, math.nan, 4.0, 6.0), "bounds[1]"),
        ((18.0, 22.0, math.nan, 6.0), "bounds[2]"),
        ((18.0, 22.0, 4.0, math.nan), "bounds[3]"),
        ((18.0, _INF, 4.0, 6.0), "bounds[1]"),
    ],
)
def test_every_box_rule_at_its_edges(box: tuple[float, ...], field: str | None) -> None:
    arrays = _boxed_base()
    arrays["track_bounds"][2, 0, 0] = box
    if field is None:
        b = BatchScenes(**arrays)
        tr = b.scene(2).lanes[0].tracks[0]
        assert tr.bounds == (None if math.isnan(box[0]) else box)
        return
    with pytest.raises(ShieldInputError) as e:
        BatchScenes(**arrays)
    want = _scalar_error(lambda: Track(20.0, 5.0, 0.0, 0.0, bounds=box))
    assert want is not None and want.field == "track." + field
    assert (e.value.row, e.value.field, e.value.message) == (2, "lanes[0].tracks[0]." + field, want.message)


_C = DEFAULT  # v_max 14, a in [-8, 2], k 3


@pytest.mark.parametrize(
    "name, cell, value, field",
    [
        ("ego_v", (1,), _C.v_max, None),
        ("ego_v", (1,), _NX(_C.v_max, _INF), "ego.v"),
        ("ego_a", (1,), _C.a_min, None),
        ("ego_a", (1,), _NX(_C.a_min, -_INF), "ego.a"),
        ("ego_a", (1,), _C.a_max, None),
        ("ego_a", (1,), _NX(_C.a_max, _INF), "ego.a"),
        # v + k sigma_v >= 0: with sigma_v = 0.5 and k = 3, v = -1.5 exactly is the edge
        ("track_v", (1, 1, 0), -1.5, None),
        ("track_v", (1, 1, 0), _NX(-1.5, -_INF), "lanes[1].tracks[0].v"),
        ("front_v", (1,), -1.5, None),
        ("front_v", (1,), _NX(-1.5, -_INF), "front.v"),
    ],
)
def test_every_config_rule_at_its_edges(
    name: str, cell: tuple[int, ...], value: float, field: str | None
) -> None:
    """The rules ``validate_scene`` adds under a config, at their edges: accepted (the masks
    equal the scalar API's), or the row refused naming the field with the scalar's message."""
    arrays = _base()
    arrays["track_sigma_v"][1, 1, 0] = 0.5
    arrays["front_sigma_v"][1] = 0.5
    arrays[name][cell] = value
    b = BatchScenes(**arrays)
    want = _scalar_error(lambda: safe_action_mask(b.scene(1), _C))
    if field is None:
        assert want is None
        assert_same(b, _C)
        b.validate(_C)
        return
    assert want is not None and want.field == field
    for check in (lambda: safe_action_masks(b, _C), lambda: b.validate(_C)):
        with pytest.raises(ShieldInputError) as e:
            check()
        assert (e.value.row, e.value.field, e.value.message) == (1, field, want.message)


def test_a_box_lifts_the_speed_rule() -> None:
    """A track with an exact box is read by its box: its (d, v, sigma) are not checked against
    ``v + k sigma_v >= 0`` (the scalar API reads it so too); without the box they are."""
    arrays = _boxed_base()
    arrays["track_v"][2, 0, 0] = -5.0  # v + 3 * 0.2 < 0, but the box is (18, 22, 4, 6)
    b = BatchScenes(**arrays)
    assert_same(b, _C)
    arrays["track_bounds"][2, 0, 0] = math.nan
    b = BatchScenes(**arrays)
    with pytest.raises(ShieldInputError) as e:
        safe_action_masks(b, _C)
    assert (e.value.row, e.value.field) == (2, "lanes[0].tracks[0].v")


def test_omitted_arrays_take_their_defaults() -> None:
    """Omitted sigmas are 0 and omitted lengths None (NaN); no tracks, no front: empty."""
    arrays = _base()
    for name in ("track_sigma_d", "track_sigma_v", "track_length"):
        arrays[name] = None
    b = BatchScenes(**arrays)
    shape = arrays["track_d"].shape
    assert b.track_sigma_d is not None and b.track_sigma_v is not None and b.track_length is not None
    assert b.track_sigma_d.shape == b.track_sigma_v.shape == b.track_length.shape == shape
    assert (b.track_sigma_d == 0.0).all() and (b.track_sigma_v == 0.0).all()
    assert np.isnan(b.track_length).all()
    tr = b.scene(0).lanes[0].tracks[0]
    assert (tr.sigma_d, tr.sigma_v, tr.length) == (0.0, 0.0, None)
    arrays = _base()
    for name in ("front_sigma_d", "front_sigma_v"):
        arrays[name] = None
    b = BatchScenes(**arrays)
    front = b.scene(0).front
    assert front is not None and (front.gap, front.v, front.sigma_d, front.sigma_v) == (20.0, 3.0, 0.0, 0.0)
    arrays = _base()
    for name in list(arrays):
        if name.startswith(("track_", "front_")):
            arrays[name] = None
    b = BatchScenes(**arrays)
    assert b.max_tracks == 0 and b.scene(0).front is None and b.scene(0).lanes[0].tracks == ()
    assert b.track_mask is not None and b.track_mask.shape == (6, 2, 0)
    assert b.front_mask is not None and b.front_mask.shape == (6,) and not b.front_mask.any()


@pytest.mark.parametrize(
    "given, field",
    [
        (("track_d", "track_mask"), "track_v"),
        (("track_d", "track_v"), "track_mask"),
        (("front_gap", "front_mask"), "front_v"),
        (("front_gap", "front_v"), "front_mask"),
    ],
)
def test_required_companions(given: tuple[str, str], field: str) -> None:
    """``track_d`` needs ``track_v`` and ``track_mask``; ``front_gap`` needs ``front_v`` and
    ``front_mask``: the missing one is named."""
    arrays = _base()
    group = "track_" if given[0].startswith("track") else "front_"
    for name in list(arrays):
        if name.startswith(group) and name not in given:
            arrays[name] = None
    with pytest.raises(ShieldInputError) as e:
        BatchScenes(**arrays)
    assert e.value.field == field
    assert e.value.message == "required with " + given[0]


@pytest.mark.parametrize(
    "name, value",
    [
        ("track_mask", np.ones((6, 2, 2))),  # not bool
        ("track_mask", np.ones((6, 2, 3), dtype=bool)),  # wrong shape
        ("front_mask", np.ones(6)),
        ("front_mask", np.ones(5, dtype=bool)),
        ("front_v", np.zeros(5)),
        ("track_bounds", np.zeros((6, 2, 2, 3))),
        ("track_sigma_d", np.zeros((6, 2, 3))),
    ],
)
def test_bad_companion_arrays_raise(name: str, value: Any) -> None:
    arrays = _base()
    arrays[name] = value
    with pytest.raises(ShieldInputError) as e:
        BatchScenes(**arrays)
    assert e.value.field == name


def test_the_arrays_are_read_only_copies() -> None:
    """Construction copies every array and makes it read-only: changing the caller's arrays
    afterwards cannot make a validated batch invalid."""
    arrays = _boxed_base()
    b = BatchScenes(**arrays)
    for f in dataclasses.fields(b):
        x = getattr(b, f.name)
        assert isinstance(x, np.ndarray) and not x.flags.writeable, f.name
        assert x is not arrays[f.name] and not np.shares_memory(x, arrays[f.name]), f.name
    arrays["track_mask"][:] = False
    arrays["front_mask"][:] = False
    arrays["zone_mask"][:] = False
    s = b.scene(0)
    assert len(s.zones) == 2 and len(s.lanes[0].tracks) == 2 and s.front is not None


# ----------------------------------------------------------------------------------------
# The vectorised ego dynamics are shield.dynamics.run, bit for bit


def _adversarial_states(rng: np.random.Generator, n: int, cfg: Config) -> tuple[np.ndarray, ...]:
    """States whose events (standstill, limiter, acceleration bound) fall close to the end of
    the step, or exactly on it."""
    dt = cfg.dt
    j = rng.choice([-cfg.j_emg, cfg.j_emg, 0.0, *cfg.actions], n)
    j = j * np.where(rng.random(n) < 0.2, rng.uniform(0.1, 2, n), 1)
    a = rng.uniform(cfg.a_min, cfg.a_max, n)
    v = rng.uniform(0, cfg.v_max, n)
    kind = rng.integers(0, 7, n)
    eps = rng.choice([0.0, 1e-15, -1e-15, 1e-12, -1e-12, 1e-9, -1e-9, 1e-6], n)
    # speed reaches 0 at ~dt under constant acceleration a < 0 (jerk 0)
    v = np.where(kind == 1, -a * dt * (1 + eps), v)
    # speed and acceleration both subnormal-ish or tiny
    v = np.where(kind == 6, rng.choice([5e-324, 1e-300, 1e-17, 3e-308], n), v)
    a = np.where(kind == 6, rng.choice([-1e-310, 1e-310, -1e-17, -8.0, 1e-300], n), a)
    # acceleration reaches its bound at ~dt
    bound = np.where(j > 0, cfg.a_max, cfg.a_min)
    a = np.where(kind == 2, bound - j * dt * (1 + eps), a)
    a = np.clip(a, cfg.a_min, cfg.a_max)
    # speed reaches v_max at ~dt
    v = np.where(kind == 3, cfg.v_max - a * dt * (1 + eps) - 0.5 * j * dt * dt, v)
    # exactly at the limits, or subnormal (read as 0 by run)
    tiny = [5e-324, 1e-310, 2.2250738585072014e-308, 2.2250738585072014e-308 * 2]
    v = np.where(kind == 4, rng.choice([0.0, cfg.v_max, -0.0, *tiny], n), v)
    a = np.where(kind == 5, rng.choice([cfg.a_min, cfg.a_max, 0.0, -0.0, *tiny, *(-t for t in tiny)], n), a)
    v = np.clip(v, 0.0, cfg.v_max)
    dur = rng.choice([dt, dt, math.inf, 2 * dt, 7 * dt], n)
    return v, a, j, dur


@pytest.mark.parametrize("cfg", [DEFAULT, OTHER])
def test_vectorised_run_is_bit_exact(cfg: Config) -> None:
    rng = np.random.default_rng(1)
    v, a, j, dur = _adversarial_states(rng, 30000, cfg)
    s_b, v_b, a_b, slots = batch_run(v, a, j, dur, cfg, 0.3, 1.5, record=True)
    per_row: list[list[tuple[float, ...]]] = [[] for _ in range(v.size)]
    for sl in slots:
        for r, t0, t1, s0, v0, a0, jj in zip(sl.rows, sl.t0, sl.t1, sl.s0, sl.v0, sl.a0, sl.j, strict=True):
            per_row[r].append((t0, t1, s0, v0, a0, jj))
    for i in range(v.size):
        segs: list[Any] = []
        ref = run(float(v[i]), float(a[i]), float(j[i]), float(dur[i]), cfg, segs, 0.3, 1.5)
        got = (s_b[i], v_b[i], a_b[i])
        assert all(x == y or (math.isnan(x) and math.isnan(y)) for x, y in zip(ref, got, strict=True)), (
            i, v[i], a[i], j[i], dur[i], ref, got,
        )
        assert [(g.t0, g.t1, g.s0, g.v0, g.a0, g.j) for g in segs] == per_row[i], i


@pytest.mark.parametrize("cfg", [DEFAULT, OTHER])
def test_vectorised_step_is_bit_exact(cfg: Config) -> None:
    """The per-action fast path of the step (no event during it) against ``run``."""
    rng = np.random.default_rng(2)
    v, a, _, _ = _adversarial_states(rng, 20000, cfg)
    s3, v3, a3 = batch_step(v, a, cfg.actions, cfg)
    for i in range(v.size):
        for c, j in enumerate(cfg.actions):
            ref = run(float(v[i]), float(a[i]), float(j), cfg.dt, cfg)
            got = (s3[i, c], v3[i, c], a3[i, c])
            assert ref == got, (v[i], a[i], j, ref, got)


@pytest.mark.parametrize("scale", [1e-7, 1e-3, 1e3, 1e7, 1e12, 1e200])
def test_extreme_magnitudes(scale: float) -> None:
    """Distances and lengths scaled far from the usual range: decided right or handed over
    within the contract's magnitude limits (1e6 m), refused like the scalar API beyond them."""
    b = random_batch(np.random.default_rng(21), 400)
    kw = _arrays(b)
    for name in (
        "zone_enter", "zone_exit", "track_d", "front_gap", "lane_visible_until", "track_sigma_d",
        "front_sigma_d", "zone_length_on_lane", "track_length",
    ):  # fmt: skip
        kw[name] = kw[name] * scale
    kw["track_bounds"][..., :2] *= scale
    if scale <= 1e3:
        assert_same(BatchScenes(**kw), DEFAULT)
        return
    with pytest.raises(ShieldInputError) as batch_error:
        BatchScenes(**kw)
    assert "must lie in" in batch_error.value.message and batch_error.value.row is not None


def test_simulator_scenes() -> None:
    """Scenes of the project's occluded-intersection simulator (crossing and merging), driven
    mostly by shielded random actions."""
    pytest.importorskip("gymnasium")
    try:
        from examples.sim.env import OccludedIntersectionEnv
    except ImportError as exc:  # pragma: no cover - depends on the checkout
        pytest.skip(f"simulator not available: {exc}")
    scenes: list[Scene] = []
    for seed in range(30):
        env = OccludedIntersectionEnv()
        _, info = env.reset(seed=seed)
        rng = np.random.default_rng(seed)
        for _ in range(300):
            scenes.append(info["scene"])
            safe = np.flatnonzero(info["safe_actions"])
            act = int(rng.choice(safe)) if safe.size and rng.random() < 0.9 else int(rng.integers(3))
            _, _, term, trunc, info = env.step(act)
            if term or trunc:
                break
    assert len(scenes) > 200
    assert_same(BatchScenes.from_scenes(scenes), DEFAULT)


@pytest.mark.parametrize("budget", [2, 8, 40])
def test_front_budget_bound(monkeypatch: pytest.MonkeyPatch, budget: int) -> None:
    """The vectorised front check calls a maneuver front-safe only when the scalar branch and
    bound cannot run out of nodes; with a tiny scalar budget that bound binds often (without
    it these batches disagree with the scalar API)."""
    import shield.batch.verifier as batch_mod
    import shield.verifier as verifier_mod

    monkeypatch.setattr(verifier_mod, "_MAX_FRONT_NODES", budget)
    monkeypatch.setattr(batch_mod, "_FRONT_BUDGET", budget - 1)
    stats = assert_same(random_batch(np.random.default_rng(budget), 3000), DEFAULT)
    assert stats["fallback_rows"] > 0 or budget > 8


def test_a_track_a_subnormal_distance_from_the_zone_is_not_dropped() -> None:
    """Found by the drift test over both twins: with other_a_max = 0.25 the batch twin of
    earliest_arrival computed 2 A d = 0 for d = 5e-324 m and divided by 0, so a car standing at
    the zone entry arrived "never" and every action of an ego inside the zone came out PSA (the
    scalar API: none). Fixed: such a distance arrives at once."""
    cfg = Config(other_a_max=0.25)
    stalled = Track.from_bounds(5e-324, 5e-324, 0.0, 0.0, 4.0)
    scene = Scene(Ego(8.0, 0.0), (Zone(-1.0, 6.0, "A", 4.0),), (Lane("A", 10.0, math.inf, (stalled,)),))
    assert safe_action_mask(scene, cfg) == (False, False, False)
    assert not safe_action_masks(BatchScenes.from_scenes([scene]), cfg).any()


@pytest.mark.parametrize("cfg, seed", [(DEFAULT, 11), (OTHER, 12)])
def test_the_batch_path_does_not_depend_on_numpy_error_state(cfg: Config, seed: int) -> None:
    """A caller may run with ``np.seterr(all="raise")`` (underflow aside) or warnings as
    errors: every inf / NaN the batch twin computes on purpose (no ghost, a standing ego, an
    empty piece) is inside its own ``np.errstate``, so construction and the masks are the
    same, and nothing is raised."""
    rng = np.random.default_rng(seed)
    b = random_batch(rng, 1500, cfg, nz=2, nt=3)
    ref = safe_action_masks(b, cfg)
    kw = _arrays(b)
    v, a, j, dur = _adversarial_states(rng, 4000, cfg)
    # numpy's default warns on these three (underflow is silent by default, and subnormal
    # states are part of the contract's inputs)
    with np.errstate(divide="raise", over="raise", invalid="raise"), warnings.catch_warnings():
        warnings.simplefilter("error")
        again = BatchScenes(**kw)
        got = safe_action_masks(again, cfg)
        s_b, v_b, a_b, _ = batch_run(v, a, j, dur, cfg)
        s3, v3, a3 = batch_step(v, a, cfg.actions, cfg)
    assert (got == ref).all()
    assert (safe_action_masks(b, cfg) == ref).all()
    assert np.array_equal(s_b, batch_run(v, a, j, dur, cfg)[0], equal_nan=True)
    assert np.array_equal(s3, batch_step(v, a, cfg.actions, cfg)[0], equal_nan=True)


@pytest.mark.parametrize("depth, budget", [(6, 125), (7, 250)])
def test_front_budget_bound_where_the_tree_is_full(
    monkeypatch: pytest.MonkeyPatch, depth: int, budget: int
) -> None:
    """The node-count bound at its worst case: the ego brakes at a_min = -front_b_max at the
    front vehicle's speed, so the gap is constant over the stop's piece of length L and the
    scalar branch and bound splits every interval down to widths below w* = sqrt((gap - sg_d)
    / c), c = -a_min / 8 = 1: a full dyadic tree of 2^(depth + 1) - 1 nodes when L / w* lies
    just above 2^(depth - 1), against the batch's bound 4 L / w* + 1 (tight there to a few
    nodes). With the scalar budget just below the tree, the scalar fails closed and the batch
    must not call the maneuver front-safe (mutation survivor: c = -a_min / 9 undercounts 6 %)."""
    import shield.batch.verifier as batch_mod
    import shield.verifier as verifier_mod

    cfg = Config(front_b_max=8.0, dt=1e-3, actions=(0.0,))
    v = 8.0
    length = v / 8.0 - cfg.dt  # the stop's piece: from the step's end to the common standstill
    x = np.linspace(2 ** (depth - 1) * 0.99, 2 ** (depth - 1) * 1.06, 60)  # L / w*
    scenes = [
        Scene(Ego(v, -8.0), front=FrontVehicle.from_bounds(g, g, v, v)) for g in cfg.sg_d + (length / x) ** 2
    ]
    monkeypatch.setattr(verifier_mod, "_MAX_FRONT_NODES", budget)
    monkeypatch.setattr(batch_mod, "_FRONT_BUDGET", budget - 1)
    ref = scalar_masks(scenes, cfg)
    assert ref.any() and not ref.all()  # the budget binds on some rows, not on all
    assert_same(BatchScenes.from_scenes(scenes), cfg)


@pytest.mark.parametrize(
    "name, without",
    [
        ("track_v", "track_d"),
        ("track_sigma_d", "track_d"),
        ("track_length", "track_d"),
        ("track_mask", "track_d"),
        ("track_bounds", "track_d"),
        ("front_v", "front_gap"),
        ("front_sigma_v", "front_gap"),
        ("front_mask", "front_gap"),
    ],
)
def test_companions_given_without_their_array_are_refused(name: str, without: str) -> None:
    """A track (front) array without ``track_d`` (``front_gap``) is an error naming it, never
    silently dropped."""
    arrays = _boxed_base()
    group = "track_" if without == "track_d" else "front_"
    for k in list(arrays):
        if k.startswith(group) and k != name:
            arrays[k] = None
    with pytest.raises(ShieldInputError) as e:
        BatchScenes(**arrays)
    assert (e.value.field, e.value.message) == (name, "given without " + without)


def test_a_ragged_array_is_refused_naming_its_field() -> None:
    """numpy cannot build an array of rows of different lengths: the field is named, and the
    message says it is not an array (DESIGN.md: bad input raises naming the field)."""
    b = BatchScenes.from_scenes([Scene(Ego(1.0, 0.0), (), (), None)])
    with pytest.raises(ShieldInputError) as ei:
        dataclasses.replace(b, ego_v=[[1.0], [1.0, 2.0]])
    assert ei.value.field == "ego_v" and ei.value.message.startswith("not an array: ")


def test_more_zones_than_max_zones_is_refused_naming_the_row() -> None:
    lanes = (Lane(0, 10.0, 0.0, ()), Lane(1, 10.0, 0.0, ()))
    two = Scene(Ego(1.0, 0.0), (Zone(5.0, 9.0, 0), Zone(12.0, 15.0, 1)), lanes)
    with pytest.raises(ShieldInputError) as ei:
        BatchScenes.from_scenes([Scene(Ego(1.0, 0.0), (), (), None), two], max_zones=1)
    assert (ei.value.field, ei.value.row) == ("zones", 1)
    assert ei.value.message == "2 zones, more than max_zones=1"
