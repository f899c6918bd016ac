"""The ego dynamics for many rows at once: the twin of :mod:`shield.dynamics`.

:func:`run` is :func:`shield.dynamics.run` vectorised operation by operation (the same IEEE
operations in the same order, including the reading of subnormal values as 0), so the
predicted states and the maneuver segments are the scalar code's, bit for bit;
:func:`step_ego` takes a direct path for one-phase steps (no event in the step, standing,
pinned at ``v_max``, held at an acceleration bound) with the same operations. Exactness is
tested (``tests/test_batch.py``: bit for bit against ``shield.dynamics.run``).
"""

from __future__ import annotations

import math
import sys
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from ..dynamics import _SMALL_DISC
from ..types import Config

FArr = npt.NDArray[np.float64]
BArr = npt.NDArray[np.bool_]
IArr = npt.NDArray[np.intp]

_INF = math.inf
_MAX_PHASES = 16  # as in shield.dynamics
_TINY = sys.float_info.min  # as in shield.dynamics: subnormal speeds/accelerations read as 0


class Segments(NamedTuple):
    """One phase of a vectorised run for the rows ``rows``: a :class:`shield.dynamics.Segment`
    per row (``t0``, ``t1``, ``s0``, ``v0``, ``a0``, ``j`` as arrays)."""

    rows: IArr
    t0: FArr
    t1: FArr
    s0: FArr
    v0: FArr
    a0: FArr
    j: FArr


def first_positive_root(p0: FArr, p1: FArr, p2: FArr) -> FArr:
    """Vectorised :func:`shield.dynamics.first_positive_root` (same operations)."""
    with np.errstate(all="ignore"):
        r_lin = -p0 / p1
        r_lin = np.where((p1 != 0.0) & (r_lin > 0.0), r_lin, _INF)
        r_zero = -p1 / p2
        r_zero = np.where(r_zero > 0.0, r_zero, _INF)
        disc = p1 * p1 - 4.0 * p2 * p0
        # the scalar's rescue of underflowing discriminants, by the same power of two
        e = np.frexp(np.maximum(np.maximum(np.abs(p0), np.abs(p1)), np.abs(p2)))[1]
        rescue = (disc < _SMALL_DISC) & (e < 0)
        if rescue.any():
            p0 = np.where(rescue, np.ldexp(p0, -e), p0)
            p1 = np.where(rescue, np.ldexp(p1, -e), p1)
            p2 = np.where(rescue, np.ldexp(p2, -e), p2)
            disc = np.where(rescue, p1 * p1 - 4.0 * p2 * p0, disc)
        q = -0.5 * (p1 + np.copysign(np.sqrt(disc), p1))
        r1 = q / p2
        best = np.where((r1 > 0.0) & (r1 < _INF), r1, _INF)
        r2 = p0 / q
        best = np.where((q != 0.0) & (r2 > 0.0) & (r2 < best), r2, best)
        best = np.where(disc < 0.0, _INF, best)
        out: FArr = np.where(p2 == 0.0, r_lin, np.where(p0 == 0.0, r_zero, best))
    return out


