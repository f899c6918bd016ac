"""PSA masks of many scenes at once: the twin of :mod:`shield.verifier`, stage for stage.

``_evaluate`` (all (row, action) pairs of a batch) runs the stages the scalar ``_evaluate``
runs for one jerk, under the same names: the zones left during the step (``_step_check``),
``_stop_check``, ``_leave_check`` (only where it can change the verdict), each front check
through ``_front_verdict``; the arrival bounds (``_ZoneBounds``, the twin of ``_zone_bound``)
only for the rows whose verdict reads them. Each stage is three-valued: surely true, surely
false, or undecided.

The guarantee, as it is: the dynamics are the scalar ones bit for bit (:mod:`.dynamics`); the
closed forms are the scalar formulas in plain floating point (:mod:`.kinematics`), within
~1e-13 relative of the scalar's outward-rounded values. A stage decides a pair only where
every margin it reads clears its threshold by a band (``REL = 1e-9`` relative to the
magnitudes involved, plus the conditioning of the roots); a pair whose margin lies inside a
band, whose arrival bound hinges on a "surely left the zone" decision too close to call, whose
leave step count ``ceil((t_last - dt) / dt)`` is too close to an integer, or whose front check
could exhaust the scalar branch-and-bound budget is re-decided by the scalar
``safe_action_mask`` of ``batch.scene(i)``. So the masks equal the scalar API's wherever the
band exceeds the float error of the plain-float formulas (tested: ``tests/test_batch.py``,
against the scalar API on adversarial batches, and the drift tests, each twin against the
proved terms within its band); they are not "identical by construction". On random batches
the scalar path takes well under 1 % of the rows (``stats``).

The front check. The scalar calls a maneuver front-safe when a lower bound of the gap ``g =
x_front - x_ego`` exceeds ``sg_d``: a quick bound (the front vehicle never goes back, the ego
never passes its final position) or a branch and bound over the maneuver's pieces. Here: the
quick bound in closed form; "not front-safe" is certified by the gap node at the end of the
maneuver (at most the front vehicle's stopping point minus the ego's final position);
otherwise the exact minimum of ``g`` on each polynomial piece (ends and roots of ``g'``)
decides (``_front_gap``), and from the piece minima the number of nodes the scalar branch and
bound can need is bounded (``g'' <= -a_min``): pairs that might exhaust its budget take the
scalar path.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np
import numpy.typing as npt

from ..errors import ShieldInputError
from ..types import DEFAULT_CONFIG, Config
from ..verifier import _MAX_FRONT_NODES, _MIN_FRONT_WIDTH, POSITION_SLACK, safe_action_mask
from .dynamics import _TINY, Segments, position, run, step_ego
from .kinematics import REL, earliest_arrival, ghost_arrival, has_left_zone, perception_box, stopping_distance
from .types import BatchScenes

FArr = npt.NDArray[np.float64]
BArr = npt.NDArray[np.bool_]
IArr = npt.NDArray[np.intp]

_INF = math.inf
_REL = REL
# nodes the scalar front branch and bound may use, with a margin (more: the scalar path)
_FRONT_BUDGET = int(_MAX_FRONT_NODES * 0.95) - 8
_CHUNK = 16384  # pairs per pass of the costlier stages: keeps their temporaries in cache
_NEWTON_STEPS = 4

__all__ = ["safe_action_masks"]


class _ZoneBounds:
    """The twin of ``verifier._zone_bound`` for every (scene, zone slot): the earliest
    worst-case arrival over the ghost and the tracks, computed on demand for the scenes whose
    verdict reads it (``need``); ``unsure`` marks the scenes where a "surely left" decision is
    too close to call (the scalar path decides them)."""

    def __init__(self, b: BatchScenes, cfg: Config, zm: BArr) -> None:
        assert b.track_mask is not None
        self.b, self.cfg = b, cfg
        self.nz = b.max_zones
        self.flat = np.where(zm, ghost_arrival(b.lane_visible_until, b.lane_v_max), _INF).reshape(-1)
        nt = b.max_tracks
        present = b.track_mask & zm[:, :, None] if nt else np.zeros((b.n, self.nz, 0), dtype=bool)
        self.tracks = np.flatnonzero(present)
        self.per_row = max(1, self.nz * nt)
        self.done = np.zeros(b.n, dtype=bool)
        self.unsure = np.zeros(b.n, dtype=bool)

    def need(self, rows: BArr) -> None:
        todo = rows & ~self.done
        if not todo.any() or self.tracks.size == 0:
            self.done |= todo
            return
        sel = self.tracks[todo[self.tracks // self.per_row]]
        for p in _pieces(sel):
            zi, arr, close = self._tracks(p)
            np.minimum.at(self.flat, zi, arr)
            if close.any():
                self.unsure[zi[close] // self.nz] = True
        self.done |= todo

    def _tracks(self, idx: IArr) -> tuple[IArr, FArr, BArr]:
        """The arrival bound [s] of the tracks at flat indices ``idx`` of (N, Z, T) (``inf``
        for a track that has surely left its zone), their flat zone indices, and whether the
        "surely left" decision is too close to call."""
        b = self.b
        assert b.track_d is not None and b.track_v is not None and b.track_length is not None
        assert b.track_sigma_d is not None and b.track_sigma_v is not None
        zi = idx // b.max_tracks
        with np.errstate(all="ignore"):
            d_lo, d_hi, v_hi = perception_box(
                b.track_d.reshape(-1)[idx],
                b.track_v.reshape(-1)[idx],
                b.track_sigma_d.reshape(-1)[idx],
                b.track_sigma_v.reshape(-1)[idx],
                self.cfg.k,
            )
            if b.track_bounds is not None:
                # a valid row's box is present iff its first bound is not NaN
                flat = b.track_bounds.reshape(-1)
                box_lo = flat[idx * 4]
                box = ~np.isnan(box_lo)
                if box.any():
                    bi = np.flatnonzero(box)
                    fb = idx[bi] * 4
                    d_lo[bi] = box_lo[bi]
                    d_hi[bi] = flat[fb + 1]
                    v_hi[bi] = flat[fb + 3]
            lol = b.zone_length_on_lane.reshape(-1)[zi]
            left, close = has_left_zone(d_hi, lol, b.track_length.reshape(-1)[idx])
            lane_v = b.lane_v_max.reshape(-1)[zi]
            v_cap = np.where(lane_v > v_hi, lane_v, v_hi)
            arr = np.where(left, _INF, earliest_arrival(d_lo, v_hi, v_cap, self.cfg.other_a_max))
        return zi, arr, close

    def of(self, rows: IArr) -> FArr:
        """(Z, len(rows)) arrival bounds of the scenes ``rows`` (computed before)."""
        out: FArr = self.flat[rows[None, :] * self.nz + np.arange(self.nz)[:, None]]
        return out


def _solve_monotone(
    s0: FArr, v0: FArr, a0: FArr, j: FArr, length: FArr, goal: FArr
) -> tuple[FArr, FArr]:
    """First ``tau`` in ``[0, length]`` with ``s0 + tau (v0 + tau (a0/2 + tau j/6)) = goal``
    (the position is nondecreasing and reaches ``goal`` by ``length``), and an error
    allowance [s] for it.

    The bracket is first cut at the inflection ``tau = -a0/j``, so that the position is
    convex or concave on it; from the chord's root, Newton then converges monotonically
    (after at most one overshoot) and quadratically."""
    n = s0.shape[0]
    with np.errstate(all="ignore"):
        lin = (j == 0.0) & (a0 == 0.0)
        tau = (goal - s0) / v0
        err = np.zeros(n)
        nl = np.flatnonzero(~lin)
        if nl.size:
            S, V, A, Jk, L, G = s0[nl], v0[nl], a0[nl], j[nl], length[nl], goal[nl]
            ti = np.where(Jk != 0.0, -A / Jk, np.where(A >= 0.0, 0.0, L))
            ti = np.minimum(np.maximum(ti, 0.0), L)
            left = position(S, V, A, Jk, ti) >= G
            lo = np.where(left, 0.0, ti)
            hi = np.where(left, ti, L)
            f_lo = position(S, V, A, Jk, lo) - G
            f_hi = position(S, V, A, Jk, hi) - G
            x = lo + (hi - lo) * (-f_lo / (f_hi - f_lo))
            x = np.where(np.isfinite(x), np.minimum(np.maximum(x, lo), hi), hi)
            for _ in range(_NEWTON_STEPS):
                f = position(S, V, A, Jk, x) - G
                fp = V + x * (A + 0.5 * Jk * x)
                nx = x - f / fp
                x = np.where(np.isfinite(nx), np.minimum(np.maximum(nx, lo), hi), x)
            f = position(S, V, A, Jk, x) - G
            fp = V + x * (A + 0.5 * Jk * x)
            e = 2.0 * np.abs(f) / fp
            floor = 1e-12 * (1.0 + x) + 1e-13 * (1.0 + np.abs(G) + np.abs(S)) / fp
            slow = ~(e <= floor)
            if slow.any():  # rare: a root where the speed is nearly 0; iterate on
                si = np.flatnonzero(slow)
                xs, Ss, Vs, As_, Js, Gs, los, his, fl = (
                    y[si] for y in (x, S, V, A, Jk, G, lo, hi, floor)
                )
                es = e[si]
                for it in range(48):
                    f = position(Ss, Vs, As_, Js, xs) - Gs
                    fp = Vs + xs * (As_ + 0.5 * Js * xs)
                    nx = xs - f / fp
                    xs = np.where(np.isfinite(nx), np.minimum(np.maximum(nx, los), his), xs)
                    if it % 8 == 7:
                        f = position(Ss, Vs, As_, Js, xs) - Gs
                        fp = Vs + xs * (As_ + 0.5 * Js * xs)
                        es = 2.0 * np.abs(f) / fp
                        if (es <= fl).all():
                            break
                f = position(Ss, Vs, As_, Js, xs) - Gs
                fp = Vs + xs * (As_ + 0.5 * Js * xs)
                x[si] = xs
                e[si] = 2.0 * np.abs(f) / fp
            x = np.where(position(S, V, A, Jk, lo) >= G, lo, x)
            tau[nl] = x
            err[nl] = np.where(np.isnan(e), _INF, e)
        speed = v0 + tau * (a0 + 0.5 * j * tau)
        scale = 1.0 + np.abs(goal) + np.abs(s0)
        err = err + 1e-11 * (1.0 + np.abs(tau)) + 1e-14 * scale / speed
        err = np.where(np.isnan(err), _INF, err)
    return tau, err


def _time_to_reach(slots: list[Segments], n: int, goal: FArr) -> tuple[FArr, FArr]:
    """Vectorised ``verifier._time_to_reach``: first time [s] each row's front reaches
    ``goal + POSITION_SLACK`` on the recorded segments (``goal``: (n, K), NaN = not
    wanted), ``inf`` if never; and an error allowance [s] of that time."""
    g = goal + POSITION_SLACK
    kk = g.shape[1]
    res = np.full((n, kk), _INF)
    err = np.zeros((n, kk))
    done = np.isnan(g)
    with np.errstate(all="ignore"):
        for sl in slots:
            if done.all():
                break
            length = sl.t1 - sl.t0
            end = position(sl.s0, sl.v0, sl.a0, sl.j, length)
            end = np.where(sl.t1 < _INF, end, np.where(sl.v0 > 0.0, _INF, sl.s0))
            G = g[sl.rows]
            hit = ~done[sl.rows] & (end[:, None] >= G)
            if not hit.any():
                continue
            r, c = np.nonzero(hit)
            rr = sl.rows[r]
            tau, e = _solve_monotone(sl.s0[r], sl.v0[r], sl.a0[r], sl.j[r], length[r], G[r, c])
            res[rr, c] = sl.t0[r] + tau
            err[rr, c] = e
            done[rr, c] = True
    return res, err


def _leave_times(
    v1: FArr, a1: FArr, s1: FArr, t1: float, goal: FArr, cfg: Config
) -> tuple[FArr, FArr]:
    """Clearing times [s] under the emergency leave (jerk ``+j_emg`` from ``(v1, a1)`` at
    ``(t1, s1)``): the first time the front reaches ``goal + POSITION_SLACK`` (``goal``:
    (K, n), NaN = not wanted), with an error allowance. The leave profile in closed form:
    an optional ramp to standstill (from a braking state), a ramp of ``a`` to ``a_max`` (or
    until the limiter), a hold at ``a_max`` until ``v_max``, then ``v_max``: the phases
    ``shield.dynamics.run`` goes through."""
    J, vm, am = cfg.j_emg, cfg.v_max, cfg.a_max
    g = goal + POSITION_SLACK
    with np.errstate(all="ignore"):
        low = v1 < _TINY
        v = np.minimum(np.where(low, 0.0, v1), vm)
        a = np.where((low & (a1 < 0.0)) | ((a1 > -_TINY) & (a1 < _TINY)), 0.0, a1)
        pin0 = (v >= vm) & (a >= 0.0)
        dip = ~pin0 & (a < 0.0) & (v - a * a / (2.0 * J) <= 0.0) & (v > 0.0)
        tau0 = 2.0 * v / (-a + np.sqrt(np.maximum(a * a - 2.0 * J * v, 0.0)))
        tau0 = np.where(dip, tau0, 0.0)
        s_dip = s1 + tau0 * (v + tau0 * (0.5 * a + tau0 * J / 6.0))
        vr = np.where(dip, 0.0, v)
        ar = np.where(dip, 0.0, a)
        sr = np.where(dip, s_dip, s1)
        tr = t1 + tau0
        tau_a = np.maximum((am - ar) / J, 0.0)
        dvm = vm - vr
        root = np.sqrt(ar * ar + 2.0 * J * dvm)
        tau_m = np.where(ar > 0.0, 2.0 * dvm / (ar + root), (root - ar) / J)
        ramp = np.where(pin0, 0.0, np.minimum(tau_a, tau_m))
        s_ramp = sr + ramp * (vr + ramp * (0.5 * ar + ramp * J / 6.0))
        v_h = vr + ramp * (ar + 0.5 * J * ramp)
        hold = ~pin0 & (tau_a < tau_m)
        hold_len = np.where(hold, np.maximum(vm - v_h, 0.0) / am, 0.0)
        s_hold = s_ramp + hold_len * (v_h + 0.5 * am * hold_len)
        t_lin = tr + ramp + hold_len
        # per wanted (zone, row) pair: the linear piece by default, else an earlier piece
        res = np.full(g.shape, _INF)
        err = np.zeros(g.shape)
        c, r = np.nonzero(~np.isnan(g))
        gp = g[c, r]
        tp = t_lin[r] + (gp - s_hold[r]) / vm
        ep = 1e-11 * (1.0 + np.abs(tp)) + 1e-14 * (1.0 + np.abs(gp) + np.abs(s1[r])) / vm
        in_dip = dip[r] & (gp <= s_dip[r])
        in_ramp = ~in_dip & (ramp[r] > 0.0) & (gp <= s_ramp[r])
        in_hold = ~in_dip & ~in_ramp & hold[r] & (gp <= s_hold[r])
        for sel, kind in ((in_dip, 0), (in_ramp, 1)):
            if sel.any():
                q = np.flatnonzero(sel)
                rq = r[q]
                if kind == 0:
                    ss, vv, aa, ll, t0 = s1[rq], v[rq], a[rq], tau0[rq], np.full(q.size, t1)
                else:
                    ss, vv, aa, ll, t0 = sr[rq], vr[rq], ar[rq], ramp[rq], tr[rq]
                tau, e = _solve_monotone(ss, vv, aa, np.full(q.size, J), ll, gp[q])
                tp[q] = t0 + tau
                ep[q] = e
        if in_hold.any():
            q = np.flatnonzero(in_hold)
            rq = r[q]
            d = gp[q] - s_ramp[rq]
            vh = v_h[rq]
            tau = 2.0 * d / (vh + np.sqrt(vh * vh + 2.0 * am * d))
            t = tr[rq] + ramp[rq] + tau
            tp[q] = t
            ep[q] = 1e-11 * (1.0 + np.abs(t)) + 1e-14 * (1.0 + np.abs(gp[q]) + np.abs(s1[rq])) / (
                vh + am * tau
            )
        res[c, r] = tp
        err[c, r] = np.where(np.isnan(ep), _INF, ep)
    return res, err


def _decide(x: FArr, thr: float | FArr, tol: FArr) -> tuple[BArr, BArr]:
    """``x > thr`` as (surely true, surely false); within ``tol`` (or NaN): neither."""
    d = x - thr
    yes: BArr = d > tol
    no: BArr = d < -tol
    return yes, no


def _front_gap(
    slots: list[Segments], n: int, gap_lo: FArr, v_lo: FArr, cfg: Config, req: float, tol: FArr
) -> tuple[FArr, FArr]:
    """Smallest gap [m] to the worst-case front vehicle over the moving segments (the exact
    minimum on each polynomial piece, which the scalar branch and bound approximates from
    below), and a bound on the number of nodes the scalar branch and bound needs to
    certify it. A node interval of width ``w`` is split only while ``min g - c w^2 <= sg_d``
    (``c = -a_min/8``), i.e. only while ``w >= w0 = sqrt(e / c)`` on a piece whose minimum
    exceeds ``sg_d`` by ``e``; the dyadic tree of a piece of length ``L`` then has at most
    ``2^(D+2) - 1 <= 4 L / w0 + 1`` nodes (``2^D <= L / w0``), or 1 when ``L < w0``."""
    b = cfg.front_b_max
    c = -cfg.a_min / 8.0
    with np.errstate(all="ignore"):
        t_f = v_lo / b
        f_stop = gap_lo + v_lo * v_lo / (2.0 * b)
        gmin = np.full(n, _INF)
        pops = np.zeros(n)
        moving_any = np.zeros(n, dtype=bool)
        for sl in slots:
            mv = (sl.t1 > sl.t0) & ~((sl.v0 == 0.0) & (sl.a0 == 0.0) & (sl.j == 0.0))
            if not mv.any():
                continue
            rows = sl.rows[mv]
            t0, t1, s0, v0, a0, j = sl.t0[mv], sl.t1[mv], sl.s0[mv], sl.v0[mv], sl.a0[mv], sl.j[mv]
            moving_any[rows] = True
            tf, gl, vl, fs, tl = t_f[rows], gap_lo[rows], v_lo[rows], f_stop[rows], tol[rows]
            m_all = np.full(rows.size, _INF)
            p_all = np.zeros(rows.size)
            for before in (True, False):
                if before:
                    sel = t0 < tf
                    ta = t0
                    tb = np.minimum(t1, tf)
                else:
                    sel = t1 > tf
                    ta = np.maximum(t0, tf)
                    tb = t1
                if not sel.any():
                    continue
                ua = ta - t0
                ub = tb - t0
                c2 = -0.5 * j
                if before:
                    c0 = vl - b * t0 - v0
                    c1 = -b - a0
                else:
                    c0 = -v0
                    c1 = -a0
                disc = np.maximum(c1 * c1 - 4.0 * c2 * c0, 0.0)
                q = -0.5 * (c1 + np.copysign(np.sqrt(disc), c1))
                r1 = np.where(c2 != 0.0, q / c2, -c0 / c1)
                r2 = np.where(c2 != 0.0, c0 / q, ua)
                best = np.full(rows.size, _INF)
                for u in (ua, ub, r1, r2):
                    u = np.where(np.isfinite(u), np.minimum(np.maximum(u, ua), ub), ua)
                    t = t0 + u
                    front = gl + vl * t - 0.5 * b * t * t if before else fs
                    g = front - position(s0, v0, a0, j, u) - POSITION_SLACK
                    best = np.minimum(best, g)
                best = np.where(sel, best, _INF)
                width = ub - ua
                excess = best - req - tl
                w0 = np.sqrt(excess / c) * (1.0 - 1e-6)
                p = np.where(width < w0, 1.0, 4.0 * width / w0 + 1.0)
                p = np.where((excess > 0.0) & (w0 > 4.0 * _MIN_FRONT_WIDTH), p, _INF)
                p = np.where(np.isnan(p), _INF, p)
                p_all += np.where(sel, p, 0.0)
                m_all = np.minimum(m_all, best)
            gmin[rows] = np.minimum(gmin[rows], m_all)
            pops[rows] += p_all
        gmin = np.where(moving_any, gmin, gap_lo - POSITION_SLACK)
    return gmin, pops


def _config_subset(cfg: Config, actions: tuple[float, ...], cache: dict[Any, Config]) -> Config:
    got = cache.get(actions)
    if got is None:
        got = replace(cfg, actions=actions)
        cache[actions] = got
    return got


def safe_action_masks(
    batch: BatchScenes, config: Config | None = None, *, stats: dict[str, Any] | None = None
) -> BArr:
    """PSA of each of ``config.actions`` for each row: a bool array (N, len(actions)), equal
    to ``[safe_action_mask(batch.scene(i), config) for i in range(N)]``.

    Raises ``ShieldInputError(field, message, row=i)`` for the first row the scalar API
    rejects. ``stats`` (optional dict) receives ``rows``, ``checks``, ``fallback_rows`` and
    ``fallback_checks`` (how many rows / (row, action) pairs took the scalar path).
    """
    cfg = DEFAULT_CONFIG if config is None else config
    if not isinstance(batch, BatchScenes):
        raise ShieldInputError("batch", f"expected BatchScenes, got {type(batch).__name__}")
    if not isinstance(cfg, Config):
        raise ShieldInputError("config", f"expected Config, got {type(cfg).__name__}")
    batch.validate(cfg)
    yes, no = _evaluate(batch, cfg)
    out = yes
    unk = ~(yes | no)
    rows = np.flatnonzero(unk.any(axis=1))
    cache: dict[Any, Config] = {}
    acts = cfg.actions
    for i in rows:
        cols = np.flatnonzero(unk[i])
        sub = _config_subset(cfg, tuple(acts[c] for c in cols), cache)
        out[i, cols] = safe_action_mask(batch.scene(int(i)), sub)
    if stats is not None:
        stats["rows"] = batch.n
        stats["checks"] = int(unk.size)
        stats["fallback_rows"] = int(rows.size)
        stats["fallback_checks"] = int(unk.sum())
    return out


def _pieces(idx: IArr, size: int = _CHUNK) -> list[IArr]:
    return [idx[p : p + size] for p in range(0, idx.size, size)]


def _any0(x: BArr) -> BArr:
    out = x[0].copy() if x.shape[0] else np.zeros(x.shape[1:], dtype=bool)
    for i in range(1, x.shape[0]):
        out |= x[i]
    return out


def _all0(x: BArr) -> BArr:
    out = x[0].copy() if x.shape[0] else np.ones(x.shape[1:], dtype=bool)
    for i in range(1, x.shape[0]):
        out &= x[i]
    return out


def _max0(x: FArr) -> FArr:
    out = x[0].copy() if x.shape[0] else np.full(x.shape[1:], -_INF)
    for i in range(1, x.shape[0]):
        np.maximum(out, x[i], out=out)
    return out


class _Pairs:
    """The (row, action) pairs of one batch (``m = n * na``, row-major): the step of each and
    how it leaves the zones (zone-major arrays, (Z, m), so that reductions over zones are a
    few whole-array operations)."""

    def __init__(self, b: BatchScenes, cfg: Config) -> None:
        assert b.front_mask is not None and b.front_gap is not None and b.front_v is not None
        assert b.front_sigma_d is not None and b.front_sigma_v is not None
        self.b, self.cfg = b, cfg
        n, nz = b.n, b.max_zones
        acts = np.asarray(cfg.actions, dtype=np.float64)
        na = acts.size
        m = n * na
        self.n, self.na, self.m = n, na, m
        self.inst = np.empty((nz, m), dtype=bool)  # zones the ego leaves during the step
        self.remz = np.empty((nz, m), dtype=bool)  # zones not yet cleared after it
        self.exit_t = np.ascontiguousarray(b.zone_exit.T)
        self.v0 = np.repeat(b.ego_v, na)
        self.a0 = np.repeat(b.ego_a, na)
        self.jerk = np.tile(acts, n)
        zm_all = b.zone_mask & (b.zone_exit > 0.0)
        self.arrivals = _ZoneBounds(b, cfg, zm_all)
        s3, v3, a3 = step_ego(b.ego_v, b.ego_a, cfg.actions, cfg)
        self.s1, self.v1, self.a1 = s3.reshape(-1), v3.reshape(-1), a3.reshape(-1)
        self.inside = np.zeros(m, dtype=bool)
        self.near = np.full(m, _INF)
        for z in range(nz):
            ez = b.zone_exit[:, z, None]
            mz = zm_all[:, z, None]
            passed = (ez <= s3).reshape(-1)
            mzm = np.broadcast_to(mz, s3.shape).reshape(-1)
            self.inst[z] = mzm & passed
            rz = mzm & ~passed
            self.remz[z] = rz
            enz = np.broadcast_to(b.zone_enter[:, z, None], s3.shape).reshape(-1)
            self.inside |= rz & (enz <= self.s1)
            np.minimum(self.near, np.where(rz, enz, _INF), out=self.near)
        self.fmm = np.repeat(b.front_mask, na)
        self.gap_lo = b.front_gap - cfg.k * b.front_sigma_d
        self.v_lo = np.maximum(b.front_v - cfg.k * b.front_sigma_v, 0.0)

    def rows_of(self, pairs: IArr) -> IArr:
        out: IArr = pairs // self.na
        return out

    def need_arrivals(self, pairs: IArr) -> None:
        rows = np.zeros(self.n, dtype=bool)
        rows[self.rows_of(pairs)] = True
        self.arrivals.need(rows)


def _step_check(p: _Pairs) -> tuple[BArr, BArr]:
    """Zones the ego leaves during the step: each one's worst case arrives more than sg_t
    after the rear is out (``min(t_out, dt)``). (surely held, surely not) per pair."""
    cfg = p.cfg
    step_y = np.ones(p.m, dtype=bool)
    step_n = np.zeros(p.m, dtype=bool)
    ri = np.flatnonzero(_any0(p.inst))
    if ri.size:
        rr = p.rows_of(ri)
        p.need_arrivals(ri)
        _, _, _, slots = run(p.v0[ri], p.a0[ri], p.jerk[ri], cfg.dt, cfg, record=True)
        sel = p.inst[:, ri]
        goal = np.where(sel, p.exit_t[:, rr], np.nan)
        t_out, err = _time_to_reach(slots, ri.size, goal.T)
        t_out = np.minimum(t_out.T, cfg.dt)
        ta = p.arrivals.of(rr)
        tol = _REL * (1.0 + np.abs(ta) + np.abs(t_out)) + err.T
        y, no = _decide(ta - t_out, cfg.sg_t, tol)
        step_y[ri] = _all0(y | ~sel)
        step_n[ri] = _any0(no & sel)
    return step_y, step_n


def _stop_check(p: _Pairs, live: BArr) -> tuple[BArr, BArr]:
    """The emergency stop from the state after the step: not inside a zone, its stopping point
    more than sg_d before the nearest zone not yet cleared, front-safe."""
    cfg = p.cfg
    s1, v1, a1 = p.s1, p.v1, p.a1
    has_near = p.near < _INF
    sd = np.zeros(p.m)
    for ni in _pieces(np.flatnonzero(live & ~p.inside & (has_near | p.fmm))):
        sd[ni] = stopping_distance(v1[ni], a1[ni], cfg)
    margin = (p.near - s1) - sd
    tol = _REL * (1.0 + np.abs(p.near) + np.abs(s1) + sd)
    y, no = _decide(margin, cfg.sg_d, tol)
    sz_y = ~p.inside & (~has_near | y)
    sz_n = p.inside | (has_near & no)
    sf_y = np.ones(p.m, dtype=bool)
    sf_n = np.zeros(p.m, dtype=bool)
    rf = np.flatnonzero(live & ~sz_n & p.fmm)
    if rf.size:

        def segments(rs: IArr) -> list[Segments]:
            _, _, _, pre = run(p.v0[rs], p.a0[rs], p.jerk[rs], cfg.dt, cfg, record=True)
            _, _, _, man = run(v1[rs], a1[rs], -cfg.j_emg, _INF, cfg, cfg.dt, s1[rs], record=True)
            return pre + man

        sf_y[rf], sf_n[rf] = _front_verdict(p, rf, s1[rf] + sd[rf], segments)
    return sz_y & sf_y, sz_n | sf_n


def _leave_check(p: _Pairs, need: BArr, stop_y: BArr, stop_n: BArr) -> tuple[BArr, BArr]:
    """The emergency leave, for the pairs ``need`` (where it can change the verdict): every
    zone not yet cleared is cleared more than sg_t before its worst case arrives, and the gap
    holds under +j_emg for whole steps until the step of the last clearing ends, then -j_emg.
    Without a zone left to clear the leave check is the stop's."""
    cfg = p.cfg
    dt, J = cfg.dt, cfg.j_emg
    s1, v1, a1 = p.s1, p.v1, p.a1
    lv_y = np.zeros(p.m, dtype=bool)
    lv_n = np.zeros(p.m, dtype=bool)
    any_rem = _any0(p.remz)
    same = need & ~any_rem
    lv_y[same] = stop_y[same]
    lv_n[same] = stop_n[same]
    rl = np.flatnonzero(need & any_rem)
    lz_y = np.zeros(p.m, dtype=bool)
    lz_n = np.zeros(p.m, dtype=bool)
    t_last = np.zeros(p.m)
    t_err = np.zeros(p.m)
    p.need_arrivals(rl)
    lz_n[rl] = _leave_rejected(p, rl)
    for q in _pieces(rl[~lz_n[rl]]):
        rr = p.rows_of(q)
        sel = p.remz[:, q]
        goal = np.where(sel, p.exit_t[:, rr], np.nan)
        t_clear, err = _leave_times(v1[q], a1[q], s1[q], dt, goal, cfg)
        ta = p.arrivals.of(rr)
        tol = _REL * (1.0 + np.abs(ta) + np.abs(t_clear)) + err
        y, no = _decide(ta - t_clear, cfg.sg_t, tol)
        lz_y[q] = _all0(y | ~sel)
        lz_n[q] = _any0(no & sel)
        t_last[q] = _max0(np.where(sel, t_clear, -_INF))
        t_err[q] = _max0(np.where(sel, err + _REL * (1.0 + np.abs(t_clear)), 0.0))
    lf_y = np.ones(p.m, dtype=bool)
    lf_n = np.zeros(p.m, dtype=bool)
    rs = rl[~lz_n[rl] & p.fmm[rl]]
    if rs.size:
        # +j_emg for whole steps until the step in which the last zone is cleared ends
        x = (t_last[rs] - dt) / dt
        ok_n = ~(np.abs(x - np.round(x)) <= t_err[rs] / dt + 1e-12 * (1.0 + x))
        ok_n &= np.isfinite(x)
        dur = np.where(ok_n, np.ceil(x), 1.0) * dt
        sn, vn, an, _ = run(v1[rs], a1[rs], J, dur, cfg, dt, s1[rs])

        def segments(rs2: IArr) -> list[Segments]:
            d = dur[np.searchsorted(rs, rs2)]  # rs2 is a subset of rs, and both are sorted
            _, _, _, pre = run(p.v0[rs2], p.a0[rs2], p.jerk[rs2], dt, cfg, record=True)
            sa, va, aa, man1 = run(v1[rs2], a1[rs2], J, d, cfg, dt, s1[rs2], record=True)
            _, _, _, man2 = run(va, aa, -J, _INF, cfg, dt + d, sa, record=True)
            return pre + man1 + man2

        fy, fn = _front_verdict(p, rs, sn + stopping_distance(vn, an, cfg), segments)
        lf_y[rs] = fy & ok_n
        lf_n[rs] = fn & ok_n
    lv_y[rl] = lz_y[rl] & lf_y[rl]
    lv_n[rl] = lz_n[rl] | lf_n[rl]
    return lv_y, lv_n


