"""Ego dynamics of DESIGN.md: the single source of truth for the verifier and the world.

State ``(s, v, a)`` under a piecewise-constant commanded jerk ``j``. Inside a phase
``a = a0 + j t``, ``v = v0 + a0 t + j t^2/2``, ``s = v0 t + a0 t^2/2 + j t^3/6``. Phases end at
events, each computed in closed form (no small-step integration):

* ``a`` reaches ``a_max`` or ``a_min`` and is held there;
* ``v`` reaches 0: the car stands with ``a = 0`` while ``j <= 0``; a positive jerk builds ``a``
  up from 0 at once (an input ``(v = 0, a < 0)`` reads as ``(0, 0)``);
* ``v`` reaches ``v_max`` with ``a > 0``: the limiter holds ``v = v_max`` while ``a`` keeps
  following the jerk; braking starts once the jerk has brought ``a`` below 0.

Every phase order these rules allow is produced by one loop (:func:`run`), which the
verifier's maneuvers, ``step_ego`` and the simulator all share.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Iterable, Sequence
from typing import NamedTuple

from .errors import ShieldInputError
from .types import Config, Ego, read_duration, read_jerk, validate_ego

INF = math.inf
_TINY = sys.float_info.min  # smallest normal float
_SMALL_DISC = 1e-250  # below this a discriminant may have lost digits to underflow
_MAX_PHASES = 16  # a step has at most ~5 phases; the bound only guards against a logic error
_FAST = True  # run's one-phase fast path (tests switch it off to compare with the loop)


class Segment(NamedTuple):
    """One polynomial piece of an ego trajectory, valid for ``t0 <= t <= t1`` [s].

    Kinematics: ``s = s0 + v0 tau + a0 tau^2/2 + j tau^3/6`` with ``tau = t - t0`` [m],
    ``v = ds/dt``, ``a_kin = dv/dt``. ``acc0 + acc_rate * tau`` is the acceleration *state*
    (it differs from ``a_kin`` only while the limiter pins ``v`` at ``v_max``).
    """

    t0: float
    t1: float
    s0: float
    v0: float
    a0: float
    j: float
    acc0: float
    acc_rate: float

    # (The methods unpack the tuple: a NamedTuple's fields read by name at twice the cost, and
    # position is the front-gap search's inner loop.)
    def position(self, t: float) -> float:
        """Front position [m] at time ``t``."""
        t0, _, s0, v0, a0, j, _, _ = self
        tau = t - t0
        return s0 + tau * (v0 + tau * (0.5 * a0 + tau * j / 6.0))

    def speed(self, t: float) -> float:
        """Speed [m/s] at time ``t``."""
        t0, _, _, v0, a0, j, _, _ = self
        tau = t - t0
        return v0 + tau * (a0 + 0.5 * j * tau)

    def acceleration(self, t: float) -> float:
        """Acceleration state [m/s^2] at time ``t``."""
        t0, _, _, _, _, _, acc0, acc_rate = self
        return acc0 + acc_rate * (t - t0)


def _segment(fields: tuple[float, float, float, float, float, float, float, float]) -> Segment:
    """``Segment(*fields)`` without the keyword handling of a NamedTuple's constructor (half
    its cost; run builds several per maneuver)."""
    return tuple.__new__(Segment, fields)


def first_positive_root(p0: float, p1: float, p2: float) -> float:
    """Smallest ``tau > 0`` with ``p0 + p1 tau + p2 tau^2 = 0`` [s], ``inf`` if none.

    Uses the cancellation-free form of the quadratic formula.
    """
    if p2 == 0.0:
        if p1 == 0.0:
            return INF
        r = -p0 / p1
        return r if r > 0.0 else INF
    if p0 == 0.0:
        r = -p1 / p2
        return r if r > 0.0 else INF
    disc = p1 * p1 - 4.0 * p2 * p0
    if disc < _SMALL_DISC:
        # Small coefficients can underflow the discriminant (and lose a real root): scale
        # them up by a power of two, which changes no root and rounds nothing.
        e = math.frexp(max(abs(p0), abs(p1), abs(p2)))[1]
        if e < 0:
            p0, p1, p2 = math.ldexp(p0, -e), math.ldexp(p1, -e), math.ldexp(p2, -e)
            disc = p1 * p1 - 4.0 * p2 * p0
    if disc < 0.0:
        return INF
    q = -0.5 * (p1 + math.copysign(math.sqrt(disc), p1))
    best = INF
    r1 = q / p2
    if 0.0 < r1 < best:
        best = r1
    if q != 0.0:
        r2 = p0 / q
        if 0.0 < r2 < best:
            best = r2
    return best


def run(
    v: float,
    a: float,
    jerk: float,
    duration: float,
    config: Config,
    segments: list[Segment] | None = None,
    t_start: float = 0.0,
    s_start: float = 0.0,
) -> tuple[float, float, float]:
    """Apply constant ``jerk`` [m/s^3] for ``duration`` [s] (may be ``inf`` when the motion
    settles: standing, or pinned at ``v_max``) from speed ``v`` [m/s], acceleration ``a``.

    Returns the final ``(s, v, a)`` (``s`` [m] includes ``s_start``) and appends the
    trajectory's segments, in time order, to ``segments`` when given.
    """
    v_max, a_max, a_min = config.v_max, config.a_max, config.a_min
    # Subnormal speeds and accelerations read as 0: their event times would underflow to 0
    # and be lost (a car at 5e-324 m/s braking would otherwise run backwards).
    if v < _TINY:
        v = 0.0
        if a < 0.0:
            a = 0.0
    if -_TINY < a < _TINY:
        a = 0.0
    if v > v_max:
        v = v_max
    pinned = v >= v_max and (a > 0.0 or (a == 0.0 and jerk > 0.0))
    if _FAST and 0.0 < duration < INF and v > 0.0 and not pinned:  # no time: the loop writes no segment
        # The common step: one free phase that certainly outlasts the duration, computed
        # without the loop's roots. The acceleration bound is not reached (the loop's own
        # comparison) and the speed stays away from 0 and v_max over 1.001 duration by 1e-6 of
        # its scale, far beyond the float error of the loop's roots, which are then beyond the
        # duration (~1e-8 relative even at a near-double root; a spurious root of a negative
        # discriminant needs a speed within about 1e-16 a^2 / j of 0). The operations are the
        # loop's, so the result is too, bit for bit (tests/test_dynamics.py).
        jk = jerk
        if jk > 0.0 and a >= a_max:
            jk, a = 0.0, a_max
        elif jk < 0.0 and a <= a_min:
            jk, a = 0.0, a_min
        if jk > 0.0:
            quiet = (a_max - a) / jk > duration
        elif jk < 0.0:
            quiet = (a_min - a) / jk > duration
        else:
            quiet = True
        if quiet:
            h = duration * 1.001
            v_end = v + h * (a + 0.5 * jk * h)
            lo, hi = (v, v_end) if v < v_end else (v_end, v)
            if jk != 0.0 and 0.0 < -a / jk < h:  # the speed turns inside: its extremum
                vv = v - a * a / (2.0 * jk)
                if vv < lo:
                    lo = vv
                elif vv > hi:
                    hi = vv
            margin = 1e-6 * (1.0 + v + (a if a > 0.0 else -a) * h + (jk if jk > 0.0 else -jk) * h * h)
            quiet = lo > margin and hi < v_max - margin
        if quiet:
            if segments is not None:
                segments.append(_segment((t_start, t_start + duration, s_start, v, a, jk, a, jk)))
            s = s_start
            s += duration * (v + duration * (0.5 * a + duration * jk / 6.0))
            v_new = v + duration * (a + 0.5 * jk * duration)
            a_new = a + jk * duration
            # min(max(x, lo), hi) without the calls (same result, NaN and -0.0 included)
            v = v_new if not v_new < 0.0 else 0.0
            v = v if not v_max < v else v_max
            a = a_new if not a_min > a_new else a_min
            a = a if not a_max < a else a_max
            if v < _TINY:
                v = 0.0
            if -_TINY < a < _TINY:
                a = 0.0
            return s, v, a
    t = 0.0
    s = s_start
    for _ in range(_MAX_PHASES):
        if t >= duration:
            break
        rem = duration - t
        # Standing: a = 0 while the jerk does not push forward.
        if v <= 0.0 and a <= 0.0 and jerk <= 0.0:
            if segments is not None:
                segments.append(_segment((t_start + t, t_start + duration, s, 0.0, 0.0, 0.0, 0.0, 0.0)))
            return s, 0.0, 0.0
        # Pinned at v_max: v held, the acceleration state follows the jerk.
        if v >= v_max and (a > 0.0 or (a == 0.0 and jerk > 0.0)):
            if jerk > 0.0:
                tau, rate, target = ((a_max - a) / jerk, jerk, a_max) if a < a_max else (INF, 0.0, a)
            elif jerk < 0.0:
                tau, rate, target = a / -jerk, jerk, 0.0
            else:
                tau, rate, target = INF, 0.0, a
            step = tau if tau < rem else rem
            if segments is not None:
                segments.append(_segment((t_start + t, t_start + t + step, s, v_max, 0.0, 0.0, a, rate)))
            s += v_max * step
            t += step
            v = v_max
            a = target if step == tau else min(max(a + rate * step, a_min), a_max)
            continue
        # Free motion with the jerk, unless the acceleration is held at a bound it reached.
        jk = jerk
        if jk > 0.0 and a >= a_max:
            jk, a = 0.0, a_max
        elif jk < 0.0 and a <= a_min:
            jk, a = 0.0, a_min
        if jk > 0.0:
            tau_a = (a_max - a) / jk
        elif jk < 0.0:
            tau_a = (a_min - a) / jk
        else:
            tau_a = INF
        # A polynomial whose coefficients all have one sign has no positive root, and
        # first_positive_root returns inf for it exactly (signed zeros and the underflow
        # rescaling included; tests/test_dynamics.py): skip the call where the sign rule
        # decides (accelerating: no standstill; braking below v_max: no limiter).
        tau_0 = INF if v > 0.0 and a >= 0.0 and jk >= 0.0 else first_positive_root(v, a, 0.5 * jk)
        tau_m = INF if v < v_max and a <= 0.0 and jk <= 0.0 else first_positive_root(v - v_max, a, 0.5 * jk)
        tau = min(tau_a, tau_0, tau_m)
        if tau == INF and rem == INF:  # no event ever: this motion goes on forever
            if segments is not None:
                segments.append(_segment((t_start + t, INF, s, v, a, jk, a, jk)))
            return (INF if v > 0.0 or a > 0.0 or jk > 0.0 else s), v, a
        step = tau if tau < rem else rem
        if segments is not None:
            segments.append(_segment((t_start + t, t_start + t + step, s, v, a, jk, a, jk)))
        s += step * (v + step * (0.5 * a + step * jk / 6.0))
        v_new = v + step * (a + 0.5 * jk * step)
        a_new = a + jk * step
        t += step
        if step < tau:  # the duration ran out before any event
            v = min(max(v_new, 0.0), v_max)
            a = min(max(a_new, a_min), a_max)
            if v < _TINY:
                v = 0.0
            if -_TINY < a < _TINY:
                a = 0.0
            break
        if tau == tau_0:  # standstill: the acceleration resets to 0
            v, a = 0.0, 0.0
        elif tau == tau_m:  # the limiter engages
            v = v_max
            a = a_max if tau == tau_a else max(a_new, 0.0)
        else:  # the acceleration reached its bound
            v = min(max(v_new, 0.0), v_max)
            a = a_max if jk > 0.0 else a_min
    else:
        raise AssertionError("ego dynamics: too many phases (a logic error, please report)")
    return s, v, a


def stands_under_braking(v: float, a: float) -> bool:
    """Whether :func:`run` from speed ``v`` [m/s] and acceleration ``a`` [m/s^2] stands for
    the whole duration at every jerk ``<= 0`` (``-0.0`` included), whatever the duration and
    the config: its reading of subnormals makes ``v`` and ``a`` both ``0`` (a speed below the
    smallest normal float reads as ``0`` and a negative acceleration with it; an acceleration
    below that float reads as ``0``), its fast path needs ``v > 0``, and its loop's first
    phase is then the standing branch, which returns at once. So the segments and the state
    it returns are the same at every such jerk: it reads the jerk only to choose that branch."""
    return v < _TINY and a < _TINY


def advance_ego(ego: Ego, jerk: float, dt: float, config: Config) -> tuple[float, Ego]:
    """Apply ``jerk`` [m/s^3] for ``dt`` [s]; return the distance travelled [m] and the new state.

    Input is checked (``ShieldInputError`` naming the field): ``ego`` within the config's
    limits, ``jerk`` a finite real, ``dt`` in ``[0, MAX_DURATION]``."""
    s, v, a = advance_ego_state(ego, jerk, dt, config)
    return s, Ego(v, a)


def advance_ego_state(ego: Ego, jerk: float, dt: float, config: Config) -> tuple[float, float, float]:
    """:func:`advance_ego` as plain floats ``(distance [m], v [m/s], a [m/s^2])``, input checked
    the same way (for callers that only compare the new state: ``Ego``'s constructor costs as
    much as the step itself)."""
    validate_ego(ego, config)
    j = read_jerk(jerk)
    return run(ego.v, ego.a, j, read_duration(dt), config)


def step_ego(ego: Ego, jerk: float, dt: float, config: Config) -> Ego:
    """The ego state after applying ``jerk`` [m/s^3] for ``dt`` [s] (input checked as in
    :func:`advance_ego`)."""
    return advance_ego(ego, jerk, dt, config)[1]


class Trajectory:
    """Exact piecewise-polynomial ego trajectory (a tuple of :class:`Segment`) and the state
    ``(s, v, a)`` at its end (an event at the very end, such as the reset of ``a`` at
    standstill, shows only there)."""

    __slots__ = ("end", "segments")

    def __init__(self, segments: Sequence[Segment], end: tuple[float, float, float] | None = None) -> None:
        self.segments = tuple(segments)
        self.end = end

    @property
    def duration(self) -> float:
        """End time [s]."""
        return self.segments[-1].t1 if self.segments else 0.0

    def segment_at(self, t: float) -> Segment:
        """The segment that holds time ``t`` [s] (clamped to the trajectory's span); at a
        boundary the later one, so an event's jump (the reset at standstill) has happened."""
        segs = self.segments
        for seg in segs:
            if t < seg.t1:
                return seg
        return segs[-1]

    def position(self, t: float) -> float:
        """Front position [m] at time ``t`` [s]."""
        return self.segment_at(t).position(t)

    def speed(self, t: float) -> float:
        """Speed [m/s] at time ``t`` [s]."""
        return self.segment_at(t).speed(t)

    def acceleration(self, t: float) -> float:
        """Acceleration state [m/s^2] at time ``t`` [s]."""
        if self.end is not None and t >= self.duration:
            return self.end[2]
        return self.segment_at(t).acceleration(t)

    def __repr__(self) -> str:
        return f"Trajectory({len(self.segments)} segments, {self.duration:.3f} s)"


def ego_trajectory(ego: Ego, jerks: Iterable[float], dt: float, config: Config) -> Trajectory:
    """The exact trajectory of the jerk sequence ``jerks`` [m/s^3], each held ``dt`` [s].

    Steps are chained through the same :func:`run` that ``step_ego`` uses, so the state at
    ``i * dt`` equals ``step_ego`` applied ``i`` times, bit for bit.
    """
    validate_ego(ego, config)
    step = read_duration(dt)
    if isinstance(jerks, str | bytes) or not isinstance(jerks, Iterable):
        raise ShieldInputError("jerks", "must be a sequence of jerks")
    commands = [read_jerk(j, f"jerks[{i}]") for i, j in enumerate(jerks)]
    segments: list[Segment] = []
    s, v, a = 0.0, ego.v, ego.a
    for i, j in enumerate(commands):
        s, v, a = run(v, a, j, step, config, segments, t_start=i * step, s_start=s)
    return Trajectory(segments, (s, v, a))
