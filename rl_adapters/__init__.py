"""Thin adapters between RL code and :mod:`shield`.

* :class:`ShieldWrapper`: gymnasium wrapper, training mode (unsafe action -> ``-lambda`` and the
  episode ends, the action is stored unchanged) or evaluation mode (unsafe action -> shield
  emergency action, J_interference recorded); ``action_masks()`` for maskable policies.
* :class:`SafePolicy`: any ``obs -> action`` policy behind the shield.

Depends on :mod:`shield` and gymnasium/numpy only (never on ``examples``).
"""

from __future__ import annotations

from .policy import SafeDecision, SafePolicy
from .wrapper import WORLD_FIELDS, InterferenceStats, Mode, ShieldWrapper, Verifier, resolve_config, safe_mask

__all__ = [
    "InterferenceStats",
    "Mode",
    "SafeDecision",
    "SafePolicy",
    "ShieldWrapper",
    "Verifier",
    "WORLD_FIELDS",
    "resolve_config",
    "safe_mask",
]
