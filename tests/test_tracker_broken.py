"""Broken trackers the tests must kill, kept as tests (issue 11): each deliberately broken
tracker of ``tests/tracker_broken.py`` undoes one rule, and the property that rule serves
must FAIL on it.

* the history oracle (``tracker_world.judge``, the check of ``test_tracker_props``): no hidden
  tracks, no v_max cut, d_lo propagated without the acceleration term, front braking ignored,
  the new-id bound without the vanished tracks, boxes widened instead of narrowed;
* the closed loop (``test_tracker_closed_loop``, a PSA start never meets a step without a PSA
  jerk): no occlusion memory, a vanished track turned into the ghost's bound, no hidden tracks.
"""

from __future__ import annotations

import pytest
import tracker_broken as B
import tracker_world as W

import shield


@pytest.mark.parametrize("broken", B.BY_PROPERTY, ids=lambda c: c.__name__)
def test_the_history_property_fails_on_a_broken_tracker(broken):
    failures = []
    for seed in range(60):
        try:
            W.judge(broken, seed, shield.Config(), W.Knobs())
        except AssertionError as exc:
            failures.append(str(exc))
            break
    assert failures, f"{broken.__name__} passed the history property on 60 histories"


@pytest.mark.parametrize("broken", [B.NoOcclusionMemory, B.VanishedAsGhost], ids=lambda c: c.__name__)
def test_the_history_property_alone_cannot_see_feasibility(broken):
    """These two keep every vehicle covered (a lower visibility is sound): only the closed
    loop sees what they break. Kept so that nobody takes the property for the whole promise."""
    for seed in range(10):
        W.judge(broken, seed, shield.Config(), W.Knobs())
