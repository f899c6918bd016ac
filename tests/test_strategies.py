"""shield.strategies: valid, composable, documented; and shield properties fuzzed with them."""

from __future__ import annotations

import math
import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import oracles as O
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import shield
from shield import strategies as S
from shield.testing import falsify
from shield.types import validate_scene

ROOT = Path(__file__).resolve().parents[1]
SCALE = O.n_examples(100) / 100  # 1 in the gate; > 1 in make fuzz (deeper runs)


def examples(n: int) -> settings:
    return settings(
        max_examples=max(1, int(n * SCALE)),
        deadline=None,
        suppress_health_check=[HealthCheck.too_slow],
    )


FAST = examples(60)


def test_import_shield_does_not_import_hypothesis() -> None:
    code = (
        "import sys, shield, shield.testing.falsify, shield.__main__\n"
        "assert 'hypothesis' not in sys.modules, 'hypothesis imported'\n"
        "import shield.strategies\n"
        "assert 'hypothesis' in sys.modules\n"
    )
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT, env=env)


def test_the_trusted_package_does_not_import_the_test_support() -> None:
    """``import shield`` and the command line import neither the campaign engine nor the
    strategies (shield/testing/ is outside the trusted base; the CLI imports the engine only
    in the commands that run it)."""
    code = (
        "import sys, shield, shield.__main__, shield.batch\n"
        "loaded = sorted(m for m in sys.modules\n"
        "                if m.startswith('shield.testing') or m == 'shield.strategies')\n"
        "assert not loaded, loaded\n"
    )
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT, env=env)


def test_the_old_module_names_are_aliases_of_shield_testing() -> None:
    import shield.dask_campaign
    import shield.testing.dask_campaign
    import shield.testing.strategies

    assert S.__all__ == shield.testing.strategies.__all__
    assert all(getattr(S, n) is getattr(shield.testing.strategies, n) for n in S.__all__)
    assert shield.dask_campaign.run_on_dask is shield.testing.dask_campaign.run_on_dask


@pytest.mark.parametrize("name", S.__all__)
def test_every_strategy_is_documented_with_an_example(name: str) -> None:
    doc = getattr(S, name).__doc__ or ""
    assert len(doc) > 80, name
    if name != "lane_ids":
        assert ">>>" in doc, f"{name} has no example"


@FAST
@given(S.configured_scenes(max_zones=3))
def test_scenes_are_valid_for_their_config(cs: tuple[shield.Config, shield.Scene]) -> None:
    config, scene = cs
    validate_scene(scene, config)
    shield.safe_actions(scene, config)  # never a ShieldInputError
    assert shield.Scene.from_dict(scene.to_dict()) == scene


@FAST
@given(S.configs())
def test_configs_keep_the_contract_signs(c: shield.Config) -> None:
    assert c.dt > 0 and c.j_emg > 0 and c.a_max > 0 and c.a_min < 0
    assert c.sg_d >= 0 and c.sg_t >= 0 and c.k >= 0 and c.other_a_max > 0 and c.front_b_max > 0
    assert len(set(c.actions)) == len(c.actions) >= 1
    assert shield.Config.from_dict(c.to_dict()) == c


@FAST
@given(S.egos(shield.DEFAULT_CONFIG))
def test_egos_inside_the_limits(e: shield.Ego) -> None:
    cfg = shield.DEFAULT_CONFIG
    assert 0 <= e.v <= cfg.v_max and cfg.a_min <= e.a <= cfg.a_max


@FAST
@given(
    S.scenes(
        min_zones=2, max_zones=2, front=True, sigmas=False, lengths=True, visible_until=math.inf, enter=5.0
    )
)
def test_scene_knobs_fix_their_fields(scene: shield.Scene) -> None:
    assert len(scene.zones) == 2 and scene.front is not None
    assert scene.front.sigma_d == scene.front.sigma_v == 0.0
    assert all(z.enter == 5.0 and z.length_on_lane is not None for z in scene.zones)
    for lane in scene.lanes:
        assert lane.visible_until == math.inf
        for t in lane.tracks:
            assert t.sigma_d == t.sigma_v == 0.0 and t.length is not None
            if t.bounds is not None:
                assert t.bounds[0] == t.bounds[1]


