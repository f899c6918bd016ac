"""Fail closed (DESIGN.md "Scene"/"Config"): input the shield cannot check raises
``ShieldInputError`` naming the field, never a verdict, for every public entry point.

A valid baseline scene is built from plain parts; one field at a time is replaced by
Hypothesis-generated garbage (None, bools, strings, NaN, infinities, containers, complex
numbers, values of the wrong sign, ...), for every field of every type and of the config
and for the jerk argument. The whole construct-and-call is inside ``pytest.raises``: the
error may come from a constructor or from the entry point, but it must be a
``ShieldInputError`` and its ``field`` must name the field. Any other exception or any
returned verdict fails the test.
"""

from __future__ import annotations

import copy
import math

import oracles as O  # noqa: E402
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import shield  # noqa: E402
from shield import Config, Ego, FrontVehicle, Lane, Scene, ShieldInputError, Track, Zone  # noqa: E402

# ------------------------------------------------------------------------------------------
# the baseline scene, as plain parts


def base_parts() -> dict:
    return {
        "ego": {"v": 5.0, "a": 0.0},
        "zone": {"enter": 10.0, "exit": 20.0, "lane": "A", "length_on_lane": 4.0},
        "lane": {"id": "A", "v_max": 10.0, "visible_until": 50.0},
        "track": {"d": 30.0, "v": 5.0, "sigma_d": 0.1, "sigma_v": 0.1, "length": 4.5, "bounds": None},
        "front": {"gap": 30.0, "v": 5.0, "sigma_d": 0.1, "sigma_v": 0.1},
        "config": {},
        "call": {"jerk": 0.0},
    }


def build(parts: dict):
    """Scene, config and jerk from the parts (``parts["scene"]`` overrides Scene arguments)."""
    track = Track(**parts["track"])
    lane_kw = dict(parts["lane"])
    tracks = lane_kw.pop("tracks", (track,))
    scene_kw = {
        "ego": Ego(**parts["ego"]),
        "zones": (Zone(**parts["zone"]),),
        "lanes": (Lane(**lane_kw, tracks=tracks),),
        "front": FrontVehicle(**parts["front"]),
    }
    scene_kw.update(parts.get("scene", {}))
    scene = Scene(**scene_kw)
    cfg = Config(**parts["config"])
    return scene, cfg, parts["call"]["jerk"]


def call(api: str, scene, cfg, jerk):
    if api == "safe_actions":
        return shield.safe_actions(scene, cfg)
    if api == "check":
        return shield.check(scene, jerk, cfg)
    if api == "is_safe_state":
        return shield.is_safe_state(scene, cfg)
    if api == "emergency_action":
        return shield.emergency_action(scene, cfg)
    raise AssertionError(api)


APIS = ["safe_actions", "check", "is_safe_state", "emergency_action"]


def test_baseline_is_valid_and_gives_verdicts():
    scene, cfg, jerk = build(base_parts())
    for api in APIS:
        call(api, scene, cfg, jerk)


# ------------------------------------------------------------------------------------------
# garbage by kind

