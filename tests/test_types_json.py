"""JSON round trip of Scene and Config (DESIGN.md "Scene": every infinity is the string
``"inf"``, ``null`` where a number is expected is an error, a missing or an unknown key is an
error, optional keys are omitted when absent), and the verdict's JSON form."""

from __future__ import annotations

import copy
import json
import math

import oracles as O  # noqa: E402
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import shield  # noqa: E402
from shield import Config, Ego, FrontVehicle, Lane, Scene, ShieldInputError, Track, Zone  # noqa: E402

FIN = st.floats(-1e5, 1e5, allow_nan=False, allow_infinity=False)
NONNEG = st.floats(0.0, 100.0)
POS = st.floats(1e-3, 100.0)
IDS = st.one_of(st.integers(-5, 50), st.text(max_size=4))


@st.composite
def tracks(draw):
    if draw(st.booleans()):
        d_lo = draw(FIN)
        v_lo = draw(st.floats(-5.0, 30.0))
        return Track.from_bounds(
            d_lo, d_lo + draw(NONNEG), v_lo, max(v_lo, 0.0) + draw(NONNEG), draw(st.none() | POS),
            draw(st.none() | IDS),
        )  # fmt: skip
    sv = draw(NONNEG)
    v = draw(st.floats(-3 * sv, 40.0)) if sv > 0 else draw(st.floats(0.0, 40.0))
    return Track(draw(FIN), v, draw(NONNEG), sv, draw(st.none() | POS), draw(st.none() | IDS))


@st.composite
def scenes(draw):
    n = draw(st.integers(0, 3))
    ids = draw(
        st.lists(st.one_of(st.integers(-5, 50), st.text(max_size=4)), min_size=n, max_size=n, unique=True)
    )
    zones, lanes = [], []
    for lid in ids:
        enter = draw(FIN)
        zones.append(Zone(enter, enter + draw(POS), lid, draw(st.none() | POS)))
        vis = draw(st.one_of(st.just(math.inf), FIN))
        lane_tracks = draw(
            st.lists(tracks(), max_size=3, unique_by=lambda t: t.id if t.id is not None else id(t))
        )
        lanes.append(Lane(lid, draw(POS), vis, tuple(lane_tracks)))
    sv = draw(NONNEG)
    front = draw(
        st.none()
        | st.builds(FrontVehicle, FIN, st.floats(0.0, 40.0), NONNEG, st.just(sv), st.none() | IDS)
        | st.builds(FrontVehicle.from_bounds, st.just(1.0), st.just(2.0), st.just(0.5), st.just(3.0), IDS)
    )
    ego = Ego(draw(st.floats(0.0, 30.0)), draw(st.floats(-10.0, 10.0)))
    return Scene(ego, tuple(zones), tuple(lanes[::-1] if draw(st.booleans()) else lanes), front)


@settings(max_examples=O.n_examples(200), deadline=None)
@given(scenes())
def test_scene_json_round_trip(scene):
    text = json.dumps(scene.to_dict(), allow_nan=False)  # no NaN / Infinity in the JSON
    back = Scene.from_dict(json.loads(text))
    assert back == scene
    assert back.to_dict() == scene.to_dict()
    for lane, raw in zip(scene.lanes, json.loads(text)["lanes"], strict=True):
        assert (raw["visible_until"] == "inf") == math.isinf(lane.visible_until)
        for t, rt in zip(lane.tracks, raw["tracks"], strict=True):  # optional keys omitted
            assert ("length" in rt) == (t.length is not None) and ("id" in rt) == (t.id is not None)
            assert ("bounds" in rt) != ("d" in rt)


def test_infinite_visible_until_is_the_string_inf_and_finite_values_stay_numbers():
    sc = Scene(
        Ego(3.0, 0.0),
        (Zone(5.0, 9.0, "a"), Zone(12.0, 15.0, 7)),
        (Lane("a", 10.0, math.inf, ()), Lane(7, 8.0, -2.5, ())),
    )
    d = sc.to_dict()
    assert d["lanes"][0]["visible_until"] == "inf"
    assert d["lanes"][1]["visible_until"] == -2.5
    assert Scene.from_dict(json.loads(json.dumps(d))).lanes[0].visible_until == math.inf
    # the ghost survives the round trip: a hidden vehicle at -2.5 is already at the zone
    back = Scene.from_dict(json.loads(json.dumps(d)))
    assert shield.verifier.zone_arrival(back, 1, Config())[0] == 0.0
    assert shield.safe_actions(back) == shield.safe_actions(sc)


