"""Replay of a regression record (``tests/regressions/*.json``; the format ``fuzz --out``
writes and ``shield check`` reads): every way the shield's verdicts at the recorded states can
be wrong, judged by the independent oracle of ``psa_oracle``. Returns the problems found."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

from psa_oracle import oracle_psa

import shield
from shield import Config, Scene
from shield.testing import falsify

ORACLE_TOLERANCE = 1e-9  # [m or s] the oracle's slack below which a "PSA" is wrong


def scene_problems(scene: Scene, config: Config, jerks: list[float]) -> list[str]:
    """Soundness at one state: every jerk the shield calls PSA is PSA by the oracle (within
    ``ORACLE_TOLERANCE``), a PSS state has a verified emergency action, and the emergency
    action the shield calls verified is PSA by the oracle too."""
    problems = []
    ea = shield.emergency_action(scene, config)
    candidates = sorted({*jerks, *config.actions, -config.j_emg, config.j_emg, ea.jerk})
    for j in candidates:
        if shield.check(scene, j, config).safe:
            safe, slacks = oracle_psa(scene, j, config)
            if not safe and min(slacks) < -ORACLE_TOLERANCE:
                problems.append(f"jerk {j} called PSA, the oracle finds slack {min(slacks):.3g}")
    if shield.is_safe_state(scene, config) and not ea.verified:
        problems.append(f"PSS but no verified emergency action ({ea.reason})")
    return problems


def tracked_problems(record: dict[str, Any]) -> list[str]:
    """Every problem of a tracked record (``{"config", "steps": [{"scene", "executed_jerk"}]}``,
    ``fuzz --noise fresh``), replayed through a ``shield.Tracker``: its worlds obey H with boxes
    that hold the truth, so no box may be inconsistent; after an executed jerk that was PSA on
    its tracked scene the next tracked scene has a verified emergency action (while the
    tracker's premise held, ``premise_broken_at``); and at the last two tracked states the
    shield's verdicts agree with the oracle (:func:`scene_problems`)."""
    config, steps = falsify.tracked_record(record)
    tracker = shield.Tracker(config)
    broken = record.get("premise_broken_at")
    out: list[str] = []
    tracked: list[Scene] = []
    prev_psa = False
    for k, (scene, jerk) in enumerate(steps):
        tracked.append(tracker.update(scene, jerk))
        out += [f"step {k}: inconsistent {note}" for note in tracker.last_inconsistencies]
        held = broken is None or k < broken
        if prev_psa and held and not shield.emergency_action(tracked[-1], config).verified:
            out.append(f"step {k}: no verified emergency action after a PSA step")
        nxt = steps[k + 1][1] if k + 1 < len(steps) else None
        prev_psa = nxt is not None and bool(shield.safe_actions(tracked[-1], replace(config, actions=(nxt,))))
    for k in range(max(0, len(steps) - 2), len(steps)):
        nxt = steps[k + 1][1] if k + 1 < len(steps) else None
        jerks = [] if nxt is None else [nxt]
        out += [f"tracked step {k}: {p}" for p in scene_problems(tracked[k], config, jerks)]
    return out


def record_problems(record: dict[str, Any]) -> list[str]:
    """Every problem at the states of a scene record (``scene``, ``previous``, ``after``), or
    of a tracked record (:func:`tracked_problems`)."""
    if "steps" in record:
        return tracked_problems(record)
    config = Config.from_dict(record["shield_config"])
    out = []
    states: list[tuple[str, dict[str, Any], list[float]]] = [("scene", record["scene"], [record["jerk"]])]
    if record.get("previous"):
        states.append(("previous", record["previous"]["scene"], [record["previous"]["jerk"]]))
    if record.get("after"):
        states.append(("after", record["after"], []))
    for name, data, jerks in states:
        out += [f"{name}: {p}" for p in scene_problems(Scene.from_dict(data), config, jerks)]
    return out


def files(directory: Path) -> list[Path]:
    return sorted(directory.glob("*.json"))
