"""The probes of issue 10 (a sensor pipeline's mistakes, a JavaScript client, a typo in a JSON
key, the command line), each as a named regression test of the behaviour that replaced it.
The broader campaign over every field is ``test_bad_input.py``."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

import shield
from shield import Config, Ego, FrontVehicle, Lane, Scene, ShieldInputError, Track, Zone
from shield.__main__ import main
from shield.batch import BatchScenes, safe_action_masks

INF = math.inf


def scene_with_a_hidden_lane(visible_until: float = 20.0) -> Scene:
    return Scene(
        Ego(6.0, 0.0),
        (Zone(10.0, 20.0, "north", 4.0),),
        (Lane("north", 12.0, visible_until, (Track(40.0, 8.0, 0.5, 0.5, 4.5, "car-17"),)),),
        FrontVehicle(50.0, 5.0, 0.2, 0.2, "lead"),
    )


def test_probe_json_infinity_is_the_string_inf_in_scenes_and_verdicts():
    d = scene_with_a_hidden_lane(INF).to_dict()
    assert d["lanes"][0]["visible_until"] == "inf"
    v = shield.check(
        Scene(Ego(8.0, 0.0), (Zone(-1.0, 3.0, "A"),), (Lane("A", 10.0, 0.0, ()),)), 0.0
    ).to_dict()
    text = json.dumps(v, allow_nan=False)
    assert '"-inf"' in text or '"inf"' in text
    assert Scene.from_dict(json.loads(json.dumps(d))).lanes[0].visible_until == INF


def test_probe_null_visibility_from_a_javascript_nan_is_an_error_not_fully_visible():
    d = scene_with_a_hidden_lane().to_dict()
    d["lanes"][0]["visible_until"] = None  # JSON.stringify(NaN) === "null"
    with pytest.raises(ShieldInputError) as ei:
        Scene.from_dict(d)
    assert ei.value.field == "lanes[0].visible_until" and "null" in ei.value.message


def test_probe_front_null_still_means_no_front_vehicle_and_the_key_is_required():
    d = scene_with_a_hidden_lane().to_dict()
    d["front"] = None
    assert Scene.from_dict(d).front is None
    del d["front"]
    with pytest.raises(ShieldInputError, match="front: missing"):
        Scene.from_dict(d)


def test_probe_to_dict_omits_absent_optional_keys():
    sc = Scene(Ego(1.0, 0.0), (Zone(5.0, 9.0, "a"),), (Lane("a", 10.0, INF, (Track(20.0, 3.0, 0.0, 0.0),)),))
    d = sc.to_dict()
    assert "length_on_lane" not in d["zones"][0]
    assert set(d["lanes"][0]["tracks"][0]) == {"d", "v", "sigma_d", "sigma_v"}


def test_probe_a_typo_in_a_key_is_an_error():
    d = scene_with_a_hidden_lane().to_dict()
    d["lanes"][0]["tracks"][0]["lenght"] = d["lanes"][0]["tracks"][0].pop("length")
    with pytest.raises(ShieldInputError) as ei:
        Scene.from_dict(d)
    assert ei.value.field == "lanes[0].tracks[0].lenght" and ei.value.message == "unknown key"


def test_probe_a_track_with_both_bounds_and_a_measurement_is_an_error():
    d = scene_with_a_hidden_lane().to_dict()
    d["lanes"][0]["tracks"][0]["bounds"] = [38.0, 42.0, 6.0, 10.0]
    with pytest.raises(ShieldInputError) as ei:
        Scene.from_dict(d)
    assert ei.value.field.startswith("lanes[0].tracks[0].") and ei.value.message == "unknown key"


def test_probe_track_sigmas_and_lane_tracks_are_required_in_python():
    with pytest.raises(TypeError):
        Track(10.0, 5.0)  # type: ignore[call-arg]  # no silent exact measurement
    with pytest.raises(TypeError):
        Lane("a", 10.0, INF)  # type: ignore[call-arg]  # no silently empty lane
    with pytest.raises(TypeError):
        FrontVehicle(10.0, 5.0)  # type: ignore[call-arg]


def test_probe_witnesses_and_reasons_name_the_callers_id():
    sc = Scene(
        Ego(8.0, 0.0),
        (Zone(-1.0, 30.0, "north", 4.0),),
        (Lane("north", 12.0, INF, (Track(15.0, 10.0, 0.5, 0.5, 4.5, "car-17"),)),),
    )
    v = shield.check(sc, 1.5)
    w = next(w for w in v.witnesses if w.cause == "headway")
    assert w.vehicle_id == "car-17" and "'car-17'" in w.reason()
    assert any(x.get("vehicle_id") == "car-17" for x in v.to_dict()["witnesses"])
    front = Scene(Ego(8.0, 0.0), (), (), FrontVehicle(2.0, 0.0, 0.0, 0.0, 42))
    fw = shield.check(front, 1.5).witnesses[-1]
    assert fw.vehicle_id == 42 and "id 42" in fw.reason()


@pytest.mark.parametrize("cast", [np.float32, np.float64, np.int64, np.int32])
def test_probe_numpy_scalars_are_read_as_floats(cast):
    sc = Scene(
        Ego(cast(6), cast(0)),
        (Zone(cast(10), cast(20), "north"),),
        (Lane("north", cast(12), cast(20), (Track(cast(40), cast(8), cast(0), cast(1)),)),),
    )
    assert type(sc.ego.v) is float and shield.safe_actions(sc) == shield.safe_actions(
        Scene.from_dict(sc.to_dict())
    )
    with pytest.raises(ShieldInputError, match="bool"):
        Ego(np.bool_(True), 0.0)


@pytest.mark.parametrize("j_emg", [1e-170, 1e-4, 1e300])
def test_probe_config_magnitudes_outside_their_range_are_refused(j_emg):
    with pytest.raises(ShieldInputError) as ei:
        Config(j_emg=j_emg)  # 1e-170 made stopping distances negative and a ghost-held zone safe
    assert ei.value.field == "config.j_emg" and "must lie in" in ei.value.message


def test_probe_a_1e308_m_zone_is_refused():
    with pytest.raises(ShieldInputError, match="zone.exit"):
        Zone(10.0, 1.7e308, "a")  # check and safe_actions disagreed; emergency_action overflowed


@pytest.mark.parametrize(
    ("obj", "field"),
    [("track", "d"), ("ego", "v")],
)
def test_probe_nan_written_into_validated_objects_fails_closed(obj, field):
    sc = Scene(
        Ego(5.0, 0.0),
        (Zone(8.0, 20.0, "A", 4.0),),
        (Lane("A", 10.0, INF, (Track.from_bounds(-3.0, -1.0, 0.0, 1.0, 4.0), Track(30.0, 5.0, 0.1, 0.1))),),
    )
    target = sc.lanes[0].tracks[1] if obj == "track" else sc.ego
    vars(target)[field] = math.nan  # validation bypassed
    with pytest.raises(ShieldInputError):
        shield.safe_actions(sc)
    with pytest.raises(ShieldInputError):
        shield.is_safe_state(sc)


def test_probe_float_drift_state_keeps_a_verified_emergency_action():
    """The former strict xfail test_recursive_feasibility_at_a_1e12_s_headway_margin (the
    closed-loop property is tests/test_float_drift.py)."""
    sc = Scene(
        Ego(7.057645336297728, -6.5900442057198765),
        (Zone(-1.0, 23.023890792708404, 0),),
        (Lane(0, 10.0, 49.99286679467141, ()),),
    )
    assert shield.is_safe_state(sc) and shield.emergency_action(sc).verified


@pytest.mark.parametrize(
    ("call", "field"),
    [
        (lambda: shield.step_ego(Ego(5.0, 0.0), "1.5", 0.3, Config()), "jerk"),  # type: ignore[arg-type]
        (lambda: shield.step_ego(Ego(5.0, 0.0), 1.5, -0.3, Config()), "dt"),
        (lambda: shield.advance_ego(Ego(5.0, 0.0), math.nan, 0.3, Config()), "jerk"),
        (lambda: shield.ego_trajectory(Ego(5.0, 0.0), [0.0, "x"], 0.3, Config()), "jerks[1]"),  # type: ignore[list-item]
        (lambda: shield.step_ego(Ego(20.0, 0.0), 0.0, 0.3, Config()), "ego.v"),
    ],
)
def test_probe_the_dynamics_validate_their_input(call, field):
    with pytest.raises(ShieldInputError) as ei:
        call()
    assert ei.value.field == field


def test_probe_dynamics_with_nan_in_a_bypassed_ego_name_the_field():
    ego = Ego(5.0, 0.0)
    vars(ego)["v"] = math.nan
    with pytest.raises(ShieldInputError) as ei:
        shield.step_ego(ego, 0.0, 0.3, Config())
    assert ei.value.field == "ego.v"


def test_probe_error_paths_keep_the_place_through_json_and_the_batch():
    d = Scene(
        Ego(1.0, 0.0),
        (Zone(5.0, 9.0, "a"), Zone(12.0, 15.0, "b")),
        (
            Lane("a", 10.0, INF, ()),
            Lane("b", 10.0, INF, (Track(1.0, 1.0, 0.0, 0.0), Track(2.0, 1.0, 0.0, 0.0))),
        ),
    ).to_dict()
    d["lanes"][1]["tracks"][1]["sigma_d"] = -0.1
    with pytest.raises(ShieldInputError) as ei:
        Scene.from_dict(d)
    assert ei.value.field == "lanes[1].tracks[1].sigma_d" and ei.value.message.startswith("must lie in")
    ok = Scene.from_dict({**d, "lanes": [d["lanes"][0], {**d["lanes"][1], "tracks": []}]})
    batch = BatchScenes.from_scenes([ok, ok])
    arrays = {k: (np.array(v, copy=True) if isinstance(v, np.ndarray) else v) for k, v in vars(batch).items()}
    arrays["ego_v"][1] = -1.0
    with pytest.raises(ShieldInputError) as ei:
        safe_action_masks(BatchScenes(**arrays), Config())
    assert (ei.value.row, ei.value.field) == (
        1,
        "ego.v",
    ) and ei.value.message == "must lie in [0, 1000], got -1.0"


def test_probe_reasons_never_mislead_by_rounding():
    w = shield.Witness("stop", "zone_ahead", 0.3, 0.49999999999999994, 0.5, 0, "a")
    reason = w.reason()  # was "ends 0.500 m before ... (needs more than 0.500 m before)"
    import re

    value, required = (float(x) for x in re.findall(r"\d+\.\d+", reason))
    assert value < required == 0.5, reason


def test_probe_a_track_counted_inside_its_zone_for_lack_of_a_length_says_so():
    sc = Scene(
        Ego(8.0, 0.0), (Zone(-1.0, 6.0, "A"),), (Lane("A", 10.0, INF, (Track(-30.0, 5.0, 0.0, 0.0),)),)
    )
    reasons = " ".join(shield.check(sc, 1.5).reasons)
    assert "no length known" in reasons


@pytest.mark.parametrize(
    ("data", "needle"),
    [
        (b"[" * 100_000, "nested too deeply"),
        (b'{"ego": {"v": ' + b"7" * 5000 + b', "a": 0}}', "invalid JSON"),
        (b"\xff\xfe{}", "not UTF-8"),
        (b"{,}", "invalid JSON"),
    ],
    ids=["deep-nesting", "5000-digit-integer", "not-utf8", "bad-json"],
)
def test_probe_cli_exits_2_with_one_line_never_a_traceback(tmp_path: Path, capsys, data, needle):
    p = tmp_path / "scene.json"
    p.write_bytes(data)
    assert main(["check", str(p)]) == 2
    err = capsys.readouterr().err
    assert needle in err and err.count("\n") == 1 and "Traceback" not in err


@pytest.mark.parametrize(
    "args",
    [
        ["--budget", "nan"],
        ["--budget", "-1"],
        ["--budget", "1", "--seed", "-3"],
        ["--budget", "1", "--max-scenes", "0"],
    ],
    ids=["budget-nan", "budget-negative", "seed-negative", "max-scenes-0"],
)
def test_probe_fuzz_refuses_arguments_that_ran_forever_or_tested_nothing(args, capsys):
    assert main(["fuzz", "--no-progress", *args]) == 2
    assert "error: --" in capsys.readouterr().err


def test_the_user_documentation_lists_every_range_as_the_code_has_it():
    """docs/contract.md's range table is the code's LIMITS, row for row."""
    text = (Path(__file__).parents[1] / "docs" / "contract.md").read_text()
    for name, (lo, hi, what) in shield.types.LIMITS.items():
        assert f"| `{name}` | {lo:g} | {hi:g} | {what} |" in text, name


def test_the_gate_draws_no_constants_from_loaded_modules():
    """Determinism of the gate: Hypothesis's local-constant pool depends on which modules the
    tests that ran before happened to import (pytest-xdist distributes them dynamically), so
    conftest empties it under the gate profile."""
    import conftest
    from hypothesis.internal.conjecture import providers

    if conftest.PROFILE != "gate":
        pytest.skip("the random exploration keeps Hypothesis's constants")
    import examples.sim.env  # noqa: F401  (a module full of numeric literals)

    assert len(providers._get_local_constants()) == 0