def _base() -> Scene:
    return Scene(
        Ego(5.0, 0.0),
        (Zone(10.0, 20.0, "A", 4.0),),
        (
            Lane(
                "A",
                10.0,
                math.inf,
                (Track(30.0, 5.0, 0.1, 0.1, 4.5), Track.from_bounds(40.0, 41.0, 2.0, 3.0)),
            ),
        ),
        FrontVehicle(30.0, 5.0, 0.2, 0.2),
    )


def _delete(d: dict, path: tuple) -> dict:
    dd = copy.deepcopy(d)
    o = dd
    for p in path[:-1]:
        o = o[p]
    del o[path[-1]]
    return dd


REQUIRED_KEYS = [
    ("ego",),
    ("ego", "v"),
    ("ego", "a"),
    ("zones", 0, "enter"),
    ("zones", 0, "exit"),
    ("zones", 0, "lane"),
    ("lanes", 0, "id"),
    ("lanes", 0, "v_max"),
    ("lanes", 0, "visible_until"),
    ("lanes", 0, "tracks", 0, "d"),
    ("lanes", 0, "tracks", 0, "v"),
    ("front", "gap"),
    ("front", "v"),
    ("zones",),  # the lane then feeds no zone
    ("lanes",),  # the zone then names an unknown lane
]

# keys whose absence silently makes the scene *less* conservative: a missing front vehicle, a
# lane without its tracks, a measurement without its noise, an empty scene
FAIL_OPEN_KEYS = [
    ("front",),
    ("lanes", 0, "tracks"),
    ("lanes", 0, "tracks", 0, "sigma_d"),
    ("lanes", 0, "tracks", 0, "sigma_v"),
    ("front", "sigma_d"),
    ("front", "sigma_v"),
    ("lanes", 0, "tracks", 1, "bounds"),  # an exact box is written alone: nothing is left of it
]


def _ids(keys):
    return [".".join(map(str, k)) for k in keys]


@pytest.mark.parametrize("path", REQUIRED_KEYS, ids=_ids(REQUIRED_KEYS))
def test_missing_key_is_an_error_naming_it(path):
    d = json.loads(json.dumps(_base().to_dict()))
    with pytest.raises(ShieldInputError) as ei:
        Scene.from_dict(_delete(d, path))
    leaf = str(path[-1])
    assert leaf in ei.value.field or path in (("zones",), ("lanes",)), (path, ei.value.field)


@pytest.mark.parametrize("path", FAIL_OPEN_KEYS, ids=_ids(FAIL_OPEN_KEYS))
def test_missing_key_that_would_drop_a_worst_case_is_an_error(path):
    d = json.loads(json.dumps(_base().to_dict()))
    with pytest.raises(ShieldInputError):
        Scene.from_dict(_delete(d, path))


def test_missing_zones_and_lanes_together_is_an_error():
    d = json.loads(json.dumps(_base().to_dict()))
    with pytest.raises(ShieldInputError):
        Scene.from_dict(_delete(_delete(d, ("zones",)), ("lanes",)))


def test_what_a_dropped_front_key_would_cost():
    """Why FAIL_OPEN_KEYS matter: dropping the front vehicle turns a rejected jerk into a
    safe one (the front vehicle is 1 m ahead and standing)."""
    sc = Scene(Ego(8.0, 0.0), front=FrontVehicle(1.0, 0.0, 0.0, 0.0))
    d = json.loads(json.dumps(sc.to_dict()))
    assert shield.safe_actions(sc) == ()
    try:
        lost = Scene.from_dict(_delete(d, ("front",)))
    except ShieldInputError:
        return  # fixed: the missing key is an error
    assert lost.front is None and shield.safe_actions(lost) == Config().actions


