"""Every counterexample record in ``tests/regressions/`` replays clean: ``shield check``
reads it, and the verdicts at its states agree with the independent oracle
(``regression_replay``). Adding a case = adding a file."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from regression_replay import files, record_problems

from shield import verifier
from shield.__main__ import main

DIRECTORY = Path(__file__).parent / "regressions"
RECORDS = files(DIRECTORY)


def test_there_are_records_to_replay():
    assert RECORDS, "tests/regressions/ holds no record: the replay below would test nothing"


@pytest.mark.parametrize("path", RECORDS, ids=[p.stem for p in RECORDS])
def test_record_replays_clean(path: Path, capsys: pytest.CaptureFixture[str]):
    assert main(["check", str(path)]) == 0, capsys.readouterr().err
    json.loads(capsys.readouterr().out)  # the report is strict JSON
    record = json.loads(path.read_text())
    assert record_problems(record) == []


def test_the_replay_fails_the_shield_it_was_found_against(monkeypatch: pytest.MonkeyPatch):
    """The replay can fail: against the ghost-blind shield the first record was found with,
    it reports a jerk called PSA that the oracle refutes."""
    orig = verifier.ghost_arrival
    monkeypatch.setattr(
        verifier, "ghost_arrival", lambda vis, v_max: math.inf if vis > 0 else orig(vis, v_max)
    )
    record = json.loads((DIRECTORY / "found-against-a-ghost-blind-shield-seed2029-scene0.json").read_text())
    problems = record_problems(record)
    assert any("called PSA" in p for p in problems), problems


def test_the_tracked_replay_fails_the_tracker_it_was_found_against(monkeypatch: pytest.MonkeyPatch):
    """The tracked replay can fail: the first tracker never asked whether a track not matched by
    id could be a vanished one (so it kept no reach apart), and on the record the exact-rational
    oracle found it reports the inconsistency again."""
    import shield.tracker

    monkeypatch.setattr(shield.tracker, "_meet", lambda a, b: False)
    record = json.loads((DIRECTORY / "tracked-id-lapse-seed3.json").read_text())
    problems = record_problems(record)
    assert any("inconsistent" in p for p in problems), problems
