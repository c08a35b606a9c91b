"""Estimator kernels: one sample of each load estimator, the only copy of their updates.

* :func:`thrust_average_update`: the window average of the settled thrust (README, difference
  10), the update of ``quadmanip.estimation.thrust_average.ThrustAverageEstimator``;
* :func:`online_update`: recursive least squares with forgetting on the vertical dynamics, the
  update of ``quadmanip.estimation.online.OnlineLoadEstimator`` (its module docstring gives the
  design);
* :func:`window_unclipped_kg`, :func:`online_unclipped_kg`: each estimator's load estimate
  before its clip (the window's ``max(0, ·)``, the online estimator's ``[0, max_load_kg]``),
  what the updates clip and what the recorders report as ``load_mass_estimate_unclipped_kg``.
"""

from __future__ import annotations

import math

from . import kernel

__all__ = ["thrust_average_update", "online_update", "window_unclipped_kg", "online_unclipped_kg"]


@kernel
def window_unclipped_kg(mass_sum_kg, samples, mass_without_load_kg):
    """The window estimate before its clip at 0: the mean of ``u (R e3)·e3 / g`` over the
    ``samples`` (> 0) of the window, minus m0 [kg]."""
    return mass_sum_kg / samples - mass_without_load_kg


@kernel
def online_unclipped_kg(total_mass_kg, mass_without_load_kg):
    """The online estimate before its clip to ``[0, max_load_kg]``: m̂T − m0 [kg]."""
    return total_mass_kg - mass_without_load_kg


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
        unclipped = window_unclipped_kg(mass_sum_kg, samples, mass_without_load_kg)
        return mass_sum_kg, samples, True, max(0.0, unclipped)
    return mass_sum_kg, samples, False, load_mass_kg


@kernel
def online_update(t_last_s, thrust_filtered_N, velocity_filtered_m_s, total_mass_kg, covariance,
                  has_release, released_kg, released_t_s, handovers, t_s, thrust_N, quat_wxyz,
                  velocity_z_m_s, mass_without_load_kg, gravity_m_s2, filter_time_constant_s,
                  forgetting_time_s, start_s, release_s, threshold_kg, min_interval_s,
                  max_load_kg):
    """One sample of the online RLS estimator at ``t_s`` [s]: commanded thrust u [N], the
    measured attitude ``quat_wxyz`` and vertical velocity [m/s] (world). Before ``start_s``
    nothing changes; the first sample starts the filters at the signals.

    The state is ``(t_last_s, thrust_filtered_N, velocity_filtered_m_s, total_mass_kg,
    covariance, has_release, released_kg, released_t_s, handovers)`` (``released_kg``
    meaningful only when ``has_release``); returns the new state.
    """
    if t_s < start_s:
        return (t_last_s, thrust_filtered_N, velocity_filtered_m_s, total_mass_kg, covariance,
                has_release, released_kg, released_t_s, handovers)
    x, y = quat_wxyz[1], quat_wxyz[2]
    vertical_thrust = thrust_N * (1.0 - 2.0 * (x * x + y * y))
    vz = velocity_z_m_s
    if not math.isfinite(t_last_s):  # first sample: the filters start at the signals
        return (t_s, vertical_thrust, vz, total_mass_kg, covariance, has_release, released_kg,
                released_t_s, handovers)
    dt = t_s - t_last_s
    tau = filter_time_constant_s
    alpha = dt / (tau + dt)
    yf = thrust_filtered_N + alpha * (vertical_thrust - thrust_filtered_N)
    vf = velocity_filtered_m_s + alpha * (vz - velocity_filtered_m_s)
    phi = gravity_m_s2 + (vz - vf) / tau
    beta = max(0.0, 1.0 - dt / forgetting_time_s)
    p = covariance
    gain = p * phi / (beta + phi * phi * p)
    mass = total_mass_kg + gain * (yf - phi * total_mass_kg)
    p = (1.0 - gain * phi) * p / beta if beta > 0 else p
    if t_s >= release_s and t_s - released_t_s >= min_interval_s - 1e-12:
        load = min(max(online_unclipped_kg(mass, mass_without_load_kg), 0.0), max_load_kg)
        if not has_release or abs(load - released_kg) > threshold_kg:
            has_release, released_kg, released_t_s = True, load, t_s
            handovers += 1
    return (t_s, yf, vf, mass, p, has_release, released_kg, released_t_s, handovers)
