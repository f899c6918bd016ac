"""Bad-input campaign (issue 10): every number of a scene and of the config, replaced by NaN,
+-inf, a huge or a tiny value, a wrong type or a numpy scalar, through the Python API, JSON,
the batch API and the command line; and NaN written into validated objects (validation
bypassed). The shield must refuse loudly, naming the field, or decide as it would for real
values: never "safe" on something it did not check.

The oracle for a bypassed NaN: whatever the shield returns with NaN in a field must be at
least as cautious as its verdict for *every* probe value of that field (the original, both
ends of its range, 0, half and double): PSA jerks with NaN are PSA for every probe, a PSS
with NaN is PSS for every probe, a verified emergency jerk is PSA for every probe.
"""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import shield
from shield import DEFAULT_CONFIG, Config, Ego, FrontVehicle, Lane, Scene, ShieldInputError, Track, Zone
from shield.__main__ import main
from shield.batch import BatchScenes, safe_action_masks

NAN = math.nan
INF = math.inf


def base_scene() -> Scene:
    """Every kind of field: two zones (one with its length on the lane), a measured and an
    exact-box track, a ghost behind a finite and an infinite visibility, a front vehicle."""
    return Scene(
        Ego(5.0, 0.5),
        (Zone(8.0, 22.0, "north", 4.0), Zone(26.0, 34.0, "south")),
        (
            Lane(
                "north",
                12.0,
                35.0,
                (Track(30.0, 8.0, 0.5, 0.5, 4.5, "car-1"), Track.from_bounds(-3.0, -1.0, 0.0, 2.0, 4.0, 7)),
            ),
            Lane("south", 10.0, INF, (Track(45.0, 9.0, 1.0, 1.0, None, "car-2"),)),
        ),
        FrontVehicle(40.0, 6.0, 0.3, 0.3, "lead"),
    )


BASE = base_scene()
BASE_JSON = json.loads(json.dumps(BASE.to_dict()))


def leaf_paths(doc: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    """Paths of every number in a JSON document (and ``"inf"`` strings)."""
    if isinstance(doc, dict):
        return [p for k, v in doc.items() for p in leaf_paths(v, (*prefix, k))]
    if isinstance(doc, list):
        return [p for i, v in enumerate(doc) for p in leaf_paths(v, (*prefix, i))]
    if isinstance(doc, bool) or not isinstance(doc, int | float | str) or prefix[-1] in ("lane", "id"):
        return []
    if isinstance(doc, str) and doc != "inf":
        return []
    return [prefix]


LEAVES = leaf_paths(BASE_JSON)


def dotted(path: tuple[Any, ...]) -> str:
    out = ""
    for p in path:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else p)
    return out


def replaced(doc: Any, path: tuple[Any, ...], value: Any) -> Any:
    d = copy.deepcopy(doc)
    o = d
    for p in path[:-1]:
        o = o[p]
    o[path[-1]] = value
    return d


def test_the_base_scene_has_safe_actions_to_lose():
    """Otherwise the bypass oracle below could not fail: the blocking track in zone 0 leaves
    only the stop, and some actions (not all) are PSA."""
    safe = shield.safe_actions(BASE)
    assert safe and safe != Config().actions and shield.is_safe_state(BASE)
    assert shield.emergency_action(BASE).verified


def test_the_campaign_sees_every_kind_of_field():
    names = {p[-1] if not isinstance(p[-1], int) else "bounds" for p in LEAVES}
    assert names >= {"v", "a", "enter", "exit", "length_on_lane", "v_max", "visible_until", "d", "sigma_d",
                     "sigma_v", "length", "gap", "bounds"}  # fmt: skip
    assert len(LEAVES) == 29  # 2 ego, 5 zone, 4 lane, 14 track, 4 front numbers


# ------------------------------------------------------------------------------------------
# JSON: every number replaced by what a broken client writes