_NONREAL = st.one_of(
    st.none(),
    st.booleans(),
    st.text(max_size=5),
    st.just(float("nan")),
    st.just(-float("nan")),
    st.lists(st.floats(allow_nan=False), max_size=3),
    st.dictionaries(st.text(max_size=2), st.integers(), max_size=2),
    st.complex_numbers(allow_nan=False, allow_infinity=False, max_magnitude=10),
    st.binary(max_size=3),
    st.builds(object),
    st.just(Ego(1.0, 0.0)),
    st.just([1.0]),
    st.just((1.0, 2.0)),
)
REAL = st.one_of(_NONREAL, st.just(math.inf), st.just(-math.inf))
NONNEG = st.one_of(
    REAL, st.floats(max_value=-1e-300, allow_nan=False, allow_infinity=False), st.integers(-100, -1)
)
POS = st.one_of(
    REAL, st.floats(max_value=0.0, allow_nan=False, allow_infinity=False), st.just(0), st.just(-0.0)
)
NEG = st.one_of(REAL, st.floats(min_value=0.0, allow_nan=False, allow_infinity=False), st.just(0))
VISIBLE = st.one_of(_NONREAL, st.just(-math.inf))  # +inf is valid (fully visible)
OPT_POS = st.one_of(
    st.booleans(),
    st.text(max_size=3),
    st.just(float("nan")),
    st.just(math.inf),
    st.floats(max_value=0.0, allow_nan=False, allow_infinity=False),
    st.lists(st.floats(), max_size=2),
)
LANE_ID = st.one_of(
    st.none(),
    st.booleans(),
    st.floats(allow_nan=True),
    st.lists(st.integers(), max_size=2),
    st.binary(max_size=2),
    st.builds(object),
)
OBJ_SEQ = st.one_of(  # not a sequence of the right objects
    st.none(),
    st.sampled_from(["", b"", bytearray(b""), b"\x01"]),
    st.integers(),
    st.floats(),
    st.text(min_size=1, max_size=3),
    st.lists(
        st.one_of(st.integers(), st.none(), st.text(max_size=2), st.just(Ego(1.0, 0.0))),
        min_size=1,
        max_size=3,
    ),
    st.dictionaries(st.text(max_size=2), st.integers(), min_size=1, max_size=2),
    st.builds(object),
)
ACTIONS = st.one_of(
    st.none(),
    st.just(()),
    st.just([]),
    st.floats(),
    st.text(max_size=3),
    st.lists(
        st.one_of(st.just(float("nan")), st.just(math.inf), st.booleans(), st.text(max_size=2), st.none()),
        min_size=1,
        max_size=3,
    ).map(lambda xs: [0.0, *xs]),
)
NOT_EGO = st.one_of(
    st.none(), st.integers(), st.text(max_size=3), st.just({"v": 1.0, "a": 0.0}), st.just((1.0, 0.0))
)
NOT_FRONT = st.one_of(
    st.integers(), st.text(max_size=3), st.just({"gap": 1.0, "v": 0.0}), st.just(Ego(1.0, 0.0))
)

# (part, key, garbage strategy, expected error field prefix)
FIELDS = [
    ("ego", "v", NONNEG, "ego.v"),
    ("ego", "a", REAL, "ego.a"),
    ("zone", "enter", REAL, "zone.enter"),
    ("zone", "exit", REAL, "zone.exit"),
    ("zone", "lane", LANE_ID, "zone.lane"),
    ("zone", "length_on_lane", OPT_POS, "zone.length_on_lane"),
    ("lane", "id", LANE_ID, "lane.id"),
    ("lane", "v_max", POS, "lane.v_max"),
    ("lane", "visible_until", VISIBLE, "lane.visible_until"),
    ("lane", "tracks", OBJ_SEQ, "lane.tracks"),
    ("track", "d", REAL, "track.d"),
    ("track", "v", REAL, "track.v"),
    ("track", "sigma_d", NONNEG, "track.sigma_d"),
    ("track", "sigma_v", NONNEG, "track.sigma_v"),
    ("track", "length", OPT_POS, "track.length"),
    (
        "track",
        "bounds",
        st.one_of(
            st.just((1.0, 2.0)),
            st.just((0.0, 1.0, 2.0, float("nan"))),
            st.just((5.0, 1.0, 0.0, 1.0)),
            st.just((0.0, 1.0, 3.0, 2.0)),
            st.just((0.0, 1.0, -2.0, -1.0)),
            st.just((0.0, True, 1.0, 2.0)),
            st.just("abcd"),
            st.integers(),
        ),
        "track.bounds",
    ),
    ("front", "gap", REAL, "front.gap"),
    ("front", "v", REAL, "front.v"),
    ("front", "sigma_d", NONNEG, "front.sigma_d"),
    ("front", "sigma_v", NONNEG, "front.sigma_v"),
    ("scene", "ego", NOT_EGO, "ego"),
    ("scene", "zones", OBJ_SEQ, "zones"),
    ("scene", "lanes", OBJ_SEQ, "lanes"),
    ("scene", "front", NOT_FRONT, "front"),
    ("config", "dt", POS, "config.dt"),
    ("config", "actions", ACTIONS, "config.actions"),
    ("config", "j_emg", POS, "config.j_emg"),
    ("config", "sg_d", NONNEG, "config.sg_d"),
    ("config", "sg_t", NONNEG, "config.sg_t"),
    ("config", "k", NONNEG, "config.k"),
    ("config", "v_max", POS, "config.v_max"),
    ("config", "a_max", POS, "config.a_max"),
    ("config", "a_min", NEG, "config.a_min"),
    ("config", "other_a_max", POS, "config.other_a_max"),
    ("config", "front_b_max", POS, "config.front_b_max"),
    ("call", "jerk", REAL, "jerk"),
]


