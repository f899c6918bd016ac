"""shield: proactive safety verification for automated driving decisions (Kamran et al. 2021).

``shield.safe_actions(scene)`` returns the proactively safe subset of the configured jerk
actions; ``shield.emergency_action(scene)`` the gentlest safe emergency jerk; ``shield.check``
explains one verdict. Only numpy is needed at run time; see DESIGN.md for the contract.
"""

from __future__ import annotations

from .dynamics import Segment, Trajectory, advance_ego, ego_trajectory, step_ego
from .errors import ShieldInputError
from .types import DEFAULT_CONFIG, Config, Ego, FrontVehicle, Lane, Scene, Track, Zone

__all__ = [
    "DEFAULT_CONFIG",
    "Config",
    "Ego",
    "FrontVehicle",
    "Lane",
    "Scene",
    "Segment",
    "ShieldInputError",
    "Track",
    "Trajectory",
    "Zone",
    "advance_ego",
    "ego_trajectory",
    "step_ego",
]

try:  # the verifier is imported last: it builds on everything above
    from .verifier import (  # noqa: F401
        EmergencyAction,
        Verdict,
        Witness,
        check,
        emergency_action,
        is_safe_state,
        safe_actions,
    )

    __all__ += [
        "EmergencyAction",
        "Verdict",
        "Witness",
        "check",
        "emergency_action",
        "is_safe_state",
        "safe_actions",
    ]
except ModuleNotFoundError as exc:  # pragma: no cover - only while the verifier is being written
    if exc.name != f"{__name__}.verifier":
        raise