JSON_BAD = {
    "null": None,  # JavaScript's NaN
    "nan-string": "nan",
    "NaN-string": "NaN",
    "huge": 1e300,
    "inf-float": INF,  # what json.loads makes of 1e400
    "minus-inf": "-inf",
    "huge-int": 10**400,
    "bool": True,
    "string": "12.5",
    "list": [1.0],
    "object": {"value": 1.0},
}


@pytest.mark.parametrize("kind", list(JSON_BAD))
@pytest.mark.parametrize("path", LEAVES, ids=[dotted(p) for p in LEAVES])
def test_json_bad_number_is_refused_naming_the_place(path, kind):
    value = JSON_BAD[kind]
    if kind in ("inf-float",) and path[-1] == "visible_until":
        value = -INF  # +inf is a legal visibility
    doc = replaced(BASE_JSON, path, value)
    with pytest.raises(ShieldInputError) as ei:
        Scene.from_dict(doc)
    assert ei.value.field == dotted(path), (ei.value.field, dotted(path))


@pytest.mark.parametrize("path", LEAVES, ids=[dotted(p) for p in LEAVES])
def test_json_numbers_as_inf_strings_are_read_where_infinity_is_legal(path):
    doc = replaced(BASE_JSON, path, "inf")
    if path[-1] == "visible_until":
        assert math.isinf(Scene.from_dict(doc).lanes[path[1]].visible_until)
    else:
        with pytest.raises(ShieldInputError) as ei:
            Scene.from_dict(doc)
        assert ei.value.field == dotted(path)


CONFIG_JSON = Config().to_dict()
CONFIG_LEAVES = [(k,) for k in CONFIG_JSON if k != "actions"] + [("actions", 1)]


@pytest.mark.parametrize("kind", list(JSON_BAD))
@pytest.mark.parametrize("path", CONFIG_LEAVES, ids=[dotted(p) for p in CONFIG_LEAVES])
def test_config_json_bad_number_is_refused_naming_the_field(path, kind):
    doc = replaced(CONFIG_JSON, path, JSON_BAD[kind])
    with pytest.raises(ShieldInputError) as ei:
        Config.from_dict(doc)
    want = "config." + dotted(path)
    assert ei.value.field == want, (ei.value.field, want)


# ------------------------------------------------------------------------------------------
# The Python API: constructors and Config with bad values, numpy scalars read as floats


def rebuild(path: tuple[Any, ...], value: Any) -> Scene:
    """The base scene with one field replaced, built through the Python constructors."""
    d = replaced(BASE.to_dict(), path, value)
    return Scene.from_dict(d) if not isinstance(value, np.generic) else _from_dict_raw(d)


def _from_dict_raw(d: dict[str, Any]) -> Scene:
    """Scene.from_dict without JSON's number reading: numpy scalars reach the constructors."""
    return Scene.from_dict(d)


@pytest.mark.parametrize("path", LEAVES, ids=[dotted(p) for p in LEAVES])
@pytest.mark.parametrize("np_type", [np.float32, np.float64, np.int64, np.float16])
def test_numpy_scalars_are_read_as_floats(path, np_type):
    raw = BASE.to_dict()
    o: Any = raw
    for p in path[:-1]:
        o = o[p]
    value = o[path[-1]]
    if value == "inf" or (np_type in (np.int64,) and float(value) != int(value)):
        return
    typed = np_type(value)
    if float(typed) != value:  # float16/float32 round: the scene is a different (valid) one
        value = float(typed)
    sc = Scene.from_dict(replaced(raw, path, typed))
    ref = Scene.from_dict(replaced(raw, path, value))
    assert sc == ref and shield.safe_actions(sc) == shield.safe_actions(ref)
    assert all(type(x) is float for x in _numbers(sc))


def _numbers(sc: Scene) -> list[Any]:
    out: list[Any] = [sc.ego.v, sc.ego.a]
    for z in sc.zones:
        out += [z.enter, z.exit]
    for ln in sc.lanes:
        out += [ln.v_max, ln.visible_until] + [x for t in ln.tracks for x in (t.d, t.v, t.sigma_d, t.sigma_v)]
    return out


