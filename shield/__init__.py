"""shield: proactive safety verification for automated driving decisions (Kamran et al. 2021).

``shield.safe_actions(scene)`` returns the proactively safe subset of the configured jerk
actions; ``shield.emergency_action(scene)`` the gentlest safe emergency jerk; ``shield.check``
explains one verdict; ``shield.Tracker`` keeps the boxes across steps (the stateful shield:
each new observation only narrows what the last one could reach). Only numpy is needed at
run time; see DESIGN.md for the contract.
"""

from __future__ import annotations

from .dynamics import Segment, Trajectory, advance_ego, ego_trajectory, step_ego
from .errors import ShieldInputError
from .tracker import Tracker
from .types import DEFAULT_CONFIG, Config, Ego, FrontVehicle, Lane, Scene, Track, Zone
from .verifier import (
    EmergencyAction,
    ManeuverCheck,
    Verdict,
    Witness,
    check,
    emergency_action,
    emergency_candidates,
    explain_state,
    is_safe_action,
    is_safe_state,
    safe_action_mask,
    safe_actions,
    safe_actions_under,
)

__version__ = "0.1.0"

__all__ = [
    "DEFAULT_CONFIG",
    "Config",
    "Ego",
    "EmergencyAction",
    "FrontVehicle",
    "Lane",
    "ManeuverCheck",
    "Scene",
    "Segment",
    "ShieldInputError",
    "Track",
    "Tracker",
    "Trajectory",
    "Verdict",
    "Witness",
    "Zone",
    "advance_ego",
    "check",
    "ego_trajectory",
    "emergency_action",
    "emergency_candidates",
    "explain_state",
    "is_safe_action",
    "is_safe_state",
    "safe_action_mask",
    "safe_actions",
    "safe_actions_under",
    "step_ego",
]