def _expected_field_ok(got: str, expected: str, part: str, key: str) -> bool:
    if got.startswith(expected):
        return True
    # a garbage scene member is reported by its index (zones[0]) or the member's own type
    if part == "scene" and key in ("zones", "lanes"):
        return got.startswith(key) or (key == "lanes" and got.startswith("zones[0].lane"))
    # a garbage lane id can leave the zone pointing at an unknown lane, or vice versa
    return key in ("id", "lane") and got in ("zones[0].lane", "lanes[0].id")


@settings(max_examples=O.n_examples(400), deadline=None)
@given(st.sampled_from(range(len(FIELDS))), st.sampled_from(APIS), st.data())
def test_garbage_in_any_field_raises_shield_input_error_naming_it(idx, api, data):
    part, key, strategy, expected = FIELDS[idx]
    if part == "call":
        api = "check"  # the jerk is an argument of check only
    value = data.draw(strategy, label=f"{part}.{key}")
    parts = base_parts()
    parts.setdefault(part, {})[key] = value
    with pytest.raises(ShieldInputError) as ei:
        scene, cfg, jerk = build(parts)
        verdict = call(api, scene, cfg, jerk)
        pytest.fail(f"a verdict on garbage {part}.{key} = {value!r}: {verdict!r}")
    assert _expected_field_ok(ei.value.field, expected, part, key), (
        part,
        key,
        value,
        ei.value.field,
        str(ei.value),
    )
    assert ei.value.field in str(ei.value)


@pytest.mark.parametrize("api", APIS)
@pytest.mark.parametrize(
    "part,key,value,field",
    [
        ("ego", "v", float("nan"), "ego.v"),
        ("ego", "v", math.inf, "ego.v"),
        ("ego", "v", -0.1, "ego.v"),
        ("ego", "v", 14.000001, "ego.v"),  # above config.v_max
        ("ego", "a", 2.5, "ego.a"),  # above a_max
        ("ego", "a", -8.5, "ego.a"),  # below a_min
        ("ego", "a", float("nan"), "ego.a"),
        ("track", "v", -0.4, "lanes[0].tracks[0].v"),  # v + 3 sigma_v = -0.1 < 0
        ("track", "sigma_v", -0.1, "track.sigma_v"),
        ("track", "sigma_d", -1e-9, "track.sigma_d"),
        ("front", "v", -0.31, "front.v"),  # v + 3 sigma_v < 0
        ("front", "sigma_d", -0.1, "front.sigma_d"),
        ("zone", "exit", 10.0, "zone.exit"),  # exit == enter
        ("zone", "exit", 9.0, "zone.exit"),  # exit < enter
        ("zone", "lane", "B", "zones[0].lane"),  # unknown lane id
        ("lane", "visible_until", float("nan"), "lane.visible_until"),
        ("lane", "v_max", 0.0, "lane.v_max"),
        ("config", "j_emg", 0.0, "config.j_emg"),
        ("config", "a_min", 0.0, "config.a_min"),
        ("config", "a_max", -1.0, "config.a_max"),
        ("config", "dt", -0.3, "config.dt"),
        ("config", "k", -3.0, "config.k"),
        ("config", "actions", (), "config.actions"),
        ("config", "actions", (0.0, float("nan")), "config.actions[1]"),
    ],
)
def test_named_invalid_inputs(api, part, key, value, field):
    parts = base_parts()
    parts[part][key] = value
    with pytest.raises(ShieldInputError) as ei:
        scene, cfg, jerk = build(parts)
        call(api, scene, cfg, jerk)
    assert ei.value.field == field, (ei.value.field, str(ei.value))


@pytest.mark.parametrize("jerk", [float("nan"), math.inf, -math.inf, True, "1.5", None, [1.0], 1j])
def test_invalid_jerk_for_check(jerk):
    scene, cfg, _ = build(base_parts())
    with pytest.raises(ShieldInputError) as ei:
        shield.check(scene, jerk, cfg)
    assert ei.value.field == "jerk"


