"""One flight-controller step in one kernel call (``FlightController.compute_from_measurement``).

Position law → desired attitude and thrust → Γ̂arm → attitude law (eq. 20) → integral update,
composed from the kernels of :mod:`quadmanip.kernels.control`. Inputs and outputs are flat
float sequences (float64 arrays on the compiled path, lists on the pure path), so a compiled
call crosses the Python/numba boundary once with three arguments. The first moment Ŝ and the
masses come from the caller (they depend on the load estimate, not on the law).

Layouts (index constants below): ``params`` from :func:`flight_params`; ``inp`` of
:data:`FLIGHT_INPUTS` values; ``out`` of :data:`FLIGHT_OUTPUTS` values, flags as 0.0 / 1.0.
"""

from __future__ import annotations

from . import ACTIVE, kernel
from .control import _position_axis, attitude_law, desired_attitude_and_thrust

__all__ = [
    "FLIGHT_PARAMS",
    "FLIGHT_INPUTS",
    "FLIGHT_OUTPUTS",
    "PARAM",
    "IN",
    "OUT",
    "flight_params",
    "flight_control",
    "gamma_arm_hat",
]

FLIGHT_PARAMS = 35
"""``params``: λ (0:3), ρ (3:6), M_i1 (6:9), M_i2 (9:12) [attitude gains]; per axis x, y, z the
position coefficients ``(a1, a2, a3, ς, c_int, c_err)`` (12:30); thrust_max_N (30),
thrust_min_N (31), gravity_m_s2 (32), Γarm form (33: 0 free flight, 1 pivot), Γ̂arm
feed-forward (34: 1 on, 0 off)."""

PARAM = {"position_coeffs": 12, "thrust_max_N": 30, "thrust_min_N": 31, "gravity_m_s2": 32}
"""Where the position coefficients (three axes of six) and the scalars lie in ``params``."""

IN = {
    "position_world_m": slice(0, 3),
    "velocity_world_m_s": slice(3, 6),
    "quat_wxyz": slice(6, 10),
    "rate_body_rad_s": slice(10, 13),
    "position_desired_world_m": slice(13, 16),
    "yaw_desired_rad": 16,
    "position_integral_m_s": slice(17, 20),
    "first_moment_hat_kg_m": slice(20, 23),
    "mass_hat_kg": 23,
    "arm_mass_hat_kg": 24,
    "dt_s": 25,
    "accel_ff_m_s2": slice(26, 29),
    "torque_ff_body_Nm": slice(29, 32),
    "torque_bias_hat_Nm": slice(32, 35),
}
"""Where each input lives in ``inp`` (measurement, reference, controller state, Ŝ in the base
frame, m̂T, m̂a, the step; then what a composed controller feeds forward, zeros for the
paper's: an acceleration [m/s²] (world) added to the position law's output, a torque [N·m]
(the arm's reaction) and an estimated torque bias [N·m] (an observer's d̂), both added to
Γ̂arm in that order, base frame)."""
FLIGHT_INPUTS = 35

OUT = {
    "thrust_N": 0,
    "torque_body_Nm": slice(1, 4),
    "quat_desired_wxyz": slice(4, 8),
    "accel_m_s2": slice(8, 11),
    "gamma_arm_hat_Nm": slice(11, 14),
    "position_integral_next_m_s": slice(14, 17),
    "thrust_direction_world": slice(17, 20),
    "attitude_inner_saturated": slice(20, 23),
    "attitude_outer_saturated": slice(23, 26),
    "position_saturated": slice(26, 29),
    "thrust_clamped": 29,
    "com_offset_hat_m": slice(30, 33),
}
"""Where each output lives in ``out`` (flags as 0.0 / 1.0)."""
FLIGHT_OUTPUTS = 33


def flight_params(attitude_gains, position_gains, thrust_max_N: float, thrust_min_N: float,
                  gravity_m_s2: float, gamma_arm_form: str = "free_flight",
                  gamma_arm_feedforward: bool = True):
    """Pack a flight controller's settings into the ``params`` of :func:`flight_control`
    (a float64 array on the compiled path, a list on the pure path)."""
    values = [
        *attitude_gains.lambda_,
        *attitude_gains.rho,
        *attitude_gains.inner_limit_Nm,
        *attitude_gains.outer_limit_Nm,
    ]
    for axis in position_gains._arrays["coeffs"]:
        values.extend(axis)
    values += [
        float(thrust_max_N),
        float(thrust_min_N),
        float(gravity_m_s2),
        1.0 if gamma_arm_form == "pivot" else 0.0,
        1.0 if gamma_arm_feedforward else 0.0,
    ]
    values = [float(x) for x in values]
    if ACTIVE == "pure":
        return values
    import numpy as np

    return np.array(values)


