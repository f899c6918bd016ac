"""shield.held_acceleration: an explicit-Euler world that holds the acceleration per simulation
step ends every decision step where the shield predicted, and stays within the allowance in
between (issue 14, item 3). The world here is an independent loop (x += v h; v += a h)."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import shield
from shield import held_acceleration as HA
from shield.strategies import egos

CFG = shield.Config(dt=5 / 15)


def euler(v0: float, commands: tuple[float, ...], h: float) -> tuple[list[float], list[float]]:
    """Positions and speeds at the nodes of the Euler world (highway-env's Vehicle.step)."""
    x, v, xs, vs = 0.0, v0, [0.0], [v0]
    for c in commands:
        x += v * h
        v += c * h
        xs.append(x)
        vs.append(v)
    return xs, vs


def exact(ego: shield.Ego, jerk: float, t: float, cfg: shield.Config) -> float:
    return shield.advance_ego(ego, jerk, t, cfg)[0]


@settings(max_examples=300)
@given(
    egos(CFG),
    st.one_of(st.sampled_from([-5.0, -1.5, 0.0, 1.5, 5.0]), st.floats(-5.0, 5.0)),
    st.integers(2, 8),
)
def test_the_euler_world_ends_at_the_prediction_and_stays_within_the_allowance(ego, jerk, n):
    if ego.v == 0.0 and ego.a < 0.0:
        ego = shield.Ego(0.0, 0.0)  # DESIGN.md: (v = 0, a < 0) reads as (0, 0)
    cfg = shield.Config(dt=n / 15)
    h = cfg.dt / n
    xs, vs = euler(ego.v, HA.substep_commands(ego, jerk, cfg, n), h)
    s_end, end = shield.advance_ego(ego, jerk, cfg.dt, cfg)
    assert xs[-1] == pytest.approx(s_end, abs=1e-9) and vs[-1] == pytest.approx(end.v, abs=1e-9)
    delta = HA.allowance(cfg, n)
    for k in range(n):  # at the nodes and on the straight pieces between them (8 points each)
        for f in (0.0, 0.125, 0.25, 0.375, 0.5, 0.625, 0.75, 0.875):
            t = (k + f) * h
            world = xs[k] + f * (xs[k + 1] - xs[k])
            assert abs(world - exact(ego, jerk, t, cfg)) <= delta, (k, f)


def test_the_allowance_is_not_slack_everywhere_and_naive_holding_drifts():
    """The measured node deviation comes within a factor 10 of the bound (measured: 0.0178 m
    against 0.049 m; the bound lets each substep's error take its own sign, a real profile does
    not); holding the acceleration of the exact profile at each substep
    start (what issue 14 measured) misses the predicted end position."""
    n, h = 5, CFG.dt / 5
    worst = 0.0
    for v in (0.5, 4.0, 9.0):
        for a in (CFG.a_min, -3.0, 0.0, CFG.a_max):
            ego = shield.Ego(v, a)
            for jerk in (-5.0, 5.0):
                xs, _ = euler(v, HA.substep_commands(ego, jerk, CFG, n), h)
                worst = max(worst, *(abs(xs[k] - exact(ego, jerk, k * h, CFG)) for k in range(n + 1)))
    assert 0.0 < worst <= HA.allowance(CFG, n) <= 10.0 * worst
    ego = shield.Ego(6.0, 2.0)
    naive = [shield.advance_ego(ego, 0.0, k * h, CFG)[1].a for k in range(n)]
    xs, _ = euler(ego.v, tuple(naive), h)
    # a dt h / 2 = 0.022 m per decision here (0.067 m at highway-env's 1 s decisions: the 0.07)
    assert abs(xs[-1] - exact(ego, 0.0, CFG.dt, CFG)) > 0.02


def test_without_the_correction_the_end_position_is_missed():
    n, h = 5, CFG.dt / 5
    ego = shield.Ego(5.0, 1.0)
    cmds = list(HA.substep_commands(ego, 1.5, CFG, n))
    q = (cmds[0] - cmds[-1]) / 2.0  # undo the correction
    broken = (cmds[0] - q, *cmds[1:-1], cmds[-1] + q)
    xs, vs = euler(ego.v, broken, h)
    assert vs[-1] == pytest.approx(shield.advance_ego(ego, 1.5, CFG.dt, CFG)[1].v, abs=1e-9)
    assert abs(xs[-1] - exact(ego, 1.5, CFG.dt, CFG)) > 1e-3


def test_allowance_formula_and_inputs():
    n = 5
    h = CFG.dt / n
    expected = 8.0 * h * h * (1.25 + 0.125)  # A = 8; max_k (5-k)(2k-1)/8 = 1.25 at k = 3; chord 1/8
    assert HA.allowance(CFG, n) == pytest.approx(expected, rel=1e-14) and HA.allowance(CFG, n) >= expected
    for bad in (1, 0, 2.5, True):
        with pytest.raises(shield.ShieldInputError, match="substeps"):
            HA.allowance(CFG, bad)  # type: ignore[arg-type]


def test_inflate_moves_every_zone_edge_and_the_front_vehicle():
    scene = shield.Scene(
        shield.Ego(5.0, 0.0),
        zones=(shield.Zone(10.0, 20.0, "a", 4.0),),
        lanes=(shield.Lane("a", 10.0, math.inf, ()),),
        front=shield.FrontVehicle(30.0, 4.0, 0.5, 0.2, id="f"),
    )
    out = HA.inflate(scene, 0.25)
    assert (out.zones[0].enter, out.zones[0].exit, out.zones[0].length_on_lane) == (9.75, 20.25, 4.0)
    assert out.front is not None and out.front.gap == 29.75 and out.front.id == "f"
    boxed = shield.Scene(
        scene.ego, scene.zones, scene.lanes, shield.FrontVehicle.from_bounds(30.0, 31.0, 3.0, 4.0)
    )
    f = HA.inflate(boxed, 0.5).front
    assert f is not None and f.bounds == (29.5, 30.5, 3.0, 4.0)
    assert HA.inflate(scene, 0.0) is scene
    with pytest.raises(shield.ShieldInputError):
        HA.inflate(scene, -0.1)
    # the inflated scene is never less safe: what is PSA there is PSA in the scene itself
    for j in (-1.5, 0.0, 1.5):
        if shield.check(out, j).safe:
            assert shield.check(scene, j).safe
