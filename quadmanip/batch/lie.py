"""The free flyer's Lie-group operations, vectorised over a leading batch axis (numpy).

Everything here follows Pinocchio's conventions so that a batch of N states gives, row by
row, what Pinocchio's per-state functions give:

* a tangent vector (twist) of SE(3) is ``ξ = (v, w)``: linear part first, then angular, in the
  LOCAL frame (as in Pinocchio's ``v`` of a free flyer) [m, rad] (or [m/s, rad/s] per second);
* a free flyer's configuration is ``(p, quat_xyzw)``: position in the world [m] and Pinocchio's
  ``(x, y, z, w)`` quaternion, body to world; the joints after the root are revolute and
  integrate by addition.

Functions (``...`` is the batch shape):

* :func:`hat` ``(..., 3) -> (..., 3, 3)``; :func:`exp3` / :func:`log3` on SO(3);
* :func:`exp6` ``(..., 6) -> (R, p)`` and :func:`log6` ``(R, p) -> (..., 6)`` on SE(3);
* :func:`jlog6` ``(R, p) -> (..., 6, 6)``: Pinocchio's ``Jlog6``, and :func:`dexp6_inv`
  ``(..., 6) -> (..., 6, 6)``, the same matrix as a function of the tangent vector
  (``dexp6_inv(ξ) = Jlog6(exp6(ξ))``: the inverse of the right Jacobian of ``exp6``);
  :func:`dexp6_inv_apply` applies it to vectors without forming the matrix;
* :func:`integrate` ``(q (..., nq), v (..., nv)) -> (..., nq)``: ``pin.integrate`` of a model
  whose root is a free flyer followed by revolute joints.

The coefficients that cancel for small angles (``(1 - cos φ)/φ²`` and the like) switch to
their Taylor series below :data:`SERIES_BELOW_RAD`, so the results are accurate to round-off at
every angle (Pinocchio's ``Jlog6`` is not, between about 1.2e-4 and 3e-3 rad: up to ~1e-8).
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "SERIES_BELOW_RAD",
    "hat",
    "exp3",
    "log3",
    "exp6",
    "log6",
    "dexp6_inv",
    "dexp6_inv_apply",
    "jlog6",
    "quat_xyzw_multiply",
    "quat_xyzw_exp",
    "rotation_from_quat_xyzw",
    "integrate",
]

SERIES_BELOW_RAD = 0.1
"""Rotation angle [rad] below which the angle-dependent coefficients use Taylor series."""


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product over the last axis (faster than ``np.cross`` for small batches)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.einsum("...i,...i->...", a, b)


def hat(w: np.ndarray) -> np.ndarray:
    """Skew matrices ``[w×]`` (..., 3, 3) of vectors (..., 3)."""
    w = np.asarray(w, dtype=float)
    out = np.zeros(w.shape + (3,))
    out[..., 0, 1], out[..., 0, 2] = -w[..., 2], w[..., 1]
    out[..., 1, 0], out[..., 1, 2] = w[..., 2], -w[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -w[..., 1], w[..., 0]
    return out


def _series(phi2: np.ndarray, coeffs: tuple[float, ...]) -> np.ndarray:
    """``Σ coeffs[k] φ^(2k)`` (Horner in φ²)."""
    out = np.full_like(phi2, coeffs[-1])
    for c in coeffs[-2::-1]:
        out = out * phi2 + c
    return out


def _switch(phi: np.ndarray, series, closed) -> np.ndarray:
    """``series(φ²)`` where ``φ < SERIES_BELOW_RAD``, ``closed(φ)`` elsewhere (no warnings)."""
    small = phi < SERIES_BELOW_RAD
    out = series(phi * phi)
    if not small.all():
        big = ~small
        out = np.array(out, copy=True)
        out[big] = closed(phi[big])
    return out


# Taylor coefficients (in φ²) of the angle functions used below.
_A = tuple((-1) ** k / float(np.prod(np.arange(1, 2 * k + 3))) for k in range(7))  # (1-cos)/φ²
_B = tuple((-1) ** k / float(np.prod(np.arange(1, 2 * k + 4))) for k in range(7))  # (φ-sin)/φ³
_C = (1.0 / 12.0, 1.0 / 720.0, 1.0 / 30240.0, 1.0 / 1209600.0, 1.0 / 47900160.0)
_D = (1.0 / 360.0, 1.0 / 7560.0, 1.0 / 201600.0, 1.0 / 5987520.0)


def _coeff_a(phi: np.ndarray) -> np.ndarray:
    """``(1 - cos φ) / φ²``."""
    return _switch(phi, lambda p2: _series(p2, _A), lambda p: (1.0 - np.cos(p)) / (p * p))


def _coeff_b(phi: np.ndarray) -> np.ndarray:
    """``(φ - sin φ) / φ³``."""
    return _switch(phi, lambda p2: _series(p2, _B), lambda p: (p - np.sin(p)) / (p * p * p))


def _coeff_c(phi: np.ndarray) -> np.ndarray:
    """``c(φ) = 1/φ² - (1 + cos φ) / (2 φ sin φ)``: ``Jr⁻¹ = I + ½[w×] + c [w×]²`` on SO(3)."""

    def closed(p):
        return 1.0 / (p * p) - (1.0 + np.cos(p)) / (2.0 * p * np.sin(p))

    return _switch(phi, lambda p2: _series(p2, _C), closed)


def _coeff_d(phi: np.ndarray) -> np.ndarray:
    """``c'(φ) / φ`` (the derivative of :func:`_coeff_c` divided by φ)."""

    def closed(p):
        half = 0.5 * p
        return (
            -2.0 / p**4
            + 1.0 / (2.0 * p**3 * np.tan(half))
            + 1.0 / (4.0 * p * p * np.sin(half) ** 2)
        )

    return _switch(phi, lambda p2: _series(p2, _D), closed)


