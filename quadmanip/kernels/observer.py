"""The torque-bias observer (:class:`quadmanip.controllers.disturbance_observer.TorqueObserver`)
on floats: ``ż = Γ + Γ̂arm + d̂ − w × J w``, ``d̂ = L (J w − z)`` clipped to ``±d_max``, with
anti-windup of ``z``. ``inertia`` is J [kg·m²] about O, base frame, row-major (9 floats);
vectors are 3 floats, base frame (see :mod:`quadmanip.kernels`).
"""

from __future__ import annotations

from . import kernel

__all__ = ["observer_momentum", "observer_estimate", "observer_update"]


@kernel
def observer_momentum(inertia, rate_body_rad_s):
    """``J w`` [N·m·s] (3-tuple): the base's angular momentum of the locked vehicle; the
    observer's state at d̂ = 0."""
    j, w = inertia, rate_body_rad_s
    return (
        j[0] * w[0] + j[1] * w[1] + j[2] * w[2],
        j[3] * w[0] + j[4] * w[1] + j[5] * w[2],
        j[6] * w[0] + j[7] * w[1] + j[8] * w[2],
    )


@kernel
def _clip(x, lo, hi):
    return min(max(x, lo), hi)


@kernel
def observer_estimate(inertia, bandwidth_rad_s, limit_Nm, z_Nms, rate_body_rad_s):
    """d̂ = clip(L (J w − z), ±d_max) [N·m] (3-tuple)."""
    jw = observer_momentum(inertia, rate_body_rad_s)
    lim, k = limit_Nm, bandwidth_rad_s
    return (
        _clip(k * (jw[0] - z_Nms[0]), -lim[0], lim[0]),
        _clip(k * (jw[1] - z_Nms[1]), -lim[1], lim[1]),
        _clip(k * (jw[2] - z_Nms[2]), -lim[2], lim[2]),
    )


@kernel
def observer_update(inertia, bandwidth_rad_s, limit_Nm, z_Nms, rate_body_rad_s,
                    torque_cmd_body_Nm, gamma_arm_hat_Nm, dt_s):
    """``z`` after ``dt_s`` [s] (explicit Euler) with the commanded torque and the known
    feed-forward [N·m] of this step, kept where d̂ stays within its clip (anti-windup);
    3-tuple [N·m·s]."""
    w = rate_body_rad_s
    jw = observer_momentum(inertia, w)
    d = observer_estimate(inertia, bandwidth_rad_s, limit_Nm, z_Nms, w)
    tq, gh, lim, k = torque_cmd_body_Nm, gamma_arm_hat_Nm, limit_Nm, bandwidth_rad_s
    c0 = w[1] * jw[2] - w[2] * jw[1]  # w × J w
    c1 = w[2] * jw[0] - w[0] * jw[2]
    c2 = w[0] * jw[1] - w[1] * jw[0]
    z0 = z_Nms[0] + dt_s * (tq[0] + gh[0] + d[0] - c0)
    z1 = z_Nms[1] + dt_s * (tq[1] + gh[1] + d[1] - c1)
    z2 = z_Nms[2] + dt_s * (tq[2] + gh[2] + d[2] - c2)
    return (
        _clip(z0, jw[0] - lim[0] / k, jw[0] + lim[0] / k),
        _clip(z1, jw[1] - lim[1] / k, jw[1] + lim[1] / k),
        _clip(z2, jw[2] - lim[2] / k, jw[2] + lim[2] / k),
    )