def _clearing_time_lower(distance: FArr, v: FArr, cfg: Config) -> FArr:
    """``verifier._clearing_time_lower``: no admissible history from speed ``v`` [m/s] covers
    ``distance`` [m] sooner than at v_max, nor than from ``v`` at a_max (0 for distance <= 0)."""
    with np.errstate(all="ignore"):
        at_v_max = distance / cfg.v_max
        accelerating = 2.0 * distance / (v + np.sqrt(v * v + 2.0 * cfg.a_max * distance))
        out: FArr = np.where(distance <= 1e-300, 0.0, np.maximum(at_v_max, accelerating))
    return out


def _leave_rejected(p: _Pairs, pairs: IArr) -> BArr:
    """The scalar ``_leave_check``'s early reject for ``pairs``: some zone not yet cleared
    cannot be cleared more than sg_t before its worst case arrives even by the bound of
    :func:`_clearing_time_lower` (the certified clearing time is no sooner)."""
    out = np.zeros(pairs.size, dtype=bool)
    for k, q in enumerate(_pieces(pairs)):
        rr = p.rows_of(q)
        sel = p.remz[:, q]
        lower = p.cfg.dt + _clearing_time_lower(p.exit_t[:, rr] - p.s1[q], p.v1[q], p.cfg)
        ta = p.arrivals.of(rr)
        _, no = _decide(ta - lower, p.cfg.sg_t, _REL * (1.0 + np.abs(ta) + np.abs(lower)))
        out[k * _CHUNK : k * _CHUNK + q.size] = _any0(no & sel)
    return out


