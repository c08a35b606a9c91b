"""Quaternion conventions of quadmanip. This module is the one place that owns them.

* Order: **scalar first**, ``quat_wxyz = (w, x, y, z)`` = ``(q0, qv)`` as in the paper.
* ``rotation_matrix(q)`` maps body-frame vectors to the world frame (paper eq. 3):
  ``R(q) = I + 2 q0 [qv×] + 2 [qv×]²``.
* Kinematics ``q̇ = ½ q ⊗ (0, w)`` with ``w`` the angular velocity in the body frame (eq. 4).
* Pinocchio stores the free-flyer quaternion as ``(x, y, z, w)``: convert only with
  :func:`wxyz_from_pinocchio_xyzw` / :func:`pinocchio_xyzw_from_wxyz`.

All functions broadcast over leading axes: a ``(..., 4)`` array of quaternions gives a
``(..., 3, 3)`` array of matrices, and so on, so controllers can run over a batch.
"""

from __future__ import annotations

import numpy as np

from .errors import StateError

__all__ = [
    "IDENTITY_WXYZ",
    "wxyz_from_pinocchio_xyzw",
    "pinocchio_xyzw_from_wxyz",
    "multiply",
    "conjugate",
    "rotation_matrix",
    "from_rotation_matrix",
    "from_axis_angle",
    "error_quaternion",
    "positive_hemisphere",
    "euler_zyx_from_quaternion",
    "check_unit",
    "UNIT_NORM_TOLERANCE",
]

IDENTITY_WXYZ = np.array([1.0, 0.0, 0.0, 0.0])
UNIT_NORM_TOLERANCE = 1e-6
"""Largest accepted | |q| - 1 | for a quaternion given by a user [-]."""


def wxyz_from_pinocchio_xyzw(quat_xyzw: np.ndarray) -> np.ndarray:
    """Convert Pinocchio's ``(x, y, z, w)`` storage to quadmanip's ``(w, x, y, z)``."""
    quat_xyzw = np.asarray(quat_xyzw, dtype=float)
    return np.concatenate([quat_xyzw[..., 3:4], quat_xyzw[..., 0:3]], axis=-1)


def pinocchio_xyzw_from_wxyz(quat_wxyz: np.ndarray) -> np.ndarray:
    """Convert quadmanip's ``(w, x, y, z)`` to Pinocchio's ``(x, y, z, w)`` storage."""
    quat_wxyz = np.asarray(quat_wxyz, dtype=float)
    return np.concatenate([quat_wxyz[..., 1:4], quat_wxyz[..., 0:1]], axis=-1)


def check_unit(quat_wxyz: np.ndarray, name: str = "quaternion") -> np.ndarray:
    """Return ``quat_wxyz`` as a float array, or raise :class:`StateError` if it is not unit.

    Accepted: finite values with | |q| - 1 | <= ``UNIT_NORM_TOLERANCE``, order ``(w, x, y, z)``.
    """
    q = np.asarray(quat_wxyz, dtype=float)
    if q.shape[-1:] != (4,):
        raise StateError(f"{name} must have 4 components (w, x, y, z); got shape {q.shape}")
    if not np.all(np.isfinite(q)):
        raise StateError(f"{name} must be finite; got {q.tolist()}")
    norm = np.linalg.norm(q, axis=-1)
    if np.any(np.abs(norm - 1.0) > UNIT_NORM_TOLERANCE):
        raise StateError(
            f"{name} must be a unit quaternion (w, x, y, z) with | |q| - 1 | <= "
            f"{UNIT_NORM_TOLERANCE:g}; got {q.tolist()} with norm {np.round(norm, 9).tolist()}"
        )
    return q


def multiply(p_wxyz: np.ndarray, q_wxyz: np.ndarray) -> np.ndarray:
    """Hamilton product ``p ⊗ q`` (scalar first)."""
    p = np.asarray(p_wxyz, dtype=float)
    q = np.asarray(q_wxyz, dtype=float)
    p0, p1, p2, p3 = p[..., 0], p[..., 1], p[..., 2], p[..., 3]
    q0, q1, q2, q3 = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack(
        [
            p0 * q0 - p1 * q1 - p2 * q2 - p3 * q3,
            p0 * q1 + p1 * q0 + p2 * q3 - p3 * q2,
            p0 * q2 - p1 * q3 + p2 * q0 + p3 * q1,
            p0 * q3 + p1 * q2 - p2 * q1 + p3 * q0,
        ],
        axis=-1,
    )


def conjugate(q_wxyz: np.ndarray) -> np.ndarray:
    """``q⁻¹ = (q0, -qv)`` for a unit quaternion."""
    q = np.array(q_wxyz, dtype=float, copy=True)
    q[..., 1:] *= -1.0
    return q