# ----------------------------------------------------------------------------------- SO(3)
def exp3(w: np.ndarray) -> np.ndarray:
    """Rotation matrices ``exp([w×])`` (..., 3, 3) of rotation vectors ``w`` (..., 3) [rad]."""
    w = np.asarray(w, dtype=float)
    phi = np.linalg.norm(w, axis=-1)
    k = hat(w)
    sin_c = np.sinc(phi / np.pi)  # sin φ / φ
    a = _coeff_a(phi)
    return np.eye(3) + sin_c[..., None, None] * k + a[..., None, None] * (k @ k)


def log3(rot: np.ndarray) -> np.ndarray:
    """Rotation vectors (..., 3) [rad], angle in [0, π], of rotation matrices (..., 3, 3).

    Through the quaternion of the matrix (accurate at every angle, also near π)."""
    from ..quaternion import from_rotation_matrix

    quat = from_rotation_matrix(rot)  # (w, x, y, z), w >= 0
    s = np.linalg.norm(quat[..., 1:], axis=-1)
    angle = 2.0 * np.arctan2(s, quat[..., 0])
    # angle / s = 2 / (sinc(angle / 2π) cos(angle / 2)) ... written to stay exact at s -> 0:
    scale = np.where(s > 0.0, angle / np.where(s > 0.0, s, 1.0), 2.0 / quat[..., 0])
    return scale[..., None] * quat[..., 1:]


