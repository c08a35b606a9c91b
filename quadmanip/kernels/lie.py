"""Lie-group kernels of the free flyer (SE(3)) and of the pivot (SO(3)), Pinocchio's conventions.

A configuration of the free flyer is ``(px, py, pz, qx, qy, qz, qw)``: position in the world
[m] and Pinocchio's ``(x, y, z, w)`` quaternion; a twist ``(ρ, ω)`` is (linear, angular) in the
LOCAL (body) frame, as Pinocchio's ``v``. The functions match Pinocchio's:

* :func:`exp6`: ``pin.exp6_quat``; ``_compose(config, exp6(θ), True)`` is ``pin.integrate`` of
  the free-flyer joint, ``M ⊕ θ = M exp6(θ)`` (quaternion hemisphere kept, first-order
  renormalisation);
* :func:`dexp_inv_se3`: ``pin.Jlog6(pin.exp6(θ)) @ ξ``, the inverse of the right Jacobian of
  ``exp6`` at θ (``dexp⁻¹``), for ``|ω| < π``;
* :func:`integrate_so3`, :func:`dexp_inv_so3`: the same for the spherical root of the pivot.

Unlike ``pin.Jlog6`` / ``pin.Jlog3`` (whose ``1 − cos θ`` loses up to ~1e-8 for rotation
angles between ~1.2e-4 and 3e-3 rad, which a 1 ms step meets at body rates of ~0.1-3 rad/s;
measured in ``tests/test_kernels_lie.py``), the coefficients here are exact to round-off at
every angle: Taylor series (Bernoulli numbers) below 0.25 rad, closed forms in half angles
above. This is the project's one statement of that loss; other modules point here.
"""

from __future__ import annotations

import math

from . import kernel

__all__ = [
    "SERIES_ANGLE_RAD",
    "exp6",
    "dexp_inv_se3",
    "integrate_so3",
    "dexp_inv_so3",
]

SERIES_ANGLE_RAD = 0.25
"""Below this rotation angle [rad] the coefficients come from their Taylor series."""


@kernel
def _exp_coefficients(t2):
    """``(cos(t/2), sin(t/2)/(t/2), (1 − cos t)/t², (t − sin t)/t³)`` for ``t² = |ω|²``."""
    t = math.sqrt(t2)
    x = 0.5 * t
    c, s = math.cos(x), math.sin(x)
    sinc = s / x if x > 0.0 else 1.0
    a_wxv = 0.5 * sinc * sinc
    if t < 0.25:  # SERIES_ANGLE_RAD; (t - sin t)/t³ = Σ (-1)^n t^(2n) / (2n+3)!
        a_w2 = 1.0 / 6.0 + t2 * (
            -1.0 / 120.0
            + t2 * (1.0 / 5040.0 + t2 * (-1.0 / 362880.0 + t2 * (1.0 / 39916800.0
                    + t2 * (-1.0 / 6227020800.0))))
        )
    else:
        a_w2 = (t - 2.0 * s * c) / (t * t2)
    return c, sinc, a_wxv, a_w2


@kernel
def _jlog_coefficients(t2):
    """``(d, α, β̇/θ)`` of Pinocchio's Jlog3/Jlog6 for ``t² = θ²``: ``d = (θ/2) cot(θ/2)``,
    ``α = β = (1 − d)/θ²``, ``β̇/θ = α'(θ)/θ``; series (Bernoulli numbers) below 0.25 rad."""
    t = math.sqrt(t2)
    if t < 0.25:  # SERIES_ANGLE_RAD
        alpha = 1.0 / 12.0 + t2 * (
            1.0 / 720.0
            + t2 * (1.0 / 30240.0 + t2 * (1.0 / 1209600.0 + t2 * (1.0 / 47900160.0
                    + t2 * (691.0 / 1307674368000.0))))
        )
        beta_dot = 1.0 / 360.0 + t2 * (
            1.0 / 7560.0
            + t2 * (1.0 / 201600.0 + t2 * (1.0 / 5987520.0 + t2 * (691.0 / 130767436800.0
                    + t2 * (1.0 / 6227020800.0))))
        )
        return 1.0 - t2 * alpha, alpha, beta_dot
    x = 0.5 * t
    s, c = math.sin(x), math.cos(x)
    d = x * c / s
    alpha = (1.0 - d) / t2
    # Pinocchio's -2/θ⁴ + (1 + sin θ/θ) / (θ² 2 (1 - cos θ)), with 1 - cos θ = 2 sin²(θ/2).
    beta_dot = -2.0 / (t2 * t2) + (1.0 + 2.0 * s * c / t) / (4.0 * t2 * s * s)
    return d, alpha, beta_dot


@kernel
def exp6(twist):
    """``exp6`` of a body twist ``(ρ, ω)`` as ``(px, py, pz, qx, qy, qz, qw)``
    (``pin.exp6_quat``): translation ``ρ + a (ω×ρ) + b ω×(ω×ρ)`` and quaternion of ``exp3(ω)``."""
    rx, ry, rz, wx, wy, wz = twist[0], twist[1], twist[2], twist[3], twist[4], twist[5]
    c, sinc, a_wxv, a_w2 = _exp_coefficients(wx * wx + wy * wy + wz * wz)
    cx, cy, cz = wy * rz - wz * ry, wz * rx - wx * rz, wx * ry - wy * rx  # ω × ρ
    ccx, ccy, ccz = wy * cz - wz * cy, wz * cx - wx * cz, wx * cy - wy * cx  # ω × (ω × ρ)
    h = 0.5 * sinc
    return (
        rx + a_wxv * cx + a_w2 * ccx,
        ry + a_wxv * cy + a_w2 * ccy,
        rz + a_wxv * cz + a_w2 * ccz,
        h * wx,
        h * wy,
        h * wz,
        c,
    )