@kernel
def gamma_arm_hat(params, inp, thrust_N):
    """Γ̂arm [N·m] (base frame, 3-tuple) the flight law feeds forward at the thrust u
    ``thrust_N`` [N]: the arm's static torque from Ŝ and m̂T of ``inp`` (free-flight form
    ``−(u/m̂T) Ŝ × e3``, or the pivot form ``−g Ŝ × (Rᵀ e3)``, as ``params`` says; zero with
    the feed-forward off), plus the reaction torque and then the estimated bias of ``inp``."""
    p, x = params, inp
    sx, sy, sz = x[20], x[21], x[22]
    if p[34] == 0.0:
        g0, g1, g2 = 0.0, 0.0, 0.0
    elif p[33] == 0.0:  # free flight: -(u/mT) S × e3
        k = -(thrust_N / x[23])
        g0, g1, g2 = k * sy, k * -sx, k * 0.0
    else:  # pivot: -g S × (Rᵀ e3)
        w, qx, qy, qz = x[6], x[7], x[8], x[9]
        dx, dy, dz = 2 * (qx * qz - w * qy), 2 * (qy * qz + w * qx), 1 - 2 * (qx * qx + qy * qy)
        g = -p[32]
        g0, g1, g2 = g * (sy * dz - sz * dy), g * (sz * dx - sx * dz), g * (sx * dy - sy * dx)
    return (g0 + x[29]) + x[32], (g1 + x[30]) + x[33], (g2 + x[31]) + x[34]


@kernel
def flight_control(params, inp, out):
    """One step of the flight controller; writes ``out`` (see :data:`OUT`).

    Same law and order of operations as ``FlightController.compute_from_measurement`` and
    ``ComposedController.compute`` (the feed-forward inputs): the integral is held while the
    thrust is clamped; the recorded acceleration and Γ̂arm include the feed-forward.
    """
    p, x = params, inp
    ex, ey, ez = x[0] - x[13], x[1] - x[14], x[2] - x[15]
    vx, vy, vz = x[3], x[4], x[5]
    r0, s0 = _position_axis(p[12:18], x[17], ex, vx)
    r1, s1 = _position_axis(p[18:24], x[18], ey, vy)
    r2, s2 = _position_axis(p[24:30], x[19], ez, vz)
    r0, r1, r2 = r0 + x[26], r1 + x[27], r2 + x[28]
    thrust, qd, b3, clamped = desired_attitude_and_thrust(
        (r0, r1, r2), x[16], x[23], p[30], p[32], p[31]
    )
    q = (x[6], x[7], x[8], x[9])
    sx, sy, sz = x[20], x[21], x[22]
    g0, g1, g2 = gamma_arm_hat(p, x, thrust)
    torque, _, inner, outer = attitude_law(
        q, qd, (x[10], x[11], x[12]), (g0, g1, g2), p[0:3], p[3:6], p[6:9], p[9:12]
    )
    out[0] = thrust
    out[1], out[2], out[3] = torque[0], torque[1], torque[2]
    out[4], out[5], out[6], out[7] = qd[0], qd[1], qd[2], qd[3]
    out[8], out[9], out[10] = r0, r1, r2
    out[11], out[12], out[13] = g0, g1, g2
    h = x[25]
    if clamped:
        out[14], out[15], out[16] = x[17], x[18], x[19]
    else:
        out[14], out[15], out[16] = x[17] + h * ex, x[18] + h * ey, x[19] + h * ez
    out[17], out[18], out[19] = b3[0], b3[1], b3[2]
    for i in range(3):
        out[20 + i] = 1.0 if inner[i] else 0.0
        out[23 + i] = 1.0 if outer[i] else 0.0
    out[26] = 1.0 if s0 else 0.0
    out[27] = 1.0 if s1 else 0.0
    out[28] = 1.0 if s2 else 0.0
    out[29] = 1.0 if clamped else 0.0
    ma = x[24]
    out[30], out[31], out[32] = sx / ma, sy / ma, sz / ma


