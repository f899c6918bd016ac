"""Perception noise: truncated Gaussians scaled with the ego-vehicle distance (paper VI-A).

A measured distance is ``d + sigma_eff z`` with ``z ~ N_k^t(0, 1)`` (standard normal truncated
to ``[-k, k]``), ``sigma_eff = sigma * r / r_ref`` where ``r`` [m] is the distance from the ego's
sensor to the measured point and ``r_ref`` = ``noise_ref_distance`` (50 m as issue #4 fixes it;
docs/calibration.md measured 80 m too); speeds likewise. The shield is handed the
*effective* sigmas, so its ``k``-sigma box ``[d - k sigma_eff, d + k sigma_eff]`` contains the
true value. The sampler truncates at ``k (1 - 1e-6)``: the box then contains the truth even after
floating-point rounding of ``d + sigma z`` and ``d - k sigma``.
"""

from __future__ import annotations

import random

TRUNC_SHRINK = 1.0 - 1e-6


def truncated_normal(rng: random.Random, k: float) -> float:
    """A draw of ``N(0, 1)`` truncated to ``[-k (1 - 1e-6), k (1 - 1e-6)]`` (rejection; for
    ``k = 3`` 0.27 % of draws are rejected). ``k = 0`` returns 0."""
    lim = k * TRUNC_SHRINK
    if lim <= 0.0:
        return 0.0
    while True:
        z = rng.gauss(0.0, 1.0)
        if -lim <= z <= lim:
            return z


def effective_sigma(sigma: float, r: float, r_ref: float) -> float:
    """``sigma * r / r_ref``: the noise level at distance ``r`` [m] from the sensor."""
    return sigma * r / r_ref


def measure(rng: random.Random, value: float, sigma_eff: float, k: float) -> float:
    """``value`` perturbed by truncated Gaussian noise of std ``sigma_eff`` (none when 0).

    Draws nothing when ``sigma_eff == 0`` so noise-free runs consume no perception randomness."""
    if sigma_eff <= 0.0:
        return value
    return value + sigma_eff * truncated_normal(rng, k)
