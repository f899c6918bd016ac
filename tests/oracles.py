"""Independent oracles for the shield tests, written from the text of DESIGN.md.

Nothing here calls ``shield``'s functions: a ``Config`` is only read for its numbers.

* :func:`mp_run` is an event-driven integrator of the DESIGN.md ego dynamics in ``mpmath``
  (50 significant digits by default): every phase (ramp, hold at a bound, standstill, pinned
  at ``v_max``) is an explicit mode, every event an exact root.
* :func:`fine_run` is a deliberately naive fine-step integrator (step ``h``, no event
  location at all: saturation is applied by clamping at the end of a sub-step). It is
  structurally unlike any closed form; its error is ``O(h)`` in time and ``O(h^2)`` per
  event in distance.
* Other vehicles: :func:`mp_arrival` (earliest arrival by bisection on the covered distance,
  not by the quadratic formula), :func:`mp_front_position`.

The rules, from DESIGN.md "Ego dynamics":

1. ``a`` follows the jerk inside ``[a_min, a_max]`` and is held at a bound it reaches;
2. standstill: when ``v`` reaches 0 the car stands with ``a = 0`` while ``j <= 0``; a positive
   jerk builds ``a`` up from 0 (an input ``(v = 0, a < 0)`` reads as ``(0, 0)``);
3. ``v_max`` is a limiter: ``v`` is held at ``v_max`` while ``a > 0`` and ``a`` keeps following
   the jerk meanwhile; braking starts once ``a`` is below 0.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Any

import mpmath

INF = math.inf


def n_examples(default: int) -> int:
    """Hypothesis example count for a test: ``default`` in the gate; in the random exploration
    (``SHIELD_HYPOTHESIS_PROFILE=fuzz``, ``make fuzz``) ten times as many, or
    ``SHIELD_FUZZ_SCALE`` times as many when that is set."""
    scale = float(os.environ.get("SHIELD_FUZZ_SCALE", "0") or 0)
    if scale <= 0:
        scale = 10.0 if os.environ.get("SHIELD_HYPOTHESIS_PROFILE") == "fuzz" else 1.0
    return max(1, int(default * scale))


@dataclass(frozen=True)
class Limits:
    v_max: float
    a_max: float
    a_min: float

    @classmethod
    def of(cls, config: Any) -> Limits:
        return cls(float(config.v_max), float(config.a_max), float(config.a_min))


# ------------------------------------------------------------------------------------------
# mpmath event-driven integrator


@dataclass
class Piece:
    """One phase: for ``t0 <= t <= t1``, ``mode`` in {"stand", "pinned", "free"}.

    free:   s = s0 + v0 tau + a0 tau^2/2 + j tau^3/6, a = a0 + j tau
    pinned: s = s0 + vmax tau, v = vmax, acceleration state a = a0 + j tau
    stand:  s = s0, v = 0, a = 0
    """

    t0: Any
    t1: Any
    s0: Any
    v0: Any
    a0: Any
    j: Any
    mode: str

    def at(self, t: Any) -> tuple[Any, Any, Any]:
        tau = t - self.t0
        if self.mode == "stand":
            return self.s0, mpmath.mpf(0), mpmath.mpf(0)
        if self.mode == "pinned":
            return self.s0 + self.v0 * tau, self.v0, self.a0 + self.j * tau
        s = self.s0 + self.v0 * tau + self.a0 * tau**2 / 2 + self.j * tau**3 / 6
        v = self.v0 + self.a0 * tau + self.j * tau**2 / 2
        return s, v, self.a0 + self.j * tau


def _smallest_positive_root(c0: Any, c1: Any, c2: Any) -> Any:
    """Smallest tau > 0 with c0 + c1 tau + c2 tau^2 = 0 (exact zero c0 handled by factoring)."""
    zero = mpmath.mpf(0)
    cands = []
    if c0 == 0:
        if c2 != 0:
            cands.append(-c1 / c2)
    elif c2 == 0:
        if c1 != 0:
            cands.append(-c0 / c1)
    else:
        disc = c1 * c1 - 4 * c2 * c0
        if disc >= 0:
            # cancellation-free pair of roots (a tiny c2 must not lose the small root)
            r = mpmath.sqrt(disc)
            q = -(c1 + (r if c1 >= 0 else -r)) / 2
            if q != 0:
                cands += [q / c2, c0 / q]
            else:
                cands.append(-c1 / (2 * c2))
    pos = [c for c in cands if c > zero]
    return min(pos) if pos else mpmath.inf


class MpTrajectory:
    """Result of :func:`mp_run`: pieces in time order and the final state."""

    def __init__(
        self, pieces: list[Piece], s: Any, v: Any, a: Any, t_end: Any, stops: list[tuple[Any, Any]]
    ) -> None:
        self.pieces = pieces
        self.s, self.v, self.a = s, v, a
        self.t_end = t_end
        # (time, acceleration just before) of every instant the speed reaches 0 while moving
        self.stops = stops

    def first_stop(self) -> tuple[Any, Any]:
        """(time, position) the car first reaches v = 0 (``(inf, inf)`` if never)."""
        if not self.stops:
            return mpmath.inf, mpmath.inf
        t = self.stops[0][0]
        with mpmath.workdps(50):
            return t, self.piece_at(t).at(t)[0]

    def resets(self) -> int:
        """How often the standstill rule reset a negative acceleration to 0."""
        return sum(1 for _, a in self.stops if a < 0)

    def piece_at(self, t: Any) -> Piece:
        for p in self.pieces:
            if t <= p.t1:
                return p
        return self.pieces[-1]

    def state(self, t: float) -> tuple[float, float, float]:
        with mpmath.workdps(60):
            tt = mpmath.mpf(t)
            s, v, a = self.piece_at(tt).at(tt)
            return float(s), float(v), float(a)

    def time_standing(self) -> Any:
        """Start of the first standing piece (``inf`` if the car never stands)."""
        for p in self.pieces:
            if p.mode == "stand":
                return p.t0
        return mpmath.inf

    def time_to_reach(self, target: Any, tol: float = 1e-30) -> Any:
        """First time the position reaches ``target`` (bisection to ``tol`` s; positions
        never decrease)."""
        with mpmath.workdps(50):
            return self._time_to_reach(mpmath.mpf(target), mpmath.mpf(tol))

    def _time_to_reach(self, target: Any, tol: Any) -> Any:
        for p in self.pieces:
            end = p.at(p.t1)[0] if p.t1 != mpmath.inf else (mpmath.inf if _moving(p) else p.s0)
            if end < target:
                continue
            if p.at(p.t0)[0] >= target:
                return p.t0
            lo = p.t0
            hi = p.t1
            if hi == mpmath.inf:
                hi = p.t0 + 1
                while p.at(hi)[0] < target:
                    hi = p.t0 + 2 * (hi - p.t0)
            for _ in range(400):
                mid = (lo + hi) / 2
                if p.at(mid)[0] >= target:
                    hi = mid
                else:
                    lo = mid
                if hi - lo < tol:
                    break
            return hi
        return mpmath.inf


def _moving(p: Piece) -> bool:
    if p.mode == "stand":
        return False
    if p.mode == "pinned":
        return p.v0 > 0
    return p.v0 > 0 or p.a0 > 0 or p.j > 0


def mp_run(v: float, a: float, plan: list[tuple[float, float]], lim: Limits, dps: int = 50) -> MpTrajectory:
    """Integrate the DESIGN.md dynamics exactly (to ``dps`` digits) for ``plan``: a list of
    ``(jerk, duration)``; a duration may be ``inf`` only for the last entry, which then runs
    until the motion settles (the last piece has ``t1 = inf``)."""
    with mpmath.workdps(dps):
        mpf = mpmath.mpf
        inf = mpmath.inf
        vmax, amax, amin = mpf(lim.v_max), mpf(lim.a_max), mpf(lim.a_min)
        V, A = mpf(v), mpf(a)
        zero = mpf(0)
        if V <= 0:
            V = zero
            if A < 0:
                A = zero  # an input (0, a < 0) reads as (0, 0)
        S = zero
        t = zero
        pieces: list[Piece] = []
        stops: list[tuple[Any, Any]] = []
        for jerk, dur in plan:
            J = mpf(jerk)
            t_end = t + (inf if dur == INF else mpf(dur))
            for _ in range(64):
                if t >= t_end:
                    break
                rem = t_end - t
                # standing
                if V <= 0 and A <= 0 and J <= 0:
                    pieces.append(Piece(t, t_end, S, zero, zero, zero, "stand"))
                    V, A = zero, zero
                    t = t_end
                    break
                # pinned at v_max while the acceleration state is positive (or about to be)
                if vmax <= V and (A > 0 or (A == 0 and J > 0)):
                    V = vmax
                    if J > 0:
                        tau = (amax - A) / J if amax > A else inf
                        rate = J if amax > A else zero
                    elif J < 0:
                        tau, rate = A / (-J), J
                    else:
                        tau, rate = inf, zero
                    step = min(tau, rem)
                    pieces.append(Piece(t, t + step, S, vmax, A, rate, "pinned"))
                    S = S + vmax * step if step != inf else inf
                    t = t + step
                    if step == tau:
                        A = amax if J > 0 else zero
                    else:
                        A = A + rate * step
                    continue
                # free motion
                je = J
                if je > 0 and amax <= A:
                    je, A = zero, amax
                elif je < 0 and amin >= A:
                    je, A = zero, amin
                if je > 0:
                    tau_a = (amax - A) / je
                elif je < 0:
                    tau_a = (amin - A) / je
                else:
                    tau_a = inf
                tau_0 = _smallest_positive_root(V, A, je / 2)
                tau_m = _smallest_positive_root(V - vmax, A, je / 2)
                tau = min(tau_a, tau_0, tau_m)
                step = min(tau, rem)
                pieces.append(Piece(t, t + step, S, V, A, je, "free"))
                if step == inf:  # cruising forever (a = 0, no jerk)
                    S = inf if V > 0 else S
                    t = inf
                    break
                S = S + V * step + A * step**2 / 2 + je * step**3 / 6
                Vn = V + A * step + je * step**2 / 2
                An = A + je * step
                t = t + step
                if step < tau:
                    V, A = Vn, An
                    break
                if tau == tau_0:
                    stops.append((t, An))
                    V, A = zero, zero
                elif tau == tau_m:
                    V = vmax
                    A = amax if tau == tau_a else An
                else:
                    V = Vn
                    A = amax if je > 0 else amin
            else:
                raise AssertionError("mp_run: too many phases")
        return MpTrajectory(pieces, S, V, A, t, stops)


def mp_state(v: float, a: float, plan: list[tuple[float, float]], lim: Limits) -> tuple[float, float, float]:
    """Final ``(s, v, a)`` of a finite plan, rounded to floats."""
    tr = mp_run(v, a, plan, lim)
    return float(tr.s), float(tr.v), float(tr.a)


def mp_stop(v: float, a: float, j_emg: float, lim: Limits) -> tuple[Any, Any]:
    """Exact (distance, time) of the emergency stop: jerk ``-j_emg`` until standstill."""
    tr = mp_run(v, a, [(-j_emg, INF)], lim)
    return tr.s, tr.time_standing()


def mp_leave_time(v: float, a: float, j_emg: float, lim: Limits, distance: float) -> Any:
    """Exact time the emergency leave (jerk ``+j_emg`` forever) covers ``distance``."""
    tr = mp_run(v, a, [(j_emg, INF)], lim)
    with mpmath.workdps(50):
        return tr.time_to_reach(distance)


# ------------------------------------------------------------------------------------------
# Naive fine-step integrator


def fine_run(
    v: float,
    a: float,
    plan: list[tuple[float, float]],
    lim: Limits,
    h: float = 1e-4,
    sample_every: int = 0,
) -> tuple[float, float, float, list[tuple[float, float, float, float]]]:
    """Sub-steps of ``h`` (each ``(jerk, duration)`` entry is cut into ``round(duration/h)``
    sub-steps, at least 1); returns the final ``(s, v, a)`` and samples ``(t, s, v, a)``
    every ``sample_every`` sub-steps (and at the end of every plan entry). Its admissible
    input is a finite plan (a fixed-step integrator cannot run for ever: ``mp_run`` can)."""
    if not all(math.isfinite(dur) and dur >= 0 for _, dur in plan):
        raise ValueError("fine_run integrates finite, non-negative durations only (use mp_run)")
    vmax, amax, amin = lim.v_max, lim.a_max, lim.a_min
    if v <= 0.0:
        v = 0.0
        a = max(a, 0.0)
    s = 0.0
    t = 0.0
    samples: list[tuple[float, float, float, float]] = [(0.0, s, v, a)]
    for jerk, dur in plan:
        n = max(1, round(dur / h))
        hh = dur / n
        for i in range(n):
            if v <= 0.0 and a <= 0.0:
                v, a = 0.0, 0.0
                if jerk <= 0.0:
                    t += hh
                    if sample_every and (i + 1) % sample_every == 0:
                        samples.append((t, s, v, a))
                    continue
            if v >= vmax and (a > 0.0 or (a == 0.0 and jerk > 0.0)):
                v = vmax
                s += vmax * hh
                a = min(max(a + jerk * hh, amin), amax)
                t += hh
                if sample_every and (i + 1) % sample_every == 0:
                    samples.append((t, s, v, a))
                continue
            a_new = min(max(a + jerk * hh, amin), amax)
            ds = v * hh + hh * hh * (2.0 * a + a_new) / 6.0
            v_new = v + 0.5 * (a + a_new) * hh
            if v_new < 0.0 or (v_new == 0.0 and v > 0.0):
                # stopped inside the sub-step (at the linearly interpolated instant); the
                # rest of the sub-step starts from (0, 0): it stands, or a positive jerk
                # builds a up from 0
                f = v / (v - v_new)
                rest = (1.0 - f) * hh
                ds = 0.5 * v * f * hh
                if jerk > 0.0:
                    a_new = min(jerk * rest, amax)
                    v_new = 0.5 * jerk * rest * rest
                    ds += jerk * rest**3 / 6.0
                else:
                    v_new, a_new = 0.0, 0.0
            elif v_new > vmax:
                # the limiter engages inside the sub-step (linearly interpolated instant)
                f = (vmax - v) / (v_new - v)
                ds = (v + 0.5 * (vmax - v)) * f * hh + vmax * (1.0 - f) * hh
                v_new = vmax
            s += ds
            v, a = v_new, a_new
            t += hh
            if sample_every and (i + 1) % sample_every == 0:
                samples.append((t, s, v, a))
        samples.append((t, s, v, a))
    return s, v, a, samples


# ------------------------------------------------------------------------------------------
# Other vehicles


def mp_covered(v0: Any, v_cap: Any, acc: Any, t: Any) -> Any:
    """Distance covered by time ``t`` accelerating with ``acc`` from ``v0`` up to ``v_cap``."""
    if v0 >= v_cap:
        return v0 * t
    tc = (v_cap - v0) / acc
    if t <= tc:
        return v0 * t + acc * t * t / 2
    return v0 * tc + acc * tc * tc / 2 + v_cap * (t - tc)


def mp_arrival(d: float, v: float, v_cap: float, acc: float, dps: int = 40) -> Any:
    """Exact earliest arrival over ``d`` [m] (bisection on the covered distance)."""
    with mpmath.workdps(dps):
        d_, v_, c_, a_ = (mpmath.mpf(x) for x in (d, v, v_cap, acc))
        if d_ <= 0:
            return mpmath.mpf(0)
        hi = mpmath.mpf(1)
        while mp_covered(v_, c_, a_, hi) < d_:
            hi *= 2
        while mp_covered(v_, c_, a_, hi / 2) >= d_:
            hi /= 2
        lo = hi / 2  # bracket [hi/2, hi]: bisection is relative from here
        for _ in range(int(dps * 3.4)):
            mid = (lo + hi) / 2
            if mp_covered(v_, c_, a_, mid) >= d_:
                hi = mid
            else:
                lo = mid
        return (lo + hi) / 2


def mp_front_position(gap: float, v: float, b: float, t: float, dps: int = 50) -> Any:
    """Exact rear position of the front vehicle braking with ``b`` from ``v`` to standstill."""
    with mpmath.workdps(dps):
        g, vv, bb, tt = (mpmath.mpf(x) for x in (gap, v, b, t))
        ts = vv / bb
        if tt >= ts:
            return g + vv * vv / (2 * bb)
        return g + vv * tt - bb * tt * tt / 2


def mp_box(d: float, v: float, sigma_d: float, sigma_v: float, k: float) -> tuple[Any, Any, Any, Any]:
    """Exact k-sigma box of a measurement (``v_lo`` clipped at 0)."""
    with mpmath.workdps(50):
        d_, v_, sd, sv, kk = (mpmath.mpf(x) for x in (d, v, sigma_d, sigma_v, k))
        return d_ - kk * sd, d_ + kk * sd, max(mpmath.mpf(0), v_ - kk * sv), v_ + kk * sv