def _speed_events(v: FArr, a: FArr, jk: FArr, horizon: FArr, v_max: float) -> tuple[FArr, FArr]:
    """``first_positive_root(v, a, jk/2)`` (speed reaches 0) and
    ``first_positive_root(v - v_max, a, jk/2)`` (speed reaches ``v_max``), computed exactly
    (same operations as the scalar) for the rows where that root can come before
    ``horizon`` = min(tau_a, remaining time); elsewhere ``inf``. That is exact for the phase
    machine: a root beyond the horizon never wins the ``min`` and never equals it.

    A row is skipped only when its speed stays, over ``[0, 1.001 horizon]``, away from 0 and
    from ``v_max`` by ``1e-6`` of the speed scale (far beyond the float error of the roots,
    ~1e-8 relative even at a near-double root)."""
    n = v.shape[0]
    t0 = np.full(n, _INF)
    tm = np.full(n, _INF)
    with np.errstate(all="ignore"):
        h = horizon * 1.001 + 1e-9
        v_end = v + h * (a + 0.5 * jk * h)
        tv = -a / jk
        inner = (jk != 0.0) & (tv > 0.0) & (tv < h)
        v_vert = np.where(inner, v - a * a / (2.0 * jk), v)
        lo = np.minimum(np.minimum(v, v_end), v_vert)
        hi = np.maximum(np.maximum(v, v_end), v_vert)
        margin = 1e-6 * (1.0 + v + np.abs(a) * h + np.abs(jk) * h * h)
        unsure = ~np.isfinite(margin) | ~np.isfinite(lo) | ~np.isfinite(hi)
        need0 = (lo <= margin) | unsure
        needm = (hi >= v_max - margin) | unsure
    if need0.any():
        i = np.flatnonzero(need0)
        t0[i] = first_positive_root(v[i], a[i], 0.5 * jk[i])
    if needm.any():
        i = np.flatnonzero(needm)
        tm[i] = first_positive_root(v[i] - v_max, a[i], 0.5 * jk[i])
    return t0, tm


def _free_step(v: FArr, a: FArr, jk: float, cfg: Config) -> tuple[BArr, FArr, FArr, FArr]:
    """One free phase of ``run`` over the whole step with the Python-float jerk ``jk``: the
    rows where no event can come first (``ok``), and ``s, v, a`` after the step (the scalar
    code's operations; only meaningful where ``ok``)."""
    dt, v_max, a_max, a_min = cfg.dt, cfg.v_max, cfg.a_max, cfg.a_min
    h = dt * 1.001 + 1e-9
    if jk > 0.0:
        ok = (a_max - a) / jk > dt  # the acceleration bound is not reached
    elif jk < 0.0:
        ok = (a_min - a) / jk > dt
    else:
        ok = np.ones(v.shape, dtype=bool)
    # no speed event (0 or v_max) within 1.001 dt, by a margin (see _speed_events)
    v_end = v + h * (a + 0.5 * jk * h)
    lo = np.minimum(v, v_end)
    hi = np.maximum(v, v_end)
    if jk != 0.0:
        tv = -a / jk
        inner = (tv > 0.0) & (tv < h)
        if inner.any():
            v_vert = np.where(inner, v - a * a / (2.0 * jk), v)
            lo = np.minimum(lo, v_vert)
            hi = np.maximum(hi, v_vert)
    margin = 1e-6 * (1.0 + v + np.abs(a) * h + abs(jk) * h * h)
    # at v = 0 (resp. v_max) run's root is first_positive_root's p0 == 0 branch, -a / (jk/2):
    # computed exactly here instead of by the margin
    if jk != 0.0:
        r_edge = -a / (0.5 * jk)
        edge_ok = ~(r_edge > 0.0) | (r_edge > dt)
    else:
        edge_ok = np.ones(v.shape, dtype=bool)
    ok &= np.where(v <= 0.0, edge_ok, lo > margin)
    ok &= np.where(v >= v_max, edge_ok, hi < v_max - margin)
    s = 0.0 + dt * (v + dt * (0.5 * a + dt * jk / 6.0))
    v_new = np.minimum(np.maximum(v + dt * (a + 0.5 * jk * dt), 0.0), v_max)
    a_new = np.minimum(np.maximum(a + jk * dt, a_min), a_max)
    a_new = np.where((a_new > -_TINY) & (a_new < _TINY), 0.0, a_new)
    return ok, s, v_new, a_new


