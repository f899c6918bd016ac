"""An independent PSA, the DESIGN.md definition evaluated on the oracles of ``oracles.py``
(50-digit ego trajectories, arrivals by bisection, front gaps by dense sampling and
refinement), and the worst cases of H advanced by one step (the set a box can reach).

Shared by the verifier tests and the regression replays; nothing here calls the verifier.
"""

from __future__ import annotations

import math

import mpmath
import oracles as O

import shield
from shield import Config, FrontVehicle, Lane, Scene, Track, Zone
from shield.kinematics import front_position

INF = math.inf
LIM = O.Limits.of(Config())


def front_box(f: FrontVehicle, k: float):
    """The front vehicle's box ``(gap_lo, gap_hi, v_lo, v_hi)`` in 50-digit arithmetic."""
    if f.bounds is not None:
        return tuple(mpmath.mpf(x) for x in f.bounds)
    return O.mp_box(f.gap, f.v, f.sigma_d, f.sigma_v, k)


def oracle_min_gap(v, a, plan, gap_lo, v_lo, b, lim=LIM, n=3000):
    """Smallest gap [m] between the worst-case front vehicle and the ego on ``plan`` (which
    ends standing), its time and the ego's standstill time: dense sampling of the exact
    50-digit trajectory (plus every phase boundary and the front vehicle's stop), then a
    golden-section refinement around the three best local minima."""
    tr = O.mp_run(v, a, plan, lim)
    t_stand = tr.time_standing()
    t_front = v_lo / b
    T = float(max(t_stand if t_stand < mpmath.inf else 0, t_front)) + 1.0

    def g(t):
        with mpmath.workdps(50):
            tt = mpmath.mpf(t)
            return float(O.mp_front_position(gap_lo, v_lo, b, t) - tr.piece_at(tt).at(tt)[0])

    ts = {T * i / n for i in range(n + 1)} | {min(float(t_front), T)}
    ts |= {float(p.t0) for p in tr.pieces if p.t0 < T} | {float(p.t1) for p in tr.pieces if p.t1 < T}
    ts = sorted(ts)
    vals = [g(t) for t in ts]
    best, best_t = min(zip(vals, ts, strict=True))
    local = [
        k
        for k in range(len(ts))
        if (k == 0 or vals[k] <= vals[k - 1]) and (k == len(ts) - 1 or vals[k] <= vals[k + 1])
    ]
    phi = (math.sqrt(5) - 1) / 2
    for k in sorted(local, key=vals.__getitem__)[:3]:
        lo, hi = ts[max(0, k - 1)], ts[min(len(ts) - 1, k + 1)]
        for _ in range(60):
            m1, m2 = hi - phi * (hi - lo), lo + phi * (hi - lo)
            if g(m1) < g(m2):
                hi = m2
            else:
                lo = m1
        tm = 0.5 * (lo + hi)
        gm = g(tm)
        if gm < best:
            best, best_t = gm, tm
    return best, best_t, float(t_stand)


# ------------------------------------------------------------------------------------------
# Trap 1: a leave maneuver that switches to braking in the middle of a step


def oracle_arrival(scene: Scene, zi: int, cfg: Config):
    zone, lane = scene.zones[zi], scene.lane_of(zi)
    with mpmath.workdps(50):
        arr = [mpmath.mpf(0) if lane.visible_until <= 0 else mpmath.mpf(lane.visible_until) / lane.v_max]
        for t in lane.tracks:
            if t.bounds is not None:
                d_lo, d_hi, _, v_hi = (mpmath.mpf(x) for x in t.bounds)
            else:
                d_lo, d_hi, _, v_hi = O.mp_box(t.d, t.v, t.sigma_d, t.sigma_v, cfg.k)
            if (
                zone.length_on_lane is not None
                and t.length is not None
                and d_hi < -(zone.length_on_lane + t.length)
            ):
                continue
            arr.append(O.mp_arrival(d_lo, v_hi, max(mpmath.mpf(lane.v_max), v_hi), cfg.other_a_max))
        return min(arr)


