"""The stateful shield in closed loop (DESIGN.md "Tracking across steps", issue 11 item 3):
fresh k-sigma noise at every step, visibility that shrinks behind seen vehicles and comes back,
stable ids, through a ``shield.Tracker``: a run that starts with a PSA action never meets a
step without a PSA jerk (``emergency_action(...).verified``), and keeps every promise of the
consistent modes. The engine is ``shield.testing.falsify``'s mode ``"tracked"`` (the one
``python -m shield fuzz --noise fresh`` runs), here on the tests' own world integration.

Broken trackers must lose the PSA jerk; raw measurements (no tracker) too. Tracked
counterexample records replay through ``python -m shield check``.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import oracles as O
import pytest
import tracker_broken as B
from world import ReferenceWorld

import shield
from shield.__main__ import _write_records, main
from shield.testing import falsify as F

WORLD = ReferenceWorld()
KINDS = (("random", 0.5), ("boundary", 0.5))


def campaign(seed: int, scenes: int, stop: bool = False) -> F.CampaignResult:
    return F.run_campaign(
        seed, max_scenes=scenes, kinds=KINDS, modes=("tracked",), world=WORLD, horizon=8.0, stop_at_first=stop
    )


@pytest.fixture
def occluded(monkeypatch):
    monkeypatch.setattr(F, "OCCLUSION_START", 0.3)  # more occlusions per run than the CLI's


class Raw:
    """No tracker at all: the shield decides on the raw fresh-noise measurements."""

    def __init__(self, config: shield.Config) -> None:
        self.inconsistencies = 0
        self.hidden = ()

    def update(self, scene: shield.Scene, executed_jerk: float | None) -> shield.Scene:
        return scene


def test_a_tracked_campaign_keeps_a_psa_jerk_at_every_step(occluded):
    r = campaign(1, O.n_examples(40))
    s = r.stats
    assert not r.counterexamples, r.counterexamples[0].detail
    assert s.tracked_runs >= 30 and s.tracked_decisions >= 700
    assert s.tracked_hidden_tracks > 100  # the occlusions hid tracked vehicles
    assert s.tracked_inconsistencies == 0 and s.unverified_emergencies == 0


@pytest.mark.parametrize("broken", [*B.BY_CLOSED_LOOP, Raw], ids=lambda c: c.__name__)
def test_a_broken_tracker_loses_the_psa_jerk(broken, occluded, monkeypatch):
    monkeypatch.setattr(F, "Tracker", broken)
    r = campaign(1, 40, stop=True)
    assert r.counterexamples, f"{broken.__name__}: no counterexample in 40 tracked runs"
    assert r.stats.by_kind.get("unverified_emergency", 0) >= 1, r.stats.by_kind


def test_a_tracked_record_replays_through_check(occluded, monkeypatch, tmp_path: Path):
    monkeypatch.setattr(F, "Tracker", B.NoOcclusionMemory)
    r = campaign(1, 40, stop=True)
    cex = r.first
    assert cex is not None and cex.kind == "unverified_emergency"
    _write_records(str(tmp_path), [cex])
    (path,) = tmp_path.iterdir()
    record = json.loads(path.read_text())
    assert set(record) >= {"config", "steps"} and record["steps"][0]["executed_jerk"] is None
    config, steps = F.tracked_record(record)
    assert config == cex.shield_config and len(steps) == cex.step + 2
    # the broken tracker, replayed, reaches the state without a PSA jerk again
    _, tracked = F.replay_tracked(config, steps)
    assert not shield.emergency_action(tracked[-1], config).verified
    monkeypatch.setattr(F, "Tracker", shield.Tracker)
    assert main(["check", str(path)]) == 0  # the real tracker: the report of its last scene


def test_check_refuses_a_broken_tracked_record(tmp_path: Path, capsys):
    bad = {
        "config": {},
        "steps": [{"scene": {"ego": {"v": 1.0, "a": 0.0}, "zones": [], "lanes": [], "front": None}}],
    }
    p = tmp_path / "r.json"
    p.write_text(json.dumps(bad))
    assert main(["check", str(p)]) == 2
    assert "steps[0]" in capsys.readouterr().err


def test_fuzz_noise_fresh_runs_tracked_campaigns(capsys):
    assert main(["fuzz", "--noise", "fresh", "--max-scenes", "4", "--budget", "60", "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "noise fresh" in out and "no counterexample found" in out
    runs = re.search(r"fresh noise, tracked: +(\d+) runs, (\d+) decisions", out)
    assert runs is not None and int(runs.group(1)) >= 1 and int(runs.group(2)) >= 10, out
    with pytest.raises(SystemExit) as exc:
        main(["fuzz", "--noise", "stale"])
    assert exc.value.code == 2
