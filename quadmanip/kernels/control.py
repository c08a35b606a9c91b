"""Control-law kernels: attitude law eq. (20), position laws, desired attitude and thrust, Γ̂arm.

The only copy of each of these laws, on floats and tuples (see :mod:`quadmanip.kernels`):
:mod:`quadmanip.control.attitude`, :mod:`quadmanip.control.position` and
:mod:`quadmanip.control.saturation` apply them to arrays, the engine step and the flight
controller call them directly. Quaternions are ``(w, x, y, z)``; gains are passed as tuples, e.g.
``AttitudeGains().lambda_`` or ``PositionGains()._arrays["coeffs"]`` (per axis
``(a1, a2, a3, ς, c_int, c_err)``).
"""

from __future__ import annotations

import math

from . import kernel
from .quaternion import quat_error

__all__ = [
    "saturate",
    "attitude_law",
    "position_law",
    "integral_for_acceleration",
    "desired_attitude_and_thrust",
    "gamma_arm_free_flight",
    "gamma_arm_pivot",
]


@kernel
def saturate(x, level):
    """``(σ_M(x), active)`` of Definition 3.1 for a float ``x`` and level ``M > 0``."""
    if x > level:
        return level, True
    if x < -level:
        return -level, True
    return x, False


@kernel
def attitude_law(q, qd, rate_body_rad_s, gamma_arm_hat_Nm, lambda_, rho, inner_limit_Nm,
                 outer_limit_Nm):
    """Eq. (20): ``Γi = −σ_Mi2(Γ̂arm_i + σ_Mi1(λi (wi + ρi qe_i)))``, ``qe = qd⁻¹ ⊗ q``.

    Args: attitude q and desired attitude qd ``(w, x, y, z)``; body rate w [rad/s]; Γ̂arm
    [N·m] (base frame); gains λ [N·m·s/rad], ρ [rad/s], levels M_i1, M_i2 [N·m] (3 each).
    Returns ``(torque_body_Nm, qe, inner_saturated, outer_saturated)``: 3-tuple of floats,
    4-tuple (``qe0 >= 0``), 3-tuples of bools.
    """
    e0, e1, e2, e3 = quat_error(q, qd)
    w, gh = rate_body_rad_s, gamma_arm_hat_Nm
    lam, rho_, m1, m2 = lambda_, rho, inner_limit_Nm, outer_limit_Nm
    in0, a0 = saturate(lam[0] * (w[0] + rho_[0] * e1), m1[0])
    in1, a1 = saturate(lam[1] * (w[1] + rho_[1] * e2), m1[1])
    in2, a2 = saturate(lam[2] * (w[2] + rho_[2] * e3), m1[2])
    out0, b0 = saturate(gh[0] + in0, m2[0])
    out1, b1 = saturate(gh[1] + in1, m2[1])
    out2, b2 = saturate(gh[2] + in2, m2[2])
    return (-out0, -out1, -out2), (e0, e1, e2, e3), (a0, a1, a2), (b0, b1, b2)


@kernel
def _position_axis(c, integral, e, v):
    a1, a2, a3, vs, c_int, c_err = c[0], c[1], c[2], c[3], c[4], c[5]
    s1, b1 = saturate(v / vs, 1.0)
    s2, b2 = saturate((a1 * e + v) / vs, 1.0)
    s3, b3 = saturate((c_int * integral + c_err * e + v) / vs, 1.0)
    return -vs * (a1 * s1 + a2 * s2 + a3 * s3), b1 or b2 or b3


