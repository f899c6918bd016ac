"""The leave's front check without its brake's segments (``verifier._brake_clear_of_front``,
proofs: ``front.brake_end``).

Where the quick bound with the brake's end bounded by ``s + stopping_distance(v, a) + 4
POSITION_SLACK`` holds, ``_front_gap``'s own quick bound on the brake's segments (built with
``run``, as the check would) must hold too, so the fast verdict is the one the full check gives.
The front vehicle is put where the bound decides: ``gap_lo`` within a few slacks of ``sg_d``
plus the brake's end, from states across the config's limits and positions up to the validated
limit of a gap (1e6 m). A bound without the slacks is caught.
"""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from shield import Config, Ego, FrontVehicle, Scene, verifier
from shield.dynamics import run
from shield.kinematics import stopping_distance

CFG = Config()
SLACK = verifier.POSITION_SLACK


def _prep(gap_lo: float, cfg: Config = CFG) -> verifier._Prepared:
    scene = Scene(Ego(0.0, 0.0), (), (), FrontVehicle.from_bounds(gap_lo, gap_lo + 1.0, 0.0, 0.0))
    return verifier._prepare(scene, cfg)


def _quick_on_segments(prep: verifier._Prepared, s: float, v: float, a: float) -> bool:
    """``_front_gap``'s quick bound on the brake's own segments, as the full check builds them."""
    segs: list = []
    run(v, a, -prep.config.j_emg, math.inf, prep.config, segs, 1.0, s)
    moving = [g for g in segs if g.t1 > g.t0 and not (g.v0 == 0.0 and g.a0 == 0.0 and g.j == 0.0)]
    if not moving:
        return verifier.dn(prep.front[0] - verifier.up(s + SLACK)) > prep.config.sg_d
    last = moving[-1]
    return verifier.dn(prep.front[0] - verifier.up(last.position(last.t1) + SLACK)) > prep.config.sg_d


states = st.tuples(
    st.one_of(st.floats(0.0, 1e3), st.floats(1e3, 9.9e5), st.sampled_from([0.0, 524287.9, 524288.0, 9.9e5])),
    st.floats(0.0, CFG.v_max),
    st.floats(CFG.a_min, CFG.a_max),
    st.integers(-3, 8),
    st.floats(-1.0, 1.0),
)


@settings(max_examples=400, deadline=None)
@given(states)
def test_where_the_bound_holds_the_quick_bound_on_the_brakes_segments_holds(state) -> None:
    s, v, a, k, frac = state
    end = s + stopping_distance(v, a, CFG)
    gap_lo = CFG.sg_d + end + (k + frac) * SLACK  # within a few slacks of the bound's threshold
    prep = _prep(gap_lo)
    if verifier._brake_clear_of_front(prep, s, v, a):
        assert _quick_on_segments(prep, s, v, a), (s, v, a, gap_lo)


def test_the_bound_decides_most_states_it_is_asked_about() -> None:
    """Not vacuous: with the front 5 slacks beyond the brake's end the bound holds (below the
    range), and 2 slacks short of it it does not."""
    held = 0
    for i in range(200):
        s, v, a = i * 3.7, (i % 15) * 0.93, CFG.a_min + (i % 11) * (CFG.a_max - CFG.a_min) / 10
        end = s + stopping_distance(v, a, CFG)
        held += verifier._brake_clear_of_front(_prep(CFG.sg_d + end + 5 * SLACK), s, v, a)
        assert not verifier._brake_clear_of_front(_prep(CFG.sg_d + end + 2 * SLACK), s, v, a)
    assert held == 200


def test_a_bound_without_its_slacks_is_caught(monkeypatch: pytest.MonkeyPatch) -> None:
    """Broken: the brake's end taken as ``s + stopping_distance`` (no slack): the quick bound on
    the segments fails where this one holds."""

    def no_slack(prep: verifier._Prepared, s: float, v: float, a: float) -> bool:
        end = s + stopping_distance(v, a, prep.config)
        return verifier.dn(prep.front[0] - end) > prep.config.sg_d

    caught = 0
    for i in range(200):
        s, v, a = i * 3.7, (i % 15) * 0.93, CFG.a_min + (i % 11) * (CFG.a_max - CFG.a_min) / 10
        end = s + stopping_distance(v, a, CFG)
        prep = _prep(CFG.sg_d + end + 0.5 * SLACK)
        caught += no_slack(prep, s, v, a) and not _quick_on_segments(prep, s, v, a)
    assert caught > 0