@pytest.mark.parametrize("value", [np.bool_(True), True, False])
def test_bools_are_not_numbers(value):
    with pytest.raises(ShieldInputError, match="got bool"):
        Ego(value, 0.0)
    with pytest.raises(ShieldInputError):
        Config(dt=value)


@pytest.mark.parametrize("field", [f for f in Config.__dataclass_fields__ if f != "actions"])
@pytest.mark.parametrize("value", [NAN, INF, -INF, 1e300, -1e300, 1e-170, -1e-170, "0.3", None, True])
def test_config_field_outside_its_range_is_refused(field, value):
    lo, hi, _ = shield.types.LIMITS[f"config.{field}"]
    if not isinstance(value, str | type(None) | bool) and lo <= value <= hi:
        assert getattr(Config(**{field: value}), field) == value
        return
    with pytest.raises(ShieldInputError) as ei:
        Config(**{field: value})
    assert ei.value.field == f"config.{field}"


# ------------------------------------------------------------------------------------------
# Validation bypassed: NaN written into a validated object


BOX = ("bounds[0]", "bounds[1]", "bounds[2]", "bounds[3]")  # an exact box, bound by bound


def _objects(sc: Scene) -> list[tuple[str, Any, str]]:
    """(place, object, field) for every number field of every object of the scene."""
    out = [("ego", sc.ego, f) for f in ("v", "a")]
    for i, z in enumerate(sc.zones):
        out += [(f"zones[{i}]", z, f) for f in ("enter", "exit", "length_on_lane")]
    for i, ln in enumerate(sc.lanes):
        out += [(f"lanes[{i}]", ln, f) for f in ("v_max", "visible_until")]
        for m, t in enumerate(ln.tracks):
            fields = ("d", "v", "sigma_d", "sigma_v", "length") if t.bounds is None else ("length", *BOX)
            out += [(f"lanes[{i}].tracks[{m}]", t, f) for f in fields]
    if sc.front is not None:
        out += [("front", sc.front, f) for f in ("gap", "v", "sigma_d", "sigma_v")]
    return out


# The ego inside a zone that only a blocking track keeps it from leaving: dropping that track
# (as a NaN would if a comparison let it) turns "nothing is safe" into "+1.5 is safe".
BLOCKED = Scene(
    Ego(8.0, 0.0),
    (Zone(-1.0, 6.0, "A", 4.0),),
    (Lane("A", 10.0, INF, (Track.from_bounds(-3.0, -1.0, 0.0, 2.0, 4.0, "stalled"),)),),
)
BASES = {"base": BASE, "blocked": BLOCKED}
BYPASS = [(name, place, field) for name, sc in BASES.items() for place, _, field in _objects(sc)]


def _with(sc: Scene, place: str, field: str, value: Any) -> Scene:
    """A copy of the scene with ``value`` written into a field, bypassing validation."""
    fresh = Scene.from_dict(sc.to_dict())
    for p, obj, f in _objects(fresh):
        if (p, f) == (place, field):
            if f in BOX:
                box = list(obj.bounds)
                box[BOX.index(f)] = value
                object.__setattr__(obj, "bounds", tuple(box))
            else:
                object.__setattr__(obj, f, value)
    return fresh


def _get(sc: Scene, place: str, field: str) -> Any:
    obj = next(o for p, o, f in _objects(sc) if (p, f) == (place, field))
    return obj.bounds[BOX.index(field)] if field in BOX else getattr(obj, field)