def step_ego(v: FArr, a: FArr, acts: Sequence[float], cfg: Config) -> tuple[FArr, FArr, FArr]:
    """``run(v, a, j, cfg.dt, cfg)`` for every row and every action ``j``: (n, A) arrays of
    ``s, v, a``, bit for bit.

    With the jerk a Python float, the one-phase steps are computed directly with the scalar
    code's operations: standing (``v = 0``, ``a <= 0``, ``j <= 0``); pinned at ``v_max``
    with the acceleration bound not reached in the step; a free phase (or a hold at an
    acceleration bound) that meets no event in the step. The other rows go through
    :func:`run`."""
    dt, v_max, a_max, a_min = cfg.dt, cfg.v_max, cfg.a_max, cfg.a_min
    n = v.shape[0]
    na = len(acts)
    s1 = np.empty((n, na))
    v1 = np.empty((n, na))
    a1 = np.empty((n, na))
    with np.errstate(all="ignore"):
        # run's input normalisation: subnormal speeds and accelerations read as 0
        low = v < _TINY
        v = np.where(low, 0.0, v)
        a = np.where((low & (a < 0.0)) | ((a > -_TINY) & (a < _TINY)), 0.0, a)
        v = np.minimum(v, v_max)
        at_zero = (v <= 0.0) & (a <= 0.0)
        at_vmax = v >= v_max
        slow: list[IArr] = []
        for c, j in enumerate(acts):
            j = float(j)
            ok, s1[:, c], v1[:, c], a1[:, c] = _free_step(v, a, j, cfg)
            # standing
            standing = at_zero if j <= 0.0 else np.zeros(n, dtype=bool)
            # pinned at v_max: v held, a follows the jerk (run's pinned phase over the step)
            pinned = at_vmax & ((a > 0.0) | ((a == 0.0) & (j > 0.0)))
            # free with a held at the bound it reached: jerk 0 from the bound
            held = (a >= a_max) if j > 0.0 else ((a <= a_min) if j < 0.0 else np.zeros(n, dtype=bool))
            held &= ~standing & ~pinned
            ok &= ~standing & ~pinned & ~held
            if standing.any():
                i = np.flatnonzero(standing)
                s1[i, c] = 0.0
                v1[i, c] = 0.0
                a1[i, c] = 0.0
            if pinned.any():
                i = np.flatnonzero(pinned)
                pa = a[i]
                if j > 0.0:
                    below = pa < a_max
                    tau = np.where(below, (a_max - pa) / j, _INF)
                    rate = np.where(below, j, 0.0)
                elif j < 0.0:
                    tau = pa / -j
                    rate = np.full(i.size, j)
                else:
                    tau = np.full(i.size, _INF)
                    rate = np.zeros(i.size)
                quiet = tau > dt  # the phase outlasts the step
                s1[i, c] = 0.0 + v_max * dt
                v1[i, c] = v_max
                a1[i, c] = np.minimum(np.maximum(pa + rate * dt, a_min), a_max)
                ok[i[quiet]] = True
            if held.any():
                i = np.flatnonzero(held)
                bound = a_max if j > 0.0 else a_min
                hok, hs, hv, ha = _free_step(v[i], np.full(i.size, bound), 0.0, cfg)
                s1[i, c], v1[i, c], a1[i, c] = hs, hv, ha
                ok[i[hok]] = True
            ok |= standing
            slow.append(np.flatnonzero(~ok))
        rows = np.concatenate(slow)
        if rows.size:
            cols = np.concatenate([np.full(x.size, c) for c, x in enumerate(slow)])
            jerks = np.asarray(acts, dtype=np.float64)[cols]
            s1[rows, cols], v1[rows, cols], a1[rows, cols], _ = run(v[rows], a[rows], jerks, dt, cfg)
    return s1, v1, a1


def _as(x: Any, n: int) -> FArr:
    arr: FArr = np.array(np.broadcast_to(np.asarray(x, dtype=np.float64), (n,)))
    return arr


def _sel(idx: Any, *xs: FArr) -> list[FArr]:
    return [x[idx] for x in xs]


