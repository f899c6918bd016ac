"""Replay of a regression record (``tests/regressions/*.json``; the format ``fuzz --out``
writes and ``shield check`` reads): every way the shield's verdicts at the recorded states can
be wrong, judged by the independent oracle of ``psa_oracle``. Returns the problems found."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from psa_oracle import oracle_psa

import shield
from shield import Config, Scene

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


def record_problems(record: dict[str, Any]) -> list[str]:
    """Every problem at the states of a scene record (``scene``, ``previous``, ``after``)."""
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