def _probes(value: float | None, field: str) -> list[float | None]:
    if value is None:
        return [None, 0.5, 5.0, 50.0]
    if math.isinf(value):
        return [value, 0.0, 50.0, 1e5]
    if field in BOX:  # keep the box ordered: probe around the value
        return sorted({value, value - 0.5, value + 0.5})
    lo = 0.0 if field.startswith("sigma") or field in ("v_max", "length", "length_on_lane") else -50.0
    out = {value, value / 2, value * 2, lo + 1e-3, 60.0, 0.0 if lo < 0 else 1e-3}
    return sorted(out)


def _verdicts(sc: Scene) -> tuple[set[float], bool, Any] | None:
    try:
        acts = shield.safe_actions(sc)
        safe = set(acts)
        # the other entry points decide the same fast verdicts, NaN or not
        assert {j for j in DEFAULT_CONFIG.actions if shield.is_safe_action(sc, j)} == safe
        assert shield.safe_actions_under(sc, (DEFAULT_CONFIG, DEFAULT_CONFIG)) == (acts, acts)
        return safe, shield.is_safe_state(sc), shield.emergency_action(sc)
    except ShieldInputError:
        return None


@pytest.mark.parametrize(("base", "place", "field"), BYPASS, ids=[f"{b}:{p}.{f}" for b, p, f in BYPASS])
def test_nan_written_into_a_validated_object_never_reads_safe(base, place, field):
    scene = BASES[base]
    broken = _with(scene, place, field, NAN)
    got = _verdicts(broken)
    if got is None:
        return  # refused: fail closed
    safe, pss, ea = got
    orig = _get(scene, place, field)
    for x in _probes(orig, field):
        try:
            sc = _with(scene, place, field, x)
            ref = _verdicts(sc)
        except ShieldInputError:
            continue
        if ref is None:
            continue
        assert safe <= ref[0], (x, safe, ref[0])
        assert not pss or ref[1], x
        if ea.verified:
            assert shield.check(sc, ea.jerk).safe, (x, ea)


def test_the_bypass_oracle_catches_a_shield_that_drops_nan_tracks(monkeypatch):
    """The deliberately broken shield of the issue (a NaN track box is silently dropped) is
    caught: with NaN in the blocking track's box more jerks come out safe than for any
    real value of it."""
    real = shield.verifier.earliest_arrival

    def dropping(d_lo: float, v_hi: float, v_cap: float, a: float) -> float:
        return math.inf if d_lo != d_lo else real(d_lo, v_hi, v_cap, a)

    monkeypatch.setattr(shield.verifier, "earliest_arrival", dropping)
    with pytest.raises(AssertionError):
        test_nan_written_into_a_validated_object_never_reads_safe(
            "blocked", "lanes[0].tracks[0]", "bounds[0]"
        )


@pytest.mark.parametrize(
    ("place", "field"), [("ego", "v"), ("lanes[0].tracks[0]", "d"), ("zones[0]", "exit")]
)
def test_the_issue_probes_of_bypassed_nan_now_raise(place, field):
    """The issue's probes: a NaN d dropped the blocking track (every action safe); a NaN ego
    speed made is_safe_state True."""
    broken = _with(BASE, place, field, NAN)
    for call in (
        shield.safe_actions,
        shield.is_safe_state,
        shield.emergency_action,
        lambda s: shield.check(s, 0.0),
    ):
        with pytest.raises(ShieldInputError) as ei:
            call(broken)
        assert ei.value.field.startswith(place.split(".")[0].split("[")[0])


@pytest.mark.parametrize("field", [f for f in Config.__dataclass_fields__ if f != "actions"])
def test_nan_written_into_a_validated_config_is_refused(field):
    cfg = Config()
    object.__setattr__(cfg, field, NAN)
    for call in (
        shield.safe_actions,
        shield.is_safe_state,
        shield.emergency_action,
        lambda s, c: shield.is_safe_action(s, 0.0, c),
        lambda s, c: shield.safe_actions_under(s, (c,)),
        lambda s, c: shield.safe_actions_under(s, (Config(), c)),  # shared with a sound config
        lambda s, c: shield.safe_actions_under(s, (c, Config())),
    ):
        with pytest.raises(ShieldInputError):
            call(BASE, cfg)