@kernel
def position_law(coeffs, integral_m_s, error_m, velocity_m_s):
    """The bounded position law (both forms; :mod:`quadmanip.control.position`).

    Args: ``coeffs`` per axis ``(a1, a2, a3, ς, c_int, c_err)``
    (``PositionGains()._arrays["coeffs"]``);
    ∫e [m·s], e = position − pd [m], velocity [m/s], world frame (3 each).
    Returns ``(accel_m_s2, saturated)``: r [m/s²] (world frame) and per axis whether one of its
    three saturations was active.
    """
    r0, s0 = _position_axis(coeffs[0], integral_m_s[0], error_m[0], velocity_m_s[0])
    r1, s1 = _position_axis(coeffs[1], integral_m_s[1], error_m[1], velocity_m_s[1])
    r2, s2 = _position_axis(coeffs[2], integral_m_s[2], error_m[2], velocity_m_s[2])
    return (r0, r1, r2), (s0, s1, s2)


@kernel
def _integral_axis(c, target, e, v):
    a1, a2, a3, vs, c_int, c_err = c[0], c[1], c[2], c[3], c[4], c[5]
    s1 = min(max(v / vs, -1.0), 1.0)
    s2 = min(max((a1 * e + v) / vs, -1.0), 1.0)
    ratio = (-target / vs - a1 * s1 - a2 * s2) / a3
    exact = abs(ratio) < 1.0
    z3 = vs * min(max(ratio, -1.0), 1.0)
    return (z3 - c_err * e - v) / c_int, exact


@kernel
def integral_for_acceleration(coeffs, accel_target_m_s2, error_m, velocity_m_s):
    """The integral ∫e [m·s] for which :func:`position_law` returns ``accel_target_m_s2``
    (bumpless load switch; ``quadmanip.control.position.integral_for_acceleration``).

    Returns ``(integral_m_s, exact)``: where the target is out of the integral channel's reach,
    z3 is put at the edge of its linear zone and ``exact`` is False.
    """
    i0, x0 = _integral_axis(coeffs[0], accel_target_m_s2[0], error_m[0], velocity_m_s[0])
    i1, x1 = _integral_axis(coeffs[1], accel_target_m_s2[1], error_m[1], velocity_m_s[1])
    i2, x2 = _integral_axis(coeffs[2], accel_target_m_s2[2], error_m[2], velocity_m_s[2])
    return (i0, i1, i2), (x0, x1, x2)


@kernel
def bumpless_integral(coeffs, integral_m_s, error_m, velocity_m_s, accel_ff_m_s2, yaw_rad,
                      mass_hat_old_kg, mass_hat_new_kg, thrust_max_N, gravity_m_s2,
                      thrust_min_N):
    """The integral ∫e [m·s] after a change of the load estimate, bumpless (README, difference
    10): at this measurement (position error [m], velocity [m/s], world frame) the new m̂T
    gives the thrust vector ``u b3`` the old one gave, i.e. the position law then asks for
    ``u_old b3 / m̂T_new − g e3 − a_ff`` (``accel_ff_m_s2``: a feed-forward acceleration the
    controller adds to the law's output; zero for the paper's). Returns the integral (3-tuple).
    """
    accel, _ = position_law(coeffs, integral_m_s, error_m, velocity_m_s)
    demand = (accel[0] + accel_ff_m_s2[0], accel[1] + accel_ff_m_s2[1],
              accel[2] + accel_ff_m_s2[2])
    thrust, _, b3, _ = desired_attitude_and_thrust(demand, yaw_rad, mass_hat_old_kg,
                                                   thrust_max_N, gravity_m_s2, thrust_min_N)
    scale = thrust / mass_hat_new_kg
    target = (scale * b3[0] - accel_ff_m_s2[0], scale * b3[1] - accel_ff_m_s2[1],
              scale * b3[2] - gravity_m_s2 - accel_ff_m_s2[2])
    integral, _ = integral_for_acceleration(coeffs, target, error_m, velocity_m_s)
    return integral


