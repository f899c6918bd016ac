"""Vectorised batch API: PSA masks of N scenes of one shape at once.

``safe_action_masks(batch, config)`` is ``[safe_action_mask(batch.scene(i), config) for i in
range(N)]`` as a bool array (N, A): the vectorised stages decide the (row, action) pairs whose
margins clear their thresholds by a band, and the scalar verifier re-decides every other pair
(``stats`` counts them; see :mod:`.verifier` for the guarantee as it is). Only numpy is used.

The package mirrors the scalar modules by name: :mod:`.types` (the container and its
validation, reading the scalar field rules), :mod:`.dynamics` (``run``, bit for bit the
scalar one), :mod:`.kinematics` (the closed forms in plain floating point) and
:mod:`.verifier` (``_evaluate``, ``_step_check``, ``_stop_check``, ``_leave_check``,
``_front_verdict``, ``_zone_bound``'s twin ``_ZoneBounds``).
"""

from __future__ import annotations

from .types import BatchScenes
from .verifier import safe_action_masks

__all__ = ["BatchScenes", "safe_action_masks"]
