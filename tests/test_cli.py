"""python -m shield check / fuzz."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import pytest

import shield
import shield.verifier as verifier
from shield.__main__ import main
from shield.types import json_safe

ROOT = Path(__file__).resolve().parents[1]

SCENE = {
    "ego": {"v": 8.0, "a": 0.5},
    "zones": [{"enter": 20.0, "exit": 30.0, "lane": "a", "length_on_lane": 6.0}],
    "lanes": [
        {
            "id": "a",
            "v_max": 12.0,
            "visible_until": 40.0,
            "tracks": [{"d": 30.0, "v": 10.0, "sigma_d": 0.5, "sigma_v": 0.3, "length": 4.5}],
        }
    ],
    "front": {"gap": 25.0, "v": 5.0, "sigma_d": 0.2, "sigma_v": 0.1},
}


def run_cli(*args: str, stdin: str | None = None) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    return subprocess.run(
        [sys.executable, "-m", "shield", *args],
        input=stdin,
        capture_output=True,
        text=True,
        cwd=ROOT,
        env=env,
    )


@pytest.fixture
def scene_file(tmp_path: Path) -> Path:
    p = tmp_path / "scene.json"
    p.write_text(json.dumps(SCENE))
    return p


def test_check_prints_the_verdicts(scene_file: Path) -> None:
    r = run_cli("check", str(scene_file))
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    scene = shield.Scene.from_dict(SCENE)
    assert out["safe_actions"] == list(shield.safe_actions(scene))
    assert [v["jerk"] for v in out["verdicts"]] == list(shield.DEFAULT_CONFIG.actions)
    for v in out["verdicts"]:
        expected = shield.check(scene, v["jerk"]).to_dict()
        assert v == json.loads(json.dumps(json_safe(expected), allow_nan=False))
        assert out["reasons"][repr(v["jerk"])] == v["reasons"]
    em = shield.emergency_action(scene)
    assert out["emergency_action"] == {"jerk": em.jerk, "verified": em.verified, "reason": em.reason}
    assert out["state"]["pss"] == shield.is_safe_state(scene)


def test_check_one_jerk_with_a_config(tmp_path: Path, scene_file: Path) -> None:
    cfg = tmp_path / "config.json"
    cfg.write_text(json.dumps({"actions": [-3.0, 3.0], "sg_t": 0.2}))
    r = run_cli("check", str(scene_file), "--config", str(cfg), "--jerk", "0.7")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    config = shield.Config(actions=(-3.0, 3.0), sg_t=0.2)
    scene = shield.Scene.from_dict(SCENE)
    assert out["checked"] == [0.7] and len(out["verdicts"]) == 1
    assert out["verdicts"][0]["safe"] == shield.check(scene, 0.7, config).safe
    assert out["safe_actions"] == list(shield.safe_actions(scene, config))


def test_check_reads_stdin_and_reports_unsafe_reasons() -> None:
    blocked = json.loads(json.dumps(SCENE))
    blocked["lanes"][0]["visible_until"] = 0.0  # the ghost is at the zone
    blocked["ego"] = {"v": 12.0, "a": 0.0}
    blocked["zones"][0]["enter"] = 8.0
    r = run_cli("check", "-", stdin=json.dumps(blocked))
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    unsafe = [v for v in out["verdicts"] if not v["safe"]]
    assert unsafe and all(v["reasons"] for v in unsafe)


@pytest.mark.parametrize(
    ("mutate", "field"),
    [
        (lambda s: s["ego"].update(v=-1.0), "ego.v"),
        (lambda s: s["lanes"][0].pop("visible_until"), "visible_until"),
        (lambda s: s["lanes"][0]["tracks"][0].update(sigma_d=-0.1), "lanes[0].tracks[0].sigma_d"),
        (lambda s: s["zones"][0].update(exit=10.0), "zones[0].exit"),
        (lambda s: s["zones"][0].update(lane="nope"), "unknown lane"),
        (lambda s: s["ego"].update(a="fast"), "ego.a"),
    ],
)
def test_check_bad_input_exits_2_with_the_message(tmp_path: Path, mutate, field: str) -> None:  # type: ignore[no-untyped-def]
    bad = json.loads(json.dumps(SCENE))
    mutate(bad)
    p = tmp_path / "bad.json"
    p.write_text(json.dumps(bad))
    r = run_cli("check", str(p))
    assert r.returncode == 2
    assert field in r.stderr and r.stdout == ""
    with pytest.raises(shield.ShieldInputError) as exc:
        shield.safe_actions(shield.Scene.from_dict(bad))
    assert str(exc.value) in r.stderr


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("{not json", "invalid JSON"),
        ("[1, 2]", "expected a JSON object"),
        ('{"ego": {"v": NaN, "a": 0}}', "NaN"),
    ],
)
def test_check_unreadable_input_exits_2(tmp_path: Path, text: str, needle: str) -> None:
    p = tmp_path / "bad.json"
    p.write_text(text)
    r = run_cli("check", str(p))
    assert r.returncode == 2 and needle in r.stderr


def test_check_missing_file_bad_jerk_and_bad_config(tmp_path: Path, scene_file: Path) -> None:
    assert main(["check", str(tmp_path / "missing.json")]) == 2
    assert main(["check", str(scene_file), "--jerk", "nan"]) == 2
    cfg = tmp_path / "config.json"
    cfg.write_text(json.dumps({"k": -1}))
    assert main(["check", str(scene_file), "--config", str(cfg)]) == 2
    cfg.write_text(json.dumps({"colour": "red"}))
    assert main(["check", str(scene_file), "--config", str(cfg)]) == 2


def test_fuzz_against_the_real_shield() -> None:
    r = run_cli("fuzz", "--budget", "4", "--seed", "3", "--no-progress")
    assert r.returncode == 0, r.stdout + r.stderr
    for line in ("scenes tried:", "decisions checked:", "collisions:", "unverified emergencies:"):
        assert line in r.stdout
    assert "collisions:                0" in r.stdout and "no counterexample found" in r.stdout


def test_fuzz_two_jobs() -> None:
    r = run_cli("fuzz", "--budget", "3", "--seed", "5", "--jobs", "2", "--no-progress")
    assert r.returncode == 0, r.stdout + r.stderr
    assert "2 job(s)" in r.stdout


def test_fuzz_finds_a_broken_shield_and_prints_the_scene(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    orig = verifier.ghost_arrival
    monkeypatch.setattr(
        verifier, "ghost_arrival", lambda vis, v_max: math.inf if vis > 0 else orig(vis, v_max)
    )
    out_dir = tmp_path / "finds"
    code = main(
        [
            "fuzz",
            "--budget",
            "60",
            "--seed",
            "2029",
            "--no-progress",
            "--stop-at-first",
            "--out",
            str(out_dir),
        ]
    )
    out = capsys.readouterr().out
    assert code == 1, out
    assert "first counterexample" in out
    text = out[out.index("{", out.index("first counterexample")) :]
    scene = shield.Scene.from_dict(json.JSONDecoder().raw_decode(text)[0])
    files = sorted(out_dir.glob("*.json"))  # one record per counterexample
    records = [json.loads(f.read_text()) for f in files]
    assert records and shield.Scene.from_dict(records[0]["scene"]) == scene
    # the record replays through `check` (its scene and the config the shield was told)
    assert main(["check", str(out_dir / "missing.json")]) == 2  # missing file
    assert main(["check", str(files[0])]) == 0


def test_fuzz_without_tqdm(monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setitem(sys.modules, "tqdm", None)  # import tqdm -> ImportError
    assert main(["fuzz", "--budget", "1", "--seed", "1", "--max-scenes", "2"]) == 0
    assert "scenes tried:" in capsys.readouterr().out


def test_fuzz_with_a_config_and_bad_budget(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg = tmp_path / "config.json"
    cfg.write_text(json.dumps(replace(shield.DEFAULT_CONFIG, dt=0.2).to_dict()))
    assert main(["fuzz", "--budget", "1", "--max-scenes", "2", "--config", str(cfg), "--no-progress"]) == 0
    assert main(["fuzz", "--budget", "0"]) == 2
    assert "--budget" in capsys.readouterr().err


def test_help_and_main_are_exposed() -> None:
    import shield.__main__ as cli

    assert callable(cli.main)
    r = run_cli("--help")
    assert r.returncode == 0 and "check" in r.stdout and "fuzz" in r.stdout
