"""Tracked regression records (``tests/regressions/tracked/*.json``, the format
``python -m shield fuzz --noise fresh --out`` writes: ``{"config": ..., "steps": [{"scene":
measurement, "executed_jerk": jerk}, ...]}``) replayed through a ``shield.Tracker``: adding a
case = adding a file. Every record comes from a world that obeys H with boxes that hold the
truth, so the replay must report no inconsistency, and after every executed jerk that was PSA
on its tracked scene the next tracked scene has a verified emergency action (when its premise,
recorded by the campaign, held). ``python -m shield check FILE`` reads the same files."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import pytest

import shield
from shield import falsify as F
from shield.__main__ import main

HERE = Path(__file__).resolve().parent / "regressions" / "tracked"
RECORDS = sorted(HERE.glob("*.json"))


def replay_violations(record: dict) -> list[str]:
    config, steps = F.tracked_record(record)
    tracker = shield.Tracker(config)
    problems = []
    prev_psa = False
    for k, (scene, jerk) in enumerate(steps):
        tracked = tracker.update(scene, jerk)
        if tracker.last_inconsistencies:
            problems.append(f"step {k}: {tracker.last_inconsistencies}")
        premise_held = record.get("premise_broken_at") is None or k < record["premise_broken_at"]
        if prev_psa and premise_held and not shield.emergency_action(tracked, config).verified:
            problems.append(f"step {k}: no PSA jerk after a PSA step")
        nxt = steps[k + 1][1] if k + 1 < len(steps) else None
        prev_psa = nxt is not None and bool(shield.safe_actions(tracked, replace(config, actions=(nxt,))))
    return problems


def test_there_are_tracked_records():
    assert RECORDS, f"no records in {HERE}"


@pytest.mark.parametrize("path", RECORDS, ids=[p.stem for p in RECORDS])
def test_a_tracked_record_replays_clean(path: Path, capsys):
    record = json.loads(path.read_text())
    assert replay_violations(record) == []
    assert main(["check", str(path)]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["tracked"]["steps"] == len(record["steps"]) and report["tracked"]["inconsistencies"] == 0