@FAST
@given(S.scenes(front=False, lengths=False, ego=S.egos(v=0.0, a=0.0), visible_until=st.floats(-5, 0)))
def test_scene_knobs_take_strategies(scene: shield.Scene) -> None:
    assert scene.front is None and scene.ego == shield.Ego(0.0, 0.0)
    assert all(z.length_on_lane is None for z in scene.zones)
    assert all(-5 <= ln.visible_until <= 0 and all(t.length is None for t in ln.tracks) for ln in scene.lanes)


@FAST
@given(S.configs(k=2.0, dt=st.sampled_from([0.1, 0.2]), actions=(-1.0, 1.0)))
def test_config_knobs(c: shield.Config) -> None:
    assert c.k == 2.0 and c.dt in (0.1, 0.2) and c.actions == (-1.0, 1.0)


@FAST
@given(S.lanes("north", max_tracks=2), S.zones("north", length_on_lane=None), S.tracks(exact_box=True))
def test_parts_compose_into_scenes(lane: shield.Lane, zone: shield.Zone, track: shield.Track) -> None:
    assert track.bounds is not None
    lane = replace(lane, tracks=lane.tracks + (track,))
    scene = shield.Scene(shield.Ego(5.0, 0.0), (zone,), (lane,))
    shield.safe_actions(scene)


def test_bad_knobs_are_rejected() -> None:
    with pytest.raises(ValueError):
        S.scenes(min_zones=3, max_zones=1)


# ---------------------------------------------------------------------------------------
# Shield properties fuzzed with the strategies (metamorphic: no oracle needed).


@FAST
@given(S.configured_scenes(max_zones=2))
def test_fast_verdicts_equal_the_explained_ones(cs: tuple[shield.Config, shield.Scene]) -> None:
    """safe_actions (early exits) and check (full explanation) decide the same."""
    config, scene = cs
    fast = shield.safe_actions(scene, config)
    slow = tuple(j for j in config.actions if shield.check(scene, j, config).safe)
    assert fast == slow
    assert shield.safe_action_mask(scene, config) == tuple(j in fast for j in config.actions)


@examples(80)
@given(S.configured_scenes(max_zones=2), st.floats(0.0, 50.0), st.data())
def test_safer_scenes_keep_safe_actions(
    cs: tuple[shield.Config, shield.Scene], lam: float, data: st.DataObject
) -> None:
    """Pushing a lane's traffic away, widening visibility or the front gap never makes a safe
    action unsafe (the monotonicity the boundary bisection relies on)."""
    config, scene = cs
    knobs = falsify.knobs_of(scene, config)
    if not knobs:
        return
    knob = data.draw(st.sampled_from(knobs))
    before = set(shield.safe_actions(scene, config))
    after = set(shield.safe_actions(falsify.apply_knob(scene, knob, lam, config), config))
    assert before <= after, (knob, lam, before - after)


# ---- issue 14, item 5: knobs for tracks per lane, configs as strategies, boundary scenes --------


@FAST
@given(S.scenes(min_zones=1, tracks_per_lane=2), S.scenes(min_zones=2, tracks_per_lane=st.integers(1, 4)))
def test_tracks_per_lane_knob(fixed: shield.Scene, drawn: shield.Scene) -> None:
    assert all(len(lane.tracks) == 2 for lane in fixed.lanes)
    assert all(1 <= len(lane.tracks) <= 4 for lane in drawn.lanes)


def test_tracks_per_lane_rejects_a_negative_count() -> None:
    with pytest.raises(ValueError, match="tracks_per_lane"):
        S.scenes(tracks_per_lane=-1)


@FAST
@given(S.scenes(S.configs(v_max=3.0, a_max=0.5, a_min=-1.0, k=st.floats(0.0, 1.0)), min_zones=1, max_zones=2))
def test_scenes_take_a_config_strategy(scene: shield.Scene) -> None:
    # the ego was drawn inside the drawn config's limits (v_max 3, a in [-1, 0.5]), not the default's
    assert 0.0 <= scene.ego.v <= 3.0 and -1.0 <= scene.ego.a <= 0.5
    validate_scene(scene, shield.Config(v_max=3.0, a_max=0.5, a_min=-1.0, k=1.0))