@pytest.mark.parametrize("api", APIS)
def test_ego_limits_follow_the_config(api):
    """The same ego is valid or not depending on the config's limits."""
    parts = base_parts()
    parts["ego"] = {"v": 12.0, "a": 1.5}
    scene, _, jerk = build(parts)
    call(api, scene, Config(), jerk)
    for cfg, field in (
        (Config(v_max=11.0), "ego.v"),
        (Config(a_max=1.0), "ego.a"),
        (Config(a_min=-1.0), None),
    ):
        if field is None:
            call(api, scene, cfg, jerk)  # a = 1.5 is within [-1, 2]
            continue
        with pytest.raises(ShieldInputError) as ei:
            call(api, scene, cfg, jerk)
        assert ei.value.field == field


@pytest.mark.parametrize("api", APIS)
def test_duplicate_lane_ids_and_lanes_feeding_no_or_two_zones(api):
    lane_a = Lane("A", 10.0, 50.0, ())
    lane_b = Lane("B", 10.0, 50.0, ())
    ego = Ego(5.0, 0.0)
    cases = [
        (lambda: Scene(ego, (Zone(10, 20, "A"),), (lane_a, Lane("A", 12.0, 5.0, ()))), "lanes[1].id"),
        (lambda: Scene(ego, (Zone(10, 20, "A"),), (lane_a, lane_b)), "lanes[1].id"),  # B feeds no zone
        (lambda: Scene(ego, (Zone(10, 20, "A"), Zone(30, 40, "A")), (lane_a,)), "zones[1].lane"),
        (lambda: Scene(ego, (Zone(10, 20, "C"),), (lane_a,)), "zones[0].lane"),
        (lambda: Scene(ego, (Zone(10, 20, 1),), (lane_a,)), "zones[0].lane"),  # 1 is not "A"
    ]
    for make, field in cases:
        with pytest.raises(ShieldInputError) as ei:
            call(api, make(), Config(), 0.0)
        assert ei.value.field == field


@pytest.mark.parametrize("api", APIS)
def test_wrong_scene_or_config_objects(api):
    scene, cfg, _ = build(base_parts())
    for bad_scene in (None, {"ego": {"v": 1, "a": 0}}, scene.to_dict(), "scene", 3):
        with pytest.raises(ShieldInputError) as ei:
            call(api, bad_scene, cfg, 0.0)
        assert ei.value.field == "scene"
    for bad_cfg in ({"dt": 0.3}, "config", 3, cfg.to_dict()):
        with pytest.raises(ShieldInputError) as ei:
            call(api, scene, bad_cfg, 0.0)
        assert ei.value.field == "config"


@pytest.mark.parametrize("api", APIS)
def test_noisy_negative_measured_speed_with_a_valid_box_is_accepted(api):
    """v may be negative when the noise is large; only v + k sigma_v < 0 is invalid."""
    parts = base_parts()
    parts["track"].update(v=-0.5, sigma_v=0.2)  # -0.5 + 0.6 = 0.1 >= 0
    parts["front"].update(v=-0.3, sigma_v=0.1)  # -0.3 + 0.3 = 0 (boundary: valid)
    scene, cfg, jerk = build(parts)
    out = call(api, scene, cfg, jerk)
    assert out is not None
    # the box is [max(0, -0.5 - 0.6), -0.5 + 0.6] = [0, 0.1]: from d_lo = 29.7 at v_hi = 0.1
    # accelerating at 1 m/s^2 the track arrives at 7.61 s (the ghost at 50 / 10 = 5 s)
    arr, who = shield.verifier.zone_arrival(scene, 0, cfg)
    assert who == "ghost" and abs(arr - 5.0) < 1e-12
    lane = scene.lanes[0]
    seen = Scene(scene.ego, scene.zones, (Lane(lane.id, lane.v_max, math.inf, lane.tracks),), scene.front)
    arr, who = shield.verifier.zone_arrival(seen, 0, cfg)
    assert who == "track 0" and abs(arr - (-0.1 + math.sqrt(0.01 + 2 * 29.7))) < 1e-9
    # with k = 0 the same measurement is invalid
    with pytest.raises(ShieldInputError) as ei:
        call(api, scene, Config(k=0.0), jerk)
    assert ei.value.field == "lanes[0].tracks[0].v"


