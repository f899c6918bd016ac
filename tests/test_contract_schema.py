"""docs/scene.schema.json (the JSON Schema of scenes and configs) against the real thing: every
Scene.to_dict() output validates, the contract's example validates and parses, what Scene.from_dict
rejects for a reason a schema can state is rejected by the schema too, and the ranges are those of
shield.types.LIMITS (issue 14, item 6)."""

from __future__ import annotations

import copy
import json
import math
import re
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import shield
from shield import strategies as S
from shield.types import LIMITS, json_safe

jsonschema = pytest.importorskip("jsonschema")

ROOT = Path(__file__).resolve().parents[1]
SCHEMA = json.loads((ROOT / "docs" / "scene.schema.json").read_text())
VALIDATOR = jsonschema.Draft202012Validator(SCHEMA)
CONFIG_VALIDATOR = jsonschema.Draft202012Validator({"$defs": SCHEMA["$defs"], "$ref": "#/$defs/config"})


def doc_of(scene: shield.Scene) -> dict:
    """The JSON text a user would read (infinities as "inf"), parsed back."""
    return json.loads(json.dumps(json_safe(scene.to_dict()), allow_nan=False))


def test_the_schema_is_a_valid_draft_2020_12_schema():
    jsonschema.Draft202012Validator.check_schema(SCHEMA)


@settings(max_examples=150)
@given(S.scenes(max_zones=3, max_tracks=3), st.booleans())
def test_every_scene_to_dict_validates(scene: shield.Scene, boxes: bool):
    if boxes:  # exact boxes too (Track.from_bounds / FrontVehicle.from_bounds)
        k = shield.DEFAULT_CONFIG.k
        lanes = tuple(
            shield.Lane(
                ln.id,
                ln.v_max,
                ln.visible_until,
                tuple(
                    shield.Track.from_bounds(
                        t.d - k * t.sigma_d,
                        t.d + k * t.sigma_d,
                        max(0.0, t.v),
                        max(0.0, t.v) + 1.0,
                        t.length,
                        id=i,
                    )
                    if t.bounds is None
                    else t
                    for i, t in enumerate(ln.tracks)
                ),
            )
            for ln in scene.lanes
        )
        f = scene.front
        front = (
            None if f is None else shield.FrontVehicle.from_bounds(f.gap, f.gap + 1.0, 0.0, 5.0, id="lead")
        )
        scene = shield.Scene(scene.ego, scene.zones, lanes, front)
    doc = doc_of(scene)
    errors = [e.message for e in VALIDATOR.iter_errors(doc)]
    assert not errors, errors
    assert shield.Scene.from_dict(doc) == scene


@settings(max_examples=60)
@given(S.configs())
def test_every_config_to_dict_validates(config: shield.Config):
    assert not list(CONFIG_VALIDATOR.iter_errors(config.to_dict()))
    assert not list(CONFIG_VALIDATOR.iter_errors({}))  # every field is optional


def contract_examples() -> list[dict]:
    text = (ROOT / "docs" / "contract.md").read_text()
    blocks = re.findall(r"```json\n(.*?)```", text, re.S)
    assert len(blocks) >= 2, "docs/contract.md has a scene example and a worked merge"
    return [json.loads(b) for b in blocks]


def contract_example() -> dict:
    """The JSON section's example (lane "north")."""
    return next(d for d in contract_examples() if d["lanes"][0]["id"] == "north")


def test_the_contract_examples_validate_and_parse():
    for doc in contract_examples():
        assert not list(VALIDATOR.iter_errors(doc))
        shield.Scene.from_dict(doc)