def _front_verdict(
    p: _Pairs, pairs: IArr, fin: FArr, segments: Any
) -> tuple[BArr, BArr]:
    """Whether the gap to the worst-case front vehicle stays above sg_d along each pair's
    maneuver (ending at ``fin`` [m]): the quick bound, the end node, else the exact piece
    minima of ``segments(pairs needing them)`` (``_front_gap``) within the scalar budget."""
    cfg = p.cfg
    sg_d = cfg.sg_d
    rr = p.rows_of(pairs)
    gl, vl = p.gap_lo[rr], p.v_lo[rr]
    tolf = _REL * (1.0 + np.abs(gl) + np.abs(fin) + vl * vl / cfg.front_b_max)
    qy, _ = _decide(gl - fin - POSITION_SLACK, sg_d, tolf)
    # the node at the end of the maneuver: at most the front vehicle's stopping point minus
    # the ego's final position; below sg_d it decides "not front-safe"
    _, qn = _decide(gl + vl * vl / (2.0 * cfg.front_b_max) - fin - POSITION_SLACK, sg_d, tolf)
    fy = qy.copy()
    fn = qn & ~qy
    full = np.flatnonzero(~qy & ~qn)
    if full.size:
        gmin, pops = _front_gap(segments(pairs[full]), full.size, gl[full], vl[full], cfg, sg_d, tolf[full])
        y, no = _decide(gmin, sg_d, tolf[full])
        fy[full] = y & (pops <= _FRONT_BUDGET)
        fn[full] = no
    return fy, fn


def _evaluate(b: BatchScenes, cfg: Config) -> tuple[BArr, BArr]:
    """(surely PSA, surely not PSA) per (row, action); neither: the scalar path decides.
    PSA = the step's zones hold and (the stop or the leave holds), as the scalar ``_evaluate``."""
    with np.errstate(all="ignore"):
        p = _Pairs(b, cfg)
        step_y, step_n = _step_check(p)
        live = ~step_n
        stop_y, stop_n = _stop_check(p, live)
        lv_y, lv_n = _leave_check(p, live & ~stop_y, stop_y, stop_n)
        yes = step_y & ~step_n & (stop_y | lv_y)
        no = step_n | (stop_n & lv_n)
        unsure = np.repeat(p.arrivals.unsure, p.na)
        yes &= ~unsure
        no &= ~unsure
    return yes.reshape(p.n, p.na), no.reshape(p.n, p.na)