@pytest.mark.parametrize(
    "mutate,field",
    [
        (lambda d: d["lanes"].__setitem__(0, "A"), "lanes[0]"),
        (lambda d: d["zones"].__setitem__(0, None), "zones[0]"),
        (lambda d: d.__setitem__("front", [30.0, 5.0]), "front"),
        (lambda d: d.__setitem__("zones", {"0": 1}), "zones"),
        (lambda d: d["lanes"][0].__setitem__("tracks", "none"), "lanes[0].tracks"),
        (lambda d: d["lanes"][0]["tracks"][1].__setitem__("bounds", "1,2,3,4"), "lanes[0].tracks[1].bounds"),
        (lambda d: d["lanes"][0].__setitem__("visible_until", "Infinity"), "lanes[0].visible_until"),
        (lambda d: d["ego"].__setitem__("v", None), "ego.v"),
    ],
    ids=[
        "lane_str",
        "zone_null",
        "front_list",
        "zones_obj",
        "tracks_str",
        "bounds_str",
        "vis_str",
        "ego_v_null",
    ],
)
def test_malformed_json_containers_raise_shield_input_error(mutate, field):
    d = json.loads(json.dumps(_base().to_dict()))
    mutate(d)
    with pytest.raises(ShieldInputError) as ei:
        Scene.from_dict(d)
    assert (
        ei.value.field.startswith(field.split(".")[0])
        and field.split(".")[-1].split("[")[0] in ei.value.field
    )


@pytest.mark.parametrize("entry", [5, [30.0, 5.0], "track", None], ids=["int", "list", "str", "null"])
def test_non_object_track_entry_raises_shield_input_error(entry):
    # Scene.from_dict(...tracks: [5]...) raises AttributeError: 'int' object has no attribute 'get'
    d = json.loads(json.dumps(_base().to_dict()))
    d["lanes"][0]["tracks"][0] = entry
    with pytest.raises(ShieldInputError) as ei:
        Scene.from_dict(d)
    assert ei.value.field == "lanes[0].tracks[0]"


@pytest.mark.parametrize("data", [None, [1], "scene", 3.0])
def test_scene_from_dict_of_a_non_object(data):
    with pytest.raises(ShieldInputError):
        Scene.from_dict(data)


# ------------------------------------------------------------------------------------------
# Config


@settings(max_examples=O.n_examples(100), deadline=None)
@given(
    st.floats(1e-3, 10.0),
    st.lists(st.floats(-20.0, 20.0), min_size=1, max_size=6),
    POS,
    NONNEG,
    NONNEG,
    st.floats(0.0, 10.0),
    POS,
    POS,
    st.floats(-50.0, -1e-3),
    POS,
    POS,
)
def test_config_json_round_trip(dt, actions, j_emg, sg_d, sg_t, k, v_max, a_max, a_min, oam, fbm):
    cfg = Config(dt, tuple(actions), j_emg, sg_d, sg_t, k, v_max, a_max, a_min, oam, fbm)
    text = json.dumps(cfg.to_dict(), allow_nan=False)
    back = Config.from_dict(json.loads(text))
    assert back == cfg
    assert back.to_dict() == cfg.to_dict()


def test_config_defaults_unknown_keys_and_types():
    assert Config.from_dict({}) == Config()
    assert Config.from_dict({"dt": 0.2}) == Config(dt=0.2)
    with pytest.raises(ShieldInputError) as ei:
        Config.from_dict({"n_stack": 5})  # the RL stacking is not the truncation k
    assert (ei.value.field, ei.value.message) == ("config.n_stack", "unknown key")
    with pytest.raises(ShieldInputError) as ei:
        Config.from_dict({"actions": "1.5"})
    assert ei.value.field == "config.actions"
    with pytest.raises(ShieldInputError) as ei:
        Config.from_dict({"a_min": 8.0})
    assert ei.value.field == "config.a_min"


@pytest.mark.parametrize("data", [None, 5, [["dt", 0.3]], "dt"], ids=["none", "int", "pairs", "str"])
def test_config_from_dict_of_a_non_object(data):
    with pytest.raises(ShieldInputError) as ei:
        Config.from_dict(data)
    assert ei.value.field == "config"


# ------------------------------------------------------------------------------------------
# Verdict JSON


def test_verdict_to_dict_is_strict_json():
    sc = _base()
    for j in (-5.0, 0.0, 5.0):
        v = shield.check(sc, j)
        d = v.to_dict()
        json.dumps(d, allow_nan=False)
        assert d["safe"] == v.safe and d["jerk"] == j and d["maneuver"] == v.maneuver
        assert len(d["witnesses"]) == len(v.witnesses)
    blocked = Scene(Ego(8.0, 0.0), (Zone(-1.0, 3.0, "A"),), (Lane("A", 10.0, 0.0, ()),))
    d = shield.check(blocked, 0.0).to_dict()
    text = json.dumps(d, allow_nan=False)
    assert not d["safe"] and d["reasons"] and "inf" in text  # infinite margins as strings
