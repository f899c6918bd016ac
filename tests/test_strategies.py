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
from shield import falsify
from shield import strategies as S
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
        "import sys, shield, shield.falsify, shield.__main__\n"
        "assert 'hypothesis' not in sys.modules, 'hypothesis imported'\n"
        "import shield.strategies\n"
        "assert 'hypothesis' in sys.modules\n"
    )
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT, env=env)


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
