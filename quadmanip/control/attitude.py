"""Bounded quaternion attitude law of Theorem 3.2 (paper eq. 20).

``Γi = −σ_Mi2(Γ̂arm_i + σ_Mi1(λi (wi + ρi qe_i)))`` with ``qe = qd⁻¹ ⊗ q`` taken with
``qe0 >= 0`` (README, conventions). The sign of eq. (20) is right: with an exact estimate
``Γ̂arm = Γarm`` and an unsaturated outer level, ``Γ + Γarm = −σ_Mi1(...)`` (README, difference 6).
Everything broadcasts over leading batch axes: quaternions ``(..., 4)``, vectors ``(..., 3)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .. import _validate as val
from ..params import PAPER_TORQUE_BOUNDS_NM
from .saturation import ARRAY_OPS, SCALAR_OPS

__all__ = [
    "AttitudeGains",
    "AttitudeOutput",
    "AttitudeController",
    "attitude_law",
    "attitude_torque",
    "attitude_torque_single",
]


@dataclass(frozen=True)
class AttitudeGains:
    """Gains and saturation levels of eq. (20), per body axis (roll, pitch, yaw).

    Attributes:
        lambda_: λi [N·m·s/rad], the rate gain.
        rho: ρi [rad/s], the attitude-to-rate ratio (``λi ρi = κ`` in Theorem 3.2).
        inner_limit_Nm: M_i1 [N·m], level of the inner saturation.
        outer_limit_Nm: M_i2 [N·m], level of the outer saturation (the torque bound).
    """

    lambda_: tuple[float, float, float] = (0.015, 0.015, 0.025)
    rho: tuple[float, float, float] = (10.0 / 3.0, 10.0 / 3.0, 2.0)
    inner_limit_Nm: tuple[float, float, float] = (0.15, 0.15, 0.15)
    outer_limit_Nm: tuple[float, float, float] = PAPER_TORQUE_BOUNDS_NM
    _arrays: tuple[np.ndarray, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        o = "AttitudeGains"
        for name in ("lambda_", "rho", "inner_limit_Nm", "outer_limit_Nm"):
            object.__setattr__(self, name, val.positive_vector(o, name, getattr(self, name)))
        arrays = tuple(
            np.array(getattr(self, n))
            for n in ("lambda_", "rho", "inner_limit_Nm", "outer_limit_Nm")
        )
        for a in arrays:
            a.flags.writeable = False
        object.__setattr__(self, "_arrays", arrays)

    @property
    def lambda_array(self) -> np.ndarray:
        """λ as a read-only (3,) array."""
        return self._arrays[0]

    @property
    def rho_array(self) -> np.ndarray:
        """ρ as a read-only (3,) array."""
        return self._arrays[1]

    @property
    def inner_limit_array(self) -> np.ndarray:
        """M_i1 as a read-only (3,) array [N·m]."""
        return self._arrays[2]

    @property
    def outer_limit_array(self) -> np.ndarray:
        """M_i2 as a read-only (3,) array [N·m]."""
        return self._arrays[3]

    @property
    def kappa(self) -> np.ndarray:
        """``κi = λi ρi`` [N·m]; Theorem 3.2 needs the same value on the three axes."""
        return self._arrays[0] * self._arrays[1]


@dataclass(frozen=True)
class AttitudeOutput:
    """Result of the attitude law (arrays broadcast over the batch axes).

    Attributes:
        torque_body_Nm: Γ (..., 3), body frame [N·m]; ``|Γi| <= M_i2``.
        error_quat_wxyz: ``qe = qd⁻¹ ⊗ q`` (..., 4) with ``qe0 >= 0``.
        inner_saturated: (..., 3) True where σ_Mi1 was active.
        outer_saturated: (..., 3) True where σ_Mi2 was active.
    """

    torque_body_Nm: np.ndarray
    error_quat_wxyz: np.ndarray
    inner_saturated: np.ndarray
    outer_saturated: np.ndarray


def attitude_law(ops, gains: AttitudeGains, q, qd, w, gamma_hat):
    """Eq. (20) written once over a backend (:data:`SCALAR_OPS` or :data:`ARRAY_OPS`).

    ``q``, ``qd``: 4 components each; ``w``, ``gamma_hat``: 3 components (floats or arrays).
    Returns ``(torque, qe, inner_active, outer_active)`` as tuples of components.
    ``qe = qd⁻¹ ⊗ q`` is the Hamilton product of :mod:`quadmanip.quaternion` written out,
    then put in the hemisphere ``qe0 >= 0``.
    """
    q0, q1, q2, q3 = q
    d0, d1, d2, d3 = qd
    e0 = d0 * q0 + d1 * q1 + d2 * q2 + d3 * q3
    e1 = d0 * q1 - d1 * q0 - d2 * q3 + d3 * q2
    e2 = d0 * q2 + d1 * q3 - d2 * q0 - d3 * q1
    e3 = d0 * q3 - d1 * q2 + d2 * q1 - d3 * q0
    sign = ops.select(ops.lt(e0, 0.0), -1.0, 1.0)
    qe = (sign * e0, sign * e1, sign * e2, sign * e3)
    lam, rho, m1, m2 = gains.lambda_, gains.rho, gains.inner_limit_Nm, gains.outer_limit_Nm
    torque, inner_active, outer_active = [], [], []
    for i in range(3):
        inner, a_in = ops.sat(lam[i] * (w[i] + rho[i] * qe[i + 1]), m1[i])
        outer, a_out = ops.sat(gamma_hat[i] + inner, m2[i])
        torque.append(-outer)
        inner_active.append(a_in)
        outer_active.append(a_out)
    return tuple(torque), qe, tuple(inner_active), tuple(outer_active)


def attitude_torque(
    gains: AttitudeGains,
    quat_wxyz: np.ndarray,
    quat_desired_wxyz: np.ndarray,
    rate_body_rad_s: np.ndarray,
    gamma_arm_hat_Nm: np.ndarray,
) -> AttitudeOutput:
    """Eq. (20): ``Γ = −σ_M2(Γ̂arm + σ_M1(λ (w + ρ qe_v)))``, componentwise, broadcast.

    Args:
        gains: The gains and levels.
        quat_wxyz: Attitude q (..., 4), ``(w, x, y, z)``, body to world.
        quat_desired_wxyz: Desired attitude qd (..., 4), ``(w, x, y, z)``.
        rate_body_rad_s: Body angular velocity w (..., 3) [rad/s].
        gamma_arm_hat_Nm: Estimate of the arm torque on the base Γ̂arm (..., 3) [N·m].
    """
    q, qd = np.asarray(quat_wxyz, dtype=float), np.asarray(quat_desired_wxyz, dtype=float)
    w, gh = np.asarray(rate_body_rad_s, dtype=float), np.asarray(gamma_arm_hat_Nm, dtype=float)
    shape = np.broadcast_shapes(q.shape[:-1], qd.shape[:-1], w.shape[:-1], gh.shape[:-1])
    torque, qe, inner, outer = attitude_law(
        ARRAY_OPS,
        gains,
        [q[..., i] for i in range(4)],
        [qd[..., i] for i in range(4)],
        [w[..., i] for i in range(3)],
        [gh[..., i] for i in range(3)],
    )

    def stack(parts):
        return np.stack([np.broadcast_to(p, shape) for p in parts], axis=-1)

    return AttitudeOutput(stack(torque), stack(qe), stack(inner), stack(outer))


def attitude_torque_single(
    gains: AttitudeGains,
    quat_wxyz: np.ndarray,
    quat_desired_wxyz: np.ndarray,
    rate_body_rad_s: np.ndarray,
    gamma_arm_hat_Nm: np.ndarray,
) -> AttitudeOutput:
    """:func:`attitude_torque` for one state (same law, Python-float backend)."""
    torque, qe, inner, outer = attitude_law(
        SCALAR_OPS,
        gains,
        [float(x) for x in quat_wxyz],
        [float(x) for x in quat_desired_wxyz],
        [float(x) for x in rate_body_rad_s],
        [float(x) for x in gamma_arm_hat_Nm],
    )
    return AttitudeOutput(np.array(torque), np.array(qe), np.array(inner), np.array(outer))


class AttitudeController:
    """Eq. (20) with frozen gains; :meth:`compute` is pure (no state)."""

    def __init__(self, gains: AttitudeGains | None = None) -> None:
        self.gains = gains or AttitudeGains()

    def compute(
        self,
        quat_wxyz: np.ndarray,
        quat_desired_wxyz: np.ndarray,
        rate_body_rad_s: np.ndarray,
        gamma_arm_hat_Nm: np.ndarray,
    ) -> AttitudeOutput:
        """See :func:`attitude_torque` (one state: the Python-float backend)."""
        if np.ndim(quat_wxyz) == 1 and np.ndim(quat_desired_wxyz) == 1:
            return attitude_torque_single(
                self.gains, quat_wxyz, quat_desired_wxyz, rate_body_rad_s, gamma_arm_hat_Nm
            )
        return attitude_torque(
            self.gains, quat_wxyz, quat_desired_wxyz, rate_body_rad_s, gamma_arm_hat_Nm
        )
