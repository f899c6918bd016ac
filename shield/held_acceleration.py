"""The shield in a world that holds the acceleration per simulation step (explicit Euler).

Many simulators (highway-env among them) integrate a vehicle as ``x += v h`` then ``v += a h``
with the commanded acceleration ``a`` held over each simulation step ``h``. The shield's ego
dynamics (:func:`shield.step_ego`) are exact jerk-limited closed forms. Executing the shield's
jerk by holding the acceleration it implies at the start of each simulation step lets the world
drift from the shield's prediction (issue 14 measured up to 0.07 m per decision in highway-env,
and the next state is then not the predicted one, so recursive feasibility is lost). This
module makes the two agree without moving the ego by force:

* :func:`substep_commands`: the ``n`` accelerations to hold over the ``n`` simulation steps of
  one decision step (``config.dt = n h``) such that the Euler world ends the decision step with
  exactly the predicted distance and speed of :func:`shield.advance_ego` (two linear conditions,
  ``n >= 2`` unknowns): the world's speed follows the exact speed at every node, and the first
  and last commands carry a correction ``q = E / ((n - 1) h^2)`` for the left Riemann sum's
  position error ``E``. The acceleration state of the ego (the jerk's integral) is the
  controller's own: :func:`shield.step_ego` gives it.
* :func:`allowance`: a bound ``delta`` [m] on ``|x_world(t) - s_exact(t)|`` over the decision
  step, at the nodes and on the straight pieces between them: ``delta = A h^2 (max_k (n - k)
  (2k - 1) / (2 (n - 1)) + 1 / 8)`` with ``A = max(a_max, -a_min)``; each substep's
  left-Riemann error is at most ``A h^2 / 2`` and the node deviation is
  ``D_k = -(e_0 + .. + e_(k-1)) + (k - 1) / (n - 1) (e_0 + .. + e_(n-1))``
  (``proofs/worlds.py``, obligation ``worlds.held_acceleration``;
  ``tests/test_held_acceleration.py`` measures it against the Euler world). For ``n = 5``,
  ``A = 8``, ``h = 1/15`` s: 0.049 m.
* :func:`inflate`: the scene with every zone entered ``delta`` earlier and left ``delta`` later
  and the front gap ``delta`` shorter. A verdict on the inflated scene holds for the world's
  ego, which is never more than ``delta`` from the exact one and agrees with it at every
  decision instant (same obligation, part ``inflation``).

So an adapter checks ``inflate(scene, allowance(config, n))`` and executes
``substep_commands(...)`` through the world's own actuator, one command per simulation step.
"""

from __future__ import annotations

import math
from dataclasses import replace

from .dynamics import advance_ego
from .errors import ShieldInputError
from .types import Config, Ego, FrontVehicle, Scene, Zone


def _check_substeps(substeps: int) -> int:
    if isinstance(substeps, bool) or not isinstance(substeps, int) or substeps < 2:
        raise ShieldInputError(
            "substeps", f"must be an integer >= 2 (two conditions to meet), got {substeps!r}"
        )
    return substeps


def allowance_factor(substeps: int) -> float:
    """``delta / (A h^2)`` for ``substeps`` simulation steps per decision: the largest node
    deviation ``max_k (n - k) (2k - 1) / (2 (n - 1))`` (attained) plus the chord term ``1/8``
    (module docstring)."""
    n = _check_substeps(substeps)
    return max((n - k) * (2 * k - 1) for k in range(1, n)) / (2 * (n - 1)) + 1 / 8


def allowance(config: Config, substeps: int) -> float:
    """The bound ``delta`` [m] on the world's distance from the exact ego over a decision step,
    rounded up (module docstring)."""
    n = _check_substeps(substeps)
    h = config.dt / n
    a = max(config.a_max, -config.a_min)
    delta = a * h * h * allowance_factor(n)
    for _ in range(4):  # outward: the float products above err by a few ulps at most
        delta = math.nextafter(delta, math.inf)
    return delta


def substep_commands(ego: Ego, jerk: float, config: Config, substeps: int) -> tuple[float, ...]:
    """The accelerations [m/s^2] to hold over each of the ``substeps`` simulation steps
    ``h = config.dt / substeps`` so that an explicit-Euler world (``x += v h; v += a h``) starting
    at speed ``ego.v`` ends the decision step at :func:`shield.advance_ego`'s distance and speed."""
    n = _check_substeps(substeps)
    h = config.dt / n
    speeds = [ego.v]
    for k in range(1, n):
        speeds.append(advance_ego(ego, jerk, k * h, config)[1].v)
    s_end, end = advance_ego(ego, jerk, config.dt, config)
    speeds.append(end.v)
    cmds = [(speeds[k + 1] - speeds[k]) / h for k in range(n)]
    error = s_end - h * sum(speeds[:n])  # the left Riemann sum's shortfall [m]
    q = error / ((n - 1) * h * h)
    cmds[0] += q
    cmds[-1] -= q
    return tuple(cmds)


def inflate(scene: Scene, delta: float) -> Scene:
    """``scene`` with every zone entered ``delta`` [m] earlier and left ``delta`` later, and the
    front vehicle ``delta`` closer (module docstring)."""
    if not (math.isfinite(delta) and delta >= 0.0):
        raise ShieldInputError("delta", f"must be a finite number >= 0, got {delta!r}")
    if delta == 0.0:
        return scene
    zones = tuple(Zone(z.enter - delta, z.exit + delta, z.lane, z.length_on_lane) for z in scene.zones)
    front = scene.front
    if front is not None:
        if front.bounds is not None:
            g_lo, g_hi, v_lo, v_hi = front.bounds
            front = FrontVehicle.from_bounds(g_lo - delta, g_hi - delta, v_lo, v_hi, id=front.id)
        else:
            front = replace(front, gap=front.gap - delta)
    return Scene(scene.ego, zones, scene.lanes, front)