# ----------------------------------------------------------------------------------- SE(3)
def exp6(xi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(R, p)`` (..., 3, 3), (..., 3) of twists ``ξ = (v, w)`` (..., 6) (Pinocchio's exp6)."""
    xi = np.asarray(xi, dtype=float)
    v, w = xi[..., :3], xi[..., 3:]
    phi = np.linalg.norm(w, axis=-1)
    rot = exp3(w)
    wxv = _cross(w, v)
    p = v + _coeff_a(phi)[..., None] * wxv + _coeff_b(phi)[..., None] * _cross(w, wxv)
    return rot, p


def log6(rot: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Twists ``ξ = (v, w)`` (..., 6) with ``exp6(ξ) = (R, p)``, rotation angle in [0, π]."""
    w = log3(rot)
    phi = np.linalg.norm(w, axis=-1)
    p = np.asarray(p, dtype=float)
    # V(w)⁻¹ = I - ½[w×] + e(φ)[w×]² with e = (1 - φ sin φ / (2 (1 - cos φ))) / φ² = c(φ).
    wxp = _cross(w, p)
    v = p - 0.5 * wxp + _coeff_c(phi)[..., None] * _cross(w, wxp)
    return np.concatenate([v, w], axis=-1)


def dexp6_inv_apply(xi: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``dexp6_inv(ξ) @ x`` for (..., 6) twists and vectors, without forming the matrix.

    With ``ad_ξ = [[w×, v×], [0, w×]]`` and ``f(z) = z / (1 - e⁻ᶻ)``, ``dexp6_inv(ξ) = f(ad_ξ)
    = [[F(w), DF(w)[v]], [0, F(w)]]`` where ``F(w) = I + ½[w×] + c(|w|)[w×]²`` is SO(3)'s
    inverse right Jacobian and ``DF(w)[v]`` its derivative along ``v``.
    """
    xi = np.asarray(xi, dtype=float)
    x = np.asarray(x, dtype=float)
    v, w = xi[..., :3], xi[..., 3:]
    lin, ang = x[..., :3], x[..., 3:]
    phi = np.linalg.norm(w, axis=-1)
    c = _coeff_c(phi)[..., None]
    d = _coeff_d(phi)[..., None]
    wxa = _cross(w, ang)
    wxwxa = _cross(w, wxa)
    out_ang = ang + 0.5 * wxa + c * wxwxa
    wxl = _cross(w, lin)
    vxa = _cross(v, ang)
    out_lin = (
        lin
        + 0.5 * wxl
        + c * _cross(w, wxl)
        + 0.5 * vxa
        + c * (_cross(w, vxa) + _cross(v, wxa))
        + d * _dot(w, v)[..., None] * wxwxa
    )
    return np.concatenate([out_lin, out_ang], axis=-1)


def dexp6_inv(xi: np.ndarray) -> np.ndarray:
    """The (..., 6, 6) matrices ``Jlog6(exp6(ξ))`` of twists ``ξ`` (..., 6)."""
    xi = np.asarray(xi, dtype=float)
    eye = np.broadcast_to(np.eye(6), xi.shape[:-1] + (6, 6))
    cols = [dexp6_inv_apply(xi, np.broadcast_to(eye[..., :, j], xi.shape)) for j in range(6)]
    return np.stack(cols, axis=-1)


def jlog6(rot: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Pinocchio's ``Jlog6`` (..., 6, 6) of placements ``(R, p)``: ``dexp6_inv(log6(R, p))``."""
    return dexp6_inv(log6(rot, p))


# ------------------------------------------------------------------ free-flyer configuration
def quat_xyzw_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a ⊗ b`` of quaternions stored ``(x, y, z, w)`` (..., 4)."""
    ax, ay, az, aw = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bx, by, bz, bw = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    return np.stack(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ],
        axis=-1,
    )


def quat_xyzw_exp(w: np.ndarray) -> np.ndarray:
    """Unit quaternions ``(x, y, z, w)`` (..., 4) of rotation vectors (..., 3) [rad]."""
    w = np.asarray(w, dtype=float)
    phi = np.linalg.norm(w, axis=-1)
    s = 0.5 * np.sinc(phi / (2.0 * np.pi))  # sin(φ/2) / φ
    return np.concatenate([s[..., None] * w, np.cos(0.5 * phi)[..., None]], axis=-1)


def rotation_from_quat_xyzw(quat: np.ndarray) -> np.ndarray:
    """Body-to-world rotation matrices (..., 3, 3) of quaternions ``(x, y, z, w)`` (..., 4)."""
    x, y, z, w = quat[..., 0], quat[..., 1], quat[..., 2], quat[..., 3]
    out = np.empty(quat.shape[:-1] + (3, 3))
    out[..., 0, 0] = 1.0 - 2.0 * (y * y + z * z)
    out[..., 0, 1] = 2.0 * (x * y - z * w)
    out[..., 0, 2] = 2.0 * (x * z + y * w)
    out[..., 1, 0] = 2.0 * (x * y + z * w)
    out[..., 1, 1] = 1.0 - 2.0 * (x * x + z * z)
    out[..., 1, 2] = 2.0 * (y * z - x * w)
    out[..., 2, 0] = 2.0 * (x * z - y * w)
    out[..., 2, 1] = 2.0 * (y * z + x * w)
    out[..., 2, 2] = 1.0 - 2.0 * (x * x + y * y)
    return out


def _rotate(quat: np.ndarray, vec: np.ndarray) -> np.ndarray:
    """``R(quat) vec`` for (x, y, z, w) quaternions: ``vec + 2 w (u × vec) + 2 u × (u × vec)``."""
    u, w = quat[..., :3], quat[..., 3:4]
    t = 2.0 * _cross(u, vec)
    return vec + w * t + _cross(u, t)


def integrate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``q ⊕ v`` (..., nq): Pinocchio's ``integrate`` for a free-flyer root then revolute joints.

    The root moves by ``exp6(v[..., :6])`` in its local frame: ``p⁺ = p + R(quat) t`` and
    ``quat⁺ = quat ⊗ exp(w)``, with ``(t, exp(w)) = exp6(v[..., :6])``; as Pinocchio does,
    ``quat⁺`` is taken in the hemisphere of ``quat`` and renormalised to first order. The
    other coordinates add ``v[..., 6:]``.
    """
    q = np.asarray(q, dtype=float)
    v = np.asarray(v, dtype=float)
    lin, w = v[..., :3], v[..., 3:6]
    phi = np.linalg.norm(w, axis=-1)
    wxv = _cross(w, lin)
    t = lin + _coeff_a(phi)[..., None] * wxv + _coeff_b(phi)[..., None] * _cross(w, wxv)
    quat = q[..., 3:7]
    out = np.empty(np.broadcast_shapes(q.shape, v.shape[:-1] + (q.shape[-1],)))
    out[..., :3] = q[..., :3] + _rotate(quat, t)
    res = quat_xyzw_multiply(quat, quat_xyzw_exp(w))
    res = np.where((_dot(res, quat) < 0.0)[..., None], -res, res)
    res = res * (0.5 * (3.0 - _dot(res, res)))[..., None]
    out[..., 3:7] = res
    out[..., 7:] = q[..., 7:] + v[..., 6:]
    return out