@kernel
def desired_attitude_and_thrust(accel_m_s2, yaw_rad, mass_hat_kg, thrust_max_N, gravity_m_s2,
                                thrust_min_N):
    """Eqs. (38)-(39) rebuilt from the thrust direction (README, difference 9), any yaw.

    ``f = r + g e3`` (world frame), ``u = m̂ |f|`` clamped to ``[thrust_min_N, thrust_max_N]``,
    ``b3 = f / |f|`` (``e3`` when ``|f| < 1e-12``), qd = ``Rz(ψd) Ry(θ) Rx(φ)`` with
    ``R(qd) e3 = b3`` and ``qd0 >= 0`` (``quadmanip.control.position.desired_attitude_and_thrust``).
    Returns ``(thrust_N, qd, b3, thrust_clamped)``.
    """
    fx, fy, fz = accel_m_s2[0], accel_m_s2[1], accel_m_s2[2] + gravity_m_s2
    norm = math.sqrt(fx * fx + fy * fy + fz * fz)
    thrust = mass_hat_kg * norm
    clamped = False
    if thrust > thrust_max_N:
        thrust, clamped = thrust_max_N, True
    elif thrust < thrust_min_N:
        thrust, clamped = thrust_min_N, True
    if norm < 1e-12:
        bx, by, bz = 0.0, 0.0, 1.0
    else:
        inv = 1.0 / norm
        bx, by, bz = fx * inv, fy * inv, fz * inv
    cpsi, spsi = math.cos(yaw_rad), math.sin(yaw_rad)
    px = cpsi * bx + spsi * by  # b' = Rz(−ψ) b3
    py = -spsi * bx + cpsi * by
    sign = -1.0 if bz < 0.0 else 1.0
    theta = math.atan2(sign * px, sign * bz)
    phi = math.atan2(-py, sign * math.sqrt(px * px + bz * bz))
    ch, sh = math.cos(0.5 * phi), math.sin(0.5 * phi)
    ct, st = math.cos(0.5 * theta), math.sin(0.5 * theta)
    cy, sy = math.cos(0.5 * yaw_rad), math.sin(0.5 * yaw_rad)
    w = ch * ct * cy + sh * st * sy
    hemi = -1.0 if w < 0.0 else 1.0
    qd = (
        hemi * w,
        hemi * (sh * ct * cy - ch * st * sy),
        hemi * (ch * st * cy + sh * ct * sy),
        hemi * (ch * ct * sy - sh * st * cy),
    )
    return thrust, qd, (bx, by, bz), clamped


@kernel
def gamma_arm_free_flight(first_moment_kg_m, thrust_N, total_mass_kg):
    """``Γarm = −(u / mT) S × e3`` [N·m], base frame (README, difference 3): the free-flight
    form, from the first moment S [kg·m] (base frame), thrust u [N] and total mass mT [kg]."""
    s = first_moment_kg_m
    k = -(thrust_N / total_mass_kg)
    return (k * s[1], k * -s[0], k * 0.0)


@kernel
def gamma_arm_pivot(first_moment_kg_m, quat_wxyz, gravity_m_s2):
    """``Γarm = −g S × (Rᵀ e3)`` [N·m], base frame: the form of a base turning on a fixed pivot
    at O (README, difference 3); ``quat_wxyz`` is the base attitude, g [m/s²]."""
    s = first_moment_kg_m
    w, x, y, z = quat_wxyz[0], quat_wxyz[1], quat_wxyz[2], quat_wxyz[3]
    dx = 2 * (x * z - w * y)  # Rᵀ e3 = third row of R
    dy = 2 * (y * z + w * x)
    dz = 1 - 2 * (x * x + y * y)
    g = -gravity_m_s2
    return (
        g * (s[1] * dz - s[2] * dy),
        g * (s[2] * dx - s[0] * dz),
        g * (s[0] * dy - s[1] * dx),
    )


# --- Array forms: loops over the laws above (the laws themselves are not restated). Every
# argument is a C-contiguous float64 array with one row per state; results are written into
# the ``*_out`` arrays (flags as 0.0 / 1.0).