def run(
    v: FArr,
    a: FArr,
    jerk: Any,
    duration: Any,
    cfg: Config,
    t_start: Any = 0.0,
    s_start: Any = 0.0,
    record: bool = False,
) -> tuple[FArr, FArr, FArr, list[Segments]]:
    """Vectorised :func:`shield.dynamics.run`: final ``(s, v, a)`` per row and, with
    ``record``, the segments phase by phase (``Segments`` per phase, rows that have it)."""
    n = v.shape[0]
    v_max, a_max, a_min = cfg.v_max, cfg.a_max, cfg.a_min
    v = np.array(v, dtype=np.float64)
    a = np.array(a, dtype=np.float64)
    low = v < _TINY  # subnormal speeds and accelerations read as 0 (as in run)
    if low.any():
        v[low] = 0.0
        a[low & (a < 0.0)] = 0.0
    a[(a > -_TINY) & (a < _TINY)] = 0.0
    np.minimum(v, v_max, out=v)
    jerk = _as(jerk, n)
    dur = _as(duration, n)
    ts = _as(t_start, n)
    s = _as(s_start, n)
    t = np.zeros(n)
    rows: IArr = np.arange(n)
    out_s = np.empty(n)
    out_v = np.empty(n)
    out_a = np.empty(n)
    slots: list[Segments] = []
    zeros = np.zeros(n)
    with np.errstate(all="ignore"):
        for _ in range(_MAX_PHASES):
            if rows.size == 0:
                break
            stop = t >= dur
            standing = (v <= 0.0) & (a <= 0.0) & (jerk <= 0.0)
            if standing.any():
                st = standing & ~stop
                if record and st.any():
                    m = int(st.sum())
                    slots.append(
                        Segments(
                            rows[st], ts[st] + t[st], ts[st] + dur[st], s[st], zeros[:m], zeros[:m], zeros[:m]
                        )
                    )
                v = np.where(st, 0.0, v)
                a = np.where(st, 0.0, a)
                stop = stop | st
            if stop.any():
                out_s[rows[stop]] = s[stop]
                out_v[rows[stop]] = v[stop]
                out_a[rows[stop]] = a[stop]
                keep = ~stop
                rows = rows[keep]
                v, a, s, t, jerk, dur, ts = _sel(keep, v, a, s, t, jerk, dur, ts)
                if rows.size == 0:
                    break
            rem = dur - t
            pinned = (v >= v_max) & ((a > 0.0) | ((a == 0.0) & (jerk > 0.0)))
            if pinned.any():
                pi = np.flatnonzero(pinned)
                fi = np.flatnonzero(~pinned)
                # ---- pinned at v_max: v held, the acceleration state follows the jerk
                pa, pj, pr, pt, ps, pts = a[pi], jerk[pi], rem[pi], t[pi], s[pi], ts[pi]
                jp = pj > 0.0
                jn = pj < 0.0
                below = pa < a_max
                tau = np.where(jp, np.where(below, (a_max - pa) / pj, _INF), np.where(jn, pa / -pj, _INF))
                rate = np.where(jp & below, pj, np.where(jn, pj, 0.0))
                target = np.where(jp, np.where(below, a_max, pa), np.where(jn, 0.0, pa))
                step = np.where(tau < pr, tau, pr)
                if record:
                    m = pi.size
                    slots.append(
                        Segments(
                            rows[pi], pts + pt, pts + pt + step, ps, np.full(m, v_max), zeros[:m], zeros[:m]
                        )
                    )
                ps = ps + v_max * step
                pt = pt + step
                pa = np.where(
                    step == tau, target, np.minimum(np.maximum(pa + rate * step, a_min), a_max)
                )
                p_rows = rows[pi]
                p_state = [np.full(pi.size, v_max), pa, ps, pt, pj, dur[pi], pts]
                rows = rows[fi]
                v, a, s, t, jerk, dur, ts, rem = _sel(fi, v, a, s, t, jerk, dur, ts, rem)
            else:
                p_state = None
            if rows.size:
                # ---- free motion with the jerk, unless a is held at a bound it reached
                jk = jerk
                hold_hi = (jk > 0.0) & (a >= a_max)
                hold_lo = (jk < 0.0) & (a <= a_min)
                held = hold_hi | hold_lo
                if held.any():
                    a = np.where(hold_hi, a_max, np.where(hold_lo, a_min, a))
                    jk = np.where(held, 0.0, jk)
                tau_a = np.where(jk > 0.0, (a_max - a) / jk, np.where(jk < 0.0, (a_min - a) / jk, _INF))
                tau_0, tau_m = _speed_events(v, a, jk, np.minimum(tau_a, rem), v_max)
                tau = np.minimum(np.minimum(tau_a, tau_0), tau_m)
                step = np.where(tau < rem, tau, rem)
                if record:
                    slots.append(Segments(rows, ts + t, ts + t + step, s, v, a, jk))
                forever = (tau == _INF) & (rem == _INF)  # no event ever (as in run)
                if forever.any():
                    fi2 = np.flatnonzero(forever)
                    rf = rows[fi2]
                    moving = (v[fi2] > 0.0) | (a[fi2] > 0.0) | (jk[fi2] > 0.0)
                    out_s[rf] = np.where(moving, _INF, s[fi2])
                    out_v[rf] = v[fi2]
                    out_a[rf] = a[fi2]
                    ci = np.flatnonzero(~forever)
                    rows = rows[ci]
                    v, a, s, t, jerk, dur, ts, jk, tau, tau_0, tau_m, tau_a, step, rem = _sel(
                        ci, v, a, s, t, jerk, dur, ts, jk, tau, tau_0, tau_m, tau_a, step, rem
                    )
                s = s + step * (v + step * (0.5 * a + step * jk / 6.0))
                v_new = v + step * (a + 0.5 * jk * step)
                a_new = a + jk * step
                t = t + step
                ended = step < tau
                if ended.any():
                    ei = np.flatnonzero(ended)
                    ri = rows[ei]
                    out_s[ri] = s[ei]
                    ve = np.minimum(np.maximum(v_new[ei], 0.0), v_max)
                    ae = np.minimum(np.maximum(a_new[ei], a_min), a_max)
                    out_v[ri] = np.where(ve < _TINY, 0.0, ve)
                    out_a[ri] = np.where((ae > -_TINY) & (ae < _TINY), 0.0, ae)
                    ci = np.flatnonzero(~ended)
                    rows = rows[ci]
                    s, t, jerk, dur, ts = _sel(ci, s, t, jerk, dur, ts)
                    v_new, a_new, jk, tau, tau_0, tau_m, tau_a = _sel(
                        ci, v_new, a_new, jk, tau, tau_0, tau_m, tau_a
                    )
                if rows.size:
                    e0 = tau == tau_0
                    em = ~e0 & (tau == tau_m)
                    v = np.where(
                        e0, 0.0, np.where(em, v_max, np.minimum(np.maximum(v_new, 0.0), v_max))
                    )
                    a = np.where(
                        e0,
                        0.0,
                        np.where(
                            em,
                            np.where(tau == tau_a, a_max, np.maximum(a_new, 0.0)),
                            np.where(jk > 0.0, a_max, a_min),
                        ),
                    )
                else:
                    v = v_new
                    a = a_new
            if p_state is not None:
                rows = np.concatenate((p_rows, rows))
                v, a, s, t, jerk, dur, ts = [
                    np.concatenate((p, q))
                    for p, q in zip(p_state, (v, a, s, t, jerk, dur, ts), strict=True)
                ]
        else:
            if rows.size:
                raise AssertionError("ego dynamics: too many phases (a logic error, please report)")
    return out_s, out_v, out_a, slots


def position(s0: FArr, v0: FArr, a0: FArr, j: FArr | float, tau: FArr) -> FArr:
    """``Segment.position`` at ``tau`` after the segment's start [m]."""
    out: FArr = s0 + tau * (v0 + tau * (0.5 * a0 + tau * j / 6.0))
    return out