def rotation_matrix(q_wxyz: np.ndarray) -> np.ndarray:
    """Body-to-world rotation ``R(q) = I + 2 q0 [qv×] + 2 [qv×]²`` (paper eq. 3)."""
    q = np.asarray(q_wxyz, dtype=float)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    r = np.empty(q.shape[:-1] + (3, 3))
    r[..., 0, 0] = 1 - 2 * (y * y + z * z)
    r[..., 0, 1] = 2 * (x * y - w * z)
    r[..., 0, 2] = 2 * (x * z + w * y)
    r[..., 1, 0] = 2 * (x * y + w * z)
    r[..., 1, 1] = 1 - 2 * (x * x + z * z)
    r[..., 1, 2] = 2 * (y * z - w * x)
    r[..., 2, 0] = 2 * (x * z - w * y)
    r[..., 2, 1] = 2 * (y * z + w * x)
    r[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return r


def from_rotation_matrix(rot: np.ndarray) -> np.ndarray:
    """Unit quaternion ``(w, x, y, z)`` with ``w >= 0`` of a rotation matrix (Shepperd's method)."""
    rot = np.asarray(rot, dtype=float)
    batch = rot.shape[:-2]
    m = rot.reshape(-1, 3, 3)
    out = np.empty((m.shape[0], 4))
    tr = m[:, 0, 0] + m[:, 1, 1] + m[:, 2, 2]
    diag = np.stack([tr, m[:, 0, 0], m[:, 1, 1], m[:, 2, 2]], axis=-1)
    k = np.argmax(diag, axis=-1)
    for i in range(m.shape[0]):
        a = m[i]
        if k[i] == 0:
            s = 2.0 * np.sqrt(1.0 + tr[i])
            out[i] = [
                0.25 * s,
                (a[2, 1] - a[1, 2]) / s,
                (a[0, 2] - a[2, 0]) / s,
                (a[1, 0] - a[0, 1]) / s,
            ]
        elif k[i] == 1:
            s = 2.0 * np.sqrt(1.0 + a[0, 0] - a[1, 1] - a[2, 2])
            out[i] = [
                (a[2, 1] - a[1, 2]) / s,
                0.25 * s,
                (a[0, 1] + a[1, 0]) / s,
                (a[0, 2] + a[2, 0]) / s,
            ]
        elif k[i] == 2:
            s = 2.0 * np.sqrt(1.0 + a[1, 1] - a[0, 0] - a[2, 2])
            out[i] = [
                (a[0, 2] - a[2, 0]) / s,
                (a[0, 1] + a[1, 0]) / s,
                0.25 * s,
                (a[1, 2] + a[2, 1]) / s,
            ]
        else:
            s = 2.0 * np.sqrt(1.0 + a[2, 2] - a[0, 0] - a[1, 1])
            out[i] = [
                (a[1, 0] - a[0, 1]) / s,
                (a[0, 2] + a[2, 0]) / s,
                (a[1, 2] + a[2, 1]) / s,
                0.25 * s,
            ]
    out = positive_hemisphere(out)
    out /= np.linalg.norm(out, axis=-1, keepdims=True)
    return out.reshape(batch + (4,))


def from_axis_angle(axis: np.ndarray, angle_rad: np.ndarray | float) -> np.ndarray:
    """Quaternion ``(cos(β/2), e sin(β/2))``: rotation by ``angle_rad`` about ``axis`` (eq. 2)."""
    axis = np.asarray(axis, dtype=float)
    axis = axis / np.linalg.norm(axis, axis=-1, keepdims=True)
    half = 0.5 * np.asarray(angle_rad, dtype=float)[..., None]
    return np.concatenate([np.cos(half), np.sin(half) * axis], axis=-1)


def positive_hemisphere(q_wxyz: np.ndarray) -> np.ndarray:
    """Return ``q`` or ``-q`` so that the scalar part is ``>= 0`` (same attitude)."""
    q = np.asarray(q_wxyz, dtype=float)
    sign = np.where(q[..., :1] < 0.0, -1.0, 1.0)
    return q * sign


def error_quaternion(q_wxyz: np.ndarray, qd_wxyz: np.ndarray) -> np.ndarray:
    """Attitude error ``qe = qd⁻¹ ⊗ q`` (eq. 5), sign chosen so that ``qe0 >= 0``.

    Taking the positive hemisphere avoids unwinding: ``(-1, 0)`` is an equilibrium of eq. 20.
    """
    return positive_hemisphere(multiply(conjugate(qd_wxyz), q_wxyz))


def euler_zyx_from_quaternion(q_wxyz: np.ndarray) -> np.ndarray:
    """Roll, pitch, yaw [rad] of ``R = Rz(yaw) Ry(pitch) Rx(roll)``. For plots only (eq. 35)."""
    r = rotation_matrix(q_wxyz)
    roll = np.arctan2(r[..., 2, 1], r[..., 2, 2])
    pitch = np.arcsin(np.clip(-r[..., 2, 0], -1.0, 1.0))
    yaw = np.arctan2(r[..., 1, 0], r[..., 0, 0])
    return np.stack([roll, pitch, yaw], axis=-1)