def test_the_worked_merge_reads_as_the_contract_says():
    merge = shield.Scene.from_dict(next(d for d in contract_examples() if d["lanes"][0]["id"] == "main"))
    zone, lane = merge.zones[0], merge.lanes[0]
    assert (zone.enter, zone.exit, zone.length_on_lane) == (20.0, 35.0 + 4.5, 15.0)
    b = lane.tracks[1]
    assert b.d < 0 and not b.d < -(zone.length_on_lane + b.length)  # inside: it blocks the zone
    # standing 20 m before the overlap: every action keeps the stop; none can rely on leaving
    # (car b blocks the zone), so the maneuver that holds is the stop
    assert shield.safe_actions(merge) == (-1.5, 0.0, 1.5)
    assert all(shield.check(merge, j).maneuver == "stop" for j in (-1.5, 0.0, 1.5))


def mutations(doc: dict) -> list[tuple[str, dict]]:
    """Documents that Scene.from_dict rejects for a reason the schema states."""
    out = []

    def mutate(name, fn):
        d = copy.deepcopy(doc)
        fn(d)
        out.append((name, d))

    mutate("unknown key (a typo)", lambda d: d["lanes"][0]["tracks"][0].update(lenght=4.5))
    mutate("missing required key", lambda d: d["lanes"][0].pop("visible_until"))
    mutate("front key missing", lambda d: d.pop("front"))
    mutate("null for a number (JavaScript's NaN)", lambda d: d["lanes"][0].update(visible_until=None))
    mutate("measurement and bounds both", lambda d: d["lanes"][0]["tracks"][0].update(bounds=[1, 2, 0, 1]))
    mutate("bounds of three numbers", lambda d: d["lanes"][0]["tracks"][1].update(bounds=[1, 2, 0]))
    mutate("negative sigma", lambda d: d["lanes"][0]["tracks"][0].update(sigma_d=-0.1))
    mutate("speed out of range", lambda d: d["ego"].update(v=1e4))
    mutate("infinite distance", lambda d: d["zones"][0].update(enter="inf"))
    mutate("-inf visibility", lambda d: d["lanes"][0].update(visible_until="-inf"))
    mutate("a bool lane id", lambda d: d["zones"][0].update(lane=True))
    mutate("zero length", lambda d: d["lanes"][0]["tracks"][0].update(length=0.0))
    mutate("tracks as a string", lambda d: d["lanes"][0].update(tracks="none"))
    return out


@pytest.mark.parametrize(
    "name,doc", mutations(contract_example()), ids=lambda x: x if isinstance(x, str) else ""
)
def test_schema_and_from_dict_reject_the_same_documents(name: str, doc: dict):
    assert list(VALIDATOR.iter_errors(doc)), f"the schema accepts: {name}"
    with pytest.raises(shield.ShieldInputError):
        shield.Scene.from_dict(doc)


def test_visible_until_inf_is_the_string():
    doc = contract_example()
    doc["lanes"][0]["visible_until"] = "inf"
    assert not list(VALIDATOR.iter_errors(doc))
    assert shield.Scene.from_dict(doc).lanes[0].visible_until == math.inf


def test_schema_ranges_are_the_limits():
    defs = SCHEMA["$defs"]
    pairs = {
        ("ego.v",): SCHEMA["properties"]["ego"]["properties"]["v"],
        ("ego.a",): SCHEMA["properties"]["ego"]["properties"]["a"],
        ("zone.enter, zone.exit",): defs["zone"]["properties"]["enter"],
        ("lane.v_max",): defs["lane"]["properties"]["v_max"],
        ("track.d, front.gap",): defs["track"]["oneOf"][0]["properties"]["d"],
        ("track.sigma_v, front.sigma_v",): defs["front"]["oneOf"][0]["properties"]["sigma_v"],
    }
    for (key,), node in pairs.items():
        lo, hi, _ = LIMITS[key]
        assert (node["minimum"], node["maximum"]) == (lo, hi), key
    for name in ("dt", "j_emg", "sg_d", "sg_t", "k", "v_max", "a_max", "a_min", "other_a_max", "front_b_max"):
        lo, hi, _ = LIMITS[f"config.{name}"]
        node = defs["config"]["properties"][name]
        assert (node["minimum"], node["maximum"]) == (lo, hi), name