@kernel
def saturate_rows(x, level, value_out, active_out):
    """:func:`saturate` of each element of the 1-D arrays ``x`` and ``level``."""
    for i in range(x.shape[0]):
        value, active = saturate(x[i], level[i])
        value_out[i] = value
        active_out[i] = 1.0 if active else 0.0


@kernel
def attitude_rows(q, qd, rate_body_rad_s, gamma_arm_hat_Nm, lambda_, rho, inner_limit_Nm,
                  outer_limit_Nm, torque_out, qe_out, inner_out, outer_out):
    """:func:`attitude_law` of each row: ``q``, ``qd`` (M, 4); rates, Γ̂arm (M, 3)."""
    for i in range(q.shape[0]):
        torque, qe, inner, outer = attitude_law(
            (q[i, 0], q[i, 1], q[i, 2], q[i, 3]), (qd[i, 0], qd[i, 1], qd[i, 2], qd[i, 3]),
            (rate_body_rad_s[i, 0], rate_body_rad_s[i, 1], rate_body_rad_s[i, 2]),
            (gamma_arm_hat_Nm[i, 0], gamma_arm_hat_Nm[i, 1], gamma_arm_hat_Nm[i, 2]),
            lambda_, rho, inner_limit_Nm, outer_limit_Nm)
        for j in range(3):
            torque_out[i, j] = torque[j]
            inner_out[i, j] = 1.0 if inner[j] else 0.0
            outer_out[i, j] = 1.0 if outer[j] else 0.0
        for j in range(4):
            qe_out[i, j] = qe[j]


@kernel
def position_rows(coeffs, integral_m_s, error_m, velocity_m_s, accel_out, saturated_out):
    """:func:`position_law` of each row (M, 3)."""
    for i in range(error_m.shape[0]):
        accel, sat = position_law(
            coeffs, (integral_m_s[i, 0], integral_m_s[i, 1], integral_m_s[i, 2]),
            (error_m[i, 0], error_m[i, 1], error_m[i, 2]),
            (velocity_m_s[i, 0], velocity_m_s[i, 1], velocity_m_s[i, 2]))
        for j in range(3):
            accel_out[i, j] = accel[j]
            saturated_out[i, j] = 1.0 if sat[j] else 0.0


@kernel
def integral_rows(coeffs, accel_target_m_s2, error_m, velocity_m_s, integral_out, exact_out):
    """:func:`integral_for_acceleration` of each row (M, 3)."""
    for i in range(error_m.shape[0]):
        integral, exact = integral_for_acceleration(
            coeffs, (accel_target_m_s2[i, 0], accel_target_m_s2[i, 1], accel_target_m_s2[i, 2]),
            (error_m[i, 0], error_m[i, 1], error_m[i, 2]),
            (velocity_m_s[i, 0], velocity_m_s[i, 1], velocity_m_s[i, 2]))
        for j in range(3):
            integral_out[i, j] = integral[j]
            exact_out[i, j] = 1.0 if exact[j] else 0.0


@kernel
def thrust_attitude_rows(accel_m_s2, yaw_rad, mass_hat_kg, thrust_max_N, gravity_m_s2,
                         thrust_min_N, thrust_out, qd_out, b3_out, clamped_out):
    """:func:`desired_attitude_and_thrust` of each row: ``accel_m_s2`` (M, 3); yaw [rad] and
    m̂ [kg] (M,)."""
    for i in range(accel_m_s2.shape[0]):
        thrust, qd, b3, clamped = desired_attitude_and_thrust(
            (accel_m_s2[i, 0], accel_m_s2[i, 1], accel_m_s2[i, 2]), yaw_rad[i], mass_hat_kg[i],
            thrust_max_N, gravity_m_s2, thrust_min_N)
        thrust_out[i] = thrust
        clamped_out[i] = 1.0 if clamped else 0.0
        for j in range(3):
            b3_out[i, j] = b3[j]
        for j in range(4):
            qd_out[i, j] = qd[j]
