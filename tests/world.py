"""The tests' own world integration of the other vehicles (independent of shield's code).

It implements the ``shield.testing.falsify.World`` protocol with different numerics from the engine's
``ExactWorld``, so a campaign run on it does not trust any of shield's arithmetic for the other
vehicles:

* motion: a list of knots ``(t, x, v, a)``, ``a`` constant until the next knot; saturation of
  the speed at 0 and at the cap inserts a knot where the speed reaches the bound;
* crossing times: bisection on the (nondecreasing) position, to 1e-12 s;
* the smallest front gap: the gap sampled on a fine grid (every breakpoint of either motion
  plus 96 points per step), then golden-section refinement around every sampled local minimum.

The ego itself moves by ``shield.ego_trajectory`` (the contract makes it the world's dynamics);
only its position is read here.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence

from shield.testing.falsify import EgoStep

INF = math.inf
GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0


class KnotMotion:
    """Piecewise-constant-acceleration motion stored as knots."""

    def __init__(self, knots: list[tuple[float, float, float, float]], t1: float) -> None:
        self.knots = knots  # (t, x, v, a): from t on, until the next knot
        self.times = [k[0] for k in knots]
        self._t1 = t1

    @property
    def t0(self) -> float:
        return self.knots[0][0]

    @property
    def t1(self) -> float:
        return self._t1

    def _knot(self, t: float) -> tuple[float, float, float, float]:
        i = bisect.bisect_right(self.times, t) - 1
        return self.knots[max(i, 0)]

    def position(self, t: float) -> float:
        tk, x, v, a = self._knot(t)
        h = t - tk
        return x + v * h + 0.5 * a * h * h

    def speed(self, t: float) -> float:
        tk, _, v, a = self._knot(t)
        return v + a * (t - tk)


class ReferenceWorld:
    """World integration for the tests (see the module docstring)."""

    samples_per_step = 96

    def drive(
        self, x0: float, v0: float, v_cap: float, profile: Sequence[tuple[float, float]], t0: float, t1: float
    ) -> KnotMotion:
        # the commanded acceleration on [t0, t1] as (start, accel) pairs
        cmds: list[tuple[float, float]] = []
        first = profile[0][1] if profile else 0.0
        current = first
        for ts, a in profile:
            if ts <= t0:
                current = a
        cmds.append((t0, current))
        for ts, a in profile:
            if t0 < ts < t1:
                cmds.append((ts, a))
        cmds.append((t1, 0.0))
        knots: list[tuple[float, float, float, float]] = []
        x, v = x0, max(0.0, min(v0, v_cap))
        for (ta, acc), (tb, _) in zip(cmds, cmds[1:], strict=False):
            t = ta
            guard = 0
            while t < tb and guard < 8:
                guard += 1
                pushing_up = acc > 0.0 and v >= v_cap
                pushing_down = acc < 0.0 and v <= 0.0
                a = 0.0 if (pushing_up or pushing_down) else acc
                knots.append((t, x, v, a))
                # when does the speed hit a bound?
                t_hit = INF
                if a > 0.0:
                    t_hit = t + (v_cap - v) / a
                elif a < 0.0:
                    t_hit = t + v / (-a)
                t_next = min(tb, t_hit)
                h = t_next - t
                x = x + v * h + 0.5 * a * h * h
                v = v + a * h
                if t_next == t_hit:
                    v = v_cap if a > 0.0 else 0.0
                v = max(0.0, min(v, v_cap))
                if t_next <= t:
                    v = v_cap if a > 0.0 else 0.0
                    knots.pop()
                    continue
                t = t_next
        if not knots:
            knots.append((t0, x, v, 0.0))
        return KnotMotion(knots, t1)

    @staticmethod
    def _bisect(f_pos, lo: float, hi: float, level: float) -> float:  # type: ignore[no-untyped-def]
        if f_pos(lo) >= level:
            return lo
        if f_pos(hi) < level:
            return INF
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            if mid <= lo or mid >= hi or hi - lo < 1e-12:
                break
            if f_pos(mid) >= level:
                hi = mid
            else:
                lo = mid
        return hi

    def first_reach(self, motion: KnotMotion, level: float) -> float:  # type: ignore[override]
        return self._bisect(motion.position, motion.t0, motion.t1, level)

    def ego_first_reach(self, ego: EgoStep, level: float) -> float:
        return self._bisect(ego.position, ego.t0, ego.t1, level)

    def min_gap(self, front: KnotMotion, ego: EgoStep) -> tuple[float, float]:  # type: ignore[override]
        t0, t1 = ego.t0, ego.t1

        def gap(t: float) -> float:
            return front.position(t) - ego.position(t)

        grid = {t0, t1}
        grid.update(t for t in front.times if t0 < t < t1)
        grid.update(ego.t0 + s.t1 for s in ego.traj.segments if t0 < ego.t0 + s.t1 < t1)
        n = self.samples_per_step
        grid.update(t0 + (t1 - t0) * i / n for i in range(1, n))
        ts = sorted(grid)
        gs = [gap(t) for t in ts]
        best_i = min(range(len(ts)), key=gs.__getitem__)
        best, best_t = gs[best_i], ts[best_i]
        for i in range(1, len(ts) - 1):
            if gs[i] <= gs[i - 1] and gs[i] <= gs[i + 1]:
                g, tg = self._golden(gap, ts[i - 1], ts[i + 1])
                if g < best:
                    best, best_t = g, tg
        return best, best_t

    @staticmethod
    def _golden(f, a: float, b: float) -> tuple[float, float]:  # type: ignore[no-untyped-def]
        c = b - GOLDEN * (b - a)
        d = a + GOLDEN * (b - a)
        fc, fd = f(c), f(d)
        for _ in range(60):
            if b - a < 1e-10:
                break
            if fc < fd:
                b, d, fd = d, c, fc
                c = b - GOLDEN * (b - a)
                fc = f(c)
            else:
                a, c, fc = c, d, fd
                d = a + GOLDEN * (b - a)
                fd = f(d)
        m = 0.5 * (a + b)
        candidates = [(f(m), m), (f(a), a), (f(b), b)]
        return min(candidates)
