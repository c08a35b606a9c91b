"""Quaternion kernels on 4-tuples ``(w, x, y, z)`` (scalar first, :mod:`quadmanip.quaternion`).

``R(q)`` maps body-frame vectors to the world frame (paper eq. 3). Inputs may be tuples of
floats or float64 arrays; outputs are tuples of floats.
"""

from __future__ import annotations

import math

from . import kernel

__all__ = ["quat_multiply", "quat_rotate", "quat_error",
           "quat_times_rotation"]


@kernel
def quat_multiply(p, q):
    """Hamilton product ``p ⊗ q`` of two ``(w, x, y, z)`` quaternions -> 4-tuple."""
    p0, p1, p2, p3 = p[0], p[1], p[2], p[3]
    q0, q1, q2, q3 = q[0], q[1], q[2], q[3]
    return (
        p0 * q0 - p1 * q1 - p2 * q2 - p3 * q3,
        p0 * q1 + p1 * q0 + p2 * q3 - p3 * q2,
        p0 * q2 - p1 * q3 + p2 * q0 + p3 * q1,
        p0 * q3 + p1 * q2 - p2 * q1 + p3 * q0,
    )


@kernel
def quat_rotate(q, vec):
    """``R(q) vec``: a body-frame 3-vector expressed in the world frame -> 3-tuple."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    vx, vy, vz = vec[0], vec[1], vec[2]
    return (
        (1 - 2 * (y * y + z * z)) * vx + 2 * (x * y - w * z) * vy + 2 * (x * z + w * y) * vz,
        2 * (x * y + w * z) * vx + (1 - 2 * (x * x + z * z)) * vy + 2 * (y * z - w * x) * vz,
        2 * (x * z - w * y) * vx + 2 * (y * z + w * x) * vy + (1 - 2 * (x * x + y * y)) * vz,
    )


@kernel
def quat_error(q, qd):
    """Attitude error ``qe = qd⁻¹ ⊗ q`` (eq. 5) with ``qe0 >= 0`` -> 4-tuple."""
    q0, q1, q2, q3 = q[0], q[1], q[2], q[3]
    d0, d1, d2, d3 = qd[0], qd[1], qd[2], qd[3]
    e0 = d0 * q0 + d1 * q1 + d2 * q2 + d3 * q3
    e1 = d0 * q1 - d1 * q0 - d2 * q3 + d3 * q2
    e2 = d0 * q2 + d1 * q3 - d2 * q0 - d3 * q1
    e3 = d0 * q3 - d1 * q2 + d2 * q1 - d3 * q0
    sign = -1.0 if e0 < 0.0 else 1.0
    return (sign * e0, sign * e1, sign * e2, sign * e3)


@kernel
def quat_times_rotation(q, rotation_vector_rad):
    """``q ⊗ δq`` with ``δq = (cos(β/2), e sin(β/2))`` the rotation by ``β = |θ|`` [rad] about
    ``e = θ / |θ|`` of the rotation vector ``θ`` [rad] given in the body frame of ``q``
    (``δq`` = identity for ``θ = 0``) -> 4-tuple. The attitude a noisy sensor reads
    (:class:`quadmanip.sensors.NoisySensors`, and the engine's
    :func:`quadmanip.engine.paper_step.sense`)."""
    a, b, c = rotation_vector_rad[0], rotation_vector_rad[1], rotation_vector_rad[2]
    angle = math.sqrt(a * a + b * b + c * c)
    if angle > 0.0:
        half = 0.5 * angle
        s = math.sin(half)
        return quat_multiply(q, (math.cos(half), s * (a / angle), s * (b / angle),
                                 s * (c / angle)))
    return quat_multiply(q, (1.0, 0.0, 0.0, 0.0))