def oracle_psa(scene: Scene, jerk: float, cfg: Config):
    """(safe, slacks): PSA of ``jerk`` per DESIGN.md, and every comparison's slack
    (value - required) so that callers can skip verdicts within a tolerance of a threshold."""
    lim = O.Limits.of(cfg)
    e, dt, Jm = scene.ego, cfg.dt, cfg.j_emg
    zones = [(i, z, oracle_arrival(scene, i, cfg)) for i, z in enumerate(scene.zones) if z.exit > 0]
    step = O.mp_run(e.v, e.a, [(jerk, dt)], lim)
    s1, v1, a1 = float(step.s), float(step.v), float(step.a)
    slacks = []
    step_ok = True
    for _, z, t_arr in zones:
        if z.exit <= s1:  # left during the step
            t_out = min(step.time_to_reach(z.exit), mpmath.mpf(dt))  # (exit at the very end)
            sl = float(t_arr - t_out) - cfg.sg_t
            slacks.append(sl)
            step_ok &= sl > 0
    ahead = [(i, z, t) for i, z, t in zones if z.exit > s1]
    front = None
    if scene.front is not None:
        f = scene.front
        g_lo, _, v_lo, _ = front_box(f, cfg.k)
        front = (float(g_lo), float(max(v_lo, 0)))

    def front_ok(plan):
        if front is None:
            return True
        m, _, _ = oracle_min_gap(e.v, e.a, plan, front[0], front[1], cfg.front_b_max, lim, n=400)
        slacks.append(m - cfg.sg_d)
        return m > cfg.sg_d

    # stop
    stop_ok = True
    for _, z, _ in ahead:
        if z.enter <= s1:
            slacks.append(s1 - z.enter)  # how deep inside: ambiguous right at the entry
            stop_ok = False
    if stop_ok and ahead:
        nearest = min(z.enter for _, z, _ in ahead)
        d_stop, _ = O.mp_stop(v1, a1, Jm, lim)
        sl = nearest - s1 - float(d_stop) - cfg.sg_d
        slacks.append(sl)
        stop_ok = sl > 0
    if stop_ok:
        stop_ok = front_ok([(jerk, dt), (-Jm, INF)])
    # leave
    leave_ok = True
    t_last = dt
    if ahead:
        lv = O.mp_run(e.v, e.a, [(jerk, dt), (Jm, INF)], lim)
        for _, z, t_arr in ahead:
            tc = lv.time_to_reach(z.exit)
            t_last = max(t_last, float(tc))
            sl = float(t_arr - tc) - cfg.sg_t
            slacks.append(sl)
            leave_ok &= sl > 0
    if leave_ok and front is not None:
        n_steps = math.ceil((t_last - dt) / dt - 1e-12) if t_last > dt else 0
        if t_last > dt:  # a clearing time right at a step boundary: the step count is ambiguous
            slacks.append(abs((t_last - dt) / dt - round((t_last - dt) / dt)) * dt)
        plan = [(jerk, dt)] + ([(Jm, n_steps * dt)] if n_steps else []) + [(-Jm, INF)]
        leave_ok = front_ok(plan)
    return step_ok and (stop_ok or leave_ok), slacks


def predicted_scene(scene: Scene, jerk: float, cfg: Config, pad: float = 1e-9) -> Scene:
    """The worst cases of H advanced by dt, as exact boxes (DESIGN.md PSA): every track box
    grows to the set its vehicles can reach (accelerating at ``other_a_max`` up to the cap;
    cross traffic may brake without bound, so ``d_hi`` stays and ``v_lo`` falls to 0), the
    ghost moves ``v_max dt`` closer, the front vehicle brakes at ``front_b_max``. ``pad`` [m]
    (a thousandth of it in m/s) widens every bound outward to cover the float rounding of this
    prediction; ``pad=0`` advances in plain float arithmetic."""
    dt = cfg.dt
    s1, e1 = shield.advance_ego(scene.ego, jerk, dt, cfg)
    zones = tuple(Zone(z.enter - s1, z.exit - s1, z.lane, z.length_on_lane) for z in scene.zones)
    lanes = []
    for lane in scene.lanes:
        tracks = []
        for t in lane.tracks:
            if t.bounds is not None:
                d_lo, d_hi, v_lo, v_hi = t.bounds
            else:
                d_lo, d_hi, v_lo, v_hi = shield.kinematics.perception_box(
                    t.d, t.v, t.sigma_d, t.sigma_v, cfg.k
                )
            cap = max(lane.v_max, v_hi)
            t_cap = (cap - v_hi) / cfg.other_a_max
            if dt <= t_cap:
                far, v_hi2 = v_hi * dt + 0.5 * cfg.other_a_max * dt * dt, v_hi + cfg.other_a_max * dt
            else:
                far, v_hi2 = v_hi * t_cap + 0.5 * cfg.other_a_max * t_cap**2 + cap * (dt - t_cap), cap
            tracks.append(
                Track.from_bounds(
                    d_lo - far - pad, d_hi + pad, 0.0, min(v_hi2, cap) + 1e-3 * pad, t.length, t.id
                )
            )
        vis = lane.visible_until - lane.v_max * dt - pad
        lanes.append(Lane(lane.id, lane.v_max, max(vis, -1e6), tuple(tracks)))
    front = None
    if scene.front is not None:
        f = scene.front
        if f.bounds is not None:
            gap_lo, _, v_lo, _ = f.bounds
            v_lo = max(v_lo, 0.0)
        else:
            gap_lo, _, v_lo, _ = shield.kinematics.perception_box(f.gap, f.v, f.sigma_d, f.sigma_v, cfg.k)
        g = front_position(gap_lo, v_lo, cfg.front_b_max, dt) - s1 - pad
        front = FrontVehicle.from_bounds(
            g, g, max(0.0, v_lo - cfg.front_b_max * dt), max(0.0, v_lo - cfg.front_b_max * dt), f.id
        )
    return Scene(e1, zones, tuple(lanes), front)
