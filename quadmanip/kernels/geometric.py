"""Lee, Leok and McClamroch's geometric laws on SE(3) (CDC 2010), set-point form, on floats:
the laws of :class:`quadmanip.controllers.geometric.GeometricController` (its module
docstring states them), called by it and by the engine's step
(:func:`quadmanip.engine.paper_step.paper_control`).

* :func:`geometric_position`: ``A = −kx ex − kv ev`` [m/s²] (world), clipped per axis to r̄;
* :func:`geometric_thrust`: ``u = m̂T (A + g e3) · R e3`` [N], clamped to ``[u_min, u_max]``;
* :func:`geometric_attitude`: ``M = −kR eR − kΩ Ω + Ω × J Ω − Γ̂arm`` [N·m] (body), clipped
  per axis to the outer levels M_i2, ``eR = ½ (Rdᵀ R − Rᵀ Rd)^∨``;
* :func:`geometric_flight`: one step of the whole flight law in the row layouts of
  :mod:`quadmanip.kernels.flight` (its ``IN`` / ``OUT``), as ``flight_control`` is for eq. (20).

Quaternions are ``(w, x, y, z)``; ``inertia`` is J [kg·m²] about O, base frame, row-major
(9 floats); ``gains`` is ``(kx [1/s²], kv [1/s], kR [N·m/rad], kΩ [N·m·s/rad])``.
"""

from __future__ import annotations

from . import flight as fl
from . import kernel
from .control import desired_attitude_and_thrust, saturate
from .quaternion import quat_error

__all__ = ["geometric_position", "geometric_thrust", "geometric_attitude", "geometric_flight",
           "GEOMETRIC_PARAMS"]

G_KX, G_KV, G_KR, G_KOMEGA, G_INERTIA, G_RBAR = 0, 1, 2, 3, 4, 13
GEOMETRIC_PARAMS = 16
"""``geo`` of :func:`geometric_flight`: the gains (0:4, ``(kx, kv, kR, kΩ)``), J (4:13,
row-major), r̄ [m/s²] per world axis (13:16)."""


@kernel
def geometric_position(kx, kv, rbar_m_s2, error_m, velocity_m_s):
    """``A = clip(−kx e − kv v, ±r̄)`` [m/s²] per world axis, from the position error e [m]
    and velocity v [m/s] (world). Returns ``(accel, saturated)`` (3-tuples)."""
    a0, s0 = saturate(-kx * error_m[0] - kv * velocity_m_s[0], rbar_m_s2[0])
    a1, s1 = saturate(-kx * error_m[1] - kv * velocity_m_s[1], rbar_m_s2[1])
    a2, s2 = saturate(-kx * error_m[2] - kv * velocity_m_s[2], rbar_m_s2[2])
    return (a0, a1, a2), (s0, s1, s2)


@kernel
def geometric_thrust(accel_m_s2, mass_hat_kg, quat_wxyz, gravity_m_s2, thrust_min_N,
                     thrust_max_N):
    """The thrust ``u`` [N]: the projection of ``f = m̂T (A + g e3)`` (world) on the body's
    z axis ``R e3``, clamped to ``[thrust_min_N, thrust_max_N]``; ``accel_m_s2`` is A with
    any feed-forward (world). Returns ``(u, clamped)``."""
    w, x, y, z = quat_wxyz[0], quat_wxyz[1], quat_wxyz[2], quat_wxyz[3]
    fx = mass_hat_kg * accel_m_s2[0]
    fy = mass_hat_kg * accel_m_s2[1]
    fz = mass_hat_kg * (accel_m_s2[2] + gravity_m_s2)
    projected = fx * (2 * (x * z + w * y)) + fy * (2 * (y * z - w * x)) + fz * (
        1 - 2 * (x * x + y * y))
    u = min(max(projected, thrust_min_N), thrust_max_N)
    return u, u != projected