def test_exact_box_tracks_ignore_k_and_accept_a_negative_v_lo():
    t = Track.from_bounds(20.0, 22.0, -1.0, 3.0)
    scene = Scene(Ego(5.0, 0.0), (Zone(10, 20, "A"),), (Lane("A", 10.0, 50.0, (t,)),))
    for api in APIS:
        call(api, scene, Config(k=0.0), 0.0)


def test_a_rejected_scene_never_leaves_a_partial_verdict():
    """The verdict functions are pure: an error on one call leaves later calls unaffected."""
    parts = base_parts()
    good, cfg, _ = build(parts)
    before = shield.safe_actions(good, cfg)
    bad = copy.deepcopy(parts)
    bad["track"]["v"] = -1.0
    with pytest.raises(ShieldInputError):
        shield.safe_actions(build(bad)[0], cfg)
    assert shield.safe_actions(good, cfg) == before


# ------------------------------------------------------------------------------------------
# regressions: found by this file at b7b223e's parent (huge ints raised OverflowError,
# Lane(tracks="") / Scene(zones=b"") were accepted as empty, Config(actions=b"\x01") as (1.0,),
# Config(dt=5e-324) crashed check() with OverflowError); fixed in 5a35c77


@pytest.mark.parametrize(
    "part,key", [("ego", "v"), ("track", "d"), ("front", "gap"), ("config", "dt"), ("call", "jerk")]
)
def test_huge_python_ints_raise_shield_input_error(part, key):
    parts = base_parts()
    parts[part][key] = 10**400
    with pytest.raises(ShieldInputError) as ei:
        scene, cfg, jerk = build(parts)
        shield.check(scene, jerk, cfg)
    assert ei.value.field.endswith(key)


@pytest.mark.parametrize(
    "make",
    [
        lambda: Lane("A", 10.0, 50.0, ""),
        lambda: Lane("A", 10.0, 50.0, b""),
        lambda: Scene(Ego(1.0, 0.0), b"", ()),
        lambda: Scene(Ego(1.0, 0.0), (), b""),
        lambda: Config(actions=b"\x01"),
    ],
    ids=["tracks_empty_str", "tracks_empty_bytes", "zones_bytes", "lanes_bytes", "actions_bytes"],
)
def test_strings_and_bytes_are_not_sequences_of_objects(make):
    with pytest.raises(ShieldInputError):
        make()


def test_tiny_dt_is_rejected_or_checked_not_a_crash():
    scene = Scene(
        Ego(5.0, 0.0),
        (Zone(-1.0, 20.0, "A"),),
        (Lane("A", 10.0, 100.0, ()),),
        FrontVehicle(100.0, 5.0, 0.0, 0.0),
    )
    try:
        v = shield.check(scene, 1.0, Config(dt=5e-324))
    except ShieldInputError as e:
        assert e.field == "config.dt"
    else:
        assert isinstance(v.safe, bool)


@pytest.mark.parametrize(
    ("jerk", "message"),
    [
        ("1.5", "expected a real number, got str"),
        (None, "expected a real number, got null"),
        (10**400, "too large for a float"),
        (math.inf, "must be finite, got inf"),
        (float("nan"), "is NaN"),
        (1e4, "must lie in [-1000, 1000], got 10000.0"),
        (True, "expected a real number, got bool"),
    ],
)
def test_invalid_jerk_message_says_what_was_wrong(jerk, message):
    scene, cfg, _ = build(base_parts())
    with pytest.raises(ShieldInputError) as ei:
        shield.check(scene, jerk, cfg)
    assert ei.value.field == "jerk"
    assert message in str(ei.value)


def test_emergency_action_reasons_and_verified_flag():
    """``verified`` is a bool (not merely falsy) and the reason says which case applied."""
    free = Scene(Ego(5.0, 0.0), (), ())
    ea = shield.emergency_action(free)
    assert ea.verified is True and ea.reason == "PSA" and ea.jerk == 0.0
    # inside a zone with a worst-case vehicle already there: no PSA jerk, brake
    cfg = Config()
    stuck = Scene(
        Ego(0.5, 0.0),
        (Zone(-1.0, 5.0, "L"),),
        (Lane("L", 14.0, math.inf, (Track(-2.0, 10.0, 0.0, 0.0),)),),
    )
    ea = shield.emergency_action(stuck, cfg)
    assert ea.verified is False and ea.jerk == -cfg.j_emg and ea.reason == "no PSA jerk: braking"