@kernel
def _compose(q, e, flip):
    """``(p, quat) ∘ (e_p, e_quat)`` for 7-vectors in Pinocchio order: ``p + R(quat) e_p`` and
    ``quat ⊗ e_quat``, hemisphere of ``quat`` kept when ``flip``, first-order renormalised."""
    x, y, z, w = q[3], q[4], q[5], q[6]
    ex, ey, ez, ew = e[3], e[4], e[5], e[6]
    vx, vy, vz = e[0], e[1], e[2]
    # R(quat) v = v + 2w (u × v) + 2 u × (u × v), u = (x, y, z)
    ux, uy, uz = 2.0 * (y * vz - z * vy), 2.0 * (z * vx - x * vz), 2.0 * (x * vy - y * vx)
    px = q[0] + vx + w * ux + (y * uz - z * uy)
    py = q[1] + vy + w * uy + (z * ux - x * uz)
    pz = q[2] + vz + w * uz + (x * uy - y * ux)
    rw = w * ew - x * ex - y * ey - z * ez
    rx = w * ex + x * ew + y * ez - z * ey
    ry = w * ey - x * ez + y * ew + z * ex
    rz = w * ez + x * ey - y * ex + z * ew
    if flip and rx * x + ry * y + rz * z + rw * w < 0.0:
        rx, ry, rz, rw = -rx, -ry, -rz, -rw
    k = (3.0 - (rx * rx + ry * ry + rz * rz + rw * rw)) * 0.5
    return px, py, pz, rx * k, ry * k, rz * k, rw * k


@kernel
def _jlog3_apply(d, alpha, wx, wy, wz, x0, x1, x2):
    """``Jlog3 · x = d x + α (ω·x) ω + ½ ω × x``."""
    k = alpha * (wx * x0 + wy * x1 + wz * x2)
    return (
        d * x0 + k * wx + 0.5 * (wy * x2 - wz * x1),
        d * x1 + k * wy + 0.5 * (wz * x0 - wx * x2),
        d * x2 + k * wz + 0.5 * (wx * x1 - wy * x0),
    )


@kernel
def _dexp_inv_se3_given(twist, xi, p0, p1, p2):
    """:func:`dexp_inv_se3` with the translation ``p`` of ``exp6(twist)`` already known."""
    wx, wy, wz = twist[3], twist[4], twist[5]
    t2 = wx * wx + wy * wy + wz * wz
    d, beta, beta_dot = _jlog_coefficients(t2)
    y0, y1, y2 = _jlog3_apply(d, beta, wx, wy, wz, xi[3], xi[4], xi[5])
    a0, a1, a2 = _jlog3_apply(d, beta, wx, wy, wz, xi[0], xi[1], xi[2])
    # B y = C (A ξ_ang) with C = v3 ωᵀ + β ω pᵀ + β (ωᵀp) I + ½ [p]×,
    # v3 = (β̇/θ)(ωᵀp) ω − (θ² β̇/θ + 2β) p  (Pinocchio's Jlog6).
    wtp = wx * p0 + wy * p1 + wz * p2
    k1 = beta_dot * wtp
    k2 = t2 * beta_dot + 2.0 * beta
    wty = wx * y0 + wy * y1 + wz * y2
    pty = p0 * y0 + p1 * y1 + p2 * y2
    bw = beta * wtp
    bp = beta * pty
    b0 = (k1 * wx - k2 * p0) * wty + bp * wx + bw * y0 + 0.5 * (p1 * y2 - p2 * y1)
    b1 = (k1 * wy - k2 * p1) * wty + bp * wy + bw * y1 + 0.5 * (p2 * y0 - p0 * y2)
    b2 = (k1 * wz - k2 * p2) * wty + bp * wz + bw * y2 + 0.5 * (p0 * y1 - p1 * y0)
    return a0 + b0, a1 + b1, a2 + b2, y0, y1, y2


@kernel
def dexp_inv_se3(twist, xi):
    """``Jlog6(exp6(twist)) · xi`` (6-tuple): the body-twist rate θ̇ with ``J(θ) θ̇ = ξ``,
    J the right Jacobian of exp6 at θ (for a rotation angle ``|ω| < π``)."""
    e = exp6(twist)
    return _dexp_inv_se3_given(twist, xi, e[0], e[1], e[2])


@kernel
def integrate_so3(quat_xyzw, omega):
    """``pin.integrate`` of a spherical joint: ``quat ⊗ exp3(ω)``, first-order renormalised
    (4-tuple ``(x, y, z, w)``)."""
    wx, wy, wz = omega[0], omega[1], omega[2]
    c, sinc, _, _ = _exp_coefficients(wx * wx + wy * wy + wz * wz)
    h = 0.5 * sinc
    e = (0.0, 0.0, 0.0, h * wx, h * wy, h * wz, c)
    q = (0.0, 0.0, 0.0, quat_xyzw[0], quat_xyzw[1], quat_xyzw[2], quat_xyzw[3])
    r = _compose(q, e, False)
    return r[3], r[4], r[5], r[6]


@kernel
def dexp_inv_so3(omega, xi):
    """``Jlog3(exp3(ω)) · xi`` (3-tuple), for a rotation angle ``|ω| < π``."""
    wx, wy, wz = omega[0], omega[1], omega[2]
    d, alpha, _ = _jlog_coefficients(wx * wx + wy * wy + wz * wz)
    return _jlog3_apply(d, alpha, wx, wy, wz, xi[0], xi[1], xi[2])
