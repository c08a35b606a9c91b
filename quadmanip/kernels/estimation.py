"""Estimator kernel: one sample of the thrust-average load estimator (README, difference 10).

The same update as ``quadmanip.estimation.thrust_average.ThrustAverageEstimator.update``, on
the state ``(mass_sum_kg, samples, has_estimate, load_mass_kg)``.
"""

from __future__ import annotations

from . import kernel

__all__ = ["thrust_average_update"]


@kernel
def thrust_average_update(mass_sum_kg, samples, has_estimate, load_mass_kg, t_s, thrust_N,
                          quat_wxyz, window_start_s, window_end_s, switch_time_s,
                          mass_without_load_kg, gravity_m_s2):
    """Add the sample ``u (R e3)·e3 / g`` [kg] at time ``t_s`` [s] inside the window
    ``[window_start_s, window_end_s)``; from ``switch_time_s`` on, release
    ``m̂l = max(0, mean − m0)`` [kg] (once). ``quat_wxyz``: measured attitude; ``thrust_N``: u.

    Returns the new state ``(mass_sum_kg, samples, has_estimate, load_mass_kg)``
    (``load_mass_kg`` is meaningful only when ``has_estimate``; pass 0.0 before).
    """
    if has_estimate:
        return mass_sum_kg, samples, True, load_mass_kg
    if window_start_s <= t_s < window_end_s:
        x, y = quat_wxyz[1], quat_wxyz[2]
        vertical = 1.0 - 2.0 * (x * x + y * y)  # (R e3)·e3
        return mass_sum_kg + thrust_N * vertical / gravity_m_s2, samples + 1, False, 0.0
    if t_s >= switch_time_s and samples > 0:
        total = mass_sum_kg / samples
        return mass_sum_kg, samples, True, max(0.0, total - mass_without_load_kg)
    return mass_sum_kg, samples, False, load_mass_kg
