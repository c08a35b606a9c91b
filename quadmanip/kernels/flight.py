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
    "write_flight_output",
    "gamma_arm_hat",
]

# Offsets in ``params`` (the kernels index with these names; numba reads them as constants).
P_LAMBDA, P_RHO, P_INNER_LIMIT, P_OUTER_LIMIT, P_POSITION = 0, 3, 6, 9, 12
P_THRUST_MAX, P_THRUST_MIN, P_GRAVITY, P_PIVOT_FORM, P_FEEDFORWARD = 30, 31, 32, 33, 34
FLIGHT_PARAMS = 35
"""``params``: λ (0:3), ρ (3:6), M_i1 (6:9), M_i2 (9:12) [attitude gains]; per axis x, y, z the
position coefficients ``(a1, a2, a3, ς, c_int, c_err)`` (12:30); thrust_max_N (30),
thrust_min_N (31), gravity_m_s2 (32), Γarm form (33: 0 free flight, 1 pivot), Γ̂arm
feed-forward (34: 1 on, 0 off)."""

PARAM = {"position_coeffs": P_POSITION, "thrust_max_N": P_THRUST_MAX,
         "thrust_min_N": P_THRUST_MIN, "gravity_m_s2": P_GRAVITY}
"""Where the position coefficients (three axes of six) and the scalars lie in ``params``."""

# Offsets in ``inp`` (see IN).
I_POSITION, I_VELOCITY, I_QUAT, I_RATE = 0, 3, 6, 10
I_POSITION_DESIRED, I_YAW_DESIRED, I_INTEGRAL = 13, 16, 17
I_FIRST_MOMENT, I_MASS, I_ARM_MASS, I_DT = 20, 23, 24, 25
I_ACCEL_FF, I_TORQUE_FF, I_BIAS = 26, 29, 32

IN = {
    "position_world_m": slice(I_POSITION, I_POSITION + 3),
    "velocity_world_m_s": slice(I_VELOCITY, I_VELOCITY + 3),
    "quat_wxyz": slice(I_QUAT, I_QUAT + 4),
    "rate_body_rad_s": slice(I_RATE, I_RATE + 3),
    "position_desired_world_m": slice(I_POSITION_DESIRED, I_POSITION_DESIRED + 3),
    "yaw_desired_rad": I_YAW_DESIRED,
    "position_integral_m_s": slice(I_INTEGRAL, I_INTEGRAL + 3),
    "first_moment_hat_kg_m": slice(I_FIRST_MOMENT, I_FIRST_MOMENT + 3),
    "mass_hat_kg": I_MASS,
    "arm_mass_hat_kg": I_ARM_MASS,
    "dt_s": I_DT,
    "accel_ff_m_s2": slice(I_ACCEL_FF, I_ACCEL_FF + 3),
    "torque_ff_body_Nm": slice(I_TORQUE_FF, I_TORQUE_FF + 3),
    "torque_bias_hat_Nm": slice(I_BIAS, I_BIAS + 3),
}
"""Where each input lives in ``inp`` (measurement, reference, controller state, Ŝ in the base
frame, m̂T, m̂a, the step; then what a composed controller feeds forward, zeros for the
paper's: an acceleration [m/s²] (world) added to the position law's output, a torque [N·m]
(the arm's reaction) and an estimated torque bias [N·m] (an observer's d̂), both added to
Γ̂arm in that order, base frame)."""
FLIGHT_INPUTS = 35

# Offsets in ``out`` (see OUT).
O_THRUST, O_TORQUE, O_QUAT_DESIRED, O_ACCEL, O_GAMMA_ARM = 0, 1, 4, 8, 11
O_INTEGRAL_NEXT, O_THRUST_DIRECTION, O_INNER_SATURATED, O_OUTER_SATURATED = 14, 17, 20, 23
O_POSITION_SATURATED, O_THRUST_CLAMPED, O_COM_OFFSET = 26, 29, 30

