"""Arm servo kernel: critically damped reference filter + inertia-scaled PD + gravity term.

``τ = M (θ̈_ref + 2 ζ ωb ė + ωb² e) + g``, ``e = θ_ref − θ``, clipped to the effort limits, and
the exact discretisation of the reference filter (``quadmanip.control.arm_servo.ArmServo``).
The inertia matrix M [kg·m²] and gravity torques g [N·m] are INPUTS (e.g. the arm block of
Pinocchio's CRBA, or an effective inertia), so the kernel needs no model.
"""

from __future__ import annotations

import math

from . import kernel

__all__ = ["arm_servo"]


@kernel
def arm_servo(reference_rad, reference_rate_rad_s, targets_rad, arm_angles_rad, arm_rates_rad_s,
              inertia_kgm2, gravity_torque_Nm, effort_limit_Nm, natural_frequency_rad_s,
              bandwidth_rad_s, damping_ratio, dt_s):
    """One servo step.

    Args:
        reference_rad, reference_rate_rad_s: filter state θ_ref [rad], θ̇_ref [rad/s] (3 each).
        targets_rad: joint targets [rad]; arm_angles_rad, arm_rates_rad_s: measured θ, θ̇.
        inertia_kgm2: the 3x3 inertia matrix, row-major flat (9 values) [kg·m²]; only the
            upper triangle is read (Pinocchio's CRBA fills only that).
        gravity_torque_Nm: joint torques that hold the arm against gravity [N·m].
        effort_limit_Nm: joint effort limits [N·m].
        natural_frequency_rad_s: ωn of the reference filter; bandwidth_rad_s: ωb;
        damping_ratio: ζ; dt_s: step [s].

    Returns ``(torque_Nm, saturated, reference_accel_rad_s2, reference_next_rad,
    reference_rate_next_rad_s)`` (3-tuples; the current reference is the input one).
    """
    wn, wb, zeta, h = natural_frequency_rad_s, bandwidth_rad_s, damping_ratio, dt_s
    r, rd, tg = reference_rad, reference_rate_rad_s, targets_rad
    x0, x1, x2 = r[0] - tg[0], r[1] - tg[1], r[2] - tg[2]
    xd0, xd1, xd2 = rd[0], rd[1], rd[2]
    wn2 = wn * wn
    acc0 = -wn2 * x0 - 2.0 * wn * xd0
    acc1 = -wn2 * x1 - 2.0 * wn * xd1
    acc2 = -wn2 * x2 - 2.0 * wn * xd2
    kd, kp = 2.0 * zeta * wb, wb * wb
    th, thd = arm_angles_rad, arm_rates_rad_s
    c0 = acc0 + kd * (xd0 - thd[0]) + kp * (r[0] - th[0])
    c1 = acc1 + kd * (xd1 - thd[1]) + kp * (r[1] - th[1])
    c2 = acc2 + kd * (xd2 - thd[2]) + kp * (r[2] - th[2])
    m = inertia_kgm2
    m00, m01, m02, m11, m12, m22 = m[0], m[1], m[2], m[4], m[5], m[8]
    g, lim = gravity_torque_Nm, effort_limit_Nm
    raw0 = m00 * c0 + m01 * c1 + m02 * c2 + g[0]
    raw1 = m01 * c0 + m11 * c1 + m12 * c2 + g[1]
    raw2 = m02 * c0 + m12 * c1 + m22 * c2 + g[2]
    torque = (
        min(max(raw0, -lim[0]), lim[0]),
        min(max(raw1, -lim[1]), lim[1]),
        min(max(raw2, -lim[2]), lim[2]),
    )
    saturated = (abs(raw0) > lim[0], abs(raw1) > lim[1], abs(raw2) > lim[2])
    # exp(A h) for A = [[0, 1], [-wn², -2 wn]] (double eigenvalue -wn).
    decay = math.exp(-wn * h)
    a, bq = 1.0 + wn * h, 1.0 - wn * h
    c = -wn2 * h
    ref_next = (
        decay * (a * x0 + h * xd0) + tg[0],
        decay * (a * x1 + h * xd1) + tg[1],
        decay * (a * x2 + h * xd2) + tg[2],
    )
    rate_next = (
        decay * (c * x0 + bq * xd0),
        decay * (c * x1 + bq * xd1),
        decay * (c * x2 + bq * xd2),
    )
    return torque, saturated, (acc0, acc1, acc2), ref_next, rate_next