def mixed_share(strategy: st.SearchStrategy, n: int, configured: bool) -> tuple[float, int]:
    """Share of draws of ``strategy`` whose verdicts are mixed (some action PSA, some not)."""
    seen: list[bool] = []

    @settings(max_examples=n, deadline=None, suppress_health_check=list(HealthCheck))
    @given(strategy)
    def draw(x):  # type: ignore[no-untyped-def]
        config, scene = x if configured else (shield.DEFAULT_CONFIG, x)
        validate_scene(scene, config)
        k = len(shield.safe_actions(scene, config))
        seen.append(0 < k < len(config.actions))

    draw()
    return sum(seen) / len(seen), len(seen)


def test_boundary_scenes_have_mixed_verdicts_in_at_least_30_percent_of_draws() -> None:
    """Measured over 300 derandomized draws: boundary_scenes() 172 mixed (57 %),
    boundary_scenes(max_zones=2) 116 (39 %), configured_boundary_scenes() 140 (47 %), against
    configured_scenes() 4 (1 %), the issue's complaint."""
    n = max(80, int(80 * SCALE))
    share, drawn = mixed_share(S.boundary_scenes(), n, False)
    assert drawn >= n // 2 and share >= 0.30, share
    share, drawn = mixed_share(S.configured_boundary_scenes(), n, True)
    assert drawn >= n // 2 and share >= 0.30, share
    # the plain strategy stays far below: the boundary strategy is what makes the difference
    share, _ = mixed_share(S.configured_scenes(), n, True)
    assert share < 0.15, share


def test_boundary_scenes_sit_within_slack_of_a_verdict_change() -> None:
    """A mixed boundary draw is within 2 slack of a change of verdict of the ALL knob or of one
    of its single knobs (independent check: turning each knob both ways and comparing)."""
    checked = 0

    @settings(max_examples=max(30, int(30 * SCALE)), deadline=None, suppress_health_check=list(HealthCheck))
    @given(S.boundary_scenes(max_zones=2))
    def probe(scene: shield.Scene) -> None:
        nonlocal checked
        cfg = shield.DEFAULT_CONFIG
        here = shield.safe_actions(scene, cfg)
        if not 0 < len(here) < len(cfg.actions):
            return
        knobs = [falsify.ALL_KNOBS, *falsify.knobs_of(scene, cfg)]
        flips = [
            shield.safe_actions(falsify.apply_knob(scene, kn, lam, cfg), cfg) != here
            for kn in knobs
            for lam in (2.0 * falsify.BOUNDARY_SLACK, -2.0 * falsify.BOUNDARY_SLACK)
        ]
        assert any(flips), "a boundary scene must change its verdicts within 2 slack"
        checked += 1

    probe()
    assert checked >= 5


def test_all_knobs_turns_every_knob() -> None:
    scene = shield.Scene(
        shield.Ego(8.0, 0.0),
        zones=(shield.Zone(10.0, 20.0, "a", 4.0), shield.Zone(30.0, 40.0, "b", 4.0)),
        lanes=(
            shield.Lane("a", 10.0, 20.0, (shield.Track(30.0, 8.0, 0.0, 0.0),)),
            shield.Lane("b", 10.0, math.inf, (shield.Track(15.0, 8.0, 0.0, 0.0),)),
        ),
        front=shield.FrontVehicle(25.0, 5.0, 0.0, 0.0),
    )
    moved = falsify.apply_knob(scene, falsify.ALL_KNOBS, 3.0, shield.DEFAULT_CONFIG)
    # lane a has two knobs that move its occlusion boundary (its traffic, its visibility): both turn
    assert moved.lanes[0].visible_until == 26.0 and moved.lanes[0].tracks[0].d == 33.0
    assert moved.lanes[1].visible_until == math.inf and moved.lanes[1].tracks[0].d == 18.0
    assert moved.front is not None and moved.front.gap == 28.0