OUT = {
    "thrust_N": O_THRUST,
    "torque_body_Nm": slice(O_TORQUE, O_TORQUE + 3),
    "quat_desired_wxyz": slice(O_QUAT_DESIRED, O_QUAT_DESIRED + 4),
    "accel_m_s2": slice(O_ACCEL, O_ACCEL + 3),
    "gamma_arm_hat_Nm": slice(O_GAMMA_ARM, O_GAMMA_ARM + 3),
    "position_integral_next_m_s": slice(O_INTEGRAL_NEXT, O_INTEGRAL_NEXT + 3),
    "thrust_direction_world": slice(O_THRUST_DIRECTION, O_THRUST_DIRECTION + 3),
    "attitude_inner_saturated": slice(O_INNER_SATURATED, O_INNER_SATURATED + 3),
    "attitude_outer_saturated": slice(O_OUTER_SATURATED, O_OUTER_SATURATED + 3),
    "position_saturated": slice(O_POSITION_SATURATED, O_POSITION_SATURATED + 3),
    "thrust_clamped": O_THRUST_CLAMPED,
    "com_offset_hat_m": slice(O_COM_OFFSET, O_COM_OFFSET + 3),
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
    s = I_FIRST_MOMENT
    sx, sy, sz = x[s], x[s + 1], x[s + 2]
    if p[P_FEEDFORWARD] == 0.0:
        g0, g1, g2 = 0.0, 0.0, 0.0
    elif p[P_PIVOT_FORM] == 0.0:  # free flight: -(u/mT) S × e3
        k = -(thrust_N / x[I_MASS])
        g0, g1, g2 = k * sy, k * -sx, k * 0.0
    else:  # pivot: -g S × (Rᵀ e3)
        w, qx, qy, qz = x[I_QUAT], x[I_QUAT + 1], x[I_QUAT + 2], x[I_QUAT + 3]
        dx, dy, dz = 2 * (qx * qz - w * qy), 2 * (qy * qz + w * qx), 1 - 2 * (qx * qx + qy * qy)
        g = -p[P_GRAVITY]
        g0, g1, g2 = g * (sy * dz - sz * dy), g * (sz * dx - sx * dz), g * (sx * dy - sy * dx)
    f, b = I_TORQUE_FF, I_BIAS
    return (g0 + x[f]) + x[b], (g1 + x[f + 1]) + x[b + 1], (g2 + x[f + 2]) + x[b + 2]


@kernel
def flight_control(params, inp, out):
    """One step of the flight controller; writes ``out`` (see :data:`OUT`).

    Same law and order of operations as ``FlightController.compute_from_measurement`` and
    ``ComposedController.compute`` (the feed-forward inputs): the integral is held while the
    thrust is clamped; the recorded acceleration and Γ̂arm include the feed-forward.
    """
    p, x = params, inp
    ex, ey, ez = _position_error(x)
    v, i, c = I_VELOCITY, I_INTEGRAL, P_POSITION
    r0, s0 = _position_axis(p[c:c + 6], x[i], ex, x[v])
    r1, s1 = _position_axis(p[c + 6:c + 12], x[i + 1], ey, x[v + 1])
    r2, s2 = _position_axis(p[c + 12:c + 18], x[i + 2], ez, x[v + 2])
    a = I_ACCEL_FF
    r0, r1, r2 = r0 + x[a], r1 + x[a + 1], r2 + x[a + 2]
    thrust, qd, b3, clamped = desired_attitude_and_thrust(
        (r0, r1, r2), x[I_YAW_DESIRED], x[I_MASS], p[P_THRUST_MAX], p[P_GRAVITY], p[P_THRUST_MIN]
    )
    q = (x[I_QUAT], x[I_QUAT + 1], x[I_QUAT + 2], x[I_QUAT + 3])
    rate = (x[I_RATE], x[I_RATE + 1], x[I_RATE + 2])
    g0, g1, g2 = gamma_arm_hat(p, x, thrust)
    torque, _, inner, outer = attitude_law(
        q, qd, rate, (g0, g1, g2), p[P_LAMBDA:P_LAMBDA + 3], p[P_RHO:P_RHO + 3],
        p[P_INNER_LIMIT:P_INNER_LIMIT + 3], p[P_OUTER_LIMIT:P_OUTER_LIMIT + 3]
    )
    write_flight_output(out, x, (ex, ey, ez), thrust, torque, qd, (r0, r1, r2), (g0, g1, g2),
                        b3, clamped, inner, outer, (s0, s1, s2))


@kernel
def _position_error(inp):
    """``e = position − position_desired`` [m] (world, 3-tuple) of ``inp``."""
    x, a, b = inp, I_POSITION, I_POSITION_DESIRED
    return x[a] - x[b], x[a + 1] - x[b + 1], x[a + 2] - x[b + 2]


@kernel
def write_flight_output(out, inp, error_m, thrust_N, torque_body_Nm, quat_desired_wxyz,
                        accel_m_s2, gamma_arm_hat_Nm, thrust_direction_world, thrust_clamped,
                        inner_saturated, outer_saturated, position_saturated):
    """Write one flight-law step into ``out`` (layout :data:`OUT`, flags as 0.0 / 1.0), the
    one packing of every flight law (:func:`flight_control`, the geometric law of
    :mod:`quadmanip.kernels.geometric`). Also computed here, from ``inp`` (layout :data:`IN`)
    and the law's position error ``error_m`` [m] (world): the next position integral ∫e
    [m·s] (held while the thrust is clamped, else ``∫e + dt e``) and the CoM offset estimate
    ``Ŝ / m̂a`` [m] (base frame)."""
    x = inp
    out[O_THRUST] = thrust_N
    ex, ey, ez = error_m[0], error_m[1], error_m[2]
    h, n = x[I_DT], I_INTEGRAL
    ma = x[I_ARM_MASS]
    for i in range(3):
        out[O_TORQUE + i] = torque_body_Nm[i]
        out[O_ACCEL + i] = accel_m_s2[i]
        out[O_GAMMA_ARM + i] = gamma_arm_hat_Nm[i]
        out[O_THRUST_DIRECTION + i] = thrust_direction_world[i]
        out[O_INNER_SATURATED + i] = 1.0 if inner_saturated[i] else 0.0
        out[O_OUTER_SATURATED + i] = 1.0 if outer_saturated[i] else 0.0
        out[O_POSITION_SATURATED + i] = 1.0 if position_saturated[i] else 0.0
        out[O_COM_OFFSET + i] = x[I_FIRST_MOMENT + i] / ma
    for i in range(4):
        out[O_QUAT_DESIRED + i] = quat_desired_wxyz[i]
    if thrust_clamped:  # the integral is held
        for i in range(3):
            out[O_INTEGRAL_NEXT + i] = x[n + i]
    else:
        out[O_INTEGRAL_NEXT] = x[n] + h * ex
        out[O_INTEGRAL_NEXT + 1] = x[n + 1] + h * ey
        out[O_INTEGRAL_NEXT + 2] = x[n + 2] + h * ez
    out[O_THRUST_CLAMPED] = 1.0 if thrust_clamped else 0.0


