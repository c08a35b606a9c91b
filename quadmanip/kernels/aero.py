"""Aerodynamic wrench on the base in still air (the one copy of the law; :class:`Aerodynamics`).

:func:`aero_wrench` adds to a generalized force ``tau`` (base part, body frame) the rotor
drag (H-force and blade flapping) of each rotor at its hub, the yaw drag and the quadratic
drag of the body, from the stage's base velocity ``v`` (LOCAL twist) and the rotor speeds
held over the step. Coefficients (see :class:`quadmanip.scenario.Aerodynamics` for their
meaning, units and literature values) are packed as :data:`AERO_SIZE` floats by
:func:`aero_coefficients`.
"""

from __future__ import annotations

from . import kernel

__all__ = ["AERO_SIZE", "aero_coefficients", "aero_weights", "aero_wrench"]

AERO_SIZE = 6
"""``(c_H [N·s²/(m·rad)], c_yaw [N·m·s/rad], c_x, c_y, c_z [N·s²/m²], d [m])``: rotor drag,
yaw drag, body drag per body axis, rotor arm (hub j at ``d`` times
:data:`quadmanip.rotors.ROTOR_POSITIONS_UNIT` row j)."""


def aero_coefficients(aero, arm_length_m: float) -> list[float]:
    """The :data:`AERO_SIZE` packed coefficients of an
    :class:`~quadmanip.scenario.Aerodynamics` (``None``: zeros, no air)."""
    if aero is None:
        return [0.0, 0.0, 0.0, 0.0, 0.0, float(arm_length_m)]
    cx, cy, cz = aero.body_drag_N_s2_per_m2
    return [float(aero.rotor_drag_N_s2_per_m_rad), float(aero.yaw_drag_N_m_s_per_rad),
            float(cx), float(cy), float(cz), float(arm_length_m)]


@kernel
def aero_weights(speed_rad_s, thrust_factor, out):
    """``out[j] = thrust_factor[j] |s_j|`` [rad/s]: how much rotor j drags (a lost rotor, 0)."""
    for j in range(4):
        out[j] = thrust_factor[j] * abs(speed_rad_s[j])


@kernel
def aero_wrench(v, root_dim, coeffs, weights, tau_out):
    """Add the aerodynamic wrench at the base velocity ``v`` to ``tau_out`` (body frame).

    ``v``: the generalized velocity (free flyer, ``root_dim`` 6: linear then angular LOCAL
    velocity; pivot, 3: angular only, the base does not translate); ``coeffs``: the
    :data:`AERO_SIZE` coefficients; ``weights``: :func:`aero_weights` of the rotors.
    Rotor j at its hub ``r_j`` (in the rotor plane) feels ``-c_H w_j (v + ω × r_j)`` in
    that plane, with its moment about O; the body feels ``-c_yaw ω_z`` and
    ``-c_i |v_i| v_i`` per axis. Nothing is added when every coefficient is 0.
    """
    c_h, c_yaw, cx, cy, cz, d = coeffs[0], coeffs[1], coeffs[2], coeffs[3], coeffs[4], coeffs[5]
    if c_h == 0.0 and c_yaw == 0.0 and cx == 0.0 and cy == 0.0 and cz == 0.0:
        return
    if root_dim == 6:
        vx, vy, vz = v[0], v[1], v[2]
        wz = v[5]
        ang0 = 3
    else:
        vx, vy, vz = 0.0, 0.0, 0.0
        wz = v[2]
        ang0 = 0
    fx, fy, tz = 0.0, 0.0, 0.0
    if c_h != 0.0:
        # hubs at (-d, 0), (0, d), (d, 0), (0, -d): rotors 1..4 (quadmanip.rotors)
        for j in range(4):
            if j == 0:
                rx, ry = -d, 0.0
            elif j == 1:
                rx, ry = 0.0, d
            elif j == 2:
                rx, ry = d, 0.0
            else:
                rx, ry = 0.0, -d
            g = c_h * weights[j]
            hx = -g * (vx - wz * ry)
            hy = -g * (vy + wz * rx)
            fx += hx
            fy += hy
            tz += rx * hy - ry * hx
    tz -= c_yaw * wz
    if root_dim == 6:
        tau_out[0] += fx - cx * abs(vx) * vx
        tau_out[1] += fy - cy * abs(vy) * vy
        tau_out[2] += -cz * abs(vz) * vz
    tau_out[ang0 + 2] += tz
