"""The closed forms of shield/, as sympy terms: the single source of the proofs and of the
drift tests (tests/test_proofs_drift.py lambdifies these very terms and compares them with
the functions in shield/).

Symbols (all real): ego ``v`` [m/s], ``a`` [m/s^2], emergency jerk limit ``J`` > 0,
``A`` = a_min < 0, ``AMAX`` = a_max > 0, ``VMAX`` = v_max > 0, time ``t``; other vehicles:
distance ``d``, speed ``u``, cap ``vc``, acceleration ``Ao`` > 0; ghost ``vis``, lane speed
``vl``; front vehicle ``gap``, speed ``vf``, braking ``b`` > 0.
"""

from __future__ import annotations

import sympy as sp

v, a, J, A, AMAX, VMAX, t, j = sp.symbols("v a J A AMAX VMAX t j", real=True)
d, u, vc, Ao = sp.symbols("d u vc Ao", real=True)
vis, vl = sp.symbols("vis vl", real=True)
gap, vf, b = sp.symbols("gap vf b", real=True)
dt = sp.symbols("dt", real=True)


# ---- ego: one phase of constant jerk (DESIGN.md "Ego dynamics") ------------------------
def phase_a(a0: sp.Expr, jj: sp.Expr, tt: sp.Expr) -> sp.Expr:
    return a0 + jj * tt


def phase_v(v0: sp.Expr, a0: sp.Expr, jj: sp.Expr, tt: sp.Expr) -> sp.Expr:
    return v0 + a0 * tt + jj * tt**2 / 2


def phase_s(v0: sp.Expr, a0: sp.Expr, jj: sp.Expr, tt: sp.Expr) -> sp.Expr:
    return v0 * tt + a0 * tt**2 / 2 + jj * tt**3 / 6


# ---- emergency stop (kinematics._ramp_stop_distance, kinematics.stopping_distance) ------
DELTA = a - A  # how far the acceleration still falls to a_min
V1 = v - DELTA * (-(a + A)) / (2 * J)  # speed when a_min is reached
RAMP_HOLD = DELTA / J * (V1 + DELTA * (-a - 2 * A) / (6 * J)) + V1**2 / (-2 * A)
R = sp.sqrt(a**2 + 2 * J * v)
RAMP_STOP = (a + R) ** 2 * (2 * R - a) / (6 * J**2)
T_RAMP_STOP = (a + R) / J  # standstill during the ramp
RISE = v * a / J + a**3 / (3 * J**2)  # a > 0 falls to 0, uncapped
PEAK = v + a**2 / (2 * J)
A1 = sp.sqrt(a**2 - 2 * J * (VMAX - v))  # acceleration when the limiter engages
RISE_CAPPED = (v * (a - A1) + (a - A1) ** 2 * (2 * a + A1) / (6 * J)) / J + VMAX * A1 / J


# stop from (w, 0) once the rise has ended: the ramp-and-hold form with a = 0
def ramp_hold_at(vv: sp.Expr, aa: sp.Expr) -> sp.Expr:
    return RAMP_HOLD.subs({v: vv, a: aa}, simultaneous=True)


def ramp_stop_at(vv: sp.Expr, aa: sp.Expr) -> sp.Expr:
    return RAMP_STOP.subs({v: vv, a: aa}, simultaneous=True)


# ---- other vehicles (kinematics.earliest_arrival, ghost_arrival) -----------------------
SQ = sp.sqrt(u**2 + 2 * Ao * d)
T_ACC = 2 * d / (u + SQ)  # accelerating the whole way (ignores the cap)
T_CAP = d / vc + (vc - u) ** 2 / (2 * Ao * vc)  # accelerate to vc, then cruise
D_CAP = (vc - u) * (vc + u) / (2 * Ao)  # distance needed to reach the cap
T_GHOST = vis / vl

# ---- ego clearing-time lower bound (verifier._clearing_time_lower) -------------------------
T_CLEAR_CRUISE = d / VMAX  # no history is faster than v_max
T_CLEAR_ACC = 2 * d / (v + sp.sqrt(v**2 + 2 * AMAX * d))  # nor than from v at a_max throughout

# ---- front vehicle (kinematics.front_position) -----------------------------------------
F_PARA = gap + vf * t - b * t**2 / 2
F_STAND = gap + vf**2 / (2 * b)
T_F = vf / b


# ---- front gap (verifier._front_gap) ---------------------------------------------------
def interpolation_bound(ga: sp.Expr, gb: sp.Expr, M: sp.Expr, width: sp.Expr) -> sp.Expr:
    return sp.Min(ga, gb) - M * width**2 / 8


# ---- the emergency leave from a hard-braking state (DESIGN.md) -------------------------
T_M = -a / J  # the leave profile's acceleration reaches 0
