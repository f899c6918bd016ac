"""Closed-form worst-case kinematics for many rows at once: the twin of :mod:`shield.kinematics`.

Each function computes, in plain floating point, the real-valued formula its scalar twin
evaluates with outward rounding (same names; the proof obligations in ``proofs/`` are about
both). The results agree with the scalar ones to ~1e-13 relative, not bit for bit: a verdict
read from them is taken only where its margin clears the threshold by a band
(``shield.batch.verifier``, ``_REL``), and ``tests/test_proofs_drift.py`` checks each twin
against the proved terms within that band.
"""

from __future__ import annotations

import math
import sys

import numpy as np
import numpy.typing as npt

from ..types import Config

FArr = npt.NDArray[np.float64]
BArr = npt.NDArray[np.bool_]

_INF = math.inf
_MAXF = sys.float_info.max  # = math.nextafter(inf, 0): the scalar's arrival time of no ghost
REL = 1e-9  # the batch's decision band, relative to the magnitudes a margin is computed from


def stopping_distance(v: FArr, a: FArr, cfg: Config) -> FArr:
    """Stopping distance [m] of the emergency stop (``kinematics.stopping_distance`` without
    outward rounding; the same real-valued formula)."""
    J = cfg.j_emg
    with np.errstate(all="ignore"):
        pos = a > 0.0
        out: FArr = _ramp_stop_distance(v, np.minimum(a, 0.0), cfg)
        if pos.any():
            i = np.flatnonzero(pos)
            vp, ap = v[i], a[i]
            peak = vp + ap * ap / (2.0 * J)
            capped = peak > cfg.v_max
            a1 = np.sqrt(np.maximum(ap * ap - 2.0 * J * (cfg.v_max - vp), 0.0))
            a1 = np.minimum(a1, ap)
            da = ap - a1
            rise_c = (vp * da + da * da * (2.0 * ap + a1) / (6.0 * J)) / J + cfg.v_max * a1 / J
            rise_u = vp * ap / J + ap * ap * ap / (3.0 * J * J)
            v_r = np.where(capped, cfg.v_max, peak)
            rise = np.where(capped, rise_c, rise_u)
            out[i] = rise + _ramp_stop_distance(v_r, np.zeros(i.size), cfg)
    return out


def _ramp_stop_distance(v: FArr, a: FArr, cfg: Config) -> FArr:
    """``kinematics._ramp_stop_distance`` without outward rounding (``v >= 0``, ``a <= 0``)."""
    J = cfg.j_emg
    A = cfg.a_min
    delta = a - A
    v1 = v - delta * (-(a + A)) / (2.0 * J)
    vv = np.maximum(v1, 0.0)
    hold = delta / J * (vv + delta * (-a - 2.0 * A) / (6.0 * J)) + vv * vv / (-2.0 * A)
    r = np.sqrt(a * a + 2.0 * J * v)
    apr = 2.0 * J * v / (r - a)  # = a + r, without cancellation
    ramp = apr * apr * (2.0 * r - a) / (6.0 * J * J)
    out: FArr = np.where(v <= 0.0, 0.0, np.where(v1 > 0.0, hold, ramp))
    return out


def ghost_arrival(visible_until: FArr, lane_v_max: FArr) -> FArr:
    """Arrival bound [s] of each lane's ghost (``kinematics.ghost_arrival``; no ghost, a lane
    seen whole: the scalar's ``nextafter(inf, 0)``)."""
    with np.errstate(all="ignore"):
        out: FArr = np.where(
            visible_until <= 0.0, 0.0, np.where(np.isinf(visible_until), _MAXF, visible_until / lane_v_max)
        )
    return out


def perception_box(d: FArr, v: FArr, sigma_d: FArr, sigma_v: FArr, k: float) -> tuple[FArr, FArr, FArr]:
    """``(d_lo, d_hi, v_hi)`` of the k-sigma boxes (``kinematics.perception_box``; ``v_lo`` is
    not needed by the arrival bounds)."""
    kd = k * sigma_d
    return d - kd, d + kd, v + k * sigma_v


def has_left_zone(d_hi: FArr, length_on_lane: FArr, length: FArr) -> tuple[BArr, BArr]:
    """``kinematics.has_left_zone`` (NaN length: None, never left) and whether the decision is
    too close to call within the band (such rows go to the scalar path)."""
    with np.errstate(all="ignore"):
        reach = -(length_on_lane + length)
        left: BArr = d_hi < reach
        close: BArr = np.abs(d_hi - reach) <= REL * (1.0 + np.abs(d_hi) + np.abs(reach))
    return left, close


def earliest_arrival(d_lo: FArr, v_hi: FArr, v_cap: FArr, a_other: float) -> FArr:
    """``kinematics.earliest_arrival``: the accelerating form up to the cap's distance, the
    cruising form beyond, ``d_lo / v_cap`` at the cap, 0 inside the zone."""
    with np.errstate(all="ignore"):
        dv = v_cap - v_hi
        d_cap = dv * (v_cap + v_hi) / (2.0 * a_other)
        t_cap = d_lo / v_cap + dv * dv / (2.0 * a_other * v_cap)
        t_acc = 2.0 * d_lo / (v_hi + np.sqrt(v_hi * v_hi + 2.0 * a_other * d_lo))
        arr = np.where(d_lo > d_cap, t_cap, t_acc)
        arr = np.where(v_hi >= v_cap, d_lo / v_cap, arr)
        # a distance below 1e-300 m (its 2 A d may underflow to 0 and the accelerating form
        # divide by 0: inf, "never") arrives at once: 0 is a lower bound, within the band of
        # the scalar's outward-rounded ~1e-150 s (found by the drift test over both twins)
        out: FArr = np.where(d_lo <= 1e-300, 0.0, arr)
    return out