@kernel
def _rotation(q):
    """``R(q)`` row-major (9-tuple), body to world (paper eq. 3)."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    return (
        1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
        2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
        2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
    )


@kernel
def _transpose_product(a, b, i, j):
    """``(aᵀ b)[i, j]`` of two row-major 3×3 matrices."""
    return a[i] * b[j] + a[3 + i] * b[3 + j] + a[6 + i] * b[6 + j]


@kernel
def geometric_attitude(quat_wxyz, quat_desired_wxyz, rate_body_rad_s, gamma_arm_hat_Nm,
                       inertia, kR, kOmega, outer_limit_Nm):
    """``M = −kR eR − kΩ Ω + Ω × J Ω − Γ̂arm`` [N·m] (body frame), clipped per axis to
    ``±outer_limit_Nm`` (the set-point form ``Ωd = 0``; module docstring). Returns
    ``(torque, qe, outer_saturated)``: 3-tuple, the error ``qd⁻¹ ⊗ q`` (``qe0 >= 0``) and
    per axis whether the clip acted."""
    r, rd = _rotation(quat_wxyz), _rotation(quat_desired_wxyz)
    # eR = ½ (Rdᵀ R − Rᵀ Rd)^∨ = ½ (m21 − m12, m02 − m20, m10 − m01), m = Rdᵀ R
    e0 = 0.5 * (_transpose_product(rd, r, 2, 1) - _transpose_product(r, rd, 2, 1))
    e1 = 0.5 * (_transpose_product(rd, r, 0, 2) - _transpose_product(r, rd, 0, 2))
    e2 = 0.5 * (_transpose_product(rd, r, 1, 0) - _transpose_product(r, rd, 1, 0))
    w0, w1, w2 = rate_body_rad_s[0], rate_body_rad_s[1], rate_body_rad_s[2]
    j = inertia
    h0 = j[0] * w0 + j[1] * w1 + j[2] * w2  # J Ω
    h1 = j[3] * w0 + j[4] * w1 + j[5] * w2
    h2 = j[6] * w0 + j[7] * w1 + j[8] * w2
    gh, lim = gamma_arm_hat_Nm, outer_limit_Nm
    t0, s0 = saturate(-kR * e0 - kOmega * w0 + (w1 * h2 - w2 * h1) - gh[0], lim[0])
    t1, s1 = saturate(-kR * e1 - kOmega * w1 + (w2 * h0 - w0 * h2) - gh[1], lim[1])
    t2, s2 = saturate(-kR * e2 - kOmega * w2 + (w0 * h1 - w1 * h0) - gh[2], lim[2])
    return (t0, t1, t2), quat_error(quat_wxyz, quat_desired_wxyz), (s0, s1, s2)


@kernel
def geometric_flight(params, geo, inp, out):
    """One step of the geometric flight law (``GeometricController.compute`` with
    ``ComposedController``'s feed-forward slots); writes ``out``.

    ``params``: :func:`quadmanip.kernels.flight.flight_params` (read: the outer levels M_i2,
    the thrust range, g, the Γarm form and feed-forward switch); ``geo``: see
    :data:`GEOMETRIC_PARAMS`; ``inp`` and ``out`` in the layouts of
    :mod:`quadmanip.kernels.flight`. Γ̂arm is taken at the projected thrust u; the integral
    ∫e (unused by the law) advances while u is not clamped, as the composed controller's."""
    p, x = params, inp
    v, a, r = fl.I_VELOCITY, fl.I_ACCEL_FF, G_RBAR
    error = fl._position_error(x)
    accel, sat = geometric_position(geo[G_KX], geo[G_KV], (geo[r], geo[r + 1], geo[r + 2]),
                                    error, (x[v], x[v + 1], x[v + 2]))
    r0, r1, r2 = accel[0] + x[a], accel[1] + x[a + 1], accel[2] + x[a + 2]
    mass, u_max, u_min, g = x[fl.I_MASS], p[fl.P_THRUST_MAX], p[fl.P_THRUST_MIN], p[fl.P_GRAVITY]
    _, qd, b3, _ = desired_attitude_and_thrust((r0, r1, r2), x[fl.I_YAW_DESIRED], mass, u_max, g,
                                               u_min)
    i = fl.I_QUAT
    q = (x[i], x[i + 1], x[i + 2], x[i + 3])
    thrust, clamped = geometric_thrust((r0, r1, r2), mass, q, g, u_min, u_max)
    g0, g1, g2 = fl.gamma_arm_hat(p, x, thrust)
    w, j, m = fl.I_RATE, G_INERTIA, fl.P_OUTER_LIMIT
    torque, _, outer = geometric_attitude(q, qd, (x[w], x[w + 1], x[w + 2]), (g0, g1, g2),
                                          geo[j:j + 9], geo[G_KR], geo[G_KOMEGA], p[m:m + 3])
    no_inner = (False, False, False)  # this law has no inner saturation
    fl.write_flight_output(out, x, error, thrust, torque, qd, (r0, r1, r2), (g0, g1, g2), b3,
                           clamped, no_inner, outer, sat)