# ------------------------------------------------------------------------------------------
# The batch API: the same bad numbers in the arrays


BATCH_FIELDS = [
    *("ego_v", "ego_a", "zone_enter", "zone_exit", "lane_v_max"),
    *("track_d", "track_v", "track_sigma_d", "track_sigma_v"),
    *("front_gap", "front_v", "front_sigma_d", "front_sigma_v"),
]


@pytest.mark.parametrize("field", BATCH_FIELDS)
@pytest.mark.parametrize("value", [NAN, INF, -INF, 1e300])
def test_batch_bad_numbers_raise_with_the_row(field, value):
    lanes = tuple(
        Lane(ln.id, ln.v_max, ln.visible_until, tuple(t for t in ln.tracks if t.bounds is None))
        for ln in BASE.lanes
    )
    plain = Scene(BASE.ego, BASE.zones, lanes, BASE.front)
    batch = BatchScenes.from_scenes([plain, plain, plain])
    arrays = {k: (np.array(v, copy=True) if isinstance(v, np.ndarray) else v) for k, v in vars(batch).items()}
    arr = arrays[field]
    arr.reshape(3, -1)[1, 0] = value
    with pytest.raises(ShieldInputError) as ei:
        safe_action_masks(BatchScenes(**arrays), Config())
    assert ei.value.row == 1


# ------------------------------------------------------------------------------------------
# The command line


CLI_BAD = {
    "deep-nesting": b"[" * 100_000,
    "huge-integer": b'{"ego": {"v": ' + b"9" * 5000 + b', "a": 0}}',
    "not-utf8": b'{"ego": {"v": 1.0, "a": 0.0}, "zones": [], "lanes": [], "front": null, "x": "\xff\xfe"}',
    "bad-json": b'{"ego": ',
    "nan-literal": b'{"ego": {"v": NaN, "a": 0}, "zones": [], "lanes": [], "front": null}',
    "infinity-literal": b'{"ego": {"v": Infinity, "a": 0}, "zones": [], "lanes": [], "front": null}',
    "empty": b"",
    "array": b"[1, 2]",
}


@pytest.mark.parametrize("kind", list(CLI_BAD))
def test_cli_check_exits_2_with_one_line_on_unreadable_input(kind, tmp_path: Path, capsys):
    p = tmp_path / "scene.json"
    p.write_bytes(CLI_BAD[kind])
    assert main(["check", str(p)]) == 2
    out, err = capsys.readouterr()
    assert out == "" and err.count("\n") == 1 and "Traceback" not in err and err.startswith("error: ")


@settings(max_examples=40, deadline=None, suppress_health_check=list(HealthCheck))
@given(
    st.sampled_from(LEAVES),
    st.sampled_from([None, "nan", True, "x", [], {}, 1e300, -1e300]),
)
def test_cli_check_refuses_a_bad_number_naming_the_place(tmp_path_factory, path, value):
    p = tmp_path_factory.mktemp("cli") / "scene.json"
    p.write_text(json.dumps(replaced(BASE_JSON, path, value)))
    import contextlib
    import io

    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        code = main(["check", str(p)])
    assert code == 2 and dotted(path) in err.getvalue(), err.getvalue()


@pytest.mark.parametrize(
    "args,needle",
    [
        (["--budget", "nan"], "--budget"),
        (["--budget", "-5"], "--budget"),
        (["--budget", "inf"], "--budget"),
        (["--budget", "1", "--seed", "-1"], "--seed"),
        (["--budget", "1", "--max-scenes", "0"], "--max-scenes"),
        (["--budget", "1", "--jobs", "0"], "--jobs"),
    ],
)
def test_cli_fuzz_refuses_bad_arguments(args, needle, capsys):
    assert main(["fuzz", "--no-progress", *args]) == 2
    err = capsys.readouterr().err
    assert needle in err and err.count("\n") == 1
